//! The firmware's codec: postcard's encoding of [`DeviceMessage`] and
//! decoding of [`Command`], written out by hand.
//!
//! The generic serde path is correct everywhere but large on the AVR: its
//! monomorphised serialiser and deserialiser took about a fifth of the
//! application flash, which the USB stack needs. These functions produce
//! and accept exactly the bytes postcard does — `tests/codec.rs` checks
//! them against postcard on arbitrary messages and arbitrary payloads — so
//! the wire format stays postcard's, specified once in `docs/protocol.md`.
//!
//! postcard's rules used here: an enum is its variant index as a varint,
//! then the variant's fields; a struct is its fields in order; `u8` is one
//! raw byte; `u16` and `u32` are LEB128 varints; `i16` is zigzagged, then a
//! varint; a fixed-size array is its elements with no length prefix.

use crate::crc::{crc16, CRC_LEN};
use crate::frame::{FromPayload, MAX_DEVICE_FRAME_LEN, MAX_PAYLOAD_LEN};
use crate::message::*;
use crate::stuff::stuff_in_place;
use crate::DecodeError;

/// Bytes of a frame being written: payload from index 2 (index 0 is the
/// opening delimiter, 1 the first COBS code).
pub(crate) struct FrameWriter<'a> {
    out: &'a mut [u8; MAX_DEVICE_FRAME_LEN],
    at: usize,
}

// The longest payload plus its CRC fits behind the two header bytes, so no
// write below can run past the buffer.
const _: () = assert!(2 + MAX_PAYLOAD_LEN + CRC_LEN < MAX_DEVICE_FRAME_LEN);

impl<'a> FrameWriter<'a> {
    #[inline(always)]
    pub(crate) fn new(out: &'a mut [u8; MAX_DEVICE_FRAME_LEN]) -> Self {
        FrameWriter { out, at: 2 }
    }

    /// Not inlined: a Hello alone writes some thirty fields, each with its
    /// bounds check.
    #[inline(never)]
    pub(crate) fn byte(&mut self, b: u8) {
        self.put(b);
    }

    /// [`FrameWriter::byte`] inlined, for the sample's hot path.
    #[inline(always)]
    pub(crate) fn put(&mut self, b: u8) {
        self.out[self.at] = b;
        self.at += 1;
    }

    /// LEB128 from the little-endian bytes with 8-bit operations only: a
    /// `u32 >> 7` is a four-register shift loop on the AVR. Each group is
    /// stored as soon as it is known, and the value's size decides where to
    /// stop, so a one-byte field costs one comparison and one store. Not
    /// inlined: one copy serves every field (the call costs a few cycles a
    /// field).
    #[inline(never)]
    pub(crate) fn varint(&mut self, v: u32) {
        let [b0, b1, b2, b3] = v.to_le_bytes();
        if v < 1 << 7 {
            return self.put(b0);
        }
        self.put(b0 | 0x80);
        let g1 = ((b0 >> 7) | (b1 << 1)) & 0x7F;
        if v < 1 << 14 {
            return self.put(g1);
        }
        self.put(g1 | 0x80);
        let g2 = ((b1 >> 6) | (b2 << 2)) & 0x7F;
        if v < 1 << 21 {
            return self.put(g2);
        }
        self.put(g2 | 0x80);
        let g3 = ((b2 >> 5) | (b3 << 3)) & 0x7F;
        if v < 1 << 28 {
            return self.put(g3);
        }
        self.put(g3 | 0x80);
        self.put(b3 >> 4);
    }

    /// postcard's zigzag varint for `i16`; most deltas take one byte.
    #[inline(always)]
    pub(crate) fn zigzag(&mut self, d: i16) {
        let zz = ((d << 1) ^ (d >> 15)) as u16;
        if zz < 0x80 {
            self.put(zz as u8);
        } else {
            self.varint(u32::from(zz));
        }
    }

    /// Appends the CRC, stuffs the frame and returns its length.
    #[inline(always)]
    pub(crate) fn finish(self) -> usize {
        let crc = crc16(&self.out[2..self.at]).to_le_bytes();
        self.out[self.at] = crc[0];
        self.out[self.at + 1] = crc[1];
        let end = self.at + CRC_LEN;
        stuff_in_place(self.out, end);
        end + 1
    }
}

/// Encodes a [`DeviceMessage::Sample`] frame, byte for byte what
/// [`crate::encode_frame`] produces for it, without going through serde.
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

