//! The simulated robot and its surroundings: the arm's forward dynamics
//! (1 kHz control, 4 kHz integration), the base answering its twist as
//! `[simulation.base]` says (`robot::base_model`: the driver's limits, a
//! dead time, a lag; the controller reads the velocity the base reached), external forces at the end effector and at taxels (a person's
//! contact is computed by `sim::collision` and arrives as taxel forces), and
//! the tactile chain — the real firmware logic
//! with the virtual MPR121, the wire protocol and the host's decoder — so
//! the controllers see the cover the way they would on the robot.

use crate::control::whole_body::{BodyCommand, CartesianImpedance, FollowMe, Gains, LawKind, Target, WholeBodyLaw};
use crate::model::whole_body::{BodyState, Mount, WholeBody};
use crate::model::ArmVector;
use crate::pipeline::calibration::Calibration;
use crate::pipeline::frames::FrameDecoder;
use crate::pipeline::geometry::{Layout, WrenchMap};
use crate::pipeline::tactile::{TactileSample, TAXELS};
use crate::robot::base_model::{BaseDynamics, BaseResponse};
use crate::robot::control::{BaseLimits, BaseShaper};
use crate::robot::sim::{integrate_arm, integrate_base};
use mocas_firmware::mpr121::Config as Mpr121Config;
use mocas_firmware::sim::SimSensor;
use mocas_firmware::sim::Wire;
use mocas_firmware::App;
use mocas_protocol::ResetCause;
use nalgebra::{Vector3, Vector6};
use std::time::Instant;

/// Control period, s.
pub const DT: f64 = 0.001;

/// Firmware + virtual chip + protocol + host decoding, ticked by the world.
pub struct TactileChain {
    app: App<SimSensor>,
    wire: Wire,
    decoder: FrameDecoder,
    t_us: u64,
    latest: Option<TactileSample>,
}

impl TactileChain {
    /// A board whose baseline is captured with the cover at rest.
    pub fn new(seed: u64) -> Self {
        let mut app = App::new(
            SimSensor::new(mocas_firmware::sim::DEFAULT_NOISE_COUNTS, seed),
            Mpr121Config::default(),
            0,
        );
        let mut wire = Wire::default();
        app.start(ResetCause::PowerOn, &mut wire);
        let layout = Layout::default();
        let mut chain = TactileChain {
            app,
            wire,
            decoder: FrameDecoder::new(Calibration::default(), WrenchMap::new(&layout)),
            t_us: 0,
            latest: None,
        };
        // Let the baseline lock before the experiment starts.
        for _ in 0..200 {
            chain.step(&[0.0; TAXELS]);
        }
        chain
    }

    /// One millisecond with these normal forces on T1..T11.
    pub fn step(&mut self, forces_n: &[f64; TAXELS]) -> Option<&TactileSample> {
        self.step_link(forces_n, true);
        self.latest.as_ref()
    }

    /// One millisecond; with `link_up` false the board's bytes are lost on
    /// the way (a cut cable, a stalled port). True when a new sample
    /// reached the host in this millisecond.
    pub fn step_link(&mut self, forces_n: &[f64; TAXELS], link_up: bool) -> bool {
        self.t_us += 1000;
        let sensor = self.app.sensor_mut().bus_mut();
        for (e, f) in forces_n.iter().enumerate() {
            sensor.set_force(e, *f);
        }
        sensor.advance_to(self.t_us);
        self.app.tick(self.t_us as u32, &mut self.wire);
        let bytes = std::mem::take(&mut self.wire.bytes);
        if !link_up {
            return false;
        }
        let latest = &mut self.latest;
        let mut fresh = false;
        self.decoder.feed(
            &bytes,
            Instant::now(),
            |s| {
                *latest = Some(s);
                fresh = true;
            },
            |_| {},
        );
        fresh
    }

    /// The newest sample the host has.
    pub fn latest(&self) -> Option<&TactileSample> {
        self.latest.as_ref()
    }
}

/// Advances the robot by `dt` under `command`: the arm's forward dynamics
/// with an external TCP wrench (`wrench_arm`, arm base frame) in four
/// sub-steps, the robot adding its own gravity compensation to the commanded
/// torques as the Panda does; the base answering its velocity command
/// through `base`.
pub fn integrate_robot(
    model: &WholeBody,
    base: &mut BaseDynamics,
    state: &mut BodyState,
    command: &BodyCommand,
    wrench_arm: &Vector6<f64>,
    dt: f64,
) {
    integrate_arm(
        model,
        &mut state.arm,
        &mut state.arm_velocity,
        &command.arm_torque,
        wrench_arm,
        dt,
    );
    integrate_base(
        base,
        &mut state.base,
        &mut state.base_velocity,
        &command.base_velocity,
        dt,
    );
}

