//! Golden frames: the exact bytes `docs/protocol.md` shows. A change here is a
//! wire-format change: update the spec, SCHEMA and PROTOCOL_VERSION with it.
mod support;

use mocas_protocol::*;
use support::*;

fn example_sample() -> DeviceMessage {
    DeviceMessage::Sample(Sample {
        sequence: 300,
        timestamp_us: 1_000_000,
        status: StatusFlags(StatusFlags::FILTERED),
        dropped_frames: 0,
        deltas: [84, 0, -3, 1, 0, 0, 0, 0, 0, 0, 0, 0],
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ")
}

#[test]
fn sample_frame_matches_the_spec() {
    let frame = frame_of(&example_sample());
    assert_eq!(
        hex(&frame),
        "00 08 01 ac 02 c0 84 3d 20 03 a8 01 03 05 02 01 01 01 01 01 01 01 03 91 63 00"
    );
    let (decoded, _) = decode_all(&frame);
    assert_eq!(decoded, vec![example_sample()]);
}

#[test]
fn command_frame_matches_the_spec() {
    let mut out = [0u8; MAX_COMMAND_FRAME_LEN];
    let n = encode_frame(&Command::SetSamplePeriod { period_us: 2000 }, &mut out).unwrap();
    assert_eq!(hex(&out[..n]), "00 06 02 d0 0f 34 46 00");
}

#[test]
fn schema_hash_is_pinned() {
    // Changing SCHEMA changes this; bump PROTOCOL_VERSION when it does.
    assert_eq!(PROTOCOL_VERSION, 2);
    assert_eq!(format!("{SCHEMA_HASH:#010x}"), "0x78596b73");
}
