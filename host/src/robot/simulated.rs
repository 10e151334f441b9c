//! The robot loop (`driver::RobotLoop`, what `mocas drive` runs: the
//! whole-body controller, the safety machine and the base shaping) on the
//! simulated MOCA (`robot::sim`), as a controller of the bridge's control
//! loop: `mocas run`, `record`, `monitor` and `replay`. Each step the
//! tactile wrench the control loop judged fresh goes into the loop's
//! tactile cell, a stale step marks it invalid, and the loop runs one
//! period on a clock that advances by the control loop's `dt` (a replay
//! runs in the recording's time, not the wall clock's). The loop is
//! enabled from the start; its safety machine lets the base follow once
//! the inputs have been fresh for `fresh_for_s`, and on stale data it
//! stops the base with its ramp, the arm holding, exactly as on the robot.
//! Its reports are the state of the one simulated robot the outputs draw.

use super::base_model::BaseResponse;
use super::control::{BaseLimits, LawKind, WholeBodyController};
use super::driver::{LoopControls, LoopSettings, RobotLoop, RobotReport, MAX_STEP_S};
use super::safety::{ArmHealth, SafetyConfig};
use super::seqlock::SeqReader;
use super::sim::{SimArm, SimBase};
use super::tactile::{TactileInput, TactileWriter};
use super::PolledArm;
use crate::control::whole_body::Gains;
use crate::control::{ControlInput, ControlOutput, Controller};
use crate::model::whole_body::Mount;
use crate::pipeline::tactile::TAXELS;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Tactile input older than this is stale to the loop. The control loop
/// has judged every sample it steps on; the loop sees it at the instant of
/// the step, so only a stale step (an invalid input) stops it.
const STALENESS: Duration = Duration::from_millis(20);

/// The robot loop on the simulated arm and base, stepped by the control
/// loop.
pub struct SimulatedRobot {
    name: &'static str,
    robot_loop: RobotLoop,
    tactile: TactileWriter,
    arm: SimArm,
    t0: Instant,
    clock: Duration,
}

impl SimulatedRobot {
    /// The whole-body law `kind` (the expanded Cartesian impedance or the
    /// expanded follow-me) on MOCA in Franka's ready pose at the origin, on
    /// the default mount, the base under `limits` answering as `response`
    /// says (`[simulation.base]`), the safety machine's default settings.
    /// Returns it and a reader of the loop's reports (the robot's state).
    pub fn new(
        gains: Gains,
        kind: LawKind,
        limits: BaseLimits,
        response: BaseResponse,
    ) -> (SimulatedRobot, SeqReader<RobotReport>) {
        let controller = WholeBodyController::new(gains, Mount::default(), kind);
        let name = controller.name();
        let (tactile, reader) = super::tactile::channel();
        let controls = Arc::new(LoopControls::default());
        controls.enabled.store(true, Ordering::Release);
        let settings = LoopSettings {
            staleness: STALENESS,
            safety: SafetyConfig::default(),
            limits,
            blind: None,
        };
        let base = SimBase::with_response([0.0; 3], response);
        let (robot_loop, reports) = RobotLoop::new(controller, Box::new(base), reader, controls, settings);
        let robot = SimulatedRobot {
            name,
            robot_loop,
            tactile,
            arm: SimArm::ready(),
            t0: Instant::now(),
            clock: Duration::ZERO,
        };
        (robot, reports)
    }

    /// The robot loop's last decision.
    pub fn decision(&self) -> super::safety::Decision {
        self.robot_loop.decision()
    }

    fn input(&mut self, now: Instant, wrench: [f64; 3], forces_n: [f64; TAXELS], valid: bool) {
        self.tactile.write(&TactileInput {
            usable: true,
            invalid: !valid,
            taken: Some(now),
            sequence: 0,
            device_time_us: 0,
            wrench,
            forces_n,
            blind: 0,
        });
    }

    /// One period of the loop `dt` after the one before.
    fn period(&mut self, dt: f64, input: Option<&ControlInput>) -> ControlOutput {
        let dt = if dt.is_finite() { dt.clamp(0.0, MAX_STEP_S) } else { 0.0 };
        self.clock += Duration::from_secs_f64(dt);
        let now = self.t0 + self.clock;
        match input {
            Some(i) => self.input(now, [i.wrench.fx, i.wrench.fy, i.wrench.mz], i.forces_n, true),
            None => self.input(now, [0.0; 3], [0.0; TAXELS], false),
        }
        let arm = self.arm.read(now);
        let (command, _) = self.robot_loop.cycle_at(Some(&arm), ArmHealth::Ok, now);
        self.arm.write(&command.arm_torque, dt);
        ControlOutput {
            base_velocity: command.base_twist,
            arm_torque: Some(command.arm_torque),
            ..ControlOutput::default()
        }
    }
}

impl Controller for SimulatedRobot {
    fn name(&self) -> &'static str {
        self.name
    }

    fn step(&mut self, input: &ControlInput, dt: f64) -> ControlOutput {
        self.period(dt, Some(input))
    }

    /// The input is stale: the loop's next period stops the base (with its
    /// ramp) and the arm keeps holding.
    fn halt(&mut self) {
        let now = self.t0 + self.clock;
        self.input(now, [0.0; 3], [0.0; TAXELS], false);
    }

    /// The base ramps down at its deceleration; the arm keeps holding.
    fn stale_step(&mut self, dt: f64) -> ControlOutput {
        self.period(dt, None)
    }
}
