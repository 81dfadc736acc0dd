//! The messages of the device protocol and their payloads (`docs/device-protocol.md`).

use crate::error::{DeviceError, Result};
use crate::frame::{Frame, MAX_PAYLOAD};

/// A named channel with its unit.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Its name, e.g. `u` or `angle`.
    pub name: String,
    /// Its unit, e.g. `V` or `rad`.
    pub unit: String,
}

impl ChannelInfo {
    /// A channel `name` in `unit`.
    pub fn new(name: &str, unit: &str) -> Self {
        ChannelInfo {
            name: name.into(),
            unit: unit.into(),
        }
    }
}

/// What a device is and what it allows: its answer to HELLO.
#[derive(Debug, Clone, PartialEq)]
pub struct Caps {
    /// The device's name.
    pub name: String,
    /// The protocol version it will speak.
    pub version: u8,
    /// Its play and record clock, Hz.
    pub sample_rate: f64,
    /// DAC channels.
    pub inputs: Vec<ChannelInfo>,
    /// Measured channels.
    pub outputs: Vec<ChannelInfo>,
    /// Further recorded channels (angle, current).
    pub extras: Vec<ChannelInfo>,
    /// Input samples it stores for upload-then-play.
    pub max_samples: u32,
    /// Samples of its stream buffer; 0: no streaming.
    pub stream_buffer: u32,
    /// The largest |u| it accepts, V.
    pub u_max: f64,
    /// The largest |u(n+1) - u(n)| x fs, V/s.
    pub slew_max: f64,
    /// |angle| at which it aborts, rad (0: none).
    pub angle_limit: f64,
    /// Milliseconds of link silence after which it ramps down.
    pub watchdog_ms: u32,
}

impl Caps {
    /// Why input `values` (sample `first` on, following `before`; 0 V at the start, where
    /// the DAC rests) break this device's |u| or slew limit, if they do. The host checks an
    /// input with it before uploading, the device each upload.
    pub fn limit_breach(&self, before: f64, first: usize, values: &[f64]) -> Option<String> {
        let step_max = self.slew_max / self.sample_rate;
        let mut prev = before;
        for (i, &v) in values.iter().enumerate() {
            let n = first + i;
            if !v.is_finite() || v.abs() > self.u_max {
                return Some(format!(
                    "sample {n}: |u| = {} V, beyond the +-{} V limit",
                    v.abs(),
                    self.u_max
                ));
            }
            if (v - prev).abs() > step_max * (1.0 + 1e-12) {
                return Some(format!(
                    "sample {n}: a step of {} V, beyond the slew limit of {} V/s ({step_max} V a sample)",
                    (v - prev).abs(),
                    self.slew_max
                ));
            }
            prev = v;
        }
        None
    }
}

/// How a run plays its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlayMode {
    /// From the device's memory, on its own clock (the thesis's way).
    Play,
    /// From a buffer the host keeps filled, for records longer than the memory.
    Stream,
}

/// How a run ended, as DONE reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Done {
    /// Samples played.
    pub samples: u32,
    /// Ticks that came later than half a period.
    pub late_ticks: u32,
    /// Samples whose DATA could not be queued.
    pub overruns: u32,
    /// Stream-buffer misses.
    pub underruns: u32,
    /// The abort code, `None` for a complete run.
    pub aborted: Option<u16>,
}