/// One recorded instant.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Record {
    /// s.
    pub t: f64,
    /// TCP position, world.
    pub ee: [f64; 3],
    /// TCP target, world.
    pub ee_target: [f64; 3],
    /// Base pose x, y, yaw.
    pub base: [f64; 3],
    /// External force applied at the TCP, world.
    pub ee_force: [f64; 3],
    /// Base wrench measured by the cover.
    pub base_wrench: [f64; 3],
    /// Per-taxel forces measured by the cover.
    pub taxel_forces: [f64; TAXELS],
    /// Base velocity command, base frame.
    pub base_velocity: [f64; 3],
    /// Contact force with the person (set by the caller: `World::contact_force`).
    pub person_force: f64,
    /// The tactile data was stale this period: the base ramped down.
    pub stale: bool,
}

/// The simulated world.
pub struct World {
    /// The robot model.
    pub model: WholeBody,
    /// The robot's state.
    pub state: BodyState,
    /// The controller.
    pub controller: WholeBodyLaw,
    /// External wrench at the TCP, world frame `[f; m]`.
    pub ee_wrench: Vector6<f64>,
    /// Scripted pushes on T1..T11, N.
    pub taxel_push: [f64; TAXELS],
    /// The true contact force with a person this period, N: recorded only
    /// (the force reaches the cover through `taxel_push`).
    pub contact_force: f64,
    /// The link from the board: while false no sample reaches the host and
    /// the latest one ages.
    pub link_up: bool,
    /// A sample older than this (s), or flagged invalid, is stale: the
    /// base ramps down at its deceleration and the arm keeps holding its
    /// target. 20 ms, the
    /// bridge's default `controller.staleness_ms`.
    pub staleness_s: f64,
    /// Simulated time, s.
    pub t: f64,
    tactile: TactileChain,
    last: BodyCommand,
    last_fresh_t: f64,
    shaper: BaseShaper,
    base: BaseDynamics,
}

impl World {
    /// MOCA in Franka's ready pose at the origin, with `controller` built
    /// from the initial state (targets are the initial TCP pose), on the
    /// default base ([`BaseResponse::default`]).
    pub fn new(law: LawKind, gains: Gains, seed: u64) -> Self {
        World::on_base(law, gains, seed, BaseResponse::default())
    }

    /// The same on a base answering as `response` says.
    pub fn on_base(law: LawKind, gains: Gains, seed: u64, response: BaseResponse) -> Self {
        let model = WholeBody::new(Mount::default(), Vector3::from(gains.base.mass));
        // The SUMMIT-XL STEEL's limits (`BaseLimits::default`), the
        // controller's speed and acceleration limits where it has them.
        let limits = BaseLimits {
            max_velocity: gains.base.max_velocity,
            max_acceleration: gains.base.max_acceleration,
            ..BaseLimits::default()
        };
        let state = BodyState::ready();
        let posture = state.arm;
        let controller = if law == LawKind::FollowMe {
            let tcp = model.arm.kinematics(&state.arm).tcp;
            WholeBodyLaw::FollowMe(FollowMe::new(gains, Target::at(&tcp), posture))
        } else {
            WholeBodyLaw::Impedance(CartesianImpedance::new(gains, Target::at(&model.tcp(&state)), posture))
        };
        World {
            model,
            state,
            controller,
            ee_wrench: Vector6::zeros(),
            taxel_push: [0.0; TAXELS],
            contact_force: 0.0,
            link_up: true,
            staleness_s: 0.020,
            t: 0.0,
            tactile: TactileChain::new(seed),
            last_fresh_t: 0.0,
            shaper: BaseShaper::new(limits),
            base: BaseDynamics::new(response).with_seed(seed),
            last: BodyCommand {
                base_velocity: Vector3::zeros(),
                arm_torque: ArmVector::zeros(),
                tau_c: Default::default(),
                task_force: Vector6::zeros(),
            },
        }
    }

    /// The TCP target in the world.
    pub fn target_world(&self) -> Vector3<f64> {
        match &self.controller {
            WholeBodyLaw::Impedance(c) => c.target.position,
            WholeBodyLaw::FollowMe(c) => self.model.arm_base(&self.state.base).apply(&c.target.position),
        }
    }

