//! The simulated robot and its surroundings: the arm's forward dynamics
//! (1 kHz control, 4 kHz integration), the base under ideal velocity
//! tracking, external forces at the end effector and at taxels, a person as
//! a mass–spring–damper, and the tactile chain — the real firmware logic
//! with the virtual MPR121, the wire protocol and the host's decoder — so
//! the controllers see the cover the way they would on the robot.

use crate::calibration::Calibration;
use crate::control::whole_body::{CartesianImpedance, Command, FollowMe, Gains, Target};
use crate::frames::FrameDecoder;
use crate::geometry::{Layout, WrenchMap};
use crate::model::panda::{QD_MAX, Q_MAX, Q_MIN};
use crate::model::whole_body::{BodyState, Mount, WholeBody};
use crate::model::ArmVector;
use crate::tactile::{TactileSample, TAXELS};
use mocas_firmware::mpr121::Config as SensorConfig;
use mocas_firmware::sim::SimSensor;
use mocas_firmware::{App, Transport};
use mocas_protocol::ResetCause;
use nalgebra::{Vector3, Vector6};
use std::time::Instant;

/// Control period, s.
pub const DT: f64 = 0.001;
const SUBSTEPS: usize = 4;

/// Bytes the simulated firmware sends, straight to the decoder.
#[derive(Default)]
struct Wire(Vec<u8>);

impl Transport for Wire {
    fn send(&mut self, frame: &[u8]) -> bool {
        self.0.extend_from_slice(frame);
        true
    }
}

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
            SensorConfig::default(),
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
        self.t_us += 1000;
        let sensor = self.app.sensor_mut().bus_mut();
        for (e, f) in forces_n.iter().enumerate() {
            sensor.set_force(e, *f);
        }
        sensor.advance_to(self.t_us);
        self.app.tick(self.t_us as u32, &mut self.wire);
        let bytes = std::mem::take(&mut self.wire.0);
        let latest = &mut self.latest;
        self.decoder.feed(&bytes, Instant::now(), |s| *latest = Some(s), |_| {});
        self.latest.as_ref()
    }
}

/// A person the base can bump into: a body of `mass` held in place by a
/// soft standing spring, touched through a contact of stiffness
/// `contact_stiffness` (the chest's 25 N/mm of ISO/TS 15066 in series with
/// the taxel foam's ≈ 8.8 N/mm: 100 N over 11.4 mm, paper Table I).
#[derive(Clone, Debug)]
pub struct Person {
    /// The taxel that meets the person (0-based).
    pub taxel: usize,
    /// World y of the body surface at rest; the base approaches from −y.
    pub surface_y: f64,
    /// Displacement of the body from rest, +y away from the base.
    pub offset: f64,
    /// Its velocity.
    pub velocity: f64,
    /// Effective mass, kg (ISO/TS 15066 chest: 40 kg).
    pub mass: f64,
    /// Series contact stiffness, N/m.
    pub contact_stiffness: f64,
    /// Contact damping, N·s/m.
    pub contact_damping: f64,
    /// Standing spring, N/m.
    pub stance_stiffness: f64,
    /// Standing damping, N·s/m.
    pub stance_damping: f64,
    /// Contact force last step, N.
    pub force: f64,
}

impl Person {
    /// The chest of ISO/TS 15066 against the foam cover.
    pub fn chest(taxel: usize, surface_y: f64) -> Self {
        let chest = 25_000.0;
        let foam = 100.0 / 0.0114;
        Person {
            taxel,
            surface_y,
            offset: 0.0,
            velocity: 0.0,
            mass: 40.0,
            contact_stiffness: 1.0 / (1.0 / chest + 1.0 / foam),
            contact_damping: 150.0,
            stance_stiffness: 500.0,
            stance_damping: 300.0,
            force: 0.0,
        }
    }
}

/// Advances the robot by `dt` under `command`: the arm's forward dynamics
/// with an external TCP wrench (`wrench_arm`, arm base frame) in four
/// sub-steps, the robot adding its own gravity compensation to the commanded
/// torques as the Panda does; the base tracking its velocity command
/// exactly.
pub fn integrate_robot(
    model: &WholeBody,
    state: &mut BodyState,
    command: &Command,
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
    integrate_base(&mut state.base, &mut state.base_velocity, &command.base_velocity, dt);
}

/// The arm part of [`integrate_robot`]: forward dynamics under `torque`
/// (gravity excluded) and an external TCP wrench, four sub-steps, the
/// Panda's velocity limits and its position limits as hard stops.
pub fn integrate_arm(
    model: &WholeBody,
    q: &mut ArmVector,
    qd: &mut ArmVector,
    torque: &ArmVector,
    wrench_arm: &Vector6<f64>,
    dt: f64,
) {
    let h = dt / SUBSTEPS as f64;
    for _ in 0..SUBSTEPS {
        let m = model.arm.mass_matrix(q);
        let jt_f = crate::model::kinematics::Kinematics::new(q).jacobian().transpose() * wrench_arm;
        let bias = model.arm.coriolis(q, qd);
        let qdd = m
            .cholesky()
            .map(|c| c.solve(&(torque + jt_f - bias)))
            .unwrap_or_else(ArmVector::zeros);
        *qd += qdd * h;
        // The Panda's velocity limits, and its position limits as hard
        // stops.
        for i in 0..crate::model::ARM_DOF {
            qd[i] = qd[i].clamp(-QD_MAX[i], QD_MAX[i]);
        }
        *q += *qd * h;
        for i in 0..crate::model::ARM_DOF {
            if q[i] < Q_MIN[i] || q[i] > Q_MAX[i] {
                q[i] = q[i].clamp(Q_MIN[i], Q_MAX[i]);
                qd[i] = 0.0;
            }
        }
    }
}

