//! Sample timing: the 1 ms timer interrupt starts each sample's burst read
//! at the configured period, so samples are evenly spaced whatever the main
//! loop is doing, and the bus transfer overlaps the previous sample's
//! processing.

use crate::{clock, twi};
use core::sync::atomic::{AtomicBool, AtomicU8, Ordering};

/// Sample period in milliseconds (1..=128).
static PERIOD_MS: AtomicU8 = AtomicU8::new(1);
static COUNTDOWN: AtomicU8 = AtomicU8::new(1);
/// Where the next burst starts and how long it is, set by the main loop.
static NEXT_POINTER: AtomicU8 = AtomicU8::new(0);
static NEXT_LEN: AtomicU8 = AtomicU8::new(0);
static NEXT_STATUS: AtomicBool = AtomicBool::new(false);
/// Sample times at which no burst could start (main loop behind), not yet
/// reported.
static MISSED: AtomicU8 = AtomicU8::new(0);
/// A sample time passed (used while bursts are off).
static DUE: AtomicBool = AtomicBool::new(false);

/// Sets the sample period.
pub fn set_period_ms(ms: u8) {
    PERIOD_MS.store(ms.max(1), Ordering::SeqCst);
    COUNTDOWN.store(ms.max(1), Ordering::SeqCst);
}

/// Describes the next burst read.
pub fn set_next_burst(pointer: u8, len: usize, with_status: bool) {
    NEXT_POINTER.store(pointer, Ordering::SeqCst);
    NEXT_LEN.store(len as u8, Ordering::SeqCst);
    NEXT_STATUS.store(with_status, Ordering::SeqCst);
}

/// Missed sample times since the last call.
pub fn take_missed() -> u8 {
    avr_device::interrupt::free(|_| {
        let n = MISSED.load(Ordering::SeqCst);
        MISSED.store(0, Ordering::SeqCst);
        n
    })
}

/// Whether a sample time passed since the last call (for the synchronous
/// path while bursts are off).
pub fn take_due() -> bool {
    avr_device::interrupt::free(|_| {
        let due = DUE.load(Ordering::SeqCst);
        DUE.store(false, Ordering::SeqCst);
        due
    })
}

/// From the 1 ms timer interrupt.
#[inline(always)]
pub fn on_millisecond() {
    let left = COUNTDOWN.load(Ordering::SeqCst);
    if left > 1 {
        COUNTDOWN.store(left - 1, Ordering::SeqCst);
        return;
    }
    COUNTDOWN.store(PERIOD_MS.load(Ordering::SeqCst), Ordering::SeqCst);
    DUE.store(true, Ordering::SeqCst);
    crate::sleep::notify();
    let started = twi::start_burst(
        NEXT_POINTER.load(Ordering::SeqCst),
        usize::from(NEXT_LEN.load(Ordering::SeqCst)),
        NEXT_STATUS.load(Ordering::SeqCst),
        clock::micros(),
    );
    if started {
        DUE.store(false, Ordering::SeqCst);
    } else if twi::bursts_enabled() {
        MISSED.store(MISSED.load(Ordering::SeqCst).saturating_add(1), Ordering::SeqCst);
        DUE.store(false, Ordering::SeqCst);
    }
}
