//! The whole-body controllers as the bridge's controller task, on the
//! simulated MOCA behind the robot seam (`robot::sim`): each period the
//! tactile wrench from the cover goes into the controller together with the
//! robot's state read through the seam, and the command goes back through
//! it. Every twist passes the base limits; when the input goes stale the
//! base ramps down at its deceleration (never a step) while the arm keeps
//! holding its target.

use super::base_model::BaseResponse;
use super::control::{BaseLimits, BaseShaper, LawKind, WholeBodyController};
use super::sim::{SimArm, SimBase};
use super::{BaseInterface, PolledArm, RobotState};
use crate::control::whole_body::Gains;
use crate::control::{ControlInput, ControlOutput, Controller};
use crate::model::whole_body::{BodyState, Mount};
use std::time::Instant;

/// A whole-body controller driving the simulated robot.
pub struct RobotController {
    controller: WholeBodyController,
    arm: SimArm,
    base: SimBase,
    shaper: BaseShaper,
    state: BodyState,
}

impl RobotController {
    /// The whole-body law `kind` (the expanded Cartesian impedance or the
    /// expanded follow-me) on MOCA in Franka's ready pose, the base under
    /// the SUMMIT-XL STEEL's limits.
    pub fn new(gains: Gains, kind: LawKind) -> Self {
        RobotController::with_limits(gains, kind, BaseLimits::default())
    }

    /// The same with other base limits.
    pub fn with_limits(gains: Gains, kind: LawKind, limits: BaseLimits) -> Self {
        RobotController::with_base(gains, kind, limits, BaseResponse::default())
    }

    /// The same with other base limits on a base answering as `response`
    /// says (`[simulation.base]`).
    pub fn with_base(gains: Gains, kind: LawKind, limits: BaseLimits, response: BaseResponse) -> Self {
        RobotController {
            controller: WholeBodyController::new(gains, Mount::default(), kind),
            arm: SimArm::ready(),
            base: SimBase::with_response([0.0; 3], response),
            shaper: BaseShaper::new(limits),
            state: BodyState::ready(),
        }
    }

    /// The robot's state.
    pub fn state(&self) -> &BodyState {
        &self.state
    }

    fn run(&mut self, wrench: &[f64; 3], stale: bool, dt: f64) -> ControlOutput {
        let now = Instant::now();
        let state = RobotState {
            arm: Some(self.arm.read(now)),
            base: self.base.read(now),
            stamp: now,
        };
        if stale {
            self.controller.halt();
        }
        let command = self.controller.step(&state, wrench, dt);
        let wanted = if stale { [0.0; 3] } else { command.base_twist };
        let twist = self.shaper.next(&wanted, dt);
        self.arm.write(&command.arm_torque, dt);
        self.base.write(&twist, now, dt);
        let (q, qd) = self.arm.joints();
        let (pose, velocity) = self.base.pose_and_velocity();
        self.state = BodyState {
            base: pose,
            base_velocity: velocity,
            arm: q,
            arm_velocity: qd,
        };
        ControlOutput {
            base_velocity: twist,
            arm_torque: Some(command.arm_torque),
            ..ControlOutput::default()
        }
    }
}

impl Controller for RobotController {
    fn name(&self) -> &'static str {
        self.controller.name()
    }

    fn step(&mut self, input: &ControlInput, dt: f64) -> ControlOutput {
        let w = [input.wrench.fx, input.wrench.fy, input.wrench.mz];
        self.run(&w, false, dt)
    }

    fn halt(&mut self) {
        self.controller.halt();
    }

    /// The base ramps down at its deceleration; the arm keeps holding.
    fn stale_step(&mut self, dt: f64) -> ControlOutput {
        self.run(&[0.0; 3], true, dt)
    }
}
