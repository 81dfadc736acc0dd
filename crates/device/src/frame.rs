//! Frames of the device protocol (`docs/device-protocol.md`): magic, version, type,
//! sequence number, payload length, payload, CRC-32; little-endian throughout.

use crate::error::{DeviceError, Result};
use std::io::{Read, Write};

/// The first two bytes of every frame: `"GS"`.
pub const MAGIC: [u8; 2] = *b"GS";
/// The protocol version these frames carry.
pub const VERSION: u8 = 1;
/// Bytes before the payload: magic, version, type, sequence, length.
pub const HEADER: usize = 12;
/// The largest payload a frame may carry.
pub const MAX_PAYLOAD: usize = 65_536;

/// One frame: its message type, sequence number and payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// The message type (see [`crate::message::Message`]).
    pub kind: u8,
    /// The sender's sequence number.
    pub seq: u32,
    /// The message's fields.
    pub payload: Vec<u8>,
}

impl Frame {
    /// The frame's bytes: header, payload, CRC-32 of both. The payload must not exceed
    /// [`MAX_PAYLOAD`] (the message encoders split long data into several frames).
    pub fn encode(&self, version: u8) -> Vec<u8> {
        debug_assert!(self.payload.len() <= MAX_PAYLOAD);
        let mut out = Vec::with_capacity(HEADER + self.payload.len() + 4);
        out.extend_from_slice(&MAGIC);
        out.push(version);
        out.push(self.kind);
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&(self.payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&self.payload);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Writes the frame to `w` in one write.
    pub fn write_to(&self, w: &mut impl Write, version: u8) -> Result<()> {
        w.write_all(&self.encode(version))
            .and_then(|()| w.flush())
            .map_err(DeviceError::link)
    }

    /// Reads one frame from `r`, checking magic, version, length and CRC. A version other
    /// than `version` is [`DeviceError::Version`] (the frame is otherwise sound).
    pub fn read_from(r: &mut impl Read, version: u8) -> Result<Frame> {
        let mut header = [0u8; HEADER];
        r.read_exact(&mut header).map_err(DeviceError::link)?;
        Frame::check_header(&header, version)?;
        let len = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes")) as usize;
        let mut rest = vec![0u8; len + 4];
        r.read_exact(&mut rest).map_err(DeviceError::link)?;
        let mut crc = crc32fast::Hasher::new();
        crc.update(&header);
        crc.update(&rest[..len]);
        let sent = u32::from_le_bytes(rest[len..].try_into().expect("4 bytes"));
        let computed = crc.finalize();
        if sent != computed {
            return Err(DeviceError::BadFrame(format!(
                "CRC {sent:#010x} where the bytes give {computed:#010x}"
            )));
        }
        rest.truncate(len);
        Ok(Frame {
            kind: header[3],
            seq: u32::from_le_bytes(header[4..8].try_into().expect("4 bytes")),
            payload: rest,
        })
    }

    /// Decodes a whole frame held in `bytes` (exactly one frame, nothing after it).
    pub fn decode(bytes: &[u8], version: u8) -> Result<Frame> {
        let mut r = bytes;
        let frame = Frame::read_from(&mut r, version)?;
        if !r.is_empty() {
            return Err(DeviceError::BadFrame(format!(
                "{} bytes after the frame",
                r.len()
            )));
        }
        Ok(frame)
    }

    fn check_header(header: &[u8; HEADER], version: u8) -> Result<()> {
        if header[..2] != MAGIC {
            return Err(DeviceError::BadFrame(format!(
                "magic {:02x} {:02x}, not \"GS\"",
                header[0], header[1]
            )));
        }
        let len = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes")) as usize;
        if len > MAX_PAYLOAD {
            return Err(DeviceError::BadFrame(format!(
                "a payload of {len} bytes, over the {MAX_PAYLOAD} allowed"
            )));
        }
        if header[2] != version {
            return Err(DeviceError::Version {
                ours: version,
                theirs: header[2],
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crc_is_the_zlib_one() {
        assert_eq!(crc32fast::hash(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn frames_round_trip_and_every_flipped_bit_is_caught() {
        let f = Frame {
            kind: 6,
            seq: 0xDEAD_BEEF,
            payload: (0..=255).collect(),
        };
        let bytes = f.encode(VERSION);
        assert_eq!(bytes.len(), HEADER + 256 + 4);
        assert_eq!(Frame::decode(&bytes, VERSION).unwrap(), f);
        for bit in 0..bytes.len() * 8 {
            let mut bad = bytes.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(Frame::decode(&bad, VERSION).is_err(), "bit {bit}");
        }
    }

    #[test]
    fn an_oversized_length_is_refused_before_any_allocation() {
        let mut bytes = Frame {
            kind: 1,
            seq: 0,
            payload: vec![],
        }
        .encode(VERSION);
        bytes[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = Frame::decode(&bytes, VERSION).unwrap_err().to_string();
        assert!(e.contains("over the 65536 allowed"), "{e}");
    }
}
