//! The host side of an experiment: check the input against the device, upload it (or
//! stream it, for an input longer than the device's memory), start, collect the record
//! while keeping the link alive (and the device's stream buffer filled), and end with the
//! device's counters. A run that does not complete returns what arrived, marked as partial.

use crate::error::{code_name, DeviceError, Result};
use crate::frame::VERSION;
use crate::link::{split, Sender, Transport};
use crate::message::{samples_per_frame, Caps, Done, Message, PlayMode};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Time allowed for each answer outside the run (CAPS, ACK).
const ANSWER: Duration = Duration::from_secs(5);
/// Pings while the device plays, to feed its watchdog.
const PING_EVERY: Duration = Duration::from_millis(100);

/// One run's record: a channel per device output and extra, in CAPS order.
#[derive(Clone, PartialEq)]
pub struct Run {
    /// `outputs` then `extras`, each as long as the samples received.
    pub channels: Vec<Vec<f64>>,
    /// The device's counters, `None` when its DONE never came.
    pub done: Option<Done>,
    /// Wall time of the run, s.
    pub seconds: f64,
    /// From the device's memory or streamed.
    pub mode: PlayMode,
}

impl std::fmt::Debug for Run {
    /// The counts, not the samples: a record is too long to print.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Run")
            .field("channels", &self.channels.len())
            .field("samples", &self.channels.first().map_or(0, Vec::len))
            .field("done", &self.done)
            .field("seconds", &self.seconds)
            .field("mode", &self.mode)
            .finish()
    }
}

/// Why a session did not complete, and what arrived before it failed.
#[derive(Debug)]
pub struct Failed {
    /// The cause.
    pub error: DeviceError,
    /// The device's CAPS, where they came.
    pub caps: Option<Caps>,
    /// Complete runs before the failing one, then the failing run's samples.
    pub runs: Vec<Run>,
}

impl std::fmt::Display for Failed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

/// Checks an input (one channel a sample) against a device's CAPS (its |u| and slew, and
/// its length for the mode) and chooses the mode: `asked`, or for `None` play when the
/// input fits the device's memory and stream when it does not.
pub fn check_input(caps: &Caps, u: &[f64], asked: Option<PlayMode>) -> Result<PlayMode> {
    if caps.inputs.len() != 1 {
        return Err(DeviceError::Limit(format!(
            "the device has {} inputs; acquire plays one",
            caps.inputs.len()
        )));
    }
    if u.is_empty() {
        return Err(DeviceError::Limit("the input has no samples".into()));
    }
    let fits = u.len() <= caps.max_samples as usize;
    let streams = caps.stream_buffer > 0;
    let mode = match (asked, fits, streams) {
        (Some(PlayMode::Play), false, _) => {
            return Err(DeviceError::Limit(format!(
                "the input has {} samples; the device stores 1 to {}{}",
                u.len(),
                caps.max_samples,
                if streams {
                    " (it streams: ask for stream mode)"
                } else {
                    ""
                }
            )))
        }
        (Some(PlayMode::Stream), _, false) | (None, false, false) => {
            return Err(DeviceError::Limit(format!(
                "the input has {} samples; the device stores 1 to {} and does not stream (its stream buffer is 0)",
                u.len(),
                caps.max_samples
            )))
        }
        (Some(m), _, _) => m,
        (None, true, _) => PlayMode::Play,
        (None, false, true) => PlayMode::Stream,
    };
    if mode == PlayMode::Stream && u.len() > u32::MAX as usize {
        return Err(DeviceError::Limit(format!(
            "the input has {} samples; a stream holds at most 2^32 - 1",
            u.len()
        )));
    }
    if let Some(why) = caps.limit_breach(0.0, 0, u) {
        return Err(DeviceError::Limit(format!("the input's {why}")));
    }
    Ok(mode)
}

/// Faults the host injects, for the tests of a device's underrun handling.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HostFaults {
    /// Streaming: once this many samples have been sent, send no STREAM chunk for this long
    /// (pings go on, so the device's watchdog stays fed and only its buffer runs dry).
    pub feed_stall: Option<(u32, Duration)>,
}

/// What the host is asked to do.
#[derive(Debug, Clone, Default)]
pub struct Request<'a> {
    /// The input, one value a sample.
    pub input: &'a [f64],
    /// Runs of the same input.
    pub repeat: usize,
    /// The device's watchdog, ms; 0 for its default.
    pub watchdog_ms: u32,
    /// Play from memory or stream; `None`: play when the input fits the device's memory,
    /// else stream.
    pub mode: Option<PlayMode>,
    /// Faults to inject.
    pub faults: HostFaults,
}