/// One message of the protocol.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// Host -> device: the highest version the host speaks, and its name.
    Hello {
        /// Highest version.
        version: u8,
        /// Host name.
        host: String,
    },
    /// Device -> host: what it is and allows.
    Caps(Caps),
    /// Host -> device: input samples `first..first + n`, sample-major.
    Upload {
        /// The first sample's index.
        first: u32,
        /// `n x inputs` values.
        values: Vec<f64>,
    },
    /// Device -> host: a frame was taken.
    Ack {
        /// The sequence number acknowledged.
        seq: u32,
        /// Samples stored (upload) or buffered (stream).
        stored: u32,
    },
    /// Host -> device: play.
    Start {
        /// From memory or from the stream buffer.
        mode: PlayMode,
        /// Samples to play.
        samples: u32,
        /// Watchdog ms; 0 for the device's default.
        watchdog_ms: u32,
    },
    /// Device -> host: recorded samples `first..first + n`, each outputs then extras.
    Data {
        /// The first sample's index.
        first: u32,
        /// `n x (outputs + extras)` values.
        values: Vec<f64>,
    },
    /// Device -> host: the run ended.
    Done(Done),
    /// Host -> device: stop now (the device ramps down).
    Abort {
        /// The reason code.
        code: u16,
        /// The reason in words.
        text: String,
    },
    /// Device -> host: something went wrong.
    Error {
        /// The error code.
        code: u16,
        /// The error in words.
        text: String,
    },
    /// Either way: are you there?
    Ping(u32),
    /// The answer to a ping.
    Pong(u32),
    /// Host -> device: the next input chunk while streaming.
    Stream {
        /// The first sample's index.
        first: u32,
        /// `n x inputs` values.
        values: Vec<f64>,
    },
}

/// Samples of `width` channels that fit one frame's payload with its 6-byte header.
pub fn samples_per_frame(width: usize) -> usize {
    (MAX_PAYLOAD - 6) / (8 * width.max(1))
}

impl Message {
    /// The message's type byte.
    pub fn kind(&self) -> u8 {
        match self {
            Message::Hello { .. } => 0x01,
            Message::Caps(_) => 0x02,
            Message::Upload { .. } => 0x03,
            Message::Ack { .. } => 0x04,
            Message::Start { .. } => 0x05,
            Message::Data { .. } => 0x06,
            Message::Done(_) => 0x07,
            Message::Abort { .. } => 0x08,
            Message::Error { .. } => 0x09,
            Message::Ping(_) => 0x0A,
            Message::Pong(_) => 0x0B,
            Message::Stream { .. } => 0x0C,
        }
    }

