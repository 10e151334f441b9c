//! The serde-free codec the firmware uses agrees with postcard: the same
//! frame for every device message, and the same verdict on every command
//! payload.
mod support;

use mocas_protocol::*;
use proptest::prelude::*;
use support::*;

/// postcard's verdict on a command payload, in the codec's terms.
fn postcard_command(payload: &[u8]) -> Result<Command, DecodeError> {
    match postcard::take_from_bytes::<Command>(payload) {
        Ok((command, [])) => Ok(command),
        Ok(_) => Err(DecodeError::TrailingBytes),
        Err(_) => Err(DecodeError::Decode),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]

    #[test]
    fn device_frames_match_postcard(message in device_message()) {
        let mut compact = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_device_frame(&message, &mut compact);
        prop_assert_eq!(&compact[..n], &frame_of(&message)[..]);
    }

    #[test]
    fn command_payloads_decode_like_postcard(payload in proptest::collection::vec(any::<u8>(), 0..12)) {
        prop_assert_eq!(decode_command(&payload), postcard_command(&payload));
    }

    #[test]
    fn encoded_commands_decode(command in command()) {
        let mut buf = [0u8; 16];
        let payload = postcard::to_slice(&command, &mut buf).unwrap();
        prop_assert_eq!(decode_command(payload), Ok(command));
    }
}

#[test]
fn varint_edges_decode_like_postcard() {
    // SetSamplePeriod with every interesting varint shape: minimal and
    // overlong encodings, the largest u32, a fifth byte with too many bits,
    // and a sixth byte.
    let cases: &[&[u8]] = &[
        &[2, 0x00],
        &[2, 0x80, 0x00],
        &[2, 0xFF, 0xFF, 0xFF, 0xFF, 0x0F],
        &[2, 0xFF, 0xFF, 0xFF, 0xFF, 0x10],
        &[2, 0xFF, 0xFF, 0xFF, 0xFF, 0x8F, 0x00],
        &[2, 0x80, 0x80, 0x80, 0x80, 0x80],
        &[2],
        &[3],
        &[3, 7, 0],
        &[5],
        &[0x80, 0x00],
        &[0x84, 0x00],
        &[],
    ];
    for &payload in cases {
        assert_eq!(
            decode_command(payload),
            postcard_command(payload),
            "payload {payload:02x?}"
        );
    }
}

#[test]
fn every_event_kind_matches_postcard() {
    let events = [
        Event::Boot {
            cause: ResetCause::Watchdog,
        },
        Event::BusFault {
            fault: BusFault::Verify,
            consecutive: u16::MAX,
        },
        Event::SensorRecovered { failed_attempts: 300 },
        Event::BaselineCaptured {
            baseline: [1023; 12],
            spread: 128,
        },
        Event::BaselineNotAtRest {
            spread: 0,
            electrode: 11,
        },
        Event::CommandAccepted {
            command: CommandKind::EnterBootloader,
        },
        Event::CommandRejected {
            command: CommandKind::SetSamplePeriod,
            reason: CommandError::Busy,
        },
        Event::CommandLinkErrors { total: 127 },
        Event::OutOfRange { status: 0x8000 },
        Event::OutOfRange { status: 0x0401 },
    ];
    for event in events {
        let message = DeviceMessage::Event(event);
        let mut compact = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_device_frame(&message, &mut compact);
        assert_eq!(&compact[..n], &frame_of(&message)[..], "{message:?}");
    }
}
