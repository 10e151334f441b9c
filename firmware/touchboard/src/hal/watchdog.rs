//! Watchdog, reset cause, and the jump into the Caterina bootloader.

use crate::hal::regs::{self, write_reg};
use avr_device::interrupt;
use mocas_protocol::ResetCause;

const WDCE: u8 = 1 << 4;
const WDE: u8 = 1 << 3;
/// WDP2:0 = 100: 0.25 s (datasheet table 10-2).
const TIMEOUT_250MS: u8 = 0b100;
/// WDP = 0: 16 ms, the shortest.
const TIMEOUT_16MS: u8 = 0;

/// Reads and clears MCUSR. Under the Caterina bootloader the flags may
/// already have been cleared, which reads as `Other`.
pub fn reset_cause() -> ResetCause {
    let cpu = regs::cpu();
    let flags = cpu.mcusr().read().bits();
    write_reg!(cpu.mcusr(), 0);
    if flags & (1 << 3) != 0 {
        ResetCause::Watchdog
    } else if flags & (1 << 2) != 0 {
        ResetCause::BrownOut
    } else if flags & (1 << 1) != 0 {
        ResetCause::External
    } else if flags & (1 << 0) != 0 {
        ResetCause::PowerOn
    } else {
        ResetCause::Other
    }
}

fn set(timeout: u8) {
    interrupt::free(|_| {
        avr_device::asm::wdr();
        let wdt = regs::wdt();
        // Timed sequence: WDCE|WDE, then the new value within four cycles.
        write_reg!(wdt.wdtcsr(), WDCE | WDE);
        write_reg!(wdt.wdtcsr(), WDE | timeout);
        // Restart the count at the new timeout. (simavr also needs this: it
        // keeps the old timeout's deadline after a prescaler change.)
        avr_device::asm::wdr();
    });
}

/// Resets the chip if the main loop stops feeding it for 0.25 s.
pub fn enable() {
    set(TIMEOUT_250MS);
}

/// Restarts the watchdog's count.
pub fn feed() {
    avr_device::asm::wdr();
}

/// Caterina enters its bootloader after a watchdog reset only if RAM word
/// 0x0800 holds 0x7777 (what the Arduino core's 1200-baud touch writes).
pub fn enter_bootloader() -> ! {
    interrupt::disable();
    // Safety: 0x0800 is inside the 32u4's SRAM (0x0100..=0x0AFF); nothing
    // runs after this write but the wait for the watchdog.
    unsafe { core::ptr::write_volatile(0x0800 as *mut u16, 0x7777) };
    set(TIMEOUT_16MS);
    loop {
        // Wait for the watchdog; nothing else may run.
        avr_device::asm::nop();
    }
}
