//! Bytes shared between the main loop and the interrupt handlers.
//!
//! On the AVR a one-byte load or store is a single instruction, so it cannot
//! be torn, and the firmware runs on one core. `core`'s `AtomicU8` is
//! nevertheless lowered to "save SREG, disable interrupts, access, restore
//! SREG" on every access, about three times the code of a plain access; the
//! firmware makes about a hundred of them. These cells are volatile
//! accesses between compiler fences instead: the fences keep the compiler
//! from moving other memory accesses across them (what the rings' index
//! stores rely on), and volatile keeps each access.

use core::cell::UnsafeCell;
use core::sync::atomic::{compiler_fence, Ordering};

/// A byte the main loop and interrupt handlers both touch.
#[repr(transparent)]
pub struct SharedU8(UnsafeCell<u8>);

// Safety: single core, and every access is one indivisible byte access.
unsafe impl Sync for SharedU8 {}

impl SharedU8 {
    /// A cell holding `value`.
    pub const fn new(value: u8) -> Self {
        SharedU8(UnsafeCell::new(value))
    }

    /// Reads the byte.
    #[inline(always)]
    pub fn get(&self) -> u8 {
        compiler_fence(Ordering::SeqCst);
        // Safety: the pointer is to this cell's own byte.
        let value = unsafe { self.0.get().read_volatile() };
        compiler_fence(Ordering::SeqCst);
        value
    }

    /// Writes the byte.
    #[inline(always)]
    pub fn set(&self, value: u8) {
        compiler_fence(Ordering::SeqCst);
        // Safety: as above.
        unsafe { self.0.get().write_volatile(value) };
        compiler_fence(Ordering::SeqCst);
    }
}

/// A flag the main loop and interrupt handlers both touch.
#[repr(transparent)]
pub struct SharedBool(SharedU8);

impl SharedBool {
    /// A flag holding `value`.
    pub const fn new(value: bool) -> Self {
        SharedBool(SharedU8::new(value as u8))
    }

    /// Reads the flag.
    #[inline(always)]
    pub fn get(&self) -> bool {
        self.0.get() != 0
    }

    /// Writes the flag.
    #[inline(always)]
    pub fn set(&self, value: bool) {
        self.0.set(value as u8);
    }
}
