//! The device's hello as the benches' simulated device sends it at the
//! start of a session (without one the decoder uses no sample).

use mocas_protocol::{
    encode_frame, DeviceInfo, DeviceMessage, FirmwareVersion, SensorConfig, MAX_DEVICE_FRAME_LEN, PROTOCOL_VERSION,
    SCHEMA_HASH,
};

/// A compatible hello (firmware 0.1.0, 12 electrodes, 1 ms samples), as
/// the bytes of its frame.
pub fn hello_frame() -> Vec<u8> {
    let hello = DeviceMessage::Hello(DeviceInfo {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
        firmware_version: FirmwareVersion {
            major: 0,
            minor: 1,
            patch: 0,
        },
        electrode_count: 12,
        sample_period_us: 1000,
        filter_shift: 0,
        sensor: SensorConfig::default(),
    });
    let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
    let n = encode_frame(&hello, &mut buf).expect("a hello fits its frame");
    buf[..n].to_vec()
}
