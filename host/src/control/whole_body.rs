//! The paper's two expanded whole-body controllers (Section III), in the
//! consistent forms of docs/controllers.md:
//!
//! - [`CartesianImpedance`]: the end-effector task `F = K_d(x_d − x) +
//!   D_d(ẋ_d − ẋ)` solved over all ten joints with the weighted dynamically
//!   consistent solution `τ_c = W⁻¹M⁻¹JᵀΛ_WΛ⁻¹F + Nτ₀`, `W = HᵀM⁻¹H`,
//!   `Λ_W = (JM⁻¹W⁻¹M⁻¹Jᵀ)⁻¹`, `N = I − W⁻¹M⁻¹JᵀΛ_W JM⁻¹`; the null-space
//!   torque's base part is the taxel wrench (eq. 11), its arm part a posture
//!   task. The base part of `τ_c` drives the base admittance.
//! - [`FollowMe`]: arm Cartesian impedance with a posture null space
//!   (eq. 15–16); the base admittance is driven by the taxel wrench plus the
//!   end-effector wrench estimated from the external joint torques
//!   (`(J_Aᵀ)⁺τ_ext`) mapped into the base frame (eq. 13–14).

use crate::config::AdmittanceConfig;
use crate::control::admittance::BaseAdmittance;
use crate::model::panda::{TAU_MAX, TAU_RATE_MAX};
use crate::model::spatial::Pose;
use crate::model::whole_body::{BodyJacobian, BodyMatrix, BodyState, BodyTerms, BodyVector};
use crate::model::{ArmMatrix, ArmVector, ARM_DOF, BASE_DOF, DOF};
use nalgebra::{SMatrix, UnitQuaternion, Vector3, Vector6};
use serde::Deserialize;

type Matrix6 = SMatrix<f64, 6, 6>;

/// Controller gains, from `[whole_body]` in the configuration.
#[derive(Clone, Debug, PartialEq, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// Cartesian stiffness K_d: x, y, z (N/m), then rotation (N·m/rad).
    /// franka_ros's Cartesian impedance example: 200 N/m and 10 N·m/rad.
    pub stiffness: [f64; 6],
    /// Cartesian damping D_d; absent: 2√K (critical for unit mass).
    pub damping: Option<[f64; 6]>,
    /// Null-space posture stiffness K₀ (N·m/rad, every joint).
    pub nullspace_stiffness: f64,
    /// Null-space damping D₀; absent: 2√K₀.
    pub nullspace_damping: Option<f64>,
    /// Loco-manipulation gain η_B of the base (eq. 9): larger keeps the base
    /// out of the end-effector task.
    pub eta_base: f64,
    /// Loco-manipulation gain η_A of the arm.
    pub eta_arm: f64,
    /// The base's virtual mass and damping (eq. 2) and its limits.
    pub base: AdmittanceConfig,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            damping: None,
            nullspace_stiffness: 20.0,
            nullspace_damping: None,
            // Ours (the paper gives no values): weighting the base four
            // times the arm lets the arm lead and the base follow through
            // the posture task, as the paper describes its collision run.
            eta_base: 4.0,
            eta_arm: 1.0,
            base: AdmittanceConfig {
                mass: [20.0, 20.0, 5.0],
                damping: [60.0, 60.0, 20.0],
                // The SUMMIT-XL STEEL driver's limits (Robotnik's
                // rbsummit_steel_ros2_control.yaml, robotnik_simulation):
                // ±1.0 m/s, ±1.5 rad/s, 1.5 m/s² and 7.5 rad/s² speeding up.
                max_velocity: [1.0, 1.0, 1.5],
                max_acceleration: [1.5, 1.5, 7.5],
            },
        }
    }
}

impl Gains {
    fn damping(&self) -> [f64; 6] {
        self.damping.unwrap_or(self.stiffness.map(|k| 2.0 * k.sqrt()))
    }

    fn nullspace_damping(&self) -> f64 {
        self.nullspace_damping.unwrap_or(2.0 * self.nullspace_stiffness.sqrt())
    }
}

/// A desired end-effector pose and twist (world frame for the impedance
/// controller, arm base frame for follow-me).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Position.
    pub position: Vector3<f64>,
    /// Orientation.
    pub rotation: UnitQuaternion<f64>,
    /// Desired linear and angular velocity.
    pub twist: Vector6<f64>,
}

