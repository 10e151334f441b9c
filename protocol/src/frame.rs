//! One message on the wire:
//!
//! ```text
//! 0x00 ‖ COBS( postcard(message) ‖ CRC-16/IBM-3740(postcard bytes), little-endian ) ‖ 0x00
//! ```
//!
//! The leading delimiter costs one byte a frame and means that garbage before
//! a frame (line noise, a half-sent frame after a reset) ends as its own bad
//! frame instead of corrupting the good one behind it.

use crate::crc::{crc16, CRC_LEN};
use crate::message::{Command, DeviceMessage};
use crate::stuff::stuff_in_place;
use crate::{DecodeError, EncodeError};
use postcard::experimental::max_size::MaxSize;
use serde::{de::DeserializeOwned, Serialize};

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

// Every payload plus CRC is shorter than one COBS block (254 bytes), which
// is what lets `encode_frame` stuff the bytes in place.
const _: () = assert!(MAX_PAYLOAD_LEN + CRC_LEN < 254);

/// Encodes `message` as a complete frame into `out` and returns its length.
///
/// `out` of [`MAX_DEVICE_FRAME_LEN`] (or [`MAX_COMMAND_FRAME_LEN`]) bytes is
/// always large enough. The payload is serialised straight into its final
/// place and byte-stuffed there, so encoding copies nothing: with fewer than
/// 254 bytes, COBS leaves every non-zero byte where it is, turns each zero
/// into the distance to the next one, and puts the first distance in front.
pub fn encode_frame<M: Serialize + MaxSize>(message: &M, out: &mut [u8]) -> Result<usize, EncodeError> {
    if out.len() < 2 + 1 + CRC_LEN + 1 {
        return Err(EncodeError::BufferTooSmall);
    }
    // Layout: [0] delimiter, [1] first COBS code, [2..] payload ‖ CRC, then
    // the closing delimiter.
    let room = (out.len() - 3).min(MAX_PAYLOAD_LEN + CRC_LEN);
    let payload_len = postcard::serialize_with_flavor(
        message,
        ByteCursor {
            buf: &mut out[2..2 + room],
            len: 0,
        },
    )
    .map_err(|e| match e {
        postcard::Error::SerializeBufferFull => EncodeError::BufferTooSmall,
        _ => EncodeError::Serialize,
    })?;
    if payload_len + CRC_LEN > room {
        return Err(EncodeError::BufferTooSmall);
    }
    let crc = crc16(&out[2..2 + payload_len]);
    out[2 + payload_len..2 + payload_len + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    // The index of the closing delimiter. Stuff from the back: each zero
    // (and the code slot at [1]) gets the distance to the next zero or to
    // the end.
    let end = 2 + payload_len + CRC_LEN;
    stuff_in_place(out, end);
    Ok(end + 1)
}

/// postcard output into a slice, one byte at a time. postcard's own slice
/// flavour copies each varint with `copy_from_slice`, which on the AVR is a
/// call into a generic `memcpy` per field; pushing bytes is several times
/// cheaper there and no slower on the host.
struct ByteCursor<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl postcard::ser_flavors::Flavor for ByteCursor<'_> {
    type Output = usize;

    #[inline]
    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        match self.buf.get_mut(self.len) {
            Some(slot) => {
                *slot = byte;
                self.len += 1;
                Ok(())
            }
            None => Err(postcard::Error::SerializeBufferFull),
        }
    }

    #[inline]
    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        data.iter().try_for_each(|&b| self.try_push(b))
    }

    fn finalize(self) -> postcard::Result<usize> {
        Ok(self.len)
    }
}

/// Encodes `command` as a complete frame into `out` and returns its length.
///
/// It cannot fail: `out` holds the largest command's frame by construction
/// ([`MAX_COMMAND_FRAME_LEN`] is derived from `Command`'s postcard size,
/// `protocol/tests/max_size.rs` encodes the largest one), and postcard
/// serialises every `Command`.
pub fn encode_command_frame(command: &Command, out: &mut [u8; MAX_COMMAND_FRAME_LEN]) -> usize {
    match encode_frame(command, out) {
        Ok(n) => n,
        Err(e) => unreachable!("a command always fits its frame: {e}"),
    }
}

/// Decodes one frame body (the bytes between two delimiters, without them).
///
/// The body is COBS-decoded in place, so its contents are destroyed.
pub fn decode_frame<M: DeserializeOwned>(body: &mut [u8]) -> Result<M, DecodeError> {
    whole_payload(frame_payload(body)?)
}

/// A postcard payload that must hold exactly one `M`.
fn whole_payload<M: DeserializeOwned>(payload: &[u8]) -> Result<M, DecodeError> {
    let (message, rest) = postcard::take_from_bytes::<M>(payload).map_err(|_| DecodeError::Decode)?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes);
    }
    Ok(message)
}

/// Undoes the COBS stuffing of a frame body in place and checks its CRC;
/// returns the postcard payload.
pub fn frame_payload(body: &mut [u8]) -> Result<&[u8], DecodeError> {
    // A delimiter inside a body means the caller split the stream wrongly;
    // COBS would silently stop there.
    if body.contains(&0) {
        return Err(DecodeError::Cobs);
    }
    let len = cobs::decode_in_place(body).map_err(|_| DecodeError::Cobs)?;
    let raw = body.get(..len).ok_or(DecodeError::Cobs)?;
    if raw.len() < 1 + CRC_LEN {
        return Err(DecodeError::TooShort);
    }
    let (payload, crc_bytes) = raw.split_at(raw.len() - CRC_LEN);
    let sent = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
    if crc16(payload) != sent {
        return Err(DecodeError::Crc);
    }
    Ok(payload)
}

/// A message the [`crate::Deframer`] can produce from a checked payload.
pub trait FromPayload: Sized {
    /// Decodes a whole payload; bytes left over are [`DecodeError::TrailingBytes`].
    fn from_payload(payload: &[u8]) -> Result<Self, DecodeError>;
}

impl FromPayload for DeviceMessage {
    fn from_payload(payload: &[u8]) -> Result<Self, DecodeError> {
        whole_payload(payload)
    }
}
