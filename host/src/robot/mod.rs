//! The robot seam: one interface between the whole-body controllers and a
//! robot, in the sense of ros2_control's hardware interfaces and
//! franka_ros's: the controller reads a [`RobotState`] and writes a
//! [`RobotCommand`] and never knows which hardware it runs on.
//!
//! The arm and the base are separate hardware (on MOCA the arm speaks FCI,
//! the base ROS 2), so they have separate interfaces, joined into one robot
//! by [`driver::RobotLoop`]:
//!
//! - an arm is either its own clock ([`ClockedArm`], e.g. FCI: it calls a
//!   closure every 1 ms with its measured state and wants torques back) or
//!   polled by the caller's clock ([`PolledArm`], the simulated arm under
//!   the feed's timer); [`Timed`] makes any polled arm a clocked one;
//! - a base ([`BaseInterface`]) is read (odometry) and written (twist)
//!   without blocking: the ROS 2 base exchanges both with its DDS task
//!   through lock-free cells ([`seqlock`]).
//!
//! The controller step runs inside the arm's cycle: it allocates nothing,
//! takes no lock and never awaits. The latest tactile input reaches it the
//! same way ([`tactile::TactileInput`] in a seqlock, written by the bridge).

pub mod base_model;
pub mod config;
pub mod control;
pub mod driver;
pub mod franka;
pub mod identify;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod safety;
pub mod seqlock;
pub mod sim;
pub mod simulated;
pub mod tactile;

use crate::model::ARM_DOF;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The arm's measured state, one control period (franka's `RobotState`:
/// `q`, `dq`, `tau_J`, `tau_ext_hat_filtered`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    /// Joint positions, rad.
    pub q: [f64; ARM_DOF],
    /// Joint velocities, rad/s.
    pub dq: [f64; ARM_DOF],
    /// Measured joint torques, N·m.
    pub tau_measured: [f64; ARM_DOF],
    /// Estimated external joint torques, N·m (what follow-me feels).
    pub tau_ext: [f64; ARM_DOF],
    /// When it was measured.
    pub stamp: Instant,
    /// The arm reports itself able to take torque commands (no error, no
    /// reflex).
    pub valid: bool,
}

impl ArmState {
    /// At rest in `q`, measured at `stamp`.
    pub fn at_rest(q: [f64; ARM_DOF], stamp: Instant) -> Self {
        ArmState {
            q,
            dq: [0.0; ARM_DOF],
            tau_measured: [0.0; ARM_DOF],
            tau_ext: [0.0; ARM_DOF],
            stamp,
            valid: true,
        }
    }
}

/// The base's state from odometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseState {
    /// Pose in the odometry frame: x, y (m), yaw (rad).
    pub pose: [f64; 3],
    /// Velocity in the base frame: vx, vy (m/s), wz (rad/s).
    pub velocity: [f64; 3],
    /// When the odometry was received (`None`: none yet).
    pub stamp: Option<Instant>,
    /// The odometry was well formed (finite numbers).
    pub valid: bool,
}

impl Default for BaseState {
    fn default() -> Self {
        BaseState {
            pose: [0.0; 3],
            velocity: [0.0; 3],
            stamp: None,
            valid: false,
        }
    }
}

impl BaseState {
    /// At rest at the origin of `odom`, valid odometry read at `stamp`.
    pub fn at_rest(stamp: Instant) -> Self {
        BaseState {
            stamp: Some(stamp),
            valid: true,
            ..BaseState::default()
        }
    }

    /// Usable at `now` with odometry no older than `timeout`.
    pub fn fresh(&self, now: Instant, timeout: Duration) -> bool {
        self.valid && self.stamp.is_some_and(|s| now.saturating_duration_since(s) <= timeout)
    }
}

/// The whole robot's state, one control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState {
    /// The arm (`None` while no arm state has come, or the arm is lost).
    pub arm: Option<ArmState>,
    /// The base.
    pub base: BaseState,
    /// When the period began.
    pub stamp: Instant,
}

/// What the controller commands, one control period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotCommand {
    /// Arm joint torques without gravity (the arm compensates its own), N·m.
    pub arm_torque: [f64; ARM_DOF],
    /// Base twist in the base frame: vx, vy (m/s), wz (rad/s).
    pub base_twist: [f64; 3],
}