impl Target {
    /// At rest at `pose`.
    pub fn at(pose: &Pose) -> Self {
        Target {
            position: pose.origin,
            rotation: UnitQuaternion::from_matrix(&pose.rotation),
            twist: Vector6::zeros(),
        }
    }
}

/// What the robot is told to do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Base velocity in the base frame (x, y in m/s; yaw in rad/s).
    pub base_velocity: Vector3<f64>,
    /// Arm torques to command (gravity excluded, as libfranka expects:
    /// the robot compensates its own gravity).
    pub arm_torque: ArmVector,
    /// The whole-body torque τ_c the arm and base parts came from.
    pub tau_c: BodyVector,
    /// The Cartesian force F of the end-effector task.
    pub task_force: Vector6<f64>,
}

/// The 6-vector pose error `[p_d − p; axis·angle of R_d Rᵀ]`.
pub fn pose_error(target: &Target, pose: &Pose) -> Vector6<f64> {
    let current = UnitQuaternion::from_matrix(&pose.rotation);
    let mut rot = target.rotation * current.inverse();
    // The short way round.
    if rot.w < 0.0 {
        rot = UnitQuaternion::new_unchecked(-rot.into_inner());
    }
    let o = rot.scaled_axis();
    let p = target.position - pose.origin;
    Vector6::new(p.x, p.y, p.z, o.x, o.y, o.z)
}

/// Torque saturation and the 1000 N·m/s rate limit of the Panda.
#[derive(Clone, Debug)]
pub struct TorqueLimiter {
    last: ArmVector,
}

impl Default for TorqueLimiter {
    fn default() -> Self {
        TorqueLimiter {
            last: ArmVector::zeros(),
        }
    }
}

impl TorqueLimiter {
    /// Limits `tau` given the control period `dt`.
    pub fn limit(&mut self, tau: ArmVector, dt: f64) -> ArmVector {
        let step = TAU_RATE_MAX * dt;
        let mut out = ArmVector::zeros();
        for i in 0..ARM_DOF {
            let t = tau[i].clamp(self.last[i] - step, self.last[i] + step);
            out[i] = t.clamp(-TAU_MAX[i], TAU_MAX[i]);
        }
        self.last = out;
        out
    }

    /// Starts from zero torque again.
    pub fn reset(&mut self) {
        self.last = ArmVector::zeros();
    }
}

/// The weighted dynamically consistent solution and its pieces.
pub struct Solution {
    /// τ_c.
    pub tau_c: BodyVector,
    /// The null-space projector N.
    pub nullspace: BodyMatrix,
    /// The dynamically consistent Jacobian's transpose J̄ᵀ = ΛJM⁻¹.
    pub jbar_t: SMatrix<f64, 6, DOF>,
}

/// `τ_c = W⁻¹M⁻¹JᵀΛ_WΛ⁻¹F + (I − W⁻¹M⁻¹JᵀΛ_W JM⁻¹)τ₀` with
/// `W = HᵀM⁻¹H`, `H = diag(η_B I₃, η_A I₇)`.
pub fn weighted_solution(
    mass_inv: &BodyMatrix,
    jacobian: &BodyJacobian,
    eta_base: f64,
    eta_arm: f64,
    force: &Vector6<f64>,
    tau0: &BodyVector,
) -> Option<Solution> {
    let mut h = BodyMatrix::zeros();
    for i in 0..DOF {
        h[(i, i)] = if i < BASE_DOF { eta_base } else { eta_arm };
    }
    let w = h.transpose() * mass_inv * h;
    let w_inv = w.try_inverse()?;
    let jm = jacobian * mass_inv; // J M⁻¹
    let lambda_inv: Matrix6 = jm * jacobian.transpose();
    let lambda = lambda_inv.try_inverse()?;
    let a = w_inv * mass_inv * jacobian.transpose(); // W⁻¹ M⁻¹ Jᵀ
    let lambda_w = (jm * a).try_inverse()?; // (J M⁻¹ W⁻¹ M⁻¹ Jᵀ)⁻¹
    let nullspace = BodyMatrix::identity() - a * lambda_w * jm;
    let tau_c = a * lambda_w * lambda_inv * force + nullspace * tau0;
    Some(Solution {
        tau_c,
        nullspace,
        jbar_t: lambda * jm,
    })
}

