//! Arbitrary bytes, in arbitrary chunks, through both de-framers: no panic,
//! bounded memory, and every decoded message re-encodes to a valid frame.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocas_protocol::frame::{MAX_COMMAND_BODY_LEN, MAX_DEVICE_BODY_LEN};
use mocas_protocol::*;

fuzz_target!(|data: &[u8]| {
    // The first byte picks a chunk size so that splits are explored too.
    let Some((&chunk, stream)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);

    let mut device = Deframer::<DeviceMessage, MAX_DEVICE_BODY_LEN>::new();
    let mut command = Deframer::<Command, MAX_COMMAND_BODY_LEN>::new();
    let mut frames = 0u32;
    for piece in stream.chunks(chunk) {
        for message in device.feed(piece).flatten() {
            frames += 1;
            let mut out = [0u8; MAX_DEVICE_FRAME_LEN];
            let n = encode_frame(&message, &mut out).expect("decoded message re-encodes");
            let mut again = Deframer::<DeviceMessage, MAX_DEVICE_BODY_LEN>::new();
            let back: Vec<_> = again.feed(&out[..n]).collect();
            assert_eq!(back, vec![Ok(message)]);
        }
        assert!(device.pending() <= MAX_DEVICE_BODY_LEN);
        for _ in command.feed(piece) {}
        assert!(command.pending() <= MAX_COMMAND_BODY_LEN);
    }
    assert_eq!(device.stats().frames, frames);
});
