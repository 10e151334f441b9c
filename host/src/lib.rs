//! The mocas host bridge: it reads the Touch Board on the MOCA-S base,
//! turns counts into per-taxel forces and a planar base wrench, and feeds a
//! controller task that makes the robot yield to touch.
//!
//! The modules follow the data flow: [`link`] (serial port) → [`frames`]
//! (de-framing, decoding, calibration via [`calibration`] and the wrench via
//! [`geometry`]) → [`tactile`] (the shared sample type) → [`control`]
//! (the fail-safe controller feed). [`sim`] runs the firmware logic on a
//! pseudo-terminal so everything works without hardware; [`bridge`] wires it
//! together for the `mocas` command.
#![deny(missing_docs)]
// Per-axis and per-taxel state lives in parallel arrays; an index loop says
// that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod bridge;
pub mod calibration;
pub mod clock;
pub mod config;
pub mod control;
pub mod cover;
pub mod frames;
pub mod geometry;
pub mod link;
pub mod model;
pub mod output;
pub mod realtime;
pub mod rig_fit;
pub mod robot;
pub mod sim;
pub mod tactile;
