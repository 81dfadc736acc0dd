//! A virtual gimbal: the digital twin served over the device protocol, with the safety a
//! real gimbal's electronics need (limits checked on upload, an angle limit before the
//! stops, a watchdog on the link, a ramp to 0 V whenever a run ends early) and faults to
//! inject for tests.
//!
//! It plays either from memory (upload-then-play) or from a stream buffer the host keeps
//! filled (streaming, for records longer than the memory). Streaming on the realtime clock,
//! a tick that finds the buffer empty is an underrun; in fast pace there is no clock, so the
//! device plays as fast as the chunks arrive and waits for the next one, and only a buffer
//! empty for longer than the watchdog time is an underrun. An underrun aborts the run: the
//! device ramps its input to 0 V, sends ERROR `UNDERRUN` and DONE with the counter at 1.

use crate::error::{code, DeviceError, Result};
use crate::frame::VERSION;
use crate::link::{split, Incoming, Sender, Transport};
use crate::message::{samples_per_frame, Caps, ChannelInfo, Done, Message, PlayMode};
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use sysid_core::gimbal::{Player, TwinParams};

/// How the device keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// One sample per period of the sample clock, as the electronics play.
    Realtime,
    /// As fast as the twin computes (tests, dry runs).
    Fast,
}

/// Faults the device injects, for the tests of everything that must survive them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Close the link after this many samples of a run.
    pub drop_after: Option<u32>,
    /// Corrupt (one flipped byte) every K-th DATA frame.
    pub corrupt_every: Option<u32>,
    /// Stop answering and playing for this many ms at this sample.
    pub stall: Option<(u32, u64)>,
    /// Speak this protocol version instead.
    pub version: Option<u8>,
}

/// What the device allows, as its CAPS say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest |u|, V.
    pub u_max: f64,
    /// Largest slew, V/s.
    pub slew_max: f64,
    /// |angle| at which a run aborts, rad.
    pub angle_limit: f64,
    /// Link silence after which a run ramps down.
    pub watchdog: Duration,
    /// Input samples stored.
    pub max_samples: u32,
    /// Samples of the stream buffer; 0: no streaming.
    pub stream_buffer: u32,
}

impl Limits {
    /// The limits for a twin: a +-10 V DAC that crosses its range in one sample (the thesis
    /// plays steps), the angle limit at 90 % of the stop angle, a 500 ms watchdog, 10
    /// minutes of samples in memory and a stream buffer of 8192 samples (3.3 s at 2500 Hz).
    pub fn for_twin(p: &TwinParams) -> Limits {
        let u_max = 10.0;
        Limits {
            u_max,
            slew_max: 2.0 * u_max * p.sample_rate,
            angle_limit: if p.stops.enabled {
                0.9 * p.stops.angle
            } else {
                0.0
            },
            watchdog: Duration::from_millis(500),
            max_samples: (600.0 * p.sample_rate) as u32,
            stream_buffer: 8192,
        }
    }
}

/// How one run ended, for the device's own log and the tests.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLog {
    /// Samples played before the end.
    pub samples: u32,
    /// The abort code, `None` for a complete run.
    pub aborted: Option<u16>,
    /// The DAC output when the run ended, V.
    pub last_u: f64,
    /// Samples the ramp to 0 V took (0 when the run ended at 0 V).
    pub ramp_samples: usize,
    /// Ticks later than half a period.
    pub late_ticks: u32,
    /// Stream-buffer misses (0 or 1: an underrun aborts the run).
    pub underruns: u32,
    /// From memory or streamed.
    pub mode: PlayMode,
}

/// The stream buffer: the samples received and not yet played, the index of the next one
/// due, and the last value taken (the slew check runs across chunk boundaries).
#[derive(Debug, Default)]
struct StreamBuf {
    buf: VecDeque<f64>,
    next: u32,
    last: f64,
}

