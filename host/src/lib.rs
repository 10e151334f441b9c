//! The mocas host bridge: it reads the Touch Board on the MOCA-S base,
//! turns counts into per-taxel forces and a planar base wrench, and feeds a
//! controller task that makes the robot yield to touch.
//!
//! The modules follow the data flow: [`pipeline`] (serial link → frames →
//! calibration → wrench, and the tactile sample that comes out) →
//! [`control`] (the controllers and the fail-safe control loop) → [`robot`]
//! (the hardware interface: simulated, ROS 2 base, Franka arm), with
//! [`model`] the robot's kinematics and dynamics. [`output`] publishes and
//! records; [`sim`] runs the firmware logic and the paper's experiments
//! without hardware; [`tools`] holds the offline rig fit; [`bridge`] wires
//! it together for the `mocas` command, [`config`] reads its settings and
//! [`realtime`] gives its threads real-time priority.
#![deny(missing_docs)]
// Per-axis and per-taxel state lives in parallel arrays; an index loop says
// that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod bridge;
pub mod config;
pub mod control;
pub mod model;
pub mod output;
pub mod pipeline;
pub mod realtime;
pub mod robot;
pub mod sim;
pub mod tools;
