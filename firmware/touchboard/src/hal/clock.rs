//! Timer/counter 1 as the device clock and the sample pacing tick.
//!
//! Prescaler 8 at 16 MHz: 2 counts a microsecond, overflow every 32.768 ms.
//! `micros()` wraps every 2³² µs (71.6 minutes), like the protocol's
//! timestamp. Compare A fires every millisecond; its interrupt belongs to
//! the sample schedule (`schedule.rs`), which re-arms it here, so the rate
//! is exact without drift.

use crate::hal::regs::{self, write_reg};
use avr_device::interrupt::{self, Mutex};
use core::cell::Cell;

const TICKS_PER_MS: u16 = 2000;
const TOV1: u8 = 1 << 0;

static OVERFLOWS: Mutex<Cell<u32>> = Mutex::new(Cell::new(0));

/// Starts the timer: normal mode, clk/8, compare-A and overflow interrupts.
pub fn init() {
    let tc = regs::tc1();
    write_reg!(tc.tccr1a(), 0);
    write_reg!(tc.ocr1a(), TICKS_PER_MS);
    write_reg!(tc.tccr1b(), 0b010); // CS11: clk/8
    write_reg!(tc.timsk1(), (1 << 1) | TOV1); // OCIE1A | TOIE1
}

/// Microseconds since start-up, wrapping.
pub fn micros() -> u32 {
    interrupt::free(|cs| {
        let tc = regs::tc1();
        let mut overflows = OVERFLOWS.borrow(cs).get();
        let count = tc.tcnt1().read().bits();
        // An overflow that happened after interrupts were disabled is still
        // pending: count it if the counter has visibly wrapped.
        if tc.tifr1().read().bits() & TOV1 != 0 && count < 0x8000 {
            overflows = overflows.wrapping_add(1);
        }
        overflows.wrapping_mul(32_768).wrapping_add(u32::from(count / 2))
    })
}

/// Moves the next compare-A interrupt (the next sample time) `counts` timer
/// counts later. Called with interrupts off, well inside a period (the main
/// loop steers after processing a sample, long before the next tick).
pub fn delay_next_tick(counts: u16) {
    let tc = regs::tc1();
    let next = tc.ocr1a().read().bits().wrapping_add(counts);
    // Any 16-bit value is a valid compare value.
    write_reg!(tc.ocr1a(), next);
}

/// Sets the next compare-A interrupt one millisecond after the one being
/// served, plus `adjust` timer counts (the phase lock's trim). Called from
/// that interrupt (`schedule.rs`, which owns the tick).
#[inline(always)]
pub fn next_tick_after_this(adjust: i16) {
    let tc = regs::tc1();
    let next = tc
        .ocr1a()
        .read()
        .bits()
        .wrapping_add(TICKS_PER_MS)
        .wrapping_add(adjust as u16);
    // Any 16-bit value is a valid compare value.
    write_reg!(tc.ocr1a(), next);
}

#[avr_device::interrupt(atmega32u4)]
fn TIMER1_OVF() {
    interrupt::free(|cs| {
        let o = OVERFLOWS.borrow(cs);
        o.set(o.get().wrapping_add(1));
    });
}