/// Rotates a planar base-frame wrench into the world by the base yaw.
fn base_to_world(wrench_base: &Vector3<f64>, yaw: f64) -> Vector3<f64> {
    let (s, c) = yaw.sin_cos();
    Vector3::new(
        c * wrench_base.x - s * wrench_base.y,
        s * wrench_base.x + c * wrench_base.y,
        wrench_base.z,
    )
}

fn world_to_base(v: &Vector3<f64>, yaw: f64) -> Vector3<f64> {
    base_to_world(v, -yaw)
}

/// The expanded whole-body Cartesian impedance controller.
pub struct CartesianImpedance {
    /// Gains.
    pub gains: Gains,
    /// End-effector target, world frame.
    pub target: Target,
    /// Arm posture for the null space.
    pub posture: ArmVector,
    admittance: BaseAdmittance,
    limiter: TorqueLimiter,
}

impl CartesianImpedance {
    /// Holding `target` with the arm near `posture`.
    pub fn new(gains: Gains, target: Target, posture: ArmVector) -> Self {
        let admittance = BaseAdmittance::new(gains.base.clone());
        CartesianImpedance {
            gains,
            target,
            posture,
            admittance,
            limiter: TorqueLimiter::default(),
        }
    }

    /// One step: `taxel_wrench` is the cover's (Fx, Fy, Mz) in the base frame.
    pub fn step(&mut self, state: &BodyState, terms: &BodyTerms, taxel_wrench: &Vector3<f64>, dt: f64) -> Command {
        let qd = state.qd();
        let twist = terms.jacobian * qd;
        let error = pose_error(&self.target, &terms.tcp);
        let k = self.gains.stiffness;
        let d = self.gains.damping();
        let mut force = Vector6::zeros();
        for i in 0..6 {
            force[i] = k[i] * error[i] + d[i] * (self.target.twist[i] - twist[i]);
        }
        let mut tau0 = BodyVector::zeros();
        tau0.fixed_rows_mut::<BASE_DOF>(0)
            .copy_from(&base_to_world(taxel_wrench, state.base.z));
        let k0 = self.gains.nullspace_stiffness;
        let d0 = self.gains.nullspace_damping();
        let posture = (self.posture - state.arm) * k0 - state.arm_velocity * d0;
        tau0.fixed_rows_mut::<ARM_DOF>(BASE_DOF).copy_from(&posture);
        let tau_c = weighted_solution(
            &terms.mass_inv,
            &terms.jacobian,
            self.gains.eta_base,
            self.gains.eta_arm,
            &force,
            &tau0,
        )
        .map(|s| s.tau_c)
        .unwrap_or_else(BodyVector::zeros);
        let tau_v = Vector3::new(tau_c[0], tau_c[1], tau_c[2]);
        let v_world = Vector3::from(self.admittance.integrate(tau_v.into(), dt));
        let arm = tau_c.fixed_rows::<ARM_DOF>(BASE_DOF).into_owned() + terms.coriolis;
        Command {
            base_velocity: world_to_base(&v_world, state.base.z),
            arm_torque: self.limiter.limit(arm, dt),
            tau_c,
            task_force: force,
        }
    }

    /// Stops the base and drops the torque history (stale input).
    pub fn halt(&mut self) {
        self.admittance.halt_motion();
    }
}

/// The planar wrench about the base origin of an end-effector wrench
/// `[f; m_tcp]` given in the arm base frame at the TCP (paper eq. 14's
/// `ᴮT_A`, applied to the wrench moved to the arm base origin).
pub fn ee_wrench_on_base(
    ee_wrench_arm: &Vector6<f64>,
    tcp_in_arm: &Vector3<f64>,
    mount_yaw: f64,
    mount_xy: (f64, f64),
) -> Vector3<f64> {
    let f = Vector3::new(ee_wrench_arm[0], ee_wrench_arm[1], ee_wrench_arm[2]);
    let m_tcp = Vector3::new(ee_wrench_arm[3], ee_wrench_arm[4], ee_wrench_arm[5]);
    // Moment about the arm base origin.
    let m_arm = m_tcp + tcp_in_arm.cross(&f);
    let (s, c) = mount_yaw.sin_cos();
    let fx = c * f.x - s * f.y;
    let fy = s * f.x + c * f.y;
    // Then about the base origin: M_B = M_A + (r_BA × F_B)_z.
    let mz = m_arm.z + (mount_xy.0 * fy - mount_xy.1 * fx);
    Vector3::new(fx, fy, mz)
}