/// Encodes any [`DeviceMessage`] as a complete frame, byte for byte what
/// [`crate::encode_frame`] produces, and returns its length.
pub fn encode_device_frame(message: &DeviceMessage, out: &mut [u8; MAX_DEVICE_FRAME_LEN]) -> usize {
    let mut w = FrameWriter::new(out);
    match message {
        DeviceMessage::Hello(info) => {
            w.byte(0);
            w.varint(u32::from(info.protocol_version));
            w.varint(info.schema_hash);
            w.byte(info.firmware_version.major);
            w.byte(info.firmware_version.minor);
            w.byte(info.firmware_version.patch);
            w.byte(info.electrode_count);
            w.varint(info.sample_period_us);
            w.byte(info.filter_shift);
            let s = &info.sensor;
            for b in [s.afe1, s.afe2, s.ecr, s.auto_config, s.usl, s.lsl, s.target_level] {
                w.byte(b);
            }
            for &b in s.cdc.iter().chain(s.cdt.iter()) {
                w.byte(b);
            }
            w.varint(u32::from(s.out_of_range));
        }
        DeviceMessage::Sample(sample) => return encode_sample_frame(sample, w.out),
        DeviceMessage::Event(event) => {
            w.byte(2);
            write_event(&mut w, event);
        }
    }
    w.finish()
}

fn write_event(w: &mut FrameWriter<'_>, event: &Event) {
    match *event {
        Event::Boot { cause } => {
            w.byte(0);
            w.byte(cause as u8);
        }
        Event::BusFault { fault, consecutive } => {
            w.byte(1);
            w.byte(fault as u8);
            w.varint(u32::from(consecutive));
        }
        Event::SensorRecovered { failed_attempts } => {
            w.byte(2);
            w.varint(u32::from(failed_attempts));
        }
        Event::BaselineCaptured { ref baseline, spread } => {
            w.byte(3);
            for &b in baseline {
                w.varint(u32::from(b));
            }
            w.varint(u32::from(spread));
        }
        Event::BaselineNotAtRest { spread, electrode } => {
            w.byte(4);
            w.varint(u32::from(spread));
            w.byte(electrode);
        }
        Event::CommandAccepted { command } => {
            w.byte(5);
            // A variant index below 128 is one varint byte.
            w.byte(command as u8);
        }
        Event::CommandRejected { command, reason } => {
            w.byte(6);
            w.byte(command as u8);
            w.byte(reason as u8);
        }
        Event::CommandLinkErrors { total } => {
            w.byte(7);
            w.varint(u32::from(total));
        }
        Event::OutOfRange { status } => {
            w.byte(8);
            w.varint(u32::from(status));
        }
    }
}

/// Reads a postcard payload.
struct Reader<'a> {
    bytes: &'a [u8],
}

impl Reader<'_> {
    fn byte(&mut self) -> Result<u8, DecodeError> {
        let (&first, rest) = self.bytes.split_first().ok_or(DecodeError::Decode)?;
        self.bytes = rest;
        Ok(first)
    }

    /// A `u32` varint as postcard accepts it: at most five bytes, and the
    /// fifth may only carry the top four bits.
    fn varint_u32(&mut self) -> Result<u32, DecodeError> {
        let mut value = 0u32;
        let mut shift = 0;
        loop {
            let b = self.byte()?;
            if shift == 28 && b > 0x0F {
                return Err(DecodeError::Decode);
            }
            value |= u32::from(b & 0x7F) << shift;
            if b & 0x80 == 0 {
                return Ok(value);
            }
            shift += 7;
        }
    }
}

/// Decodes a [`Command`] payload (COBS and CRC already removed), accepting
/// and rejecting exactly what `postcard::from_bytes::<Command>` does, with
/// [`DecodeError::TrailingBytes`] for a valid command followed by more bytes.
pub fn decode_command(payload: &[u8]) -> Result<Command, DecodeError> {
    let mut r = Reader { bytes: payload };
    let command = match r.varint_u32()? {
        0 => Command::RequestInfo,
        1 => Command::RecaptureBaseline,
        2 => Command::SetSamplePeriod {
            period_us: r.varint_u32()?,
        },
        3 => Command::SetFilter { shift: r.byte()? },
        4 => Command::EnterBootloader,
        _ => return Err(DecodeError::Decode),
    };
    if !r.bytes.is_empty() {
        return Err(DecodeError::TrailingBytes);
    }
    Ok(command)
}

/// Commands are decoded by this serde-free decoder, which the firmware uses
/// (here rather than in [`crate::frame`], which then needs nothing from this
/// module).
impl FromPayload for Command {
    fn from_payload(payload: &[u8]) -> Result<Self, DecodeError> {
        decode_command(payload)
    }
}
