//! An arbitrary frame body and an arbitrary payload: decoding never panics,
//! whatever decodes re-encodes to a frame that decodes to the same value,
//! and the firmware's hand-written command decoder gives postcard's verdict.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocas_protocol::*;

fuzz_target!(|data: &[u8]| {
    // As a COBS body.
    let mut body = data.to_vec();
    if let Ok(message) = decode_frame::<DeviceMessage>(&mut body) {
        let mut out = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_frame(&message, &mut out).unwrap();
        let again: DeviceMessage = decode_frame(&mut out[1..n - 1]).unwrap();
        assert_eq!(again, message);
    }
    let mut body = data.to_vec();
    let _ = decode_frame::<Command>(&mut body);

    // As a bare postcard payload: the message types themselves must not
    // panic on any input.
    let _ = postcard::from_bytes::<DeviceMessage>(data);
    let by_postcard = match postcard::take_from_bytes::<Command>(data) {
        Ok((command, [])) => Ok(command),
        Ok(_) => Err(DecodeError::TrailingBytes),
        Err(_) => Err(DecodeError::Decode),
    };
    assert_eq!(decode_command(data), by_postcard);
});
