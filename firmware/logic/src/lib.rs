//! Touch Board firmware logic for the MOCA-S tactile cover, independent of
//! the hardware so that it runs and is tested on the host:
//!
//! - [`mpr121`]: the MPR121 driver over `embedded_hal::i2c::I2c`;
//! - [`pipeline`]: baseline, delta, low-pass, timestamps, drop counting;
//! - [`app`]: bring-up, the per-sample tick, fault recovery, host commands;
//! - [`math`]: arithmetic the AVR lacks (run-time division);
//! - `sim` (feature `sim`): a register-level virtual MPR121 with a foam model.
//!
//! The ATmega32U4 binary in `firmware/touchboard/` only wires these to the TWI,
//! a timer, the watchdog and the serial transport.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(unsafe_code, missing_docs)]
// Per-electrode state lives in parallel arrays indexed by electrode number;
// an index loop says that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod app;
pub mod math;
pub mod mpr121;
pub mod pipeline;
#[cfg(feature = "sim")]
pub mod sim;

pub use app::{Action, App, Transport, FIRMWARE_VERSION};