/// `(J_Aᵀ)⁺ τ_ext`: the end-effector wrench that explains external joint
/// torques (least squares; the Panda is redundant by one).
pub fn ee_wrench_from_joint_torques(arm_jacobian: &SMatrix<f64, 6, ARM_DOF>, tau_ext: &ArmVector) -> Vector6<f64> {
    // Damped to stay finite near singularities.
    let jjt: Matrix6 = arm_jacobian * arm_jacobian.transpose() + Matrix6::identity() * 1e-6;
    jjt.try_inverse()
        .map(|inv| inv * arm_jacobian * tau_ext)
        .unwrap_or_else(Vector6::zeros)
}

/// The expanded follow-me controller.
pub struct FollowMe {
    /// Gains (η are unused: the arm task runs on the arm alone).
    pub gains: Gains,
    /// End-effector target in the arm base frame.
    pub target: Target,
    /// Arm posture for the null space.
    pub posture: ArmVector,
    admittance: BaseAdmittance,
    limiter: TorqueLimiter,
}

impl FollowMe {
    /// Holding `target` (arm base frame).
    pub fn new(gains: Gains, target: Target, posture: ArmVector) -> Self {
        let admittance = BaseAdmittance::new(gains.base.clone());
        FollowMe {
            gains,
            target,
            posture,
            admittance,
            limiter: TorqueLimiter::default(),
        }
    }

    /// One step. `tau_ext` is the arm's external joint torque estimate
    /// (Franka reports it); `mount` the arm base in the base frame.
    pub fn step(
        &mut self,
        state: &BodyState,
        terms: &BodyTerms,
        taxel_wrench: &Vector3<f64>,
        tau_ext: &ArmVector,
        mount: (f64, f64, f64),
        dt: f64,
    ) -> Command {
        let ja = &terms.arm_jacobian;
        let kin_tcp = crate::model::kinematics::Kinematics::new(&state.arm).tcp;
        let twist = ja * state.arm_velocity;
        let error = pose_error(&self.target, &kin_tcp);
        let k = self.gains.stiffness;
        let d = self.gains.damping();
        let mut force = Vector6::zeros();
        for i in 0..6 {
            force[i] = k[i] * error[i] + d[i] * (self.target.twist[i] - twist[i]);
        }
        let m_inv: ArmMatrix = terms
            .mass_inv
            .fixed_view::<ARM_DOF, ARM_DOF>(BASE_DOF, BASE_DOF)
            .into_owned();
        let lambda = (ja * m_inv * ja.transpose())
            .try_inverse()
            .unwrap_or_else(Matrix6::zeros);
        let k0 = self.gains.nullspace_stiffness;
        let d0 = self.gains.nullspace_damping();
        let tau0 = (self.posture - state.arm) * k0 - state.arm_velocity * d0;
        // eq. 15: τ = J_Aᵀ F + (I − J_Aᵀ Λ J_A M_A⁻¹) τ₀.
        let n = ArmMatrix::identity() - ja.transpose() * lambda * ja * m_inv;
        let tau_arm = ja.transpose() * force + n * tau0 + terms.coriolis;

        let ee = ee_wrench_from_joint_torques(ja, tau_ext);
        let tau_v_ext = taxel_wrench + ee_wrench_on_base(&ee, &kin_tcp.origin, mount.2, (mount.0, mount.1));
        // The base admittance works in the base frame here: its input is a
        // base-frame wrench and its output the base-frame velocity.
        let v = Vector3::from(self.admittance.integrate(tau_v_ext.into(), dt));
        let mut tau_c = BodyVector::zeros();
        tau_c.fixed_rows_mut::<BASE_DOF>(0).copy_from(&tau_v_ext);
        tau_c
            .fixed_rows_mut::<ARM_DOF>(BASE_DOF)
            .copy_from(&(tau_arm - terms.coriolis));
        Command {
            base_velocity: v,
            arm_torque: self.limiter.limit(tau_arm, dt),
            tau_c,
            task_force: force,
        }
    }

    /// Stops the base (stale input).
    pub fn halt(&mut self) {
        self.admittance.halt_motion();
    }
}
