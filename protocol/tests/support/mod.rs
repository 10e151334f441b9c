//! proptest strategies for every message type, shared by the test files.
#![allow(dead_code)]

use mocas_protocol::*;
use proptest::prelude::*;

pub fn firmware_version() -> impl Strategy<Value = FirmwareVersion> {
    (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(major, minor, patch)| FirmwareVersion { major, minor, patch })
}

pub fn sensor_config() -> impl Strategy<Value = SensorConfig> {
    (any::<[u8; 7]>(), any::<[u8; 12]>(), any::<[u8; 6]>(), any::<u16>()).prop_map(|(r, cdc, cdt, out_of_range)| {
        SensorConfig {
            afe1: r[0],
            afe2: r[1],
            ecr: r[2],
            auto_config: r[3],
            usl: r[4],
            lsl: r[5],
            target_level: r[6],
            cdc,
            cdt,
            out_of_range,
        }
    })
}

pub fn device_info() -> impl Strategy<Value = DeviceInfo> {
    (
        any::<u16>(),
        any::<u32>(),
        firmware_version(),
        any::<u8>(),
        any::<u32>(),
        any::<u8>(),
        sensor_config(),
    )
        .prop_map(
            |(
                protocol_version,
                schema_hash,
                firmware_version,
                electrode_count,
                sample_period_us,
                filter_shift,
                sensor,
            )| DeviceInfo {
                protocol_version,
                schema_hash,
                firmware_version,
                electrode_count,
                sample_period_us,
                filter_shift,
                sensor,
            },
        )
}

pub fn sample() -> impl Strategy<Value = Sample> {
    (
        any::<u32>(),
        any::<u32>(),
        any::<u16>(),
        any::<u32>(),
        any::<[i16; 12]>(),
    )
        .prop_map(|(sequence, timestamp_us, status, dropped_frames, deltas)| Sample {
            sequence,
            timestamp_us,
            status: StatusFlags(status),
            dropped_frames,
            deltas,
        })
}

pub fn reset_cause() -> impl Strategy<Value = ResetCause> {
    prop_oneof![
        Just(ResetCause::PowerOn),
        Just(ResetCause::External),
        Just(ResetCause::BrownOut),
        Just(ResetCause::Watchdog),
        Just(ResetCause::Other),
    ]
}

pub fn bus_fault() -> impl Strategy<Value = BusFault> {
    prop_oneof![
        Just(BusFault::AddressNack),
        Just(BusFault::DataNack),
        Just(BusFault::ArbitrationLost),
        Just(BusFault::Timeout),
        Just(BusFault::BusStuck),
        Just(BusFault::Verify),
    ]
}

pub fn command_kind() -> impl Strategy<Value = CommandKind> {
    prop_oneof![
        Just(CommandKind::RequestInfo),
        Just(CommandKind::RecaptureBaseline),
        Just(CommandKind::SetSamplePeriod),
        Just(CommandKind::SetFilter),
        Just(CommandKind::EnterBootloader),
    ]
}

pub fn event() -> impl Strategy<Value = Event> {
    let reason = prop_oneof![Just(CommandError::OutOfRange), Just(CommandError::Busy)];
    prop_oneof![
        reset_cause().prop_map(|cause| Event::Boot { cause }),
        (bus_fault(), any::<u16>()).prop_map(|(fault, consecutive)| Event::BusFault { fault, consecutive }),
        any::<u16>().prop_map(|failed_attempts| Event::SensorRecovered { failed_attempts }),
        (any::<[u16; 12]>(), any::<u16>()).prop_map(|(baseline, spread)| Event::BaselineCaptured { baseline, spread }),
        (any::<u16>(), any::<u8>()).prop_map(|(spread, electrode)| Event::BaselineNotAtRest { spread, electrode }),
        command_kind().prop_map(|command| Event::CommandAccepted { command }),
        (command_kind(), reason).prop_map(|(command, reason)| Event::CommandRejected { command, reason }),
        any::<u16>().prop_map(|total| Event::CommandLinkErrors { total }),
        any::<u16>().prop_map(|status| Event::OutOfRange { status }),
    ]
}

pub fn device_message() -> impl Strategy<Value = DeviceMessage> {
    prop_oneof![
        device_info().prop_map(DeviceMessage::Hello),
        sample().prop_map(DeviceMessage::Sample),
        event().prop_map(DeviceMessage::Event),
    ]
}

pub fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::RequestInfo),
        Just(Command::RecaptureBaseline),
        any::<u32>().prop_map(|period_us| Command::SetSamplePeriod { period_us }),
        any::<u8>().prop_map(|shift| Command::SetFilter { shift }),
        Just(Command::EnterBootloader),
    ]
}

/// Encodes a device message into a fresh vector.
pub fn frame_of(message: &DeviceMessage) -> Vec<u8> {
    let mut out = [0u8; MAX_DEVICE_FRAME_LEN];
    let n = encode_frame(message, &mut out).expect("every message fits MAX_DEVICE_FRAME_LEN");
    out[..n].to_vec()
}

pub type HostDeframer = Deframer<DeviceMessage, { mocas_protocol::frame::MAX_DEVICE_BODY_LEN }>;

/// Runs a whole stream through a fresh de-framer and keeps the good messages.
pub fn decode_all(stream: &[u8]) -> (Vec<DeviceMessage>, DeframerStats) {
    let mut deframer = HostDeframer::new();
    let messages = deframer.feed(stream).filter_map(Result::ok).collect();
    (messages, deframer.stats())
}

pub mod spec_doc;
