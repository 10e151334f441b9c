//! Damage to a frame is detected, never decoded as a different message.
mod support;

use mocas_protocol::*;
use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::TestRunner;
use support::*;

/// A fixed set of messages (deterministic seed) so that the exhaustive
/// bit-flip test checks the same frames on every run.
fn fixed_messages(count: usize) -> Vec<DeviceMessage> {
    let mut runner = TestRunner::deterministic();
    let strategy = device_message();
    (0..count)
        .map(|_| strategy.new_tree(&mut runner).unwrap().current())
        .collect()
}

#[test]
fn every_single_bit_flip_is_rejected() {
    let mut flips = 0usize;
    for message in fixed_messages(300) {
        let frame = frame_of(&message);
        for byte in 0..frame.len() {
            for bit in 0..8 {
                let mut damaged = frame.clone();
                damaged[byte] ^= 1 << bit;
                let (decoded, _) = decode_all(&damaged);
                assert!(
                    decoded.is_empty(),
                    "flip of bit {bit} in byte {byte} of {frame:02x?} decoded as {decoded:?}"
                );
                flips += 1;
            }
        }
    }
    assert!(flips > 300 * 8 * 20, "only {flips} flips tried");
}

#[test]
fn flipped_frame_between_good_ones_costs_only_itself() {
    for (i, message) in fixed_messages(50).into_iter().enumerate() {
        let good = frame_of(&DeviceMessage::Event(Event::SensorRecovered {
            failed_attempts: i as u16,
        }));
        let mut bad = frame_of(&message);
        let at = 1 + i % (bad.len() - 2);
        bad[at] ^= 0x10;
        let stream = [good.clone(), bad, good.clone()].concat();
        let (decoded, stats) = decode_all(&stream);
        assert_eq!(decoded.len(), 2, "stream {stream:02x?}");
        assert!(stats.errors() >= 1);
    }
}

#[test]
fn truncated_frames_are_rejected() {
    for message in fixed_messages(100) {
        let frame = frame_of(&message);
        // Cut the frame anywhere inside its body, then close it.
        for cut in 1..frame.len() - 1 {
            let mut truncated = frame[..cut].to_vec();
            truncated.push(0);
            let (decoded, _) = decode_all(&truncated);
            assert!(decoded.is_empty(), "truncation at {cut} of {frame:02x?} decoded");
        }
    }
}

#[test]
fn crc_error_is_counted_as_crc() {
    let message = DeviceMessage::Event(Event::Boot {
        cause: ResetCause::Watchdog,
    });
    let mut frame = frame_of(&message);
    // Body byte 2 is payload data (not a COBS code byte) for this message.
    frame[2] ^= 0x01;
    let (decoded, stats) = decode_all(&frame);
    assert!(decoded.is_empty());
    assert_eq!(stats.crc, 1, "{stats:?}");
}

#[test]
fn good_crc_bad_payload_is_a_decode_error() {
    // A frame built by hand with a valid CRC over a payload whose variant
    // index (9) no DeviceMessage has: what a peer with another schema sends.
    let payload = [9u8, 1, 2];
    let mut raw = payload.to_vec();
    raw.extend_from_slice(&mocas_protocol::crc::crc16(&payload).to_le_bytes());
    let mut body = vec![0u8; cobs::max_encoding_length(raw.len())];
    let n = cobs::encode(&raw, &mut body);
    let stream = [&[0u8][..], &body[..n], &[0u8][..]].concat();
    let (decoded, stats) = decode_all(&stream);
    assert!(decoded.is_empty());
    assert_eq!(stats.decode, 1, "{stats:?}");
}
