//! Idle sleep without lost wake-ups.

use crate::regs::{self, write_reg};
use avr_device::interrupt::{self, CriticalSection};

/// Selects idle mode (SMCR: SM = 000, SE = 1): the CPU stops, timers, TWI
/// and USART keep running and wake it.
pub fn init() {
    write_reg!(regs::cpu().smcr(), 0x01);
}

/// Checks `ready` with interrupts off; if it has nothing, sleeps until the
/// next interrupt and returns `None`. `SEI` followed by `SLEEP` is atomic on
/// AVR (the instruction after SEI runs before any pending interrupt), so an
/// interrupt that arrives after the check still wakes the sleep.
pub fn until<T>(ready: impl FnOnce(CriticalSection) -> Option<T>) -> Option<T> {
    interrupt::disable();
    // Safety: interrupts are disabled just above.
    let cs = unsafe { CriticalSection::new() };
    let result = ready(cs);
    if result.is_some() {
        // Safety: re-enables what `disable` turned off; no critical section
        // is alive past this point.
        unsafe { interrupt::enable() };
        return result;
    }
    // Safety: as above; `sleep` only pauses the CPU.
    unsafe { core::arch::asm!("sei", "sleep") };
    None
}
