//! Arithmetic the AVR lacks: division by a divisor known only at run time,
//! for the cold paths that need it (the auto-configuration limits, computed
//! at compile time for the default configuration).
//!
//! The AVR has no divide instruction, and the general `u32` division that
//! the compiler otherwise links in is over a kilobyte of flash; this
//! bit-by-bit long division is a few hundred bytes, and none at all when
//! only constants use it. (The baseline average divides by a power of two,
//! a shift.) Division by a constant never comes here: the compiler turns
//! it into a multiplication.

/// `n / d`, or `u32::MAX` when `d` is 0. Not inlined: a call is smaller
/// than the loop, and no caller is on the hot path.
#[inline(never)]
pub const fn div_u32(n: u32, d: u32) -> u32 {
    if d == 0 {
        return u32::MAX;
    }
    // Shift the dividend through the remainder one bit at a time (fixed
    // one-bit shifts only: a variable shift is a loop on the AVR).
    let mut rest = n;
    let mut quotient = 0u32;
    let mut remainder = 0u32;
    let mut step = 0;
    while step < 32 {
        step += 1;
        // The remainder stays below `d`; the bit shifted out of it is the
        // 33rd bit of the partial dividend.
        let carry = remainder >> 31;
        remainder = (remainder << 1) | (rest >> 31);
        rest <<= 1;
        quotient <<= 1;
        if carry != 0 || remainder >= d {
            remainder = remainder.wrapping_sub(d);
            quotient |= 1;
        }
    }
    quotient
}

#[cfg(test)]
mod tests {
    use super::div_u32;

    #[test]
    fn agrees_with_hardware_division() {
        let values = [
            0u32,
            1,
            2,
            3,
            7,
            10,
            255,
            256,
            1000,
            65_535,
            65_536,
            1 << 31,
            u32::MAX - 1,
            u32::MAX,
        ];
        for &n in &values {
            for &d in &values[1..] {
                assert_eq!(div_u32(n, d), n / d, "{n} / {d}");
            }
        }
        let mut x = 0x1234_5678u32;
        for _ in 0..10_000 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            let d = (x >> (x % 31)).max(1);
            assert_eq!(div_u32(x, d), x / d, "{x} / {d}");
        }
    }

    #[test]
    fn zero_divisor_saturates() {
        assert_eq!(div_u32(5, 0), u32::MAX);
    }
}