/// Runs a session: HELLO, the checks `check(caps)` (the caller's: sample rate, guard), then
/// `repeat` times UPLOAD, START, DATA until DONE (or, streaming, STREAM chunks before and
/// during the run). `progress` sees the channels received so far of the present run and its
/// length after every DATA block; it returns false to stop: the host sends ABORT, the
/// device ramps down, and the session fails with what arrived.
pub fn acquire(
    transport: Box<dyn Transport>,
    request: &Request,
    check: &mut dyn FnMut(&Caps) -> Result<()>,
    progress: &mut dyn FnMut(&[Vec<f64>], usize) -> bool,
) -> std::result::Result<(Caps, Vec<Run>), Box<Failed>> {
    let mut caps = None;
    let mut runs = Vec::new();
    let result = session(transport, request, check, progress, &mut caps, &mut runs);
    match result {
        Ok(()) => Ok((caps.expect("a session that succeeded had CAPS"), runs)),
        Err(error) => Err(Box::new(Failed { error, caps, runs })),
    }
}

/// The host's side of the stream buffer: what was sent, what is known to have left the
/// device's buffer (from ACK's buffered count and from the samples recorded), and the
/// chunks awaiting their ACK. It never sends more than the buffer can hold: the samples in
/// the buffer are at most `sent - consumed`, since the device only ever consumes more.
struct Feed<'a> {
    input: &'a [f64],
    capacity: usize,
    sent: usize,
    consumed: usize,
    unacked: VecDeque<(u32, usize)>,
    stall: Option<(u32, Duration)>,
    stalled_since: Option<Instant>,
}

