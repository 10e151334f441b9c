//! Decoding what the firmware sent, with the time each frame finished.

use mocas_protocol::frame::MAX_DEVICE_BODY_LEN;
use mocas_protocol::{Deframer, DeframerStats, DeviceMessage, Event, Sample};

/// A decoded message and the time (µs) its last byte left the UART.
#[derive(Clone, Debug)]
pub struct Timed {
    /// When the closing delimiter was sent.
    pub at_us: f64,
    /// The message.
    pub message: DeviceMessage,
}

/// A de-framer over timestamped bytes.
#[derive(Default)]
pub struct Decoder {
    deframer: Deframer<DeviceMessage, MAX_DEVICE_BODY_LEN>,
}

impl Decoder {
    /// Decodes `(time_us, byte)` pairs.
    pub fn feed(&mut self, bytes: impl IntoIterator<Item = (f64, u8)>) -> Vec<Timed> {
        let mut out = Vec::new();
        for (at_us, byte) in bytes {
            if let Some(Ok(message)) = self.deframer.push(byte) {
                out.push(Timed { at_us, message });
            }
        }
        out
    }

    /// Error counts so far.
    pub fn stats(&self) -> DeframerStats {
        self.deframer.stats()
    }
}

/// The samples among `messages`.
pub fn samples(messages: &[Timed]) -> Vec<(f64, Sample)> {
    messages
        .iter()
        .filter_map(|t| match &t.message {
            DeviceMessage::Sample(s) => Some((t.at_us, s.clone())),
            _ => None,
        })
        .collect()
}

/// The events among `messages`.
pub fn events(messages: &[Timed]) -> Vec<Event> {
    messages
        .iter()
        .filter_map(|t| match &t.message {
            DeviceMessage::Event(e) => Some(e.clone()),
            _ => None,
        })
        .collect()
}

/// Encodes a command frame.
pub fn command(command: &mocas_protocol::Command) -> Vec<u8> {
    let mut out = [0u8; mocas_protocol::MAX_COMMAND_FRAME_LEN];
    let n = mocas_protocol::encode_command_frame(command, &mut out);
    out[..n].to_vec()
}
