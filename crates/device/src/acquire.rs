//! The host side of an experiment: check the input against the device, upload it, start,
//! collect the record while keeping the link alive, and end with the device's counters.
//! A run that does not complete returns what arrived, marked as partial.

use crate::error::{code_name, DeviceError, Result};
use crate::frame::VERSION;
use crate::link::{split, Transport};
use crate::message::{samples_per_frame, Caps, Done, Message, PlayMode};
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
}

impl std::fmt::Debug for Run {
    /// The counts, not the samples: a record is too long to print.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Run")
            .field("channels", &self.channels.len())
            .field("samples", &self.channels.first().map_or(0, Vec::len))
            .field("done", &self.done)
            .field("seconds", &self.seconds)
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

/// Checks an input (one channel a sample) against a device's CAPS: its length, |u| and slew.
pub fn check_input(caps: &Caps, u: &[f64]) -> Result<()> {
    if caps.inputs.len() != 1 {
        return Err(DeviceError::Limit(format!(
            "the device has {} inputs; acquire plays one",
            caps.inputs.len()
        )));
    }
    if u.is_empty() || u.len() > caps.max_samples as usize {
        return Err(DeviceError::Limit(format!(
            "the input has {} samples; the device stores 1 to {}",
            u.len(),
            caps.max_samples
        )));
    }
    if let Some(why) = caps.limit_breach(0.0, 0, u) {
        return Err(DeviceError::Limit(format!("the input's {why}")));
    }
    Ok(())
}

/// What the host is asked to do.
pub struct Request<'a> {
    /// The input, one value a sample.
    pub input: &'a [f64],
    /// Runs of the same input.
    pub repeat: usize,
    /// The device's watchdog, ms; 0 for its default.
    pub watchdog_ms: u32,
}

/// Runs a session: HELLO, the checks `check(caps)` (the caller's: sample rate, guard), then
/// `repeat` times UPLOAD, START, DATA until DONE. `progress` sees the samples received of
/// the present run.
pub fn acquire(
    transport: Box<dyn Transport>,
    request: &Request,
    check: &mut dyn FnMut(&Caps) -> Result<()>,
    progress: &mut dyn FnMut(usize, usize),
) -> std::result::Result<(Caps, Vec<Run>), Box<Failed>> {
    let mut caps = None;
    let mut runs = Vec::new();
    let result = session(transport, request, check, progress, &mut caps, &mut runs);
    match result {
        Ok(()) => Ok((caps.expect("a session that succeeded had CAPS"), runs)),
        Err(error) => Err(Box::new(Failed { error, caps, runs })),
    }
}

fn session(
    transport: Box<dyn Transport>,
    request: &Request,
    check: &mut dyn FnMut(&Caps) -> Result<()>,
    progress: &mut dyn FnMut(usize, usize),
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
    check_input(&caps, request.input)?;
    check(&caps)?;
    let width = caps.outputs.len() + caps.extras.len();
    let n = request.input.len();
    for _ in 0..request.repeat.max(1) {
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
        // Each repeat uploads again: the device forgets its input after a run, so a repeat
        // plays exactly what was checked.
        tx.send(&Message::Start {
            mode: PlayMode::Play,
            samples: n as u32,
            watchdog_ms: request.watchdog_ms,
        })?;
        runs.push(Run {
            channels: vec![Vec::with_capacity(n); width],
            done: None,
            seconds: 0.0,
        });
        let run = runs.last_mut().expect("just pushed");
        let started = Instant::now();
        let mut pinged = Instant::now();
        let mut token = 0u32;
        // Generous: the run's own length plus time for the device to start and finish.
        let deadline = started + Duration::from_secs_f64(n as f64 / caps.sample_rate * 2.0 + 10.0);
        let done = loop {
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
            match rx.recv(PING_EVERY)? {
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
                    progress(run.channels[0].len(), n);
                }
                Some(Message::Done(d)) => break d,
                Some(Message::Pong(_)) | None => {}
                Some(Message::Error { code, text }) => {
                    return Err(DeviceError::Device { code, text });
                }
                Some(other) => return Err(unexpected(other, "DATA or DONE")),
            }
        };
        run.seconds = started.elapsed().as_secs_f64();
        run.done = Some(done);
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
