//! The error type of the device link.

use thiserror::Error;

/// Everything that can go wrong between the host and a device.
#[derive(Debug, Error)]
pub enum DeviceError {
    /// The link failed: refused, closed, timed out, or an I/O error.
    #[error("link: {0}")]
    Link(String),
    /// A frame arrived damaged (magic, length, CRC, sequence) or its payload does not parse.
    #[error("bad frame: {0}")]
    BadFrame(String),
    /// The other side speaks another protocol version.
    #[error("protocol version {theirs} where {ours} is spoken")]
    Version {
        /// Ours.
        ours: u8,
        /// Theirs.
        theirs: u8,
    },
    /// A message that the exchange does not allow at this point.
    #[error("protocol: {0}")]
    Protocol(String),
    /// The device reported an error.
    #[error("the device reports {}: {text}", code_name(*code))]
    Device {
        /// The error code (see `docs/device-protocol.md`).
        code: u16,
        /// Its text.
        text: String,
    },
    /// The input breaks a limit of the device or the guard; nothing was sent to play.
    #[error("{0}")]
    Limit(String),
    /// A URI or setting that cannot work.
    #[error("{0}")]
    Setting(String),
}

impl DeviceError {
    /// A link error from an I/O error, timeouts and closed links said in words.
    pub fn link(e: std::io::Error) -> Self {
        use std::io::ErrorKind::*;
        DeviceError::Link(match e.kind() {
            UnexpectedEof => "the other side closed the link".into(),
            WouldBlock | TimedOut => "no answer within the time allowed".into(),
            _ => e.to_string(),
        })
    }
}

/// The protocol's error and abort codes.
pub mod code {
    /// A frame with a bad magic, version, length, CRC or sequence number.
    pub const BAD_FRAME: u16 = 1;
    /// A message the device's state does not take.
    pub const BAD_STATE: u16 = 2;
    /// An input sample beyond the amplitude or slew limit.
    pub const LIMIT: u16 = 3;
    /// More samples than the device stores.
    pub const TOO_LONG: u16 = 4;
    /// The angle limit was reached while playing.
    pub const ANGLE: u16 = 5;
    /// The link was silent for longer than the watchdog time while playing.
    pub const WATCHDOG: u16 = 6;
    /// The stream buffer ran empty.
    pub const UNDERRUN: u16 = 7;
    /// No protocol version in common.
    pub const VERSION: u16 = 8;
    /// The host aborted the run.
    pub const HOST_ABORT: u16 = 9;
}

/// A code's name, for messages.
pub fn code_name(c: u16) -> &'static str {
    match c {
        code::BAD_FRAME => "BAD_FRAME",
        code::BAD_STATE => "BAD_STATE",
        code::LIMIT => "LIMIT",
        code::TOO_LONG => "TOO_LONG",
        code::ANGLE => "ANGLE",
        code::WATCHDOG => "WATCHDOG",
        code::UNDERRUN => "UNDERRUN",
        code::VERSION => "VERSION",
        code::HOST_ABORT => "HOST_ABORT",
        _ => "an unknown code",
    }
}

/// The result of every fallible function of the device link.
pub type Result<T> = std::result::Result<T, DeviceError>;