impl StreamBuf {
    /// Takes a STREAM chunk: in order, within the buffer's `capacity` and the run's `total`
    /// (when started), within the limits; the error code and text otherwise.
    fn take(
        &mut self,
        caps: &Caps,
        first: u32,
        values: &[f64],
        total: Option<u32>,
    ) -> std::result::Result<(), (u16, String)> {
        if first != self.next {
            return Err((
                code::BAD_STATE,
                format!("STREAM at sample {first} where {} was due", self.next),
            ));
        }
        if self.buf.len() + values.len() > caps.stream_buffer as usize {
            return Err((
                code::TOO_LONG,
                format!(
                    "a STREAM chunk of {} samples with {} buffered: more than the {} the stream buffer holds",
                    values.len(),
                    self.buf.len(),
                    caps.stream_buffer
                ),
            ));
        }
        let end = first as u64 + values.len() as u64;
        if let Some(total) = total.filter(|t| end > *t as u64) {
            return Err((
                code::TOO_LONG,
                format!("a STREAM chunk up to sample {end}, beyond the {total} samples started"),
            ));
        }
        if end > u32::MAX as u64 {
            return Err((
                code::TOO_LONG,
                "a stream of more than 2^32 - 1 samples".into(),
            ));
        }
        if let Some(why) = caps.limit_breach(self.last, first as usize, values) {
            return Err((code::LIMIT, why));
        }
        self.buf.extend(values);
        self.next = end as u32;
        self.last = values.last().copied().unwrap_or(self.last);
        Ok(())
    }
}

/// Where a run's samples come from.
enum Source<'a> {
    /// The uploaded input.
    Memory(&'a [f64]),
    /// The stream buffer, until `total` samples have played.
    Stream(&'a mut StreamBuf, u32),
}

impl Source<'_> {
    fn total(&self) -> usize {
        match self {
            Source::Memory(input) => input.len(),
            Source::Stream(_, total) => *total as usize,
        }
    }
}

/// The state of a run that the host's messages change.
struct Heard {
    /// When the host last said anything.
    at: Instant,
    /// Why the run ends early, and the ERROR text to send before DONE (stream failures).
    aborted: Option<(u16, Option<String>)>,
}

/// The twin behind the protocol.
pub struct VirtualGimbal {
    /// The twin's parameters.
    pub params: TwinParams,
    /// The seed of its sensor noise, as `plant simulate --seed`.
    pub seed: u64,
    /// Its clock.
    pub pace: Pace,
    /// What it allows.
    pub limits: Limits,
    /// What it does wrong on purpose.
    pub faults: Faults,
}

/// Samples of one DATA block: 0.1 s at 2500 Hz.
const BLOCK: usize = 250;

impl VirtualGimbal {
    /// Its answer to HELLO.
    pub fn caps(&self) -> Caps {
        Caps {
            name: "virtual gimbal (digital twin)".into(),
            version: VERSION,
            sample_rate: self.params.sample_rate,
            inputs: vec![ChannelInfo::new("u", "V")],
            outputs: vec![ChannelInfo::new("y", "rad/s")],
            extras: vec![
                ChannelInfo::new("angle", "rad"),
                ChannelInfo::new("current", "A"),
            ],
            max_samples: self.limits.max_samples,
            stream_buffer: self.limits.stream_buffer,
            u_max: self.limits.u_max,
            slew_max: self.limits.slew_max,
            angle_limit: self.limits.angle_limit,
            watchdog_ms: self.limits.watchdog.as_millis() as u32,
        }
    }

