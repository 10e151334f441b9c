//! A single-producer single-consumer byte ring for passing bytes between
//! the main loop and one interrupt handler without critical sections.
//!
//! Indices are `u8` and the capacity a power of two up to 256, so an index
//! update is a single-byte store (atomic on AVR) and wrapping is free. One
//! side only ever writes `head`, the other only `tail`.

use crate::rt::shared::SharedU8;
use core::cell::UnsafeCell;

/// A ring of `N` bytes (a power of two, at most 256) holding up to `N - 1`.
///
/// `repr(C)` fixes the layout (`buf`, then `head` at offset `N`, then `tail`
/// at `N + 1`) for the assembly transmit handler in `usart.rs`.
#[repr(C)]
pub struct Ring<const N: usize> {
    buf: UnsafeCell<[u8; N]>,
    head: SharedU8,
    tail: SharedU8,
}

// Safety: the producer only writes slots between `head` and `tail` that the
// consumer does not read until `head` moves past them, and vice versa; the
// index stores are single-byte and so atomic on AVR.
unsafe impl<const N: usize> Sync for Ring<N> {}

impl<const N: usize> Ring<N> {
    /// Offset of the producer index in the ring, for assembly (the USART1
    /// build's transmit handler; the USB build has none).
    #[cfg_attr(not(feature = "usart"), allow(dead_code))]
    pub const HEAD_OFFSET: usize = core::mem::offset_of!(Self, head);
    /// Offset of the consumer index, for assembly.
    #[cfg_attr(not(feature = "usart"), allow(dead_code))]
    pub const TAIL_OFFSET: usize = core::mem::offset_of!(Self, tail);

    const MASK: u8 = {
        assert!(N.is_power_of_two() && N <= 256);
        (N - 1) as u8
    };

    /// An empty ring.
    pub const fn new() -> Self {
        Ring {
            buf: UnsafeCell::new([0; N]),
            head: SharedU8::new(0),
            tail: SharedU8::new(0),
        }
    }

    /// Bytes waiting.
    #[inline(always)]
    pub fn len(&self) -> usize {
        usize::from(self.head.get().wrapping_sub(self.tail.get()) & Self::MASK)
    }

    /// Whether nothing is waiting.
    #[inline(always)]
    pub fn is_empty(&self) -> bool {
        self.head.get() == self.tail.get()
    }

    /// Free space.
    #[inline(always)]
    pub fn room(&self) -> usize {
        N - 1 - self.len()
    }

    /// Producer side: appends a byte; `false` when full.
    #[cfg_attr(not(feature = "usart"), allow(dead_code))]
    #[inline(always)]
    pub fn push(&self, byte: u8) -> bool {
        let head = self.head.get();
        let next = head.wrapping_add(1) & Self::MASK;
        if next == self.tail.get() {
            return false;
        }
        // Safety: slot `head` is not visible to the consumer until the store
        // of `next` below.
        unsafe { (*self.buf.get())[usize::from(head)] = byte };
        self.head.set(next);
        true
    }

    /// Producer side: appends all of `bytes` or, when there is not room for
    /// all of them, nothing. One index store for the whole slice.
    #[inline(always)]
    pub fn push_all(&self, bytes: &[u8]) -> bool {
        if bytes.len() > self.room() {
            return false;
        }
        let head = usize::from(self.head.get());
        // At most two contiguous copies (up to the end of the buffer, then
        // from its start): `memcpy` moves a byte in a third of the time an
        // indexed loop does on the AVR.
        let first = bytes.len().min(N - head);
        // Safety: these slots lie between head and tail, unseen by the
        // consumer until the index store below; `first` stays within the
        // buffer and the rest fits before `tail` (checked above).
        unsafe {
            let buf = self.buf.get() as *mut u8;
            core::ptr::copy_nonoverlapping(bytes.as_ptr(), buf.add(head), first);
            core::ptr::copy_nonoverlapping(bytes.as_ptr().add(first), buf, bytes.len() - first);
        }
        self.head.set(((head + bytes.len()) % N) as u8);
        true
    }

    /// Consumer side: takes the oldest byte.
    #[cfg_attr(not(feature = "usart"), allow(dead_code))]
    #[inline(always)]
    pub fn pop(&self) -> Option<u8> {
        let tail = self.tail.get();
        if tail == self.head.get() {
            return None;
        }
        // Safety: the producer does not write slot `tail` until the store
        // below frees it.
        let byte = unsafe { (*self.buf.get())[usize::from(tail)] };
        self.tail.set(tail.wrapping_add(1) & Self::MASK);
        Some(byte)
    }

    /// Consumer side: the oldest bytes that lie in one piece (from the
    /// tail to the head, or to the end of the buffer if the data wraps),
    /// left in place until [`Ring::skip`].
    #[cfg_attr(not(feature = "usb"), allow(dead_code))]
    pub fn contiguous(&self) -> &[u8] {
        let tail = usize::from(self.tail.get());
        let n = self.len().min(N - tail);
        // Safety: these `n` slots hold published bytes that the producer
        // does not touch until `skip` moves the tail past them; the slice is
        // used before the next `skip` (one consumer).
        unsafe { core::slice::from_raw_parts((self.buf.get() as *const u8).add(tail), n) }
    }

    /// Consumer side: drops the `n` oldest bytes (at most all of them).
    #[cfg_attr(not(feature = "usb"), allow(dead_code))]
    pub fn skip(&self, n: usize) {
        let n = n.min(self.len()) as u8;
        let tail = self.tail.get();
        self.tail.set(tail.wrapping_add(n) & Self::MASK);
    }

    /// Consumer side: drops everything waiting.
    #[cfg_attr(not(feature = "usb"), allow(dead_code))]
    pub fn clear(&self) {
        self.tail.set(self.head.get());
    }
}
