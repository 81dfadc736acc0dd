//! A virtual gimbal: the digital twin served over the device protocol, with the safety a
//! real gimbal's electronics need (limits checked on upload, an angle limit before the
//! stops, a watchdog on the link, a ramp to 0 V whenever a run ends early) and faults to
//! inject for tests.

use crate::error::{code, DeviceError, Result};
use crate::frame::VERSION;
use crate::link::{split, Incoming, Sender, Transport};
use crate::message::{samples_per_frame, Caps, ChannelInfo, Done, Message, PlayMode};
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
}

impl Limits {
    /// The limits for a twin: a +-10 V DAC that crosses its range in one sample (the thesis
    /// plays steps), the angle limit at 90 % of the stop angle, a 500 ms watchdog and 10
    /// minutes of samples.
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
            stream_buffer: 0,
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
        let mut runs = Vec::new();
        let mut input: Vec<f64> = Vec::new();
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
            match m {
                Message::Hello { version, .. } => {
                    if version < VERSION {
                        return refuse(&mut tx, code::VERSION, format!("the host speaks up to version {version}; this device speaks {VERSION}"));
                    }
                    hello = true;
                    tx.send(&Message::Caps(self.caps()))?;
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
                    if let Some(why) = self.caps().limit_breach(before, input.len(), &values) {
                        input.clear();
                        return refuse(&mut tx, code::LIMIT, why);
                    }
                    input.extend_from_slice(&values);
                    tx.send(&Message::Ack {
                        seq: rx.last_seq(),
                        stored: input.len() as u32,
                    })?;
                }
                Message::Start {
                    mode,
                    samples,
                    watchdog_ms,
                } => {
                    if mode != PlayMode::Play || samples as usize != input.len() || input.is_empty()
                    {
                        return refuse(&mut tx, code::BAD_STATE, format!("START of {samples} samples with {} stored (this device plays from memory only)", input.len()));
                    }
                    let watchdog = match watchdog_ms {
                        0 => self.limits.watchdog,
                        ms => Duration::from_millis(ms as u64),
                    };
                    let log = self.play(&input, watchdog, &mut tx, &rx)?;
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

    /// Plays `input` from rest on the device clock, sending DATA blocks and watching the
    /// link, the angle and the faults; then DONE.
    fn play(
        &self,
        input: &[f64],
        watchdog: Duration,
        tx: &mut Sender,
        rx: &Incoming,
    ) -> Result<RunLog> {
        let fs = self.params.sample_rate;
        let mut player = Player::new(&self.params, fs, self.seed)
            .map_err(|e| DeviceError::Setting(e.to_string()))?;
        let period = Duration::from_secs_f64(1.0 / fs);
        let block = BLOCK.min(samples_per_frame(3));
        let mut values = Vec::with_capacity(3 * block);
        let mut first = 0u32;
        let mut frames = 0u32;
        let mut late = 0u32;
        let started = Instant::now();
        let mut heard = Instant::now();
        let mut aborted = None;
        let mut last_u = 0.0;
        let mut played = 0u32;
        for (n, &u) in input.iter().enumerate() {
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
                });
            }
            let r = player.play(u);
            last_u = u;
            played += 1;
            values.extend_from_slice(&[r.y, r.angle, r.current]);
            if self.limits.angle_limit > 0.0 && r.angle.abs() > self.limits.angle_limit {
                aborted = Some(code::ANGLE);
            }
            if values.len() == 3 * block || n + 1 == input.len() || aborted.is_some() {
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
            loop {
                match rx.recv(Duration::ZERO) {
                    Ok(Some(Message::Ping(t))) => {
                        heard = Instant::now();
                        tx.send(&Message::Pong(t))?;
                    }
                    Ok(Some(Message::Abort { .. })) => {
                        heard = Instant::now();
                        aborted = Some(code::HOST_ABORT);
                    }
                    Ok(Some(_)) => aborted = Some(code::BAD_STATE),
                    Ok(None) => break,
                    Err(_) => {
                        aborted = Some(code::WATCHDOG);
                        break;
                    }
                }
            }
            if heard.elapsed() > watchdog {
                aborted = Some(code::WATCHDOG);
            }
            if aborted.is_some() {
                break;
            }
        }
        let ramp_samples = match aborted {
            Some(_) => self.ramp_down(&mut player, last_u),
            None => 0,
        };
        let done = Done {
            samples: played,
            late_ticks: late,
            overruns: 0,
            underruns: 0,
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
        })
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
