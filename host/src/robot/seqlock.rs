//! The latest value of a small `Copy` type, written by one thread and read
//! by others without a lock and without allocating: a sequence lock over
//! atomic words.
//!
//! The writer makes the sequence odd, stores the words, and makes it even
//! again; a reader copies the words between two loads of the sequence and
//! keeps the copy only when both loads saw the same even number. Every word
//! is an atomic, so a torn read is detected, never undefined behaviour
//! (the fences follow H.-J. Boehm, "Can seqlocks get along with programming
//! language memory models?", MSPC 2012). A reader gives up after a bounded
//! number of attempts instead of spinning on a writer that was preempted
//! mid-write, so a real-time reader never waits on a lower-priority
//! writer; it then keeps the value it read last.

use std::marker::PhantomData;
use std::sync::atomic::{fence, AtomicU64, Ordering};
use std::sync::Arc;

/// The largest value, in 64-bit words.
pub const MAX_WORDS: usize = 64;

/// A value as a fixed number of 64-bit words.
pub trait Words: Copy {
    /// How many (at most [`MAX_WORDS`]).
    const WORDS: usize;
    /// Writes the value into `w` (`w.len() == WORDS`).
    fn store(&self, w: &mut [u64]);
    /// Reads a value from `w`.
    fn load(w: &[u64]) -> Self;
}

struct Shared {
    sequence: AtomicU64,
    words: Box<[AtomicU64]>,
}

/// The one writer.
pub struct SeqWriter<T> {
    shared: Arc<Shared>,
    _t: PhantomData<fn(T)>,
}

/// A reader; clone it for more.
pub struct SeqReader<T> {
    shared: Arc<Shared>,
    last: Option<T>,
    seen: u64,
    _t: PhantomData<fn() -> T>,
}

impl<T> Clone for SeqReader<T>
where
    T: Copy,
{
    fn clone(&self) -> Self {
        SeqReader {
            shared: self.shared.clone(),
            last: self.last,
            seen: self.seen,
            _t: PhantomData,
        }
    }
}

/// A new cell holding nothing yet: its writer and a reader.
pub fn channel<T: Words>() -> (SeqWriter<T>, SeqReader<T>) {
    assert!(T::WORDS <= MAX_WORDS, "a seqlock value is at most {MAX_WORDS} words");
    let shared = Arc::new(Shared {
        sequence: AtomicU64::new(0),
        words: (0..T::WORDS).map(|_| AtomicU64::new(0)).collect(),
    });
    (
        SeqWriter {
            shared: shared.clone(),
            _t: PhantomData,
        },
        SeqReader {
            shared,
            last: None,
            seen: 0,
            _t: PhantomData,
        },
    )
}

impl<T: Words> SeqWriter<T> {
    /// Publishes `value`.
    pub fn write(&mut self, value: &T) {
        let mut buf = [0u64; MAX_WORDS];
        value.store(&mut buf[..T::WORDS]);
        let s = self.shared.sequence.load(Ordering::Relaxed);
        self.shared.sequence.store(s.wrapping_add(1), Ordering::Relaxed);
        fence(Ordering::Release);
        for (a, w) in self.shared.words.iter().zip(&buf[..T::WORDS]) {
            a.store(*w, Ordering::Relaxed);
        }
        self.shared.sequence.store(s.wrapping_add(2), Ordering::Release);
    }

    /// A reader of this cell.
    pub fn reader(&self) -> SeqReader<T> {
        SeqReader {
            shared: self.shared.clone(),
            last: None,
            seen: 0,
            _t: PhantomData,
        }
    }
}

/// Attempts a reader makes before it keeps its last value.
const ATTEMPTS: usize = 64;

impl<T: Words> SeqReader<T> {
    /// The newest value (or, if the writer is mid-write for longer than a
    /// few attempts, the last one read); `None` before the first write.
    pub fn read(&mut self) -> Option<T> {
        let mut buf = [0u64; MAX_WORDS];
        for _ in 0..ATTEMPTS {
            let s1 = self.shared.sequence.load(Ordering::Acquire);
            if s1 == 0 {
                return None;
            }
            if s1 & 1 == 1 {
                std::hint::spin_loop();
                continue;
            }
            if s1 == self.seen {
                return self.last;
            }
            for (w, a) in buf[..T::WORDS].iter_mut().zip(self.shared.words.iter()) {
                *w = a.load(Ordering::Relaxed);
            }
            fence(Ordering::Acquire);
            let s2 = self.shared.sequence.load(Ordering::Relaxed);
            if s1 == s2 {
                let v = T::load(&buf[..T::WORDS]);
                self.last = Some(v);
                self.seen = s1;
                return self.last;
            }
        }
        self.last
    }

    /// Writes so far (each write adds one).
    pub fn writes(&self) -> u64 {
        self.shared.sequence.load(Ordering::Acquire) / 2
    }
}

/// Packs `f64`s into words.
pub fn put_f64(w: &mut [u64], at: usize, v: &[f64]) {
    for (i, x) in v.iter().enumerate() {
        w[at + i] = x.to_bits();
    }
}

/// Unpacks `N` `f64`s from words.
pub fn get_f64<const N: usize>(w: &[u64], at: usize) -> [f64; N] {
    let mut out = [0.0; N];
    for (i, x) in out.iter_mut().enumerate() {
        *x = f64::from_bits(w[at + i]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy, Debug, PartialEq)]
    struct Pair([f64; 8]);

    impl Words for Pair {
        const WORDS: usize = 8;
        fn store(&self, w: &mut [u64]) {
            put_f64(w, 0, &self.0);
        }
        fn load(w: &[u64]) -> Self {
            Pair(get_f64(w, 0))
        }
    }

    #[test]
    fn reads_nothing_then_the_latest() {
        let (mut w, mut r) = channel::<Pair>();
        assert_eq!(r.read(), None);
        w.write(&Pair([1.0; 8]));
        w.write(&Pair([2.0; 8]));
        assert_eq!(r.read(), Some(Pair([2.0; 8])));
        assert_eq!(r.writes(), 2);
    }

    #[test]
    fn a_reader_never_sees_a_torn_value() {
        let (mut w, r) = channel::<Pair>();
        let writer = std::thread::spawn(move || {
            for k in 0..200_000u32 {
                w.write(&Pair([k as f64; 8]));
            }
        });
        let mut readers = Vec::new();
        for _ in 0..2 {
            let mut r = r.clone();
            readers.push(std::thread::spawn(move || {
                let mut reads = 0u32;
                while reads < 200_000 {
                    if let Some(Pair(v)) = r.read() {
                        assert!(v.iter().all(|x| *x == v[0]), "torn: {v:?}");
                    }
                    reads += 1;
                }
            }));
        }
        writer.join().unwrap();
        for r in readers {
            r.join().unwrap();
        }
    }
}
