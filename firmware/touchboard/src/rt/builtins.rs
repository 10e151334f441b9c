//! `memcpy` and `memset` as the plain byte loops avr-libc uses.
//!
//! The compiler calls these for struct copies and array fills. The generic
//! versions in compiler-builtins take about 500 bytes of flash between them
//! and are no faster on an 8-bit CPU, where every copy is one byte at a
//! time anyway; these take 26. Both follow the avr-gcc calling convention:
//! arguments in r25:r24, r23:r22, r21:r20, the result (the destination) in
//! r25:r24, and r0, X (r27:r26) and Z (r31:r30) free to clobber.

core::arch::global_asm!(
    // void *memcpy(void *dest = r25:r24, const void *src = r23:r22, size_t n = r21:r20)
    ".global memcpy",
    "memcpy:",
    "movw r30, r22",
    "movw r26, r24",
    "rjmp 2f",
    "1:",
    "ld r0, Z+",
    "st X+, r0",
    "2:",
    "subi r20, 1",
    "sbci r21, 0",
    "brcc 1b",
    "ret",
    // void *memset(void *dest = r25:r24, int value = r23:r22, size_t n = r21:r20)
    ".global memset",
    "memset:",
    "movw r26, r24",
    "rjmp 2f",
    "1:",
    "st X+, r22",
    "2:",
    "subi r20, 1",
    "sbci r21, 0",
    "brcc 1b",
    "ret",
);
