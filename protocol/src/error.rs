//! The crate's one error type.

use core::fmt;

/// Everything that can go wrong when encoding or decoding a frame.
///
/// The variants are flat and carry no data so that the firmware can count
/// them cheaply and the host can report them by kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Error {
    /// The output buffer given to the encoder cannot hold the frame.
    BufferTooSmall,
    /// postcard could not serialise the message (never happens for the
    /// crate's own types when the buffer is large enough).
    Serialize,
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

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Error::BufferTooSmall => "output buffer too small for the frame",
            Error::Serialize => "message could not be serialised",
            Error::Cobs => "invalid COBS encoding",
            Error::TooShort => "frame too short to hold a payload and its CRC",
            Error::Crc => "CRC mismatch",
            Error::Decode => "payload is not a valid message",
            Error::TrailingBytes => "bytes left over after the message",
            Error::Overlong => "frame longer than the largest valid frame",
        };
        f.write_str(text)
    }
}

impl core::error::Error for Error {}
