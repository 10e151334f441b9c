//! One message on the wire:
//!
//! ```text
//! 0x00 ‖ COBS( postcard(message) ‖ CRC-16/IBM-3740(postcard bytes), little-endian ) ‖ 0x00
//! ```
//!
//! The leading delimiter costs one byte a frame and means that garbage before
//! a frame (line noise, a half-sent frame after a reset) ends as its own bad
//! frame instead of corrupting the good one behind it.

use crate::compact::FrameWriter;
use crate::message::{Command, DeviceMessage, Sample};
use crate::Error;
use postcard::experimental::max_size::MaxSize;
use serde::{de::DeserializeOwned, Serialize};

/// CRC-16/IBM-3740 (also called CRC-16/CCITT-FALSE): poly 0x1021, init
/// 0xFFFF, no reflection, no final XOR; check value 0x29B1.
pub const CRC_INIT: u16 = 0xFFFF;

/// Adds one byte to a running CRC-16/IBM-3740, without a table.
///
/// For the MSB-first polynomial x¹⁶ + x¹² + x⁵ + 1 the eight bit steps of
/// one byte fold into shifts and XORs: with `x` the byte XOR the CRC's high
/// byte, and `x ^= x >> 4` (the feedback the low nibble picks up from the
/// high one), the new CRC is `crc << 8 ^ x << 12 ^ x << 5 ^ x` — the three
/// terms are the polynomial's three lower powers. Split into the two bytes
/// every term is an 8-bit shift: the new high byte is `lo ^ x << 4 ^ x >> 3`
/// (the old low byte moved up, `x << 12` and the top of `x << 5`), the new
/// low byte `x << 5 ^ x`. On the AVR that is a few single-register
/// instructions a byte, where the 16-bit shifts were loops, and it spares a
/// 512-byte table in flash; the test below checks it against the bit-by-bit
/// definition.
#[inline]
pub fn crc16_update(crc: u16, byte: u8) -> u16 {
    let [hi, lo] = crc.to_be_bytes();
    let mut x = hi ^ byte;
    x ^= x >> 4;
    u16::from_be_bytes([lo ^ (x << 4) ^ (x >> 3), (x << 5) ^ x])
}

/// CRC-16/IBM-3740 of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    bytes.iter().fold(CRC_INIT, |crc, &b| crc16_update(crc, b))
}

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
pub fn encode_frame<M: Serialize + MaxSize>(message: &M, out: &mut [u8]) -> Result<usize, Error> {
    if out.len() < 2 + 1 + CRC_LEN + 1 {
        return Err(Error::BufferTooSmall);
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
        postcard::Error::SerializeBufferFull => Error::BufferTooSmall,
        _ => Error::Serialize,
    })?;
    if payload_len + CRC_LEN > room {
        return Err(Error::BufferTooSmall);
    }
    let crc = crc16(&out[2..2 + payload_len]);
    out[2 + payload_len..2 + payload_len + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let end = 2 + payload_len + CRC_LEN; // index of the closing delimiter
                                         // Stuff from the back: each zero (and the code slot at [1]) gets the
                                         // distance to the next zero or to the end.
    stuff_in_place(out, end);
    Ok(end + 1)
}

/// Encodes a [`DeviceMessage::Sample`] frame, byte for byte what
/// [`encode_frame`] produces for it, without going through serde.
///
/// This is the firmware's hot path (1,000 times a second on an 8-bit CPU),
/// where the generic serialiser's cost matters. `tests/fast_path.rs` checks
/// the two encoders agree on arbitrary samples.
pub fn encode_sample_frame(sample: &Sample, out: &mut [u8; MAX_DEVICE_FRAME_LEN]) -> usize {
    // Payload first (plain stores), then the CRC over it in one tight loop:
    // folding the CRC into every store made the AVR loop several times
    // longer.
    let mut w = FrameWriter::new(out);
    w.put(SAMPLE_VARIANT);
    w.varint(sample.sequence);
    w.varint(sample.timestamp_us);
    w.varint(u32::from(sample.status.0));
    w.varint(sample.dropped_frames);
    for &d in &sample.deltas {
        w.zigzag(d);
    }
    w.finish()
}

/// postcard's variant index of [`DeviceMessage::Sample`].
const SAMPLE_VARIANT: u8 = 1;

/// COBS in place for a frame whose payload ‖ CRC occupies `out[2..end]`:
/// writes the codes and both delimiters.
#[inline]
pub(crate) fn stuff_in_place(out: &mut [u8], end: usize) {
    let mut next = end;
    for i in (1..end).rev() {
        if i == 1 || out[i] == 0 {
            out[i] = (next - i) as u8;
            next = i;
        }
    }
    out[0] = 0;
    out[end] = 0;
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

/// Decodes one frame body (the bytes between two delimiters, without them).
///
/// The body is COBS-decoded in place, so its contents are destroyed.
pub fn decode_frame<M: DeserializeOwned>(body: &mut [u8]) -> Result<M, Error> {
    whole_payload(frame_payload(body)?)
}

/// A postcard payload that must hold exactly one `M`.
fn whole_payload<M: DeserializeOwned>(payload: &[u8]) -> Result<M, Error> {
    let (message, rest) = postcard::take_from_bytes::<M>(payload).map_err(|_| Error::Decode)?;
    if !rest.is_empty() {
        return Err(Error::TrailingBytes);
    }
    Ok(message)
}

/// Undoes the COBS stuffing of a frame body in place and checks its CRC;
/// returns the postcard payload.
pub fn frame_payload(body: &mut [u8]) -> Result<&[u8], Error> {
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
    if crc16(payload) != sent {
        return Err(Error::Crc);
    }
    Ok(payload)
}

/// A message the [`crate::Deframer`] can produce from a checked payload.
pub trait FromPayload: Sized {
    /// Decodes a whole payload; bytes left over are [`Error::TrailingBytes`].
    fn from_payload(payload: &[u8]) -> Result<Self, Error>;
}

impl FromPayload for DeviceMessage {
    fn from_payload(payload: &[u8]) -> Result<Self, Error> {
        whole_payload(payload)
    }
}

/// Commands are decoded by the serde-free decoder, which the firmware uses.
impl FromPayload for Command {
    fn from_payload(payload: &[u8]) -> Result<Self, Error> {
        crate::compact::decode_command(payload)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        // The catalogue check value: CRC of ASCII "123456789".
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
    }

    #[test]
    fn crc_matches_the_bitwise_definition() {
        fn bitwise(bytes: &[u8]) -> u16 {
            let mut crc = 0xFFFFu16;
            for &b in bytes {
                crc ^= (b as u16) << 8;
                for _ in 0..8 {
                    crc = if crc & 0x8000 != 0 {
                        (crc << 1) ^ 0x1021
                    } else {
                        crc << 1
                    };
                }
            }
            crc
        }
        let mut data = [0u8; 256];
        for (i, d) in data.iter_mut().enumerate() {
            *d = (i as u8).wrapping_mul(37).wrapping_add(11);
        }
        for len in 0..=data.len() {
            assert_eq!(crc16(&data[..len]), bitwise(&data[..len]), "length {len}");
        }
    }
}
