//! The crate's errors: one for each direction, so that a decoder never has
//! to handle what only an encoder can meet.
//!
//! The variants are flat and carry no data so that the firmware can count
//! them cheaply and the host can report them by kind.

use core::fmt;

/// What can go wrong when encoding a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EncodeError {
    /// The output buffer given to the encoder cannot hold the frame.
    BufferTooSmall,
    /// postcard could not serialise the message (never happens for the
    /// crate's own types when the buffer is large enough).
    Serialize,
}

/// What can be wrong with the bytes of a received frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DecodeError {
    /// The bytes between two delimiters are not valid COBS.
    Cobs,
    /// The decoded frame is shorter than one payload byte plus the CRC.
    TooShort,
    /// The CRC-16 over the payload does not match the one sent with it.
    Crc,
    /// The CRC matched but postcard could not decode a message from the payload
    /// (unknown variant, varint out of range, payload ends early).
    Decode,
    /// A message decoded but bytes were left over after it.
    TrailingBytes,
    /// More bytes arrived without a delimiter than the largest valid frame can
    /// have; they were discarded up to the next delimiter.
    Overlong,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            EncodeError::BufferTooSmall => "output buffer too small for the frame",
            EncodeError::Serialize => "message could not be serialised",
        })
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DecodeError::Cobs => "invalid COBS encoding",
            DecodeError::TooShort => "frame too short to hold a payload and its CRC",
            DecodeError::Crc => "CRC mismatch",
            DecodeError::Decode => "payload is not a valid message",
            DecodeError::TrailingBytes => "bytes left over after the message",
            DecodeError::Overlong => "frame longer than the largest valid frame",
        })
    }
}

impl core::error::Error for EncodeError {}
impl core::error::Error for DecodeError {}
