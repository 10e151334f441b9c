//! One message on the wire:
//!
//! ```text
//! 0x00 ‖ COBS( postcard(message) ‖ CRC-16/IBM-3740(postcard bytes), little-endian ) ‖ 0x00
//! ```
//!
//! The leading delimiter costs one byte a frame and means that garbage before
//! a frame (line noise, a half-sent frame after a reset) ends as its own bad
//! frame instead of corrupting the good one behind it.

use crate::message::{Command, DeviceMessage};
use crate::Error;
use postcard::experimental::max_size::MaxSize;
use serde::{de::DeserializeOwned, Serialize};

/// CRC-16/IBM-3740 (also called CRC-16/CCITT-FALSE): poly 0x1021, init
/// 0xFFFF, no reflection, no final XOR; check value 0x29B1.
pub const CRC_ALGORITHM: crc::Algorithm<u16> = crc::CRC_16_IBM_3740;

// A 512-byte table would be copied into the AVR's 2.5 KB of RAM, so the
// firmware computes the CRC bit by bit; the host uses the table.
#[cfg(target_arch = "avr")]
type CrcImpl = crc::NoTable;
#[cfg(not(target_arch = "avr"))]
type CrcImpl = crc::Table<1>;

const CRC: crc::Crc<u16, CrcImpl> = crc::Crc::<u16, CrcImpl>::new(&CRC_ALGORITHM);

/// Bytes of CRC after the payload.
pub const CRC_LEN: usize = 2;

/// Largest postcard payload of any message in this crate.
pub const MAX_PAYLOAD_LEN: usize = max(DeviceMessage::POSTCARD_MAX_SIZE, Command::POSTCARD_MAX_SIZE);

/// Wire length, both delimiters included, of a frame whose payload is at most
/// `payload_len` bytes.
pub const fn max_frame_len(payload_len: usize) -> usize {
    cobs::max_encoding_length(payload_len + CRC_LEN) + 2
}

/// Longest frame the device can send.
pub const MAX_DEVICE_FRAME_LEN: usize = max_frame_len(DeviceMessage::POSTCARD_MAX_SIZE);
/// Longest frame the host can send.
pub const MAX_COMMAND_FRAME_LEN: usize = max_frame_len(Command::POSTCARD_MAX_SIZE);

/// Longest COBS body (between the delimiters) of a device frame; the size a
/// host [`crate::Deframer`] needs.
pub const MAX_DEVICE_BODY_LEN: usize = MAX_DEVICE_FRAME_LEN - 2;
/// Longest COBS body of a command frame; the size the firmware's
/// [`crate::Deframer`] needs.
pub const MAX_COMMAND_BODY_LEN: usize = MAX_COMMAND_FRAME_LEN - 2;

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// Encodes `message` as a complete frame into `out` and returns its length.
///
/// `out` of [`MAX_DEVICE_FRAME_LEN`] (or [`MAX_COMMAND_FRAME_LEN`]) bytes is
/// always large enough.
pub fn encode_frame<M: Serialize + MaxSize>(message: &M, out: &mut [u8]) -> Result<usize, Error> {
    let mut raw = [0u8; MAX_PAYLOAD_LEN + CRC_LEN];
    let payload_len = postcard::to_slice(message, &mut raw[..MAX_PAYLOAD_LEN])
        .map_err(|e| match e {
            postcard::Error::SerializeBufferFull => Error::BufferTooSmall,
            _ => Error::Serialize,
        })?
        .len();
    let crc = CRC.checksum(&raw[..payload_len]);
    raw[payload_len..payload_len + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let raw = &raw[..payload_len + CRC_LEN];

    if out.len() < 2 {
        return Err(Error::BufferTooSmall);
    }
    let body_end = out.len() - 1;
    out[0] = 0;
    let body_len = cobs::try_encode(raw, &mut out[1..body_end]).map_err(|_| Error::BufferTooSmall)?;
    out[1 + body_len] = 0;
    Ok(body_len + 2)
}

/// Decodes one frame body (the bytes between two delimiters, without them).
///
/// The body is COBS-decoded in place, so its contents are destroyed.
pub fn decode_frame<M: DeserializeOwned>(body: &mut [u8]) -> Result<M, Error> {
    // A delimiter inside a body means the caller split the stream wrongly;
    // COBS would silently stop there.
    if body.contains(&0) {
        return Err(Error::Cobs);
    }
    let len = cobs::decode_in_place(body).map_err(|_| Error::Cobs)?;
    let raw = body.get(..len).ok_or(Error::Cobs)?;
    if raw.len() < 1 + CRC_LEN {
        return Err(Error::TooShort);
    }
    let (payload, crc_bytes) = raw.split_at(raw.len() - CRC_LEN);
    let sent = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
    if CRC.checksum(payload) != sent {
        return Err(Error::Crc);
    }
    let (message, rest) = postcard::take_from_bytes::<M>(payload).map_err(|_| Error::Decode)?;
    if !rest.is_empty() {
        return Err(Error::TrailingBytes);
    }
    Ok(message)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        // The catalogue check value: CRC of ASCII "123456789".
        assert_eq!(CRC.checksum(b"123456789"), 0x29B1);
    }
}
