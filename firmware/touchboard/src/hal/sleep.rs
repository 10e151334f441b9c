//! Idle sleep without lost wake-ups.

use crate::hal::regs::{self, write_reg};
use crate::rt::shared::SharedU8;
use avr_device::interrupt;

/// Selects idle mode (SMCR: SM = 000, SE = 1): the CPU stops, timers, TWI
/// and USART keep running and wake it.
pub fn init() {
    write_reg!(regs::cpu().smcr(), 0x01);
}

/// Sleeps until `flag` no longer holds `value`; returns its new value. The
/// check is done with interrupts off, and `SEI` followed by `SLEEP` is atomic
/// on AVR (the instruction after SEI runs before any pending interrupt), so
/// an interrupt that arrives after the check still ends the sleep.
#[inline(always)]
pub fn while_equal(flag: &SharedU8, value: u8) -> u8 {
    loop {
        interrupt::disable();
        let now = flag.get();
        if now != value {
            // Safety: re-enables what `disable` turned off.
            unsafe { interrupt::enable() };
            return now;
        }
        // Safety: SEI then SLEEP, as the doc above says: an interrupt pending
        // after the check wakes the sleep instead of being lost.
        unsafe { core::arch::asm!("sei", "sleep") };
    }
}

/// Set by the interrupt handlers whose events the main loop acts on (a
/// finished TWI job, a received byte, a sample time); cleared by the main
/// loop before it looks for work. The many wake-ups that need nothing (each
/// TWI byte, each transmitted byte) then cost one load and a compare.
pub static WORK: SharedU8 = SharedU8::new(1);

/// Marks work for the main loop (from an interrupt handler).
#[inline(always)]
pub fn notify() {
    WORK.set(1);
}

/// Sleeps until some handler called [`notify`], and clears the mark.
#[inline(always)]
pub fn until_work() {
    while_equal(&WORK, 0);
    WORK.set(0);
}
