//! Golden frames: the worked examples of `docs/protocol.md`, read out of the
//! document itself (its `hex frame=…` and `text bytes=…` blocks) and
//! compared with what the crate's encoders produce and its decoders accept,
//! so the specification and the code cannot drift apart. A change here is a
//! wire-format change: update the spec, SCHEMA and PROTOCOL_VERSION with it.
mod support;

use mocas_protocol::crc::crc16;
use mocas_protocol::frame::MAX_COMMAND_BODY_LEN;
use mocas_protocol::*;
use support::spec_doc::{self, annotated, hex};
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

/// The default configuration after an auto-configuration that chose 42 µA
/// and 8 µs for every electrode (firmware 0.1.0).
fn example_hello() -> DeviceMessage {
    DeviceMessage::Hello(DeviceInfo {
        protocol_version: 2,
        schema_hash: 0xbd05_a4df,
        firmware_version: FirmwareVersion {
            major: 0,
            minor: 1,
            patch: 0,
        },
        electrode_count: 11,
        sample_period_us: 1000,
        filter_shift: 0,
        sensor: SensorConfig {
            afe1: 0x10,
            afe2: 0x20,
            ecr: 0x4B,
            auto_config: 0x17,
            usl: 201,
            lsl: 130,
            target_level: 180,
            cdc: [42, 42, 42, 42, 42, 42, 42, 42, 42, 42, 42, 0],
            cdt: [0x55, 0x55, 0x55, 0x55, 0x55, 0x05],
            out_of_range: 0,
        },
    })
}

fn example_boot() -> DeviceMessage {
    DeviceMessage::Event(Event::Boot {
        cause: ResetCause::PowerOn,
    })
}

enum Example {
    Device(DeviceMessage),
    Command(Command),
}

/// Every example the document shows, by the name in its blocks.
fn examples() -> Vec<(&'static str, Example)> {
    vec![
        ("sample", Example::Device(example_sample())),
        ("hello", Example::Device(example_hello())),
        ("event-boot", Example::Device(example_boot())),
        (
            "command-set-sample-period",
            Example::Command(Command::SetSamplePeriod { period_us: 2000 }),
        ),
        ("command-request-info", Example::Command(Command::RequestInfo)),
    ]
}

/// payload ‖ CRC (low byte first): what COBS encodes.
fn cobs_input<M: serde::Serialize>(message: &M) -> Vec<u8> {
    let mut buf = [0u8; 64];
    let payload = postcard::to_slice(message, &mut buf).unwrap().to_vec();
    let mut out = payload.clone();
    out.extend_from_slice(&crc16(&payload).to_le_bytes());
    out
}

#[test]
fn every_example_in_the_spec_is_checked() {
    let mut in_doc = spec_doc::names("hex frame=");
    let mut annotated_in_doc = spec_doc::names("text bytes=");
    let mut here: Vec<String> = examples().iter().map(|(n, _)| n.to_string()).collect();
    in_doc.sort();
    annotated_in_doc.sort();
    here.sort();
    assert_eq!(
        in_doc, here,
        "hex frame= blocks in docs/protocol.md vs examples in this test"
    );
    assert_eq!(
        annotated_in_doc, here,
        "text bytes= blocks in docs/protocol.md vs examples"
    );
}

#[test]
fn device_frames_match_the_spec() {
    for (name, example) in examples() {
        let Example::Device(message) = example else { continue };
        let doc = spec_doc::frame(name);
        assert_eq!(hex(&frame_of(&message)), hex(&doc), "serde encoder, example {name}");
        let mut compact = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_device_frame(&message, &mut compact);
        assert_eq!(hex(&compact[..n]), hex(&doc), "firmware encoder, example {name}");
        let (decoded, stats) = decode_all(&doc);
        assert_eq!(
            decoded,
            vec![message.clone()],
            "decoding the spec's bytes, example {name}"
        );
        assert_eq!(stats.errors(), 0);
        assert_eq!(
            hex(&annotated(name)),
            hex(&cobs_input(&message)),
            "annotation of {name}"
        );
    }
}

#[test]
fn sample_fast_path_matches_the_spec() {
    let DeviceMessage::Sample(sample) = example_sample() else {
        unreachable!()
    };
    let mut out = [0u8; MAX_DEVICE_FRAME_LEN];
    let n = encode_sample_frame(&sample, &mut out);
    assert_eq!(hex(&out[..n]), hex(&spec_doc::frame("sample")));
}

#[test]
fn command_frames_match_the_spec() {
    for (name, example) in examples() {
        let Example::Command(command) = example else { continue };
        let doc = spec_doc::frame(name);
        let mut out = [0u8; MAX_COMMAND_FRAME_LEN];
        let n = encode_frame(&command, &mut out).unwrap();
        assert_eq!(hex(&out[..n]), hex(&doc), "example {name}");
        // The firmware's de-framer and decoder accept the spec's bytes.
        let mut deframer = Deframer::<Command, MAX_COMMAND_BODY_LEN>::new();
        let decoded: Vec<_> = deframer.feed(&doc).collect();
        assert_eq!(decoded, vec![Ok(command.clone())], "example {name}");
        assert_eq!(
            hex(&annotated(name)),
            hex(&cobs_input(&command)),
            "annotation of {name}"
        );
    }
}

#[test]
fn hello_example_carries_this_crates_version_and_hash() {
    let DeviceMessage::Hello(info) = example_hello() else {
        unreachable!()
    };
    assert_eq!(info.protocol_version, PROTOCOL_VERSION);
    assert_eq!(info.schema_hash, SCHEMA_HASH);
}

#[test]
fn schema_hash_is_pinned() {
    // Changing SCHEMA changes this; bump PROTOCOL_VERSION when it does.
    assert_eq!(PROTOCOL_VERSION, 2);
    assert!(spec_doc::SPEC.starts_with("# mocas wire protocol, version 2\n"));
    assert_eq!(format!("{SCHEMA_HASH:#010x}"), "0xbd05a4df");
}

#[test]
fn command_kind_is_sent_as_the_commands_index_byte() {
    // CommandAccepted/Rejected carried a u8 index before CommandKind; the
    // bytes must be what that u8 was: Event variant, then one byte.
    let kinds = [
        CommandKind::RequestInfo,
        CommandKind::RecaptureBaseline,
        CommandKind::SetSamplePeriod,
        CommandKind::SetFilter,
        CommandKind::EnterBootloader,
    ];
    for (index, kind) in kinds.into_iter().enumerate() {
        let index = index as u8;
        let accepted = DeviceMessage::Event(Event::CommandAccepted { command: kind });
        let rejected = DeviceMessage::Event(Event::CommandRejected {
            command: kind,
            reason: CommandError::Busy,
        });
        for (message, payload) in [(accepted, vec![2, 5, index]), (rejected, vec![2, 6, index, 1])] {
            let mut buf = [0u8; 16];
            assert_eq!(postcard::to_slice(&message, &mut buf).unwrap(), payload, "{message:?}");
            let mut frame = [0u8; MAX_DEVICE_FRAME_LEN];
            let n = encode_device_frame(&message, &mut frame);
            assert_eq!(
                hex(&frame[..n]),
                hex(&frame_of(&message)),
                "firmware encoder, {message:?}"
            );
            let (decoded, stats) = decode_all(&frame[..n]);
            assert_eq!((decoded, stats.errors()), (vec![message.clone()], 0));
        }
    }
}