    /// Its name, for messages about the exchange.
    pub fn name(&self) -> &'static str {
        match self {
            Message::Hello { .. } => "HELLO",
            Message::Caps(_) => "CAPS",
            Message::Upload { .. } => "UPLOAD",
            Message::Ack { .. } => "ACK",
            Message::Start { .. } => "START",
            Message::Data { .. } => "DATA",
            Message::Done(_) => "DONE",
            Message::Abort { .. } => "ABORT",
            Message::Error { .. } => "ERROR",
            Message::Ping(_) => "PING",
            Message::Pong(_) => "PONG",
            Message::Stream { .. } => "STREAM",
        }
    }

    /// The message as a frame with sequence number `seq`.
    pub fn to_frame(&self, seq: u32) -> Frame {
        let mut p = Vec::new();
        match self {
            Message::Hello { version, host } => {
                p.push(*version);
                put_str(&mut p, host);
            }
            Message::Caps(c) => {
                put_str(&mut p, &c.name);
                p.push(c.version);
                p.extend_from_slice(&c.sample_rate.to_le_bytes());
                for list in [&c.inputs, &c.outputs, &c.extras] {
                    p.push(list.len() as u8);
                    for ch in list {
                        put_str(&mut p, &ch.name);
                        put_str(&mut p, &ch.unit);
                    }
                }
                for v in [c.max_samples, c.stream_buffer] {
                    p.extend_from_slice(&v.to_le_bytes());
                }
                for v in [c.u_max, c.slew_max, c.angle_limit] {
                    p.extend_from_slice(&v.to_le_bytes());
                }
                p.extend_from_slice(&c.watchdog_ms.to_le_bytes());
            }
            Message::Upload { first, values }
            | Message::Data { first, values }
            | Message::Stream { first, values } => {
                p.extend_from_slice(&first.to_le_bytes());
                p.extend_from_slice(&(values.len() as u16).to_le_bytes());
                for v in values {
                    p.extend_from_slice(&v.to_le_bytes());
                }
            }
            Message::Ack { seq, stored } => {
                p.extend_from_slice(&seq.to_le_bytes());
                p.extend_from_slice(&stored.to_le_bytes());
            }
            Message::Start {
                mode,
                samples,
                watchdog_ms,
            } => {
                p.push(match mode {
                    PlayMode::Play => 0,
                    PlayMode::Stream => 1,
                });
                p.extend_from_slice(&samples.to_le_bytes());
                p.extend_from_slice(&watchdog_ms.to_le_bytes());
            }
            Message::Done(d) => {
                for v in [d.samples, d.late_ticks, d.overruns, d.underruns] {
                    p.extend_from_slice(&v.to_le_bytes());
                }
                p.push(d.aborted.is_some() as u8);
                p.extend_from_slice(&d.aborted.unwrap_or(0).to_le_bytes());
            }
            Message::Abort { code, text } | Message::Error { code, text } => {
                p.extend_from_slice(&code.to_le_bytes());
                put_str(&mut p, text);
            }
            Message::Ping(t) | Message::Pong(t) => p.extend_from_slice(&t.to_le_bytes()),
        }
        Frame {
            kind: self.kind(),
            seq,
            payload: p,
        }
    }

    /// The message a frame carries; a payload that does not parse exactly is a bad frame.
    pub fn from_frame(frame: &Frame) -> Result<Message> {
        let mut r = Reader {
            bytes: &frame.payload,
            at: 0,
        };
        let m = match frame.kind {
            0x01 => Message::Hello {
                version: r.u8()?,
                host: r.string()?,
            },
            0x02 => {
                let name = r.string()?;
                let version = r.u8()?;
                let sample_rate = r.f64()?;
                let mut lists = [Vec::new(), Vec::new(), Vec::new()];
                for list in &mut lists {
                    for _ in 0..r.u8()? {
                        list.push(ChannelInfo {
                            name: r.string()?,
                            unit: r.string()?,
                        });
                    }
                }
                let [inputs, outputs, extras] = lists;
                Message::Caps(Caps {
                    name,
                    version,
                    sample_rate,
                    inputs,
                    outputs,
                    extras,
                    max_samples: r.u32()?,
                    stream_buffer: r.u32()?,
                    u_max: r.f64()?,
                    slew_max: r.f64()?,
                    angle_limit: r.f64()?,
                    watchdog_ms: r.u32()?,
                })
            }
            0x03 | 0x06 | 0x0C => {
                let first = r.u32()?;
                let n = r.u16()? as usize;
                let values = (0..n).map(|_| r.f64()).collect::<Result<Vec<_>>>()?;
                match frame.kind {
                    0x03 => Message::Upload { first, values },
                    0x06 => Message::Data { first, values },
                    _ => Message::Stream { first, values },
                }
            }
            0x04 => Message::Ack {
                seq: r.u32()?,
                stored: r.u32()?,
            },
            0x05 => Message::Start {
                mode: match r.u8()? {
                    0 => PlayMode::Play,
                    1 => PlayMode::Stream,
                    m => return Err(DeviceError::BadFrame(format!("START mode {m}"))),
                },
                samples: r.u32()?,
                watchdog_ms: r.u32()?,
            },
            0x07 => {
                let counts = [r.u32()?, r.u32()?, r.u32()?, r.u32()?];
                let aborted = r.u8()? != 0;
                let code = r.u16()?;
                Message::Done(Done {
                    samples: counts[0],
                    late_ticks: counts[1],
                    overruns: counts[2],
                    underruns: counts[3],
                    aborted: aborted.then_some(code),
                })
            }
            0x08 => Message::Abort {
                code: r.u16()?,
                text: r.string()?,
            },
            0x09 => Message::Error {
                code: r.u16()?,
                text: r.string()?,
            },
            0x0A => Message::Ping(r.u32()?),
            0x0B => Message::Pong(r.u32()?),
            k => {
                return Err(DeviceError::BadFrame(format!(
                    "unknown message type {k:#04x}"
                )))
            }
        };
        if r.at != frame.payload.len() {
            return Err(DeviceError::BadFrame(format!(
                "{} bytes left over after a {} payload",
                frame.payload.len() - r.at,
                m.name()
            )));
        }
        Ok(m)
    }
}

