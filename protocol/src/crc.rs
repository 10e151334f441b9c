//! The frame check: CRC-16/IBM-3740 over the postcard bytes, appended
//! little-endian. A leaf: both encoders ([`crate::frame`]'s serde path and
//! [`crate::codec`]'s hand-written one) and the decoder use it.

/// CRC-16/IBM-3740 (also called CRC-16/CCITT-FALSE): poly 0x1021, init
/// 0xFFFF, no reflection, no final XOR; check value 0x29B1.
pub const CRC_INIT: u16 = 0xFFFF;

/// Adds one byte to a running CRC-16/IBM-3740, without a table.
///
/// For the MSB-first polynomial x¹⁶ + x¹² + x⁵ + 1 the eight bit steps of
/// one byte fold into shifts and XORs: with `x` the byte XOR the CRC's high
/// byte, and `x ^= x >> 4` (the feedback the low nibble picks up from the
/// high one), the new CRC is `crc << 8 ^ x << 12 ^ x << 5 ^ x` — the three
/// terms are the polynomial's three lower powers. Split into the two bytes
/// every term is an 8-bit shift: the new high byte is `lo ^ x << 4 ^ x >> 3`
/// (the old low byte moved up, `x << 12` and the top of `x << 5`), the new
/// low byte `x << 5 ^ x`. On the AVR that is a few single-register
/// instructions a byte, where the 16-bit shifts were loops, and it spares a
/// 512-byte table in flash; the test below checks it against the bit-by-bit
/// definition.
#[inline]
pub fn crc16_update(crc: u16, byte: u8) -> u16 {
    let [hi, lo] = crc.to_be_bytes();
    let mut x = hi ^ byte;
    x ^= x >> 4;
    u16::from_be_bytes([lo ^ (x << 4) ^ (x >> 3), (x << 5) ^ x])
}

/// CRC-16/IBM-3740 of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    bytes.iter().fold(CRC_INIT, |crc, &b| crc16_update(crc, b))
}

/// Bytes of CRC after the payload.
pub const CRC_LEN: usize = 2;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        // The catalogue check value: CRC of ASCII "123456789".
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
    }

    #[test]
    fn crc_matches_the_bitwise_definition() {
        fn bitwise(bytes: &[u8]) -> u16 {
            let mut crc = 0xFFFFu16;
            for &b in bytes {
                crc ^= (b as u16) << 8;
                for _ in 0..8 {
                    crc = if crc & 0x8000 != 0 {
                        (crc << 1) ^ 0x1021
                    } else {
                        crc << 1
                    };
                }
            }
            crc
        }
        let mut data = [0u8; 256];
        for (i, d) in data.iter_mut().enumerate() {
            *d = (i as u8).wrapping_mul(37).wrapping_add(11);
        }
        for len in 0..=data.len() {
            assert_eq!(crc16(&data[..len]), bitwise(&data[..len]), "length {len}");
        }
    }
}
