//! The hand-written sample encoder agrees with postcard byte for byte.
mod support;

use mocas_protocol::*;
use proptest::prelude::*;
use support::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]

    #[test]
    fn sample_fast_path_matches_postcard(sample in sample()) {
        let mut fast = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_sample_frame(&sample, &mut fast);
        let generic = frame_of(&DeviceMessage::Sample(sample));
        prop_assert_eq!(&fast[..n], &generic[..]);
    }
}

#[test]
fn extremes_match_postcard() {
    for deltas in [
        [i16::MIN; 12],
        [i16::MAX; 12],
        [0; 12],
        [-1; 12],
        [63, -64, 64, -65, 8191, -8192, 8192, -8193, 0, 1, -1, 2],
    ] {
        for value in [0u32, 127, 128, 16_383, 16_384, u32::MAX] {
            let sample = Sample {
                sequence: value,
                timestamp_us: value.rotate_left(7),
                status: StatusFlags(value as u16),
                dropped_frames: value / 3,
                deltas,
            };
            let mut fast = [0u8; MAX_DEVICE_FRAME_LEN];
            let n = encode_sample_frame(&sample, &mut fast);
            assert_eq!(&fast[..n], &frame_of(&DeviceMessage::Sample(sample))[..]);
        }
    }
}
