//! Every message survives encode → frame → de-frame → decode unchanged.
mod support;

use mocas_protocol::frame::MAX_COMMAND_BODY_LEN;
use mocas_protocol::*;
use proptest::prelude::*;
use support::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn device_messages_round_trip(message in device_message()) {
        let frame = frame_of(&message);
        prop_assert!(frame.len() <= MAX_DEVICE_FRAME_LEN);
        prop_assert_eq!(frame[0], 0);
        prop_assert_eq!(*frame.last().unwrap(), 0);
        prop_assert!(!frame[1..frame.len() - 1].contains(&0), "delimiter inside body");
        let (decoded, stats) = decode_all(&frame);
        prop_assert_eq!(decoded, vec![message]);
        prop_assert_eq!(stats.errors(), 0);
    }

    #[test]
    fn commands_round_trip(command in command()) {
        let mut out = [0u8; MAX_COMMAND_FRAME_LEN];
        let n = encode_frame(&command, &mut out).unwrap();
        let mut deframer = Deframer::<Command, MAX_COMMAND_BODY_LEN>::new();
        let decoded: Vec<_> = deframer.feed(&out[..n]).collect();
        prop_assert_eq!(decoded, vec![Ok(command)]);
    }

    #[test]
    fn direct_decode_of_body(message in device_message()) {
        let mut frame = frame_of(&message);
        let end = frame.len() - 1;
        let decoded: DeviceMessage = decode_frame(&mut frame[1..end]).unwrap();
        prop_assert_eq!(decoded, message);
    }
}

#[test]
fn encoder_reports_small_buffer() {
    let message = DeviceMessage::Event(Event::Boot {
        cause: ResetCause::PowerOn,
    });
    let mut out = [0u8; 3];
    assert_eq!(encode_frame(&message, &mut out), Err(EncodeError::BufferTooSmall));
    let mut out = [0u8; 0];
    assert_eq!(encode_frame(&message, &mut out), Err(EncodeError::BufferTooSmall));
}