fn put_str(p: &mut Vec<u8>, s: &str) {
    let bytes = &s.as_bytes()[..s.len().min(u16::MAX as usize)];
    p.extend_from_slice(&(bytes.len() as u16).to_le_bytes());
    p.extend_from_slice(bytes);
}

/// Reads a payload's fields in order; running past its end is a bad frame.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        let end = self.at + N;
        let bytes = self.bytes.get(self.at..end).ok_or_else(|| {
            DeviceError::BadFrame(format!(
                "a payload of {} bytes ends early",
                self.bytes.len()
            ))
        })?;
        self.at = end;
        Ok(bytes.try_into().expect("N bytes"))
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take::<1>()?[0])
    }
    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn string(&mut self) -> Result<String> {
        let n = self.u16()? as usize;
        let bytes = self
            .bytes
            .get(self.at..self.at + n)
            .ok_or_else(|| DeviceError::BadFrame("a string runs past the payload".into()))?;
        self.at += n;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| DeviceError::BadFrame("a string is not UTF-8".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn caps() -> Caps {
        Caps {
            name: "virtual gimbal".into(),
            version: 1,
            sample_rate: 2500.0,
            inputs: vec![ChannelInfo::new("u", "V")],
            outputs: vec![ChannelInfo::new("y", "rad/s")],
            extras: vec![ChannelInfo::new("angle", "rad")],
            max_samples: 1 << 20,
            stream_buffer: 8192,
            u_max: 10.0,
            slew_max: 1e5,
            angle_limit: 0.09,
            watchdog_ms: 500,
        }
    }

    #[test]
    fn every_message_round_trips() {
        let all = [
            Message::Hello {
                version: 1,
                host: "acquire".into(),
            },
            Message::Caps(caps()),
            Message::Upload {
                first: 7,
                values: vec![0.5, -1.25, f64::MIN_POSITIVE],
            },
            Message::Ack {
                seq: 3,
                stored: 100,
            },
            Message::Start {
                mode: PlayMode::Stream,
                samples: 25_000,
                watchdog_ms: 0,
            },
            Message::Data {
                first: 0,
                values: vec![1.0; 20],
            },
            Message::Done(Done {
                samples: 9,
                late_ticks: 1,
                overruns: 2,
                underruns: 3,
                aborted: Some(5),
            }),
            Message::Abort {
                code: 9,
                text: "user".into(),
            },
            Message::Error {
                code: 3,
                text: "sample 4: |u| 12 V".into(),
            },
            Message::Ping(42),
            Message::Pong(42),
            Message::Stream {
                first: 1,
                values: vec![],
            },
        ];
        for m in all {
            let f = m.to_frame(11);
            assert_eq!(Message::from_frame(&f).unwrap(), m);
            // A payload cut short or padded is refused.
            let mut short = f.clone();
            if short.payload.pop().is_some() {
                assert!(Message::from_frame(&short).is_err(), "{}", m.name());
            }
            let mut long = f;
            long.payload.push(0);
            assert!(Message::from_frame(&long).is_err(), "{}", m.name());
        }
    }

    #[test]
    fn a_full_frame_of_samples_fits() {
        let n = samples_per_frame(3);
        let m = Message::Data {
            first: 0,
            values: vec![0.0; n * 3],
        };
        assert!(m.to_frame(0).payload.len() <= MAX_PAYLOAD);
    }
}
