//! A link to the other side: a transport (TCP or serial, by URI) split into a sender that
//! numbers and writes frames and a reader thread that checks and decodes them, so each side
//! can wait for a message with a timeout while it keeps its own clock (pings, ticks).

use crate::error::{DeviceError, Result};
use crate::frame::{Frame, VERSION};
use crate::message::Message;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

/// Where a device is: `tcp://HOST:PORT` or `serial:///dev/ttyUSB0?baud=921600`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Uri {
    /// A TCP address.
    Tcp(String),
    /// A serial port and its baud rate.
    Serial {
        /// The port, e.g. `/dev/ttyUSB0`.
        port: String,
        /// Bits per second.
        baud: u32,
    },
}

impl std::str::FromStr for Uri {
    type Err = DeviceError;
    fn from_str(s: &str) -> Result<Uri> {
        let bad = |why: &str| {
            DeviceError::Setting(format!(
                "device `{s}`: {why}; write tcp://HOST:PORT or serial:///dev/PORT?baud=N"
            ))
        };
        if let Some(addr) = s.strip_prefix("tcp://") {
            if addr
                .rsplit_once(':')
                .is_none_or(|(h, p)| h.is_empty() || p.parse::<u16>().is_err())
            {
                return Err(bad("no HOST:PORT"));
            }
            return Ok(Uri::Tcp(addr.to_string()));
        }
        if let Some(rest) = s.strip_prefix("serial://") {
            let (port, query) = rest.split_once('?').unwrap_or((rest, ""));
            if port.is_empty() {
                return Err(bad("no port"));
            }
            let mut baud = 921_600;
            for pair in query.split('&').filter(|q| !q.is_empty()) {
                match pair.split_once('=') {
                    Some(("baud", v)) => {
                        baud =
                            v.parse().ok().filter(|b| *b > 0).ok_or_else(|| {
                                bad("the baud rate is not a positive whole number")
                            })?
                    }
                    _ => return Err(bad(&format!("unknown option `{pair}`"))),
                }
            }
            return Ok(Uri::Serial {
                port: port.to_string(),
                baud,
            });
        }
        Err(bad("unknown scheme"))
    }
}

/// A byte stream both ways.
pub trait Transport: Read + Write + Send {
    /// A second handle on the same stream, for the reader thread.
    fn try_clone_box(&self) -> std::io::Result<Box<dyn Transport>>;
    /// Hangs up, so that the other side and our own reader thread see the link end.
    fn hang_up(&self);
}

impl Transport for TcpStream {
    fn try_clone_box(&self) -> std::io::Result<Box<dyn Transport>> {
        Ok(Box::new(self.try_clone()?))
    }
    fn hang_up(&self) {
        let _ = self.shutdown(std::net::Shutdown::Both);
    }
}

impl Transport for Box<dyn serialport::SerialPort> {
    fn try_clone_box(&self) -> std::io::Result<Box<dyn Transport>> {
        self.try_clone()
            .map(|p| Box::new(p) as Box<dyn Transport>)
            .map_err(std::io::Error::other)
    }
    /// A serial line has nothing to hang up: the reader's timeout ends its thread.
    fn hang_up(&self) {}
}

/// Opens the transport a URI names, waiting at most `timeout` to connect.
pub fn connect(uri: &Uri, timeout: Duration) -> Result<Box<dyn Transport>> {
    match uri {
        Uri::Tcp(addr) => {
            use std::net::ToSocketAddrs;
            let addrs: Vec<_> = addr
                .to_socket_addrs()
                .map_err(|e| DeviceError::Link(format!("{addr}: {e}")))?
                .collect();
            let mut last = None;
            for a in addrs {
                match TcpStream::connect_timeout(&a, timeout) {
                    Ok(s) => {
                        s.set_nodelay(true).map_err(DeviceError::link)?;
                        return Ok(Box::new(s));
                    }
                    Err(e) => last = Some(e),
                }
            }
            Err(DeviceError::Link(format!(
                "cannot connect to {addr}: {}",
                last.map_or("no address".into(), |e| e.to_string())
            )))
        }
        Uri::Serial { port, baud } => {
            let p = serialport::new(port, *baud)
                .timeout(Duration::from_secs(3600))
                .open()
                .map_err(|e| DeviceError::Link(format!("cannot open {port}: {e}")))?;
            Ok(Box::new(p))
        }
    }
}

/// The first connection to `listener`, as a transport.
pub fn accept(listener: &TcpListener) -> Result<Box<dyn Transport>> {
    let (s, _) = listener.accept().map_err(DeviceError::link)?;
    s.set_nodelay(true).map_err(DeviceError::link)?;
    Ok(Box::new(s))
}

