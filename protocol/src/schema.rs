//! Versioning: the protocol version and a hash of the message layout.

/// Bumped whenever a change makes old and new peers misread each other.
pub const PROTOCOL_VERSION: u16 = 2;

/// A text description of every message in wire order. It is hashed into
/// [`SCHEMA_HASH`]; edit it together with `message.rs`. The golden-frame test
/// in `tests/golden.rs` fails when the layout changes without it.
pub const SCHEMA: &str = "mocas/2;\
DeviceMessage=Hello(DeviceInfo)|Sample(Sample)|Event(Event);\
DeviceInfo{protocol_version:u16,schema_hash:u32,firmware_version:FirmwareVersion,electrode_count:u8,sample_period_us:u32,filter_shift:u8,sensor:SensorConfig};\
FirmwareVersion{major:u8,minor:u8,patch:u8};\
SensorConfig{afe1:u8,afe2:u8,ecr:u8,auto_config:u8,usl:u8,lsl:u8,target_level:u8,cdc:[u8;12],cdt:[u8;6],out_of_range:u16};\
Sample{sequence:u32,timestamp_us:u32,status:StatusFlags,dropped_frames:u32,deltas:[i16;12]};\
StatusFlags(u16);\
Event=Boot{cause:ResetCause}|BusFault{fault:BusFault,consecutive:u16}|SensorRecovered{failed_attempts:u16}\
|BaselineCaptured{baseline:[u16;12],spread:u16}|BaselineNotAtRest{spread:u16,electrode:u8}\
|CommandAccepted{command:CommandKind}|CommandRejected{command:CommandKind,reason:CommandError}|CommandLinkErrors{total:u16}|OutOfRange{status:u16};\
ResetCause=PowerOn|External|BrownOut|Watchdog|Other;\
BusFault=AddressNack|DataNack|ArbitrationLost|Timeout|BusStuck|Verify;\
CommandKind=RequestInfo|RecaptureBaseline|SetSamplePeriod|SetFilter|EnterBootloader;\
CommandError=OutOfRange|Busy;\
Command=RequestInfo|RecaptureBaseline|SetSamplePeriod{period_us:u32}|SetFilter{shift:u8}|EnterBootloader;\
frame=0x00,COBS(postcard||crc16_ibm3740_le),0x00";

/// 32-bit FNV-1a of [`SCHEMA`], computed at compile time.
pub const SCHEMA_HASH: u32 = fnv1a_32(SCHEMA.as_bytes());

/// 32-bit FNV-1a (offset basis 0x811C9DC5, prime 0x01000193, as published by
/// Fowler, Noll and Vo).
pub const fn fnv1a_32(bytes: &[u8]) -> u32 {
    let mut hash: u32 = 0x811C_9DC5;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u32;
        hash = hash.wrapping_mul(0x0100_0193);
        i += 1;
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Test vectors from the FNV reference implementation's test suite.
        assert_eq!(fnv1a_32(b""), 0x811C_9DC5);
        assert_eq!(fnv1a_32(b"a"), 0xE40C_292C);
        assert_eq!(fnv1a_32(b"foobar"), 0xBF9C_F968);
    }
}