    /// Serves one host over `transport` until it hangs up; returns the log of its runs.
    /// A host that breaks the protocol gets an ERROR and the link is closed.
    pub fn serve(&self, transport: Box<dyn Transport>) -> Result<Vec<RunLog>> {
        let (mut tx, rx) = split(transport)?;
        if let Some(v) = self.faults.version {
            tx.set_version(v);
        }
        let caps = self.caps();
        let mut runs = Vec::new();
        let mut input: Vec<f64> = Vec::new();
        let mut stream = StreamBuf::default();
        // After a stream run that ended early, its chunks still in flight (not starting at
        // sample 0) are dropped without an ACK.
        let mut leftovers = false;
        let mut hello = false;
        loop {
            let m = match rx.recv(Duration::from_secs(3600)) {
                Ok(Some(m)) => m,
                Ok(None) => continue,
                // The host hung up (or broke a frame): the session is over.
                Err(DeviceError::Link(_)) => return Ok(runs),
                Err(e) => {
                    let _ = tx.send(&Message::Error {
                        code: code::BAD_FRAME,
                        text: e.to_string(),
                    });
                    return Err(e);
                }
            };
            if !matches!(m, Message::Stream { .. } | Message::Ping(_)) {
                leftovers = false;
            }
            match m {
                Message::Hello { version, .. } => {
                    if version < VERSION {
                        return refuse(&mut tx, code::VERSION, format!("the host speaks up to version {version}; this device speaks {VERSION}"));
                    }
                    hello = true;
                    tx.send(&Message::Caps(caps.clone()))?;
                }
                Message::Ping(t) => tx.send(&Message::Pong(t))?,
                _ if !hello => {
                    return refuse(
                        &mut tx,
                        code::BAD_STATE,
                        format!("{} before HELLO", m.name()),
                    );
                }
                Message::Upload { first, values } => {
                    if stream.next > 0 {
                        return refuse(
                            &mut tx,
                            code::BAD_STATE,
                            "UPLOAD after STREAM: a run either uploads or streams its input".into(),
                        );
                    }
                    if first as usize != input.len() {
                        return refuse(
                            &mut tx,
                            code::BAD_STATE,
                            format!("UPLOAD at sample {first} where {} was due", input.len()),
                        );
                    }
                    if input.len() + values.len() > self.limits.max_samples as usize {
                        return refuse(
                            &mut tx,
                            code::TOO_LONG,
                            format!(
                                "more than the {} samples this device stores",
                                self.limits.max_samples
                            ),
                        );
                    }
                    let before = input.last().copied().unwrap_or(0.0);
                    if let Some(why) = caps.limit_breach(before, input.len(), &values) {
                        input.clear();
                        return refuse(&mut tx, code::LIMIT, why);
                    }
                    input.extend_from_slice(&values);
                    tx.send(&Message::Ack {
                        seq: rx.last_seq(),
                        stored: input.len() as u32,
                    })?;
                }
                Message::Stream { first, .. } if leftovers && first != 0 => {}
                Message::Stream { first, values } => {
                    leftovers = false;
                    if caps.stream_buffer == 0 {
                        return refuse(
                            &mut tx,
                            code::BAD_STATE,
                            "STREAM to a device that does not stream (its stream buffer is 0)"
                                .into(),
                        );
                    }
                    if !input.is_empty() {
                        return refuse(
                            &mut tx,
                            code::BAD_STATE,
                            "STREAM after UPLOAD: a run either uploads or streams its input".into(),
                        );
                    }
                    if let Err((c, why)) = stream.take(&caps, first, &values, None) {
                        return refuse(&mut tx, c, why);
                    }
                    tx.send(&Message::Ack {
                        seq: rx.last_seq(),
                        stored: stream.buf.len() as u32,
                    })?;
                }
                Message::Start {
                    mode,
                    samples,
                    watchdog_ms,
                } => {
                    let watchdog = match watchdog_ms {
                        0 => self.limits.watchdog,
                        ms => Duration::from_millis(ms as u64),
                    };
                    let log = match mode {
                        PlayMode::Play => {
                            if samples as usize != input.len() || input.is_empty() {
                                return refuse(
                                    &mut tx,
                                    code::BAD_STATE,
                                    format!(
                                        "START(play) of {samples} samples with {} stored",
                                        input.len()
                                    ),
                                );
                            }
                            self.play(Source::Memory(&input), watchdog, &mut tx, &rx)?
                        }
                        PlayMode::Stream => {
                            if caps.stream_buffer == 0 {
                                return refuse(
                                    &mut tx,
                                    code::BAD_STATE,
                                    "START(stream) on a device that does not stream (its stream buffer is 0)".into(),
                                );
                            }
                            if stream.buf.is_empty() || stream.next > samples {
                                return refuse(
                                    &mut tx,
                                    code::BAD_STATE,
                                    format!(
                                        "START(stream) of {samples} samples with {} streamed: send the first chunks with STREAM before START",
                                        stream.next
                                    ),
                                );
                            }
                            let log = self.play(
                                Source::Stream(&mut stream, samples),
                                watchdog,
                                &mut tx,
                                &rx,
                            )?;
                            stream = StreamBuf::default();
                            leftovers = log.aborted.is_some();
                            log
                        }
                    };
                    // Each run plays what was uploaded for it: a repeat uploads again.
                    input.clear();
                    let dropped = self.faults.drop_after.is_some_and(|n| log.samples >= n);
                    runs.push(log);
                    if dropped {
                        return Ok(runs);
                    }
                }
                Message::Abort { .. } => {}
                other => {
                    return refuse(
                        &mut tx,
                        code::BAD_STATE,
                        format!("{} is not a host message", other.name()),
                    );
                }
            }
        }
    }