    /// One control period.
    pub fn step(&mut self) -> Record {
        if self.tactile.step_link(&self.taxel_push, self.link_up) {
            self.last_fresh_t = self.t;
        }
        // The sample's age when this period runs, as the feed judges it;
        // a sample flagged invalid (an I2C error, a baseline capture, over
        // current: the chip is saturated or failing) is stale too, as the
        // feed and the robot loop take it (docs/host.md).
        let invalid = self.tactile.latest().is_some_and(|s| s.invalid);
        let stale = self.t - self.last_fresh_t > self.staleness_s || invalid;
        let sample = if stale { None } else { self.tactile.latest().cloned() };
        let (taxel_wrench, taxel_forces) = match &sample {
            Some(s) if !s.invalid => (Vector3::new(s.wrench.fx, s.wrench.fy, s.wrench.mz), s.forces_n),
            _ => (Vector3::zeros(), [0.0; TAXELS]),
        };

        let terms = self.model.terms(&self.state);
        let arm_rot_t = terms.arm_base.rotation.transpose();
        let f_world = Vector3::new(self.ee_wrench[0], self.ee_wrench[1], self.ee_wrench[2]);
        let m_world = Vector3::new(self.ee_wrench[3], self.ee_wrench[4], self.ee_wrench[5]);
        let (f_arm, m_arm) = (arm_rot_t * f_world, arm_rot_t * m_world);
        let wrench_arm = Vector6::new(f_arm.x, f_arm.y, f_arm.z, m_arm.x, m_arm.y, m_arm.z);
        let tau_ext = terms.arm_jacobian.transpose() * wrench_arm;
        let mut command = match &mut self.controller {
            WholeBodyLaw::Impedance(c) => {
                if stale {
                    c.hold(&self.state, &terms, DT)
                } else {
                    c.step(&self.state, &terms, &taxel_wrench, DT)
                }
            }
            WholeBodyLaw::FollowMe(c) => {
                if stale {
                    c.halt();
                }
                let m = self.model.mount;
                c.step(
                    &self.state,
                    &terms,
                    &taxel_wrench,
                    &tau_ext,
                    (m.x_m, m.y_m, m.yaw_rad),
                    DT,
                )
            }
        };

        // Stale data: the base ramps to zero at its deceleration (the
        // robot loop's `BaseShaper`), never a step; the arm's command is
        // the controller's, holding its target (the impedance controller's
        // arm alone: `CartesianImpedance::hold`). Fresh: the controller's
        // twist as it is (already within the speed and acceleration
        // limits), and the ramp starts from it.
        if stale {
            command.base_velocity = Vector3::from(self.shaper.next(&[0.0; 3], DT));
        } else {
            self.shaper.reset(command.base_velocity.into());
        }

        integrate_robot(&self.model, &mut self.base, &mut self.state, &command, &wrench_arm, DT);
        self.t += DT;
        self.last = command;

        let tcp = self.model.tcp(&self.state);
        let target = self.target_world();
        Record {
            t: self.t,
            ee: tcp.origin.into(),
            ee_target: target.into(),
            base: self.state.base.into(),
            ee_force: f_world.into(),
            base_wrench: taxel_wrench.into(),
            taxel_forces,
            base_velocity: command.base_velocity.into(),
            person_force: self.contact_force,
            stale,
        }
    }

    /// The command of the last period.
    pub fn last_command(&self) -> &BodyCommand {
        &self.last
    }

    /// How the base answers.
    pub fn base_response(&self) -> &BaseResponse {
        self.base.response()
    }

    /// The base-frame velocity the base has now.
    pub fn base_velocity_actual(&self) -> [f64; 3] {
        self.base.velocity()
    }

    /// The base limits the stop ramp runs at.
    pub fn base_limits(&self) -> &BaseLimits {
        self.shaper.limits()
    }

    /// Moves the impedance target by `velocity` (world) for one period.
    pub fn move_target(&mut self, velocity: &Vector3<f64>) {
        if let WholeBodyLaw::Impedance(c) = &mut self.controller {
            c.target.position += velocity * DT;
            c.target.twist = Vector6::new(velocity.x, velocity.y, velocity.z, 0.0, 0.0, 0.0);
        }
    }

    /// Stops moving the target.
    pub fn hold_target(&mut self) {
        if let WholeBodyLaw::Impedance(c) = &mut self.controller {
            c.target.twist = Vector6::zeros();
        }
    }
}
