//! The whole-body controllers as the bridge's controller task: each period
//! the tactile wrench from the cover goes into the controller together with
//! the robot's state, and the command goes to the robot. Until a robot
//! middleware is connected, the robot is the simulated MOCA of
//! `sim::world` (its arm dynamics and ideal base velocity tracking).

use super::whole_body::{CartesianImpedance, Command, FollowMe, Gains, Target};
use super::{ControlInput, ControlOutput, Controller};
use crate::model::kinematics::Kinematics;
use crate::model::whole_body::{BodyState, Mount, WholeBody};
use crate::model::ArmVector;
use crate::sim::world::integrate_robot;
use nalgebra::{Vector3, Vector6};

enum Law {
    Impedance(CartesianImpedance),
    FollowMe(FollowMe),
}

/// A whole-body controller driving the simulated robot.
pub struct RobotController {
    model: WholeBody,
    state: BodyState,
    law: Law,
}

impl RobotController {
    /// The expanded Cartesian impedance (or, with `follow_me`, the expanded
    /// follow-me) controller on MOCA in Franka's ready pose.
    pub fn new(gains: Gains, follow_me: bool) -> Self {
        let model = WholeBody::new(Mount::default(), Vector3::from(gains.base.mass));
        let state = BodyState::ready();
        let law = if follow_me {
            Law::FollowMe(FollowMe::new(
                gains,
                Target::at(&Kinematics::new(&state.arm).tcp),
                state.arm,
            ))
        } else {
            Law::Impedance(CartesianImpedance::new(
                gains,
                Target::at(&model.tcp(&state)),
                state.arm,
            ))
        };
        RobotController { model, state, law }
    }

    /// The robot's state.
    pub fn state(&self) -> &BodyState {
        &self.state
    }

    fn run(&mut self, wrench: &Vector3<f64>, dt: f64) -> Command {
        let terms = self.model.terms(&self.state);
        let command = match &mut self.law {
            Law::Impedance(c) => c.step(&self.state, &terms, wrench, dt),
            Law::FollowMe(c) => {
                let m = self.model.mount;
                c.step(
                    &self.state,
                    &terms,
                    wrench,
                    &ArmVector::zeros(),
                    (m.x_m, m.y_m, m.yaw_rad),
                    dt,
                )
            }
        };
        integrate_robot(&self.model, &mut self.state, &command, &Vector6::zeros(), dt);
        command
    }
}

impl Controller for RobotController {
    fn name(&self) -> &'static str {
        match self.law {
            Law::Impedance(_) => "whole-body-impedance",
            Law::FollowMe(_) => "follow-me",
        }
    }

    fn step(&mut self, input: &ControlInput, dt: f64) -> ControlOutput {
        let w = Vector3::new(input.wrench.fx, input.wrench.fy, input.wrench.mz);
        let command = self.run(&w, dt);
        ControlOutput {
            base_velocity: command.base_velocity.into(),
            arm_torque: Some(command.arm_torque.into()),
            ..ControlOutput::default()
        }
    }

    fn halt(&mut self) {
        match &mut self.law {
            Law::Impedance(c) => c.halt(),
            Law::FollowMe(c) => c.halt(),
        }
        // The base stands still; the arm keeps holding its target.
        let _ = self.run(&Vector3::zeros(), 0.0);
        self.state.base_velocity = Vector3::zeros();
    }
}
