//! A streaming de-framer: bytes in, messages out, whatever the stream holds.

use crate::frame::{frame_payload, FromPayload};
use crate::DecodeError;
use core::marker::PhantomData;

/// Counts of what a [`Deframer`] has seen, by kind. All counters wrap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeframerStats {
    /// Frames that decoded to a message.
    pub frames: u32,
    /// Bodies that were not valid COBS.
    pub cobs: u32,
    /// Frames too short for a payload and a CRC (for example a truncated
    /// frame or a single noise byte).
    pub too_short: u32,
    /// Frames whose CRC did not match.
    pub crc: u32,
    /// Frames with a good CRC but an undecodable or over-long payload
    /// (typically a peer with another schema).
    pub decode: u32,
    /// Runs of bytes longer than any valid frame, discarded up to the next
    /// delimiter.
    pub overlong: u32,
    /// Bytes thrown away inside bad frames.
    pub discarded_bytes: u32,
}

impl DeframerStats {
    /// All bad frames, whatever the kind.
    pub fn errors(&self) -> u32 {
        self.cobs
            .wrapping_add(self.too_short)
            .wrapping_add(self.crc)
            .wrapping_add(self.decode)
            .wrapping_add(self.overlong)
    }

    fn count(&mut self, error: DecodeError, bytes: usize) {
        let counter = match error {
            DecodeError::Cobs => &mut self.cobs,
            DecodeError::TooShort => &mut self.too_short,
            DecodeError::Crc => &mut self.crc,
            DecodeError::Decode | DecodeError::TrailingBytes => &mut self.decode,
            DecodeError::Overlong => &mut self.overlong,
        };
        *counter = counter.wrapping_add(1);
        self.discarded_bytes = self.discarded_bytes.wrapping_add(bytes as u32);
    }
}

/// Splits a byte stream at `0x00` delimiters and decodes each frame as an `M`.
///
/// `N` is the longest frame body accepted: use
/// [`crate::frame::MAX_DEVICE_BODY_LEN`] on the host and
/// [`crate::frame::MAX_COMMAND_BODY_LEN`] in the firmware. Memory use is fixed
/// at `N` bytes; nothing in the input can make it panic or grow.
pub struct Deframer<M, const N: usize> {
    buf: [u8; N],
    len: usize,
    /// Set when the current frame outgrew `buf`; bytes are dropped until the
    /// next delimiter.
    overflowed: bool,
    overflow_bytes: usize,
    stats: DeframerStats,
    _message: PhantomData<fn() -> M>,
}

impl<M: FromPayload, const N: usize> Default for Deframer<M, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: FromPayload, const N: usize> Deframer<M, N> {
    /// An empty de-framer.
    pub const fn new() -> Self {
        Deframer {
            buf: [0; N],
            len: 0,
            overflowed: false,
            overflow_bytes: 0,
            stats: DeframerStats {
                frames: 0,
                cobs: 0,
                too_short: 0,
                crc: 0,
                decode: 0,
                overlong: 0,
                discarded_bytes: 0,
            },
            _message: PhantomData,
        }
    }

    /// What has been seen so far.
    pub fn stats(&self) -> DeframerStats {
        self.stats
    }

    /// Bytes of an unfinished frame held right now.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Drops any unfinished frame, as after a reconnect. Statistics are kept.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflowed = false;
        self.overflow_bytes = 0;
    }

    /// Takes one byte. Returns a result when the byte ends a non-empty frame.
    pub fn push(&mut self, byte: u8) -> Option<Result<M, DecodeError>> {
        if byte != 0 {
            if self.len < N {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
                self.overflow_bytes = self.overflow_bytes.saturating_add(1);
            }
            return None;
        }

        // A delimiter: finish whatever was collected.
        let len = core::mem::replace(&mut self.len, 0);
        if self.overflowed {
            self.overflowed = false;
            let dropped = len.saturating_add(core::mem::replace(&mut self.overflow_bytes, 0));
            self.stats.count(DecodeError::Overlong, dropped);
            return Some(Err(DecodeError::Overlong));
        }
        if len == 0 {
            // Back-to-back delimiters separate frames; they are not errors.
            return None;
        }
        let result = frame_payload(&mut self.buf[..len]).and_then(M::from_payload);
        match result {
            Ok(_) => self.stats.frames = self.stats.frames.wrapping_add(1),
            Err(e) => self.stats.count(e, len),
        }
        Some(result)
    }

    /// Feeds a chunk of any size; the returned iterator yields one result per
    /// frame that ends inside the chunk. Bytes of a frame that is still open
    /// at the end of the chunk are kept for the next call. Dropping the
    /// iterator early leaves the rest of the chunk unread.
    pub fn feed<'a>(&'a mut self, bytes: &'a [u8]) -> Feed<'a, M, N> {
        Feed {
            deframer: self,
            bytes: bytes.iter(),
        }
    }
}

/// Iterator returned by [`Deframer::feed`].
pub struct Feed<'a, M, const N: usize> {
    deframer: &'a mut Deframer<M, N>,
    bytes: core::slice::Iter<'a, u8>,
}

impl<M: FromPayload, const N: usize> Iterator for Feed<'_, M, N> {
    type Item = Result<M, DecodeError>;

    fn next(&mut self) -> Option<Self::Item> {
        for &byte in self.bytes.by_ref() {
            if let Some(result) = self.deframer.push(byte) {
                return Some(result);
            }
        }
        None
    }
}
