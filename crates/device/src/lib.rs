//! The device link of gimbal-sysid: run an experiment on a gimbal's electronics as the
//! thesis's lab did (upload the input, play it on the device's clock, record the gyro), or
//! stream an input longer than the device's memory through its buffer, over the framed
//! protocol of `docs/device-protocol.md`, and a virtual gimbal that serves the digital twin
//! over the same protocol.
//!
//! - [`frame`] and [`message`]: the bytes on the wire.
//! - [`link`]: transports by URI (TCP, serial) split into a sender and a reader thread.
//! - [`acquire`]: the host side.
//! - [`virtual_gimbal`]: the device side on the twin, with its safety and fault injection.

#![deny(missing_docs)]

pub mod acquire;
pub mod error;
pub mod frame;
pub mod link;
pub mod message;
pub mod virtual_gimbal;

pub use error::{DeviceError, Result};