    /// Plays from `source` from rest on the device clock, sending DATA blocks and watching
    /// the link, the angle, the stream buffer and the faults; then DONE (after an ERROR
    /// when a stream failure ended the run).
    fn play(
        &self,
        mut source: Source,
        watchdog: Duration,
        tx: &mut Sender,
        rx: &Incoming,
    ) -> Result<RunLog> {
        let fs = self.params.sample_rate;
        let mut player = Player::new(&self.params, fs, self.seed)
            .map_err(|e| DeviceError::Setting(e.to_string()))?;
        let period = Duration::from_secs_f64(1.0 / fs);
        let total = source.total();
        let mode = match source {
            Source::Memory(_) => PlayMode::Play,
            Source::Stream(..) => PlayMode::Stream,
        };
        // Streaming, DATA is how the host sees the buffer drain: blocks of at most a
        // quarter of the buffer.
        let block = match mode {
            PlayMode::Play => BLOCK,
            PlayMode::Stream => BLOCK.min((self.limits.stream_buffer as usize / 4).max(1)),
        }
        .min(samples_per_frame(3));
        let mut values = Vec::with_capacity(3 * block);
        let mut first = 0u32;
        let mut frames = 0u32;
        let mut late = 0u32;
        let mut underruns = 0u32;
        let started = Instant::now();
        let mut heard = Heard {
            at: Instant::now(),
            aborted: None,
        };
        let mut last_u = 0.0;
        let mut played = 0u32;
        for n in 0..total {
            let n32 = n as u32;
            if self.pace == Pace::Realtime && wait_until(started + period * n32) > period / 2 {
                late += 1;
            }
            if let Some((_, ms)) = self.faults.stall.filter(|(at, _)| *at == n32) {
                std::thread::sleep(Duration::from_millis(ms));
            }
            if self.faults.drop_after == Some(n32) {
                // The link goes: the device ramps down on its own and hangs up.
                let ramp = self.ramp_down(&mut player, last_u);
                return Ok(RunLog {
                    samples: played,
                    aborted: Some(code::WATCHDOG),
                    last_u,
                    ramp_samples: ramp,
                    late_ticks: late,
                    underruns,
                    mode,
                });
            }
            let u = match &mut source {
                Source::Memory(input) => input[n],
                Source::Stream(..) => {
                    match self.next_streamed(&mut source, watchdog, &mut heard, tx, rx)? {
                        Some(u) => u,
                        None => {
                            if heard.aborted.is_none() {
                                underruns += 1;
                                heard.aborted = Some((
                                    code::UNDERRUN,
                                    Some(format!(
                                        "the stream buffer ran empty at sample {n} of {total}; the run was aborted and the input ramped to 0 V"
                                    )),
                                ));
                            }
                            break;
                        }
                    }
                }
            };
            let r = player.play(u);
            last_u = u;
            played += 1;
            values.extend_from_slice(&[r.y, r.angle, r.current]);
            if self.limits.angle_limit > 0.0 && r.angle.abs() > self.limits.angle_limit {
                heard.aborted = Some((code::ANGLE, None));
            }
            if values.len() == 3 * block || n + 1 == total || heard.aborted.is_some() {
                frames += 1;
                let m = Message::Data {
                    first,
                    values: std::mem::take(&mut values),
                };
                if self
                    .faults
                    .corrupt_every
                    .is_some_and(|k| frames.is_multiple_of(k))
                {
                    let mut bytes = tx.next_frame(&m);
                    let mid = bytes.len() / 2;
                    bytes[mid] ^= 0x5A;
                    tx.send_raw(&bytes)?;
                } else {
                    tx.send(&m)?;
                }
                first = played;
            }
            // What the host says while it plays: pings keep the watchdog fed.
            self.hear_all(&mut source, &mut heard, tx, rx)?;
            if heard.at.elapsed() > watchdog && heard.aborted.is_none() {
                heard.aborted = Some((code::WATCHDOG, None));
            }
            if heard.aborted.is_some() {
                break;
            }
        }
        // The samples played since the last block (a run that a message ended).
        if !values.is_empty() {
            let _ = tx.send(&Message::Data { first, values });
        }
        let aborted = heard.aborted.as_ref().map(|(c, _)| *c);
        let ramp_samples = match aborted {
            Some(_) => self.ramp_down(&mut player, last_u),
            None => 0,
        };
        if let Some((c, Some(text))) = heard.aborted {
            let _ = tx.send(&Message::Error { code: c, text });
        }
        let done = Done {
            samples: played,
            late_ticks: late,
            overruns: 0,
            underruns,
            aborted,
        };
        // The host may be gone (that may be why it ended); the device has already made itself safe.
        let _ = tx.send(&Message::Done(done));
        Ok(RunLog {
            samples: played,
            aborted,
            last_u,
            ramp_samples,
            late_ticks: late,
            underruns,
            mode,
        })
    }

