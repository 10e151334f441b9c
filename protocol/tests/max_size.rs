//! The compile-time maximum frame sizes are real upper bounds and are tight.
mod support;

use mocas_protocol::frame::{max_frame_len, MAX_PAYLOAD_LEN};
use mocas_protocol::*;
use postcard::experimental::max_size::MaxSize;
use proptest::prelude::*;
use support::*;

// Worst case payloads: every varint at its longest.
fn worst_sample() -> DeviceMessage {
    DeviceMessage::Sample(Sample {
        sequence: u32::MAX,
        timestamp_us: u32::MAX,
        status: StatusFlags(u16::MAX),
        dropped_frames: u32::MAX,
        deltas: [i16::MIN; 12],
    })
}

fn worst_event() -> DeviceMessage {
    DeviceMessage::Event(Event::BaselineCaptured {
        baseline: [u16::MAX; 12],
        spread: u16::MAX,
    })
}

fn worst_hello() -> DeviceMessage {
    DeviceMessage::Hello(DeviceInfo {
        protocol_version: u16::MAX,
        schema_hash: u32::MAX,
        firmware_version: FirmwareVersion {
            major: 255,
            minor: 255,
            patch: 255,
        },
        electrode_count: 255,
        sample_period_us: u32::MAX,
        filter_shift: 255,
        sensor: SensorConfig {
            afe1: 255,
            afe2: 255,
            ecr: 255,
            auto_config: 255,
            usl: 255,
            lsl: 255,
            target_level: 255,
            cdc: [255; 12],
            cdt: [255; 6],
            out_of_range: u16::MAX,
        },
    })
}

#[test]
fn constants_are_what_the_spec_says() {
    // docs/protocol.md quotes these numbers.
    assert_eq!(DeviceMessage::POSTCARD_MAX_SIZE, 55);
    assert_eq!(MAX_DEVICE_FRAME_LEN, 60);
    assert_eq!(Command::POSTCARD_MAX_SIZE, 6);
    assert_eq!(MAX_COMMAND_FRAME_LEN, 11);
    assert_eq!(MAX_PAYLOAD_LEN, 55);
}

#[test]
fn worst_cases_fit_and_one_reaches_the_bound() {
    let lens: Vec<usize> = [worst_sample(), worst_event(), worst_hello()]
        .iter()
        .map(|m| frame_of(m).len())
        .collect();
    for &len in &lens {
        assert!(len <= MAX_DEVICE_FRAME_LEN, "{len} > {MAX_DEVICE_FRAME_LEN}");
    }
    // The largest payload decides the bound; COBS overhead on it is one byte
    // below 254 bytes, so the bound is met exactly by the largest message.
    let largest = *lens.iter().max().unwrap();
    assert_eq!(largest, max_frame_len(DeviceMessage::POSTCARD_MAX_SIZE));
}

#[test]
fn worst_command_fits() {
    let command = Command::SetSamplePeriod { period_us: u32::MAX };
    let mut out = [0u8; MAX_COMMAND_FRAME_LEN];
    let n = encode_frame(&command, &mut out).unwrap();
    assert_eq!(n, MAX_COMMAND_FRAME_LEN);
}

proptest! {
    #[test]
    fn any_message_fits(message in device_message()) {
        prop_assert!(frame_of(&message).len() <= MAX_DEVICE_FRAME_LEN);
    }
}
