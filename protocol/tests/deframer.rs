//! The streaming de-framer: chunking, garbage, resync and bounded memory.
mod support;

use mocas_protocol::frame::MAX_DEVICE_BODY_LEN;
use mocas_protocol::*;
use proptest::prelude::*;
use support::*;

fn stream_of(messages: &[DeviceMessage]) -> Vec<u8> {
    messages.iter().flat_map(frame_of).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Arbitrary garbage (delimiters included) between valid frames loses
    /// none of the valid frames.
    #[test]
    fn garbage_between_frames_loses_no_frame(
        messages in prop::collection::vec(device_message(), 1..12),
        garbage in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..200), 12),
    ) {
        let mut stream = Vec::new();
        for (message, junk) in messages.iter().zip(&garbage) {
            stream.extend_from_slice(junk);
            stream.extend_from_slice(&frame_of(message));
        }
        stream.extend_from_slice(&garbage[11]);
        let (decoded, _) = decode_all(&stream);
        // Garbage may itself contain something that decodes (vanishingly
        // unlikely with a CRC-16), so require the valid frames in order.
        let mut expected = messages.iter().peekable();
        for got in &decoded {
            if expected.peek() == Some(&got) {
                expected.next();
            }
        }
        prop_assert!(expected.peek().is_none(), "lost {:?}", expected.collect::<Vec<_>>());
    }

    /// Feeding a stream in chunks of any sizes decodes the same as feeding it
    /// whole.
    #[test]
    fn chunking_does_not_matter(
        messages in prop::collection::vec(device_message(), 1..8),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..20),
    ) {
        let stream = stream_of(&messages);
        let mut cuts: Vec<usize> = cuts.iter().map(|i| i.index(stream.len() + 1)).collect();
        cuts.push(0);
        cuts.push(stream.len());
        cuts.sort_unstable();
        let mut deframer = HostDeframer::new();
        let mut decoded = Vec::new();
        for pair in cuts.windows(2) {
            decoded.extend(deframer.feed(&stream[pair[0]..pair[1]]).map(Result::unwrap));
        }
        prop_assert_eq!(decoded, messages);
    }
}

#[test]
fn split_at_every_byte_boundary_decodes_the_same() {
    let messages = vec![
        DeviceMessage::Event(Event::Boot {
            cause: ResetCause::PowerOn,
        }),
        DeviceMessage::Sample(Sample {
            sequence: 7,
            timestamp_us: 123_456,
            status: StatusFlags(StatusFlags::SATURATED),
            dropped_frames: 0,
            deltas: [0, 1, -1, 84, 300, -300, 1023, -1023, 0, 0, 0, 0],
        }),
        DeviceMessage::Event(Event::BaselineNotAtRest {
            spread: 40,
            electrode: 3,
        }),
    ];
    let stream = stream_of(&messages);
    for split in 0..=stream.len() {
        let mut deframer = HostDeframer::new();
        let mut decoded: Vec<_> = deframer.feed(&stream[..split]).map(Result::unwrap).collect();
        decoded.extend(deframer.feed(&stream[split..]).map(Result::unwrap));
        assert_eq!(decoded, messages, "split at {split}");
    }
    // And byte by byte.
    let mut deframer = HostDeframer::new();
    let decoded: Vec<_> = stream
        .iter()
        .filter_map(|&b| deframer.push(b))
        .map(Result::unwrap)
        .collect();
    assert_eq!(decoded, messages);
}

#[test]
fn overlong_run_is_dropped_and_the_next_frame_decodes() {
    let good = frame_of(&DeviceMessage::Event(Event::CommandLinkErrors { total: 3 }));
    let mut stream = vec![0u8];
    stream.extend(std::iter::repeat_n(0x55u8, 10_000));
    stream.extend_from_slice(&good);
    let mut deframer = HostDeframer::new();
    let results: Vec<_> = deframer.feed(&stream).collect();
    assert_eq!(results.len(), 2);
    assert_eq!(results[0], Err(DecodeError::Overlong));
    assert!(results[1].is_ok());
    let stats = deframer.stats();
    assert_eq!(stats.overlong, 1);
    assert_eq!(stats.discarded_bytes, 10_000);
    assert_eq!(stats.frames, 1);
}

#[test]
fn longest_valid_body_is_accepted() {
    // A body of exactly the buffer size must not be mistaken for overlong.
    let message = DeviceMessage::Sample(Sample {
        sequence: u32::MAX,
        timestamp_us: u32::MAX,
        status: StatusFlags(u16::MAX),
        dropped_frames: u32::MAX,
        deltas: [i16::MIN; 12],
    });
    let frame = frame_of(&message);
    assert_eq!(frame.len() - 2, MAX_DEVICE_BODY_LEN);
    let (decoded, stats) = decode_all(&frame);
    assert_eq!(decoded, vec![message]);
    assert_eq!(stats.errors(), 0);
}

#[test]
fn memory_is_bounded_by_the_type() {
    // The de-framer is a fixed-size value: nothing the input does can grow it.
    assert!(std::mem::size_of::<HostDeframer>() < MAX_DEVICE_BODY_LEN + 64);
    let mut deframer = HostDeframer::new();
    for _ in deframer.feed(&vec![0xAA; 1 << 16]) {}
    assert_eq!(deframer.pending(), MAX_DEVICE_BODY_LEN);
}

#[test]
fn empty_frames_are_not_errors() {
    let (decoded, stats) = decode_all(&[0, 0, 0, 0]);
    assert!(decoded.is_empty());
    assert_eq!(stats, DeframerStats::default());
}

#[test]
fn reset_drops_a_partial_frame() {
    let frame = frame_of(&DeviceMessage::Event(Event::Boot {
        cause: ResetCause::External,
    }));
    let mut deframer = HostDeframer::new();
    assert_eq!(deframer.feed(&frame[..frame.len() / 2]).count(), 0);
    deframer.reset();
    assert_eq!(deframer.pending(), 0);
    let decoded: Vec<_> = deframer.feed(&frame).collect();
    assert_eq!(decoded.len(), 1);
    assert!(decoded[0].is_ok());
}