impl<'a> Feed<'a> {
    fn new(input: &'a [f64], capacity: u32, faults: &HostFaults) -> Feed<'a> {
        Feed {
            input,
            capacity: capacity as usize,
            sent: 0,
            consumed: 0,
            unacked: VecDeque::new(),
            stall: faults.feed_stall,
            stalled_since: None,
        }
    }

    /// Samples the buffer can surely take now.
    fn room(&self) -> usize {
        self.capacity - (self.sent - self.consumed)
    }

    fn stalled(&mut self) -> bool {
        let Some((at, how_long)) = self.stall else {
            return false;
        };
        if self.sent < at as usize {
            return false;
        }
        let since = *self.stalled_since.get_or_insert_with(Instant::now);
        since.elapsed() < how_long
    }

    /// The next chunk, `first..end`, when the buffer has room for one worth sending (a
    /// quarter of the buffer, or the rest of the input); counted as sent in frame `seq`.
    fn next_chunk(&mut self, seq: u32) -> Option<(usize, usize)> {
        let left = self.input.len() - self.sent;
        if left == 0 || self.stalled() {
            return None;
        }
        let room = self.room();
        if room < left.min((self.capacity / 4).max(1)) {
            return None;
        }
        let mut k = room.min(left).min(samples_per_frame(1));
        if let Some((at, _)) = self.stall.filter(|(at, _)| self.sent < *at as usize) {
            k = k.min(at as usize - self.sent);
        }
        let first = self.sent;
        self.sent += k;
        self.unacked.push_back((seq, self.sent));
        Some((first, self.sent))
    }

    /// Sends the next chunk, if there is one to send now; whether it sent.
    fn send_one(&mut self, tx: &mut Sender) -> Result<bool> {
        let Some((first, end)) = self.next_chunk(tx.next_seq()) else {
            return Ok(false);
        };
        tx.send(&Message::Stream {
            first: first as u32,
            values: self.input[first..end].to_vec(),
        })?;
        Ok(true)
    }

    /// Sends chunks while there is room.
    fn top_up(&mut self, tx: &mut Sender) -> Result<()> {
        while self.send_one(tx)? {}
        Ok(())
    }

    /// An ACK: the chunk it names, and the samples buffered when it was taken.
    fn ack(&mut self, seq: u32, buffered: u32) -> Result<()> {
        let Some((due, end)) = self.unacked.pop_front() else {
            return Err(DeviceError::Protocol(format!(
                "ACK of frame {seq} with no STREAM chunk awaiting one"
            )));
        };
        if seq != due || buffered as usize > end || buffered as usize > self.capacity {
            return Err(DeviceError::Protocol(format!(
                "ACK of frame {seq} with {buffered} samples buffered where frame {due} (up to sample {end}) was due, in a buffer of {}",
                self.capacity
            )));
        }
        self.consumed = self.consumed.max(end - buffered as usize);
        Ok(())
    }

    /// Samples recorded: each of them has left the buffer.
    fn recorded(&mut self, samples: usize) {
        self.consumed = self.consumed.max(samples.min(self.sent));
    }
}

fn session(
    transport: Box<dyn Transport>,
    request: &Request,
    check: &mut dyn FnMut(&Caps) -> Result<()>,
    progress: &mut dyn FnMut(&[Vec<f64>], usize) -> bool,
    caps_out: &mut Option<Caps>,
    runs: &mut Vec<Run>,
) -> Result<()> {
    let (mut tx, rx) = split(transport)?;
    tx.send(&Message::Hello {
        version: VERSION,
        host: "gimbal-sysid acquire".into(),
    })?;
    let caps = match rx.expect(ANSWER, "CAPS")? {
        Message::Caps(c) => c,
        other => return Err(unexpected(other, "CAPS")),
    };
    *caps_out = Some(caps.clone());
    let mode = check_input(&caps, request.input, request.mode)?;
    check(&caps)?;
    let width = caps.outputs.len() + caps.extras.len();
    let n = request.input.len();
    for _ in 0..request.repeat.max(1) {
        let mut feed = None;
        match mode {
            PlayMode::Play => {
                for (k, chunk) in request.input.chunks(samples_per_frame(1)).enumerate() {
                    tx.send(&Message::Upload {
                        first: (k * samples_per_frame(1)) as u32,
                        values: chunk.to_vec(),
                    })?;
                    match rx.expect(ANSWER, "ACK")? {
                        Message::Ack { .. } => {}
                        other => return Err(unexpected(other, "ACK")),
                    }
                }
            }
            PlayMode::Stream => {
                // The buffer filled before START, each chunk acknowledged.
                let mut f = Feed::new(request.input, caps.stream_buffer, &request.faults);
                while f.send_one(&mut tx)? {
                    match rx.expect(ANSWER, "ACK")? {
                        Message::Ack { seq, stored } => f.ack(seq, stored)?,
                        other => return Err(unexpected(other, "ACK")),
                    }
                }
                feed = Some(f);
            }
        }
        // Each repeat uploads (or streams) again: the device forgets its input after a
        // run, so a repeat plays exactly what was checked.
        tx.send(&Message::Start {
            mode,
            samples: n as u32,
            watchdog_ms: request.watchdog_ms,
        })?;
        runs.push(Run {
            channels: vec![Vec::with_capacity(n); width],
            done: None,
            seconds: 0.0,
            mode,
        });
        let run = runs.last_mut().expect("just pushed");
        let started = Instant::now();
        let mut pinged = Instant::now();
        let mut token = 0u32;
        // Generous: the run's own length plus time for the device to start and finish.
        let deadline = started + Duration::from_secs_f64(n as f64 / caps.sample_rate * 2.0 + 10.0);
        // An ERROR while the run plays: the device says why it ends, then sends DONE.
        let mut failure: Option<(DeviceError, Instant)> = None;
        let mut aborting = false;
        let done = loop {
            if failure.as_ref().is_some_and(|(_, by)| Instant::now() > *by) {
                return Err(failure.expect("checked").0);
            }
            if Instant::now() > deadline {
                return Err(DeviceError::Link(
                    "the run took more than twice its length; the device is not playing".into(),
                ));
            }
            if pinged.elapsed() >= PING_EVERY {
                tx.send(&Message::Ping(token))?;
                token = token.wrapping_add(1);
                pinged = Instant::now();
            }
            if let (Some(f), None) = (feed.as_mut(), &failure) {
                f.top_up(&mut tx)?;
            }
            let got = match rx.recv(PING_EVERY) {
                Ok(m) => m,
                // The link closed after the device said why: its reason is the error.
                Err(e) => return Err(failure.map_or(e, |(f, _)| f)),
            };
            match got {
                Some(Message::Data { first, values }) => {
                    let have = run.channels[0].len();
                    if first as usize != have || values.len() % width != 0 {
                        return Err(DeviceError::Protocol(format!(
                            "DATA for sample {first} with {} values where sample {have} in rows of {width} was due",
                            values.len()
                        )));
                    }
                    for row in values.chunks_exact(width) {
                        for (ch, v) in run.channels.iter_mut().zip(row) {
                            ch.push(*v);
                        }
                    }
                    if let Some(f) = feed.as_mut() {
                        f.recorded(run.channels[0].len());
                    }
                    if !progress(&run.channels, n) && !aborting {
                        // Asked to stop: the device ramps down and ends with DONE (aborted).
                        tx.send(&Message::Abort {
                            code: crate::error::code::HOST_ABORT,
                            text: "aborted from the host".into(),
                        })?;
                        aborting = true;
                    }
                }
                Some(Message::Ack { seq, stored }) if feed.is_some() => {
                    feed.as_mut().expect("streaming").ack(seq, stored)?;
                }
                Some(Message::Done(d)) => break d,
                Some(Message::Pong(_)) | None => {}
                Some(Message::Error { code, text }) => {
                    if failure.is_none() {
                        failure =
                            Some((DeviceError::Device { code, text }, Instant::now() + ANSWER));
                    }
                }
                Some(other) => return Err(unexpected(other, "DATA or DONE")),
            }
        };
        run.seconds = started.elapsed().as_secs_f64();
        run.done = Some(done);
        if let Some((e, _)) = failure {
            return Err(e);
        }
        if let Some(c) = done.aborted {
            return Err(DeviceError::Device {
                code: c,
                text: format!("the run was aborted after {} of {n} samples ({}); the device ramped its input to 0 V", done.samples, code_name(c)),
            });
        }
        if run.channels[0].len() != n || done.samples as usize != n {
            return Err(DeviceError::Protocol(format!(
                "DONE after {} samples received of {n} ({} played)",
                run.channels[0].len(),
                done.samples
            )));
        }
    }
    Ok(())
}

fn unexpected(m: Message, wanted: &str) -> DeviceError {
    match m {
        Message::Error { code, text } => DeviceError::Device { code, text },
        other => DeviceError::Protocol(format!("{} where {wanted} was due", other.name())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::ChannelInfo;

    fn caps(max_samples: u32, stream_buffer: u32) -> Caps {
        Caps {
            name: "test".into(),
            version: 1,
            sample_rate: 2500.0,
            inputs: vec![ChannelInfo::new("u", "V")],
            outputs: vec![ChannelInfo::new("y", "rad/s")],
            extras: vec![],
            max_samples,
            stream_buffer,
            u_max: 1.0,
            slew_max: 2500.0,
            angle_limit: 0.0,
            watchdog_ms: 500,
        }
    }

    #[test]
    fn the_mode_is_play_when_the_input_fits_and_stream_when_it_does_not() {
        let u = vec![0.0; 100];
        let c = |m, b| check_input(&caps(m, b), &u, None);
        assert_eq!(c(100, 0).unwrap(), PlayMode::Play);
        assert_eq!(c(100, 10).unwrap(), PlayMode::Play);
        assert_eq!(c(99, 10).unwrap(), PlayMode::Stream);
        let e = c(99, 0).unwrap_err().to_string();
        assert!(
            e.contains("1 to 99") && e.contains("does not stream"),
            "{e}"
        );
        let asked = |m, b, mode| check_input(&caps(m, b), &u, Some(mode));
        assert_eq!(asked(100, 10, PlayMode::Stream).unwrap(), PlayMode::Stream);
        let e = asked(100, 0, PlayMode::Stream).unwrap_err().to_string();
        assert!(e.contains("does not stream"), "{e}");
        let e = asked(99, 10, PlayMode::Play).unwrap_err().to_string();
        assert!(e.contains("ask for stream mode"), "{e}");
        // The limits hold in either mode, and an empty input is refused.
        let mut bad = u.clone();
        bad[50] = 1.5;
        let e = check_input(&caps(10, 10), &bad, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sample 50"), "{e}");
        assert!(check_input(&caps(10, 10), &[], None).is_err());
    }

    /// A device that takes what arrives and plays a random amount between messages: the
    /// host never sends more than the buffer holds, whatever the ACKs and DATA tell it.
    #[test]
    fn the_feed_never_overfills_the_buffer() {
        use rand::RngExt;
        let mut rng = sysid_core::rng::seeded(3);
        for capacity in [1u32, 2, 7, 100, 1000, 9000] {
            let input = vec![0.0; 30_000];
            let mut feed = Feed::new(&input, capacity, &HostFaults::default());
            let (mut buffered, mut played, mut arrived) = (0usize, 0usize, 0usize);
            let mut seq = 0u32;
            while played < input.len() {
                if let Some((first, end)) = feed.next_chunk(seq) {
                    assert_eq!(first, arrived);
                    arrived = end;
                    buffered += end - first;
                    assert!(buffered <= capacity as usize, "{capacity}: {buffered}");
                    feed.ack(seq, buffered as u32).unwrap();
                    seq += 1;
                }
                let k = rng.random_range(0..=buffered);
                buffered -= k;
                played += k;
                if rng.random_bool(0.5) {
                    feed.recorded(played);
                }
                if k == 0 && buffered == 0 {
                    feed.recorded(played);
                }
                assert!(arrived <= input.len());
            }
        }
    }
}