/// Why an arm stopped taking commands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ArmFaultKind {
    /// A reflex or a control error of the arm (it stopped itself).
    Reflex,
    /// The connection to the arm is gone.
    ConnectionLost,
    /// The arm could not be reached or set up.
    Unavailable,
}

/// An arm fault, with the arm's own words.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{kind:?}: {message}")]
pub struct ArmFault {
    /// Which kind.
    pub kind: ArmFaultKind,
    /// What the arm said.
    pub message: String,
}

/// What an arm cycle answers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmReply {
    /// Torques for this period, gravity excluded.
    pub torque: [f64; ARM_DOF],
    /// The motion is over: the arm should end its control loop cleanly
    /// after this period (FCI: `finish`).
    pub finished: bool,
}

/// What an arm's control loop calls every period, from its own thread:
/// must not allocate, lock or block.
pub trait ArmCycle: Send {
    /// One period with the arm's state measured in it; `dt` is the time
    /// since the previous period (the arm's clock).
    fn cycle(&mut self, arm: &ArmState, dt: f64) -> ArmReply;
}

/// An arm that is its own clock (FCI): [`ClockedArm::control`] runs its
/// control loop, calling `cycle` every period until the cycle finishes or
/// the arm faults.
pub trait ClockedArm: Send {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Runs the control loop; returns when `cycle` said finished (Ok) or
    /// on a fault.
    fn control(&mut self, cycle: &mut dyn ArmCycle) -> Result<(), ArmFault>;
    /// Clears a reflex or error so that [`ClockedArm::control`] can run
    /// again (FCI: `automaticErrorRecovery`).
    fn recover(&mut self) -> Result<(), ArmFault>;
}

/// An arm read and written on the caller's clock (the simulated arm).
pub trait PolledArm: Send {
    /// Its state now.
    fn read(&mut self, now: Instant) -> ArmState;
    /// Applies `torque` (gravity excluded) for `dt` seconds.
    fn write(&mut self, torque: &[f64; ARM_DOF], dt: f64);
}

/// A base: odometry in, twist out, neither blocking.
pub trait BaseInterface: Send {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// The newest odometry at `now`.
    fn read(&mut self, now: Instant) -> BaseState;
    /// Commands `twist` (base frame) from `now` on; `dt` is the control
    /// period it holds for.
    fn write(&mut self, twist: &[f64; 3], now: Instant, dt: f64);
}

/// A polled arm run as its own clock: a thread loop at `period` (absolute
/// deadlines, so the rate does not drift).
pub struct Timed<A> {
    /// The arm.
    pub arm: A,
    /// Its control period.
    pub period: Duration,
}

impl<A: PolledArm> ClockedArm for Timed<A> {
    fn name(&self) -> &str {
        "simulated arm"
    }

    fn control(&mut self, cycle: &mut dyn ArmCycle) -> Result<(), ArmFault> {
        let mut next = Instant::now();
        let mut last: Option<Instant> = None;
        loop {
            let now = Instant::now();
            let dt = last.map_or(self.period.as_secs_f64(), |l| (now - l).as_secs_f64());
            last = Some(now);
            let state = self.arm.read(now);
            let reply = cycle.cycle(&state, dt);
            self.arm.write(&reply.torque, self.period.as_secs_f64());
            if reply.finished {
                return Ok(());
            }
            next += self.period;
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                // Behind: start again from now rather than bursting.
                next = now;
            }
        }
    }

    fn recover(&mut self) -> Result<(), ArmFault> {
        Ok(())
    }
}

/// The process's monotonic epoch, for instants stored as numbers.
pub fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// `t` as nanoseconds since [`epoch`] (`u64::MAX` for `None`; instants
/// before the epoch are 0).
pub fn instant_to_ns(t: Option<Instant>) -> u64 {
    match t {
        Some(t) => t
            .saturating_duration_since(epoch())
            .as_nanos()
            .min(u64::MAX as u128 - 1) as u64,
        None => u64::MAX,
    }
}

/// The inverse of [`instant_to_ns`].
pub fn ns_to_instant(ns: u64) -> Option<Instant> {
    (ns != u64::MAX).then(|| epoch() + Duration::from_nanos(ns))
}
