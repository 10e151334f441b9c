//! COBS byte stuffing in place, for frames shorter than 254 bytes: every
//! non-zero byte stays where it is, each zero becomes the distance to the
//! next one, and the first distance goes in front. A leaf, shared by both
//! encoders.

/// COBS in place for a frame whose payload ‖ CRC occupies `out[2..end]`:
/// writes the codes and both delimiters.
#[inline]
pub(crate) fn stuff_in_place(out: &mut [u8], end: usize) {
    let mut next = end;
    for i in (1..end).rev() {
        if i == 1 || out[i] == 0 {
            out[i] = (next - i) as u8;
            next = i;
        }
    }
    out[0] = 0;
    out[end] = 0;
}
