//! Panda dynamics: inverse dynamics by RNEA, the mass matrix by CRBA, and
//! the terms built from them. Gravity points along −z of the arm base
//! (mounted upright), 9.81 m/s².

use super::kinematics::joint_pose;
use super::panda::{inertials, Inertial, DH};
use super::spatial::{spatial_inertia, Pose};
use super::{ArmMatrix, ArmVector, ARM_DOF};
use nalgebra::{Matrix6, Vector3, Vector6};

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;

/// The arm's rigid-body model.
#[derive(Clone, Debug)]
pub struct ArmDynamics {
    inertials: [Inertial; ARM_DOF],
    spatial: [Matrix6<f64>; ARM_DOF],
}

impl Default for ArmDynamics {
    fn default() -> Self {
        ArmDynamics::new(inertials())
    }
}

impl ArmDynamics {
    /// From link inertials (link frames).
    pub fn new(inertials: [Inertial; ARM_DOF]) -> Self {
        let spatial = inertials.map(|l| spatial_inertia(l.mass, &l.com, &l.inertia));
        ArmDynamics { inertials, spatial }
    }

    /// The link inertials.
    pub fn inertials(&self) -> &[Inertial; ARM_DOF] {
        &self.inertials
    }

    /// Recursive Newton–Euler: the torques for `q̈` at `(q, q̇)` under
    /// gravity, `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`.
    pub fn rnea(&self, q: &ArmVector, qd: &ArmVector, qdd: &ArmVector) -> ArmVector {
        self.rnea_with_gravity(q, qd, qdd, GRAVITY)
    }

    fn rnea_with_gravity(&self, q: &ArmVector, qd: &ArmVector, qdd: &ArmVector, gravity: f64) -> ArmVector {
        let z = Vector3::z();
        let mut poses = [Pose::identity(); ARM_DOF];
        let mut forces = [Vector3::zeros(); ARM_DOF];
        let mut torques = [Vector3::zeros(); ARM_DOF];
        // Base: gravity as an upward acceleration of the base.
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut a = Vector3::new(0.0, 0.0, gravity);
        for i in 0..ARM_DOF {
            let pose = joint_pose(&DH[i], q[i]);
            let e = pose.rotation.transpose();
            let p = pose.origin;
            let a_child = e * (a + wd.cross(&p) + w.cross(&w.cross(&p)));
            let w_parent = e * w;
            let w_child = w_parent + z * qd[i];
            let wd_child = e * wd + w_parent.cross(&(z * qd[i])) + z * qdd[i];
            let l = &self.inertials[i];
            let a_com = a_child + wd_child.cross(&l.com) + w_child.cross(&w_child.cross(&l.com));
            forces[i] = a_com * l.mass;
            torques[i] = l.inertia * wd_child + w_child.cross(&(l.inertia * w_child));
            poses[i] = pose;
            w = w_child;
            wd = wd_child;
            a = a_child;
        }
        let mut tau = ArmVector::zeros();
        let mut f_next = Vector3::zeros();
        let mut n_next = Vector3::zeros();
        for i in (0..ARM_DOF).rev() {
            let l = &self.inertials[i];
            // Force and moment the next link exerts, in this link's frame.
            let (f_child, n_child) = if i + 1 < ARM_DOF {
                let next = &poses[i + 1];
                let f = next.rotation * f_next;
                (f, next.rotation * n_next + next.origin.cross(&f))
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            let f = forces[i] + f_child;
            let n = torques[i] + l.com.cross(&forces[i]) + n_child;
            tau[i] = n.z;
            f_next = f;
            n_next = n;
        }
        tau
    }

    /// Composite rigid body algorithm: the joint-space mass matrix.
    pub fn mass_matrix(&self, q: &ArmVector) -> ArmMatrix {
        let mut x = [Matrix6::zeros(); ARM_DOF];
        let mut ic = self.spatial;
        for i in 0..ARM_DOF {
            x[i] = joint_pose(&DH[i], q[i]).motion_to_child();
        }
        for i in (1..ARM_DOF).rev() {
            let add = x[i].transpose() * ic[i] * x[i];
            ic[i - 1] += add;
        }
        let mut m = ArmMatrix::zeros();
        for i in 0..ARM_DOF {
            // S = e₃ (rotation about the joint's z).
            let mut f: Vector6<f64> = ic[i].column(2).into_owned();
            m[(i, i)] = f[2];
            let mut j = i;
            while j > 0 {
                f = x[j].transpose() * f;
                j -= 1;
                m[(i, j)] = f[2];
                m[(j, i)] = f[2];
            }
        }
        m
    }

    /// Gravity torques g(q).
    pub fn gravity(&self, q: &ArmVector) -> ArmVector {
        self.rnea(q, &ArmVector::zeros(), &ArmVector::zeros())
    }

    /// Coriolis and centrifugal torques C(q, q̇) q̇.
    pub fn coriolis(&self, q: &ArmVector, qd: &ArmVector) -> ArmVector {
        self.rnea_with_gravity(q, qd, &ArmVector::zeros(), 0.0)
    }

    /// Forward dynamics: q̈ for the torques `tau` (gravity acting).
    pub fn forward(&self, q: &ArmVector, qd: &ArmVector, tau: &ArmVector) -> ArmVector {
        let m = self.mass_matrix(q);
        let bias = self.rnea(q, qd, &ArmVector::zeros());
        m.cholesky()
            .map(|c| c.solve(&(tau - bias)))
            .unwrap_or_else(ArmVector::zeros)
    }

    /// Kinetic energy ½ q̇ᵀ M q̇.
    pub fn kinetic_energy(&self, q: &ArmVector, qd: &ArmVector) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Potential energy Σ m g z_com (arm base frame).
    pub fn potential_energy(&self, q: &ArmVector) -> f64 {
        let k = super::kinematics::Kinematics::new(q);
        k.links
            .iter()
            .zip(&self.inertials)
            .map(|(pose, l)| l.mass * GRAVITY * pose.apply(&l.com).z)
            .sum()
    }
}