    /// The next sample of the stream buffer; `None` on an underrun, or when the host ended
    /// the run meanwhile (then `heard.aborted` says why). On the realtime clock the buffer
    /// is looked at once more (a chunk may have come during the tick); in fast pace the
    /// device waits for the next chunk up to the watchdog time.
    fn next_streamed(
        &self,
        source: &mut Source,
        watchdog: Duration,
        heard: &mut Heard,
        tx: &mut Sender,
        rx: &Incoming,
    ) -> Result<Option<f64>> {
        let pop = |s: &mut Source| match s {
            Source::Stream(b, _) => b.buf.pop_front(),
            Source::Memory(_) => None,
        };
        if let Some(u) = pop(source) {
            return Ok(Some(u));
        }
        self.hear_all(source, heard, tx, rx)?;
        if self.pace == Pace::Fast {
            let empty_since = Instant::now();
            while heard.aborted.is_none()
                && matches!(source, Source::Stream(b, _) if b.buf.is_empty())
            {
                let left = watchdog.saturating_sub(empty_since.elapsed());
                if left.is_zero() {
                    break;
                }
                match rx.recv(left) {
                    Ok(Some(m)) => self.hear(m, rx.last_seq(), source, heard, tx)?,
                    Ok(None) => {}
                    Err(_) => heard.aborted = Some((code::WATCHDOG, None)),
                }
            }
            if heard.aborted.is_none() && heard.at.elapsed() > watchdog {
                heard.aborted = Some((code::WATCHDOG, None));
            }
        }
        Ok(match heard.aborted {
            Some(_) => None,
            None => pop(source),
        })
    }

    /// Takes every message the host has sent, without waiting.
    fn hear_all(
        &self,
        source: &mut Source,
        heard: &mut Heard,
        tx: &mut Sender,
        rx: &Incoming,
    ) -> Result<()> {
        loop {
            match rx.recv(Duration::ZERO) {
                Ok(Some(m)) => self.hear(m, rx.last_seq(), source, heard, tx)?,
                Ok(None) => return Ok(()),
                Err(_) => {
                    heard.aborted.get_or_insert((code::WATCHDOG, None));
                    return Ok(());
                }
            }
        }
    }

    /// One message from the host while a run plays: a PING is answered, a STREAM chunk
    /// taken and acknowledged, an ABORT or anything else ends the run.
    fn hear(
        &self,
        m: Message,
        seq: u32,
        source: &mut Source,
        heard: &mut Heard,
        tx: &mut Sender,
    ) -> Result<()> {
        heard.at = Instant::now();
        let abort = match (m, source) {
            (Message::Ping(t), _) => {
                tx.send(&Message::Pong(t))?;
                None
            }
            (Message::Abort { .. }, _) => Some((code::HOST_ABORT, None)),
            // Chunks that come after the run ended are not taken.
            (Message::Stream { .. }, Source::Stream(..)) if heard.aborted.is_some() => None,
            (Message::Stream { first, values }, Source::Stream(buf, total)) => {
                match buf.take(&self.caps(), first, &values, Some(*total)) {
                    Ok(()) => {
                        tx.send(&Message::Ack {
                            seq,
                            stored: buf.buf.len() as u32,
                        })?;
                        None
                    }
                    Err((c, why)) => Some((
                        c,
                        Some(format!(
                            "{why}; the run was aborted and the input ramped to 0 V"
                        )),
                    )),
                }
            }
            (other, Source::Stream(..)) => Some((
                code::BAD_STATE,
                Some(format!(
                    "{} while streaming; the run was aborted",
                    other.name()
                )),
            )),
            (_, Source::Memory(_)) => Some((code::BAD_STATE, None)),
        };
        if heard.aborted.is_none() {
            heard.aborted = abort;
        }
        Ok(())
    }

    /// Ramps the DAC from `from` to 0 V at the slew limit, on the twin; the samples it took.
    fn ramp_down(&self, player: &mut Player, from: f64) -> usize {
        let step = self.limits.slew_max / self.params.sample_rate;
        let mut u = from;
        let mut samples = 0;
        while u != 0.0 {
            u = if u.abs() <= step {
                0.0
            } else {
                u - step * u.signum()
            };
            player.play(u);
            samples += 1;
        }
        samples
    }
}

/// Sends an ERROR and ends the session with it.
fn refuse(tx: &mut Sender, code: u16, text: String) -> Result<Vec<RunLog>> {
    let _ = tx.send(&Message::Error {
        code,
        text: text.clone(),
    });
    Err(DeviceError::Device { code, text })
}

/// Sleeps until `deadline` (the last stretch spinning, for a tick within microseconds of
/// it); returns how late it woke.
pub fn wait_until(deadline: Instant) -> Duration {
    const SPIN: Duration = Duration::from_micros(200);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return now - deadline;
        }
        let left = deadline - now;
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::hint::spin_loop();
        }
    }
}
