//! Runtime support with no peripheral of its own: the `memcpy`/`memset`
//! the compiler calls, the cells shared between interrupt handlers and the
//! main loop, and the single-producer single-consumer byte ring.

mod builtins;
pub mod ring;
pub mod shared;