/// The base part of [`integrate_robot`]: ideal tracking of the base-frame
/// velocity `v`; `velocity` becomes its world-frame value.
pub fn integrate_base(pose: &mut Vector3<f64>, velocity: &mut Vector3<f64>, v: &Vector3<f64>, dt: f64) {
    let (s, c) = pose.z.sin_cos();
    *velocity = Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
    *pose += *velocity * dt;
}

/// Which controller runs.
pub enum WorldController {
    /// Expanded whole-body Cartesian impedance.
    Impedance(CartesianImpedance),
    /// Expanded follow-me.
    FollowMe(FollowMe),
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
    /// Contact force with the person.
    pub person_force: f64,
}

/// The simulated world.
pub struct World {
    /// The robot model.
    pub model: WholeBody,
    /// The robot's state.
    pub state: BodyState,
    /// The controller.
    pub controller: WorldController,
    /// External wrench at the TCP, world frame `[f; m]`.
    pub ee_wrench: Vector6<f64>,
    /// Scripted pushes on T1..T11, N.
    pub taxel_push: [f64; TAXELS],
    /// Someone in the way.
    pub person: Option<Person>,
    /// Simulated time, s.
    pub t: f64,
    tactile: TactileChain,
    layout: Layout,
    last: Command,
}

impl World {
    /// MOCA in Franka's ready pose at the origin, with `controller` built
    /// from the initial state (targets are the initial TCP pose).
    pub fn new(follow_me: bool, gains: Gains, seed: u64) -> Self {
        let model = WholeBody::new(Mount::default(), Vector3::from(gains.base.mass));
        let state = BodyState::ready();
        let posture = state.arm;
        let controller = if follow_me {
            let tcp = crate::model::kinematics::Kinematics::new(&state.arm).tcp;
            WorldController::FollowMe(FollowMe::new(gains, Target::at(&tcp), posture))
        } else {
            WorldController::Impedance(CartesianImpedance::new(gains, Target::at(&model.tcp(&state)), posture))
        };
        World {
            model,
            state,
            controller,
            ee_wrench: Vector6::zeros(),
            taxel_push: [0.0; TAXELS],
            person: None,
            t: 0.0,
            tactile: TactileChain::new(seed),
            layout: Layout::default(),
            last: Command {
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
            WorldController::Impedance(c) => c.target.position,
            WorldController::FollowMe(c) => self.model.arm_base(&self.state.base).apply(&c.target.position),
        }
    }

    /// One control period.
    pub fn step(&mut self) -> Record {
        // Contact with the person, pushing on its taxel.
        let mut forces = self.taxel_push;
        if let Some(p) = self.person.as_mut() {
            let t = &self.layout.taxel[p.taxel];
            let (s, c) = self.state.base.z.sin_cos();
            let y = self.state.base.y + s * t.x_m + c * t.y_m;
            let vy = self.state.base_velocity.y + self.state.base_velocity.z * (c * t.x_m - s * t.y_m);
            let penetration = y - (p.surface_y + p.offset);
            let f = if penetration > 0.0 {
                (p.contact_stiffness * penetration + p.contact_damping * (vy - p.velocity)).max(0.0)
            } else {
                0.0
            };
            let acc = (f - p.stance_stiffness * p.offset - p.stance_damping * p.velocity) / p.mass;
            p.velocity += acc * DT;
            p.offset += p.velocity * DT;
            p.force = f;
            forces[p.taxel] += f;
        }
        let sample = self.tactile.step(&forces).cloned();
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
        let command = match &mut self.controller {
            WorldController::Impedance(c) => c.step(&self.state, &terms, &taxel_wrench, DT),
            WorldController::FollowMe(c) => {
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

        integrate_robot(&self.model, &mut self.state, &command, &wrench_arm, DT);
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
            person_force: self.person.as_ref().map(|p| p.force).unwrap_or(0.0),
        }
    }

    /// Moves the impedance target by `velocity` (world) for one period.
    pub fn move_target(&mut self, velocity: &Vector3<f64>) {
        if let WorldController::Impedance(c) = &mut self.controller {
            c.target.position += velocity * DT;
            c.target.twist = Vector6::new(velocity.x, velocity.y, velocity.z, 0.0, 0.0, 0.0);
        }
    }

    /// Stops moving the target.
    pub fn hold_target(&mut self) {
        if let WorldController::Impedance(c) = &mut self.controller {
            c.target.twist = Vector6::zeros();
        }
    }
}