/// The sending half: numbers frames and writes them.
pub struct Sender {
    writer: Box<dyn Transport>,
    seq: u32,
    version: u8,
}

impl Sender {
    /// Hangs up now (also done when the sender is dropped).
    pub fn hang_up(&self) {
        self.writer.hang_up();
    }

    /// The sequence number the next frame goes out with (what its ACK will name).
    pub fn next_seq(&self) -> u32 {
        self.seq
    }

    /// Sends one message.
    pub fn send(&mut self, m: &Message) -> Result<()> {
        let frame = m.to_frame(self.seq);
        self.seq = self.seq.wrapping_add(1);
        frame.write_to(&mut self.writer, self.version)
    }

    /// Sends raw bytes, for fault injection in tests (a corrupted frame).
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<()> {
        self.writer
            .write_all(bytes)
            .and_then(|()| self.writer.flush())
            .map_err(DeviceError::link)
    }

    /// The frame `m` would go out as next (and counts it as sent), for fault injection.
    pub fn next_frame(&mut self, m: &Message) -> Vec<u8> {
        let frame = m.to_frame(self.seq);
        self.seq = self.seq.wrapping_add(1);
        frame.encode(self.version)
    }

    /// Speaks `version` from now on (fault injection: a device of another version).
    pub fn set_version(&mut self, version: u8) {
        self.version = version;
    }
}

impl Drop for Sender {
    fn drop(&mut self) {
        self.writer.hang_up();
    }
}

/// The receiving half: messages decoded by a reader thread, in order.
pub struct Incoming {
    rx: Receiver<Result<(u32, Message)>>,
    last_seq: std::cell::Cell<u32>,
}

impl Incoming {
    /// The next message, waiting at most `timeout`; `Ok(None)` when none came in time. A
    /// bad frame or a closed link is an error, and so is every call after it.
    pub fn recv(&self, timeout: Duration) -> Result<Option<Message>> {
        match self.rx.recv_timeout(timeout) {
            Ok(m) => m.map(|(seq, m)| {
                self.last_seq.set(seq);
                Some(m)
            }),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                Err(DeviceError::Link("the link is closed".into()))
            }
        }
    }

    /// The sequence number of the last message [`Incoming::recv`] returned (what an ACK
    /// acknowledges).
    pub fn last_seq(&self) -> u32 {
        self.last_seq.get()
    }

    /// A message that must come within `timeout`, named for the error otherwise.
    pub fn expect(&self, timeout: Duration, what: &str) -> Result<Message> {
        self.recv(timeout)?.ok_or_else(|| {
            DeviceError::Link(format!("no {what} within {:.1} s", timeout.as_secs_f64()))
        })
    }
}

/// Splits a transport into its sender and its reader thread.
pub fn split(transport: Box<dyn Transport>) -> Result<(Sender, Incoming)> {
    let mut reader = transport.try_clone_box().map_err(DeviceError::link)?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut expected: Option<u32> = None;
        loop {
            let got = Frame::read_from(&mut reader, VERSION).and_then(|f| {
                if let Some(e) = expected.filter(|e| *e != f.seq) {
                    return Err(DeviceError::BadFrame(format!(
                        "sequence number {} where {e} was due",
                        f.seq
                    )));
                }
                expected = Some(f.seq.wrapping_add(1));
                Message::from_frame(&f).map(|m| (f.seq, m))
            });
            let failed = got.is_err();
            if tx.send(got).is_err() || failed {
                return;
            }
        }
    });
    Ok((
        Sender {
            writer: transport,
            seq: 0,
            version: VERSION,
        },
        Incoming {
            rx,
            last_seq: std::cell::Cell::new(0),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_parse_and_bad_ones_say_how_to_write_them() {
        assert_eq!(
            "tcp://127.0.0.1:4000".parse::<Uri>().unwrap(),
            Uri::Tcp("127.0.0.1:4000".into())
        );
        assert_eq!(
            "serial:///dev/ttyUSB0?baud=115200".parse::<Uri>().unwrap(),
            Uri::Serial {
                port: "/dev/ttyUSB0".into(),
                baud: 115_200
            }
        );
        for bad in [
            "tcp://host",
            "udp://x:1",
            "serial://",
            "serial:///dev/x?baud=fast",
            "serial:///dev/x?parity=odd",
        ] {
            let e = bad.parse::<Uri>().unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("tcp://HOST:PORT"), "{e}");
        }
    }
}
