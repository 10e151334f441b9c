//! The arm's dynamics: inverse dynamics by RNEA, the mass matrix by CRBA,
//! and the terms built from them. Gravity points along −z of the arm base
//! (mounted upright), 9.81 m/s².
//!
//! Both algorithms are Featherstone's ("Rigid Body Dynamics Algorithms",
//! 2008, ch. 5 and 6) written for a chain of joints that each turn about
//! their own z axis: each body's inertia is kept as its ten parameters
//! about the joint frame's origin (mass, first moment, rotational inertia),
//! and the rotations between neighbouring frames are applied as the few
//! products they need ([`super::joint`]), with each joint's sine and cosine
//! computed once per call. No allocation, no 6×6 matrices.

use super::arm::ArmModel;
use super::arm::JointFrames;
use super::joint::{add, cross, each_joint, scale, sub};
use super::{ArmMatrix, ArmVector, ARM_DOF};

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;

impl ArmModel {
    /// The joint frames at `q`, for the `_at` passes to share.
    #[inline(always)]
    pub fn frames(&self, q: &ArmVector) -> JointFrames<'_> {
        JointFrames::new(self, q)
    }

    /// Forward kinematics at `q`.
    pub fn kinematics(&self, q: &ArmVector) -> super::kinematics::Kinematics {
        super::kinematics::Kinematics::new(self, q)
    }

    /// Recursive Newton–Euler: the torques for `q̈` at `(q, q̇)` under
    /// gravity, `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`.
    pub fn rnea(&self, q: &ArmVector, qd: &ArmVector, qdd: &ArmVector) -> ArmVector {
        self.rnea_at(&JointFrames::new(self, q), qd, qdd, GRAVITY)
    }

    /// RNEA at the configuration of `frames` under `gravity` (m/s², along
    /// −z): `M q̈ + C q̇ + g` with [`GRAVITY`]; `C q̇` with 0 and `q̈ = 0`.
    #[inline]
    pub fn rnea_at(&self, frames: &JointFrames, qd: &ArmVector, qdd: &ArmVector, gravity: f64) -> ArmVector {
        let x = &frames.x;
        let mut forces = [[0.0; 3]; ARM_DOF];
        let mut moments = [[0.0; 3]; ARM_DOF];
        // Link 0 (fixed): gravity as an upward acceleration of the base.
        // `w`, `wd`: angular velocity and acceleration; `a`: the classical
        // acceleration of the frame origin; all in the current link's axes.
        let mut w = [0.0; 3];
        let mut wd = [0.0; 3];
        let mut a = [0.0, 0.0, gravity];
        each_joint!(i in [0 1 2 3 4 5 6] {
            let f = &x[i];
            // a + ω̇ × p + ω × (ω × p) = a − p × ω̇ − ω × (p × ω).
            a = f.child_axes(sub(a, add(f.p_cross(wd), cross(w, f.p_cross(w)))));
            let wp = f.child_axes(w);
            let wdp = f.child_axes(wd);
            // + ωₚ × (q̇ e_z) + q̈ e_z.
            wd = [wdp[0] + wp[1] * qd[i], wdp[1] - wp[0] * qd[i], wdp[2] + qdd[i]];
            w = [wp[0], wp[1], wp[2] + qd[i]];
            // Newton–Euler about the link origin with h = m c and i_o:
            // f = m a + ω̇ × h + ω × (ω × h), n = i_o ω̇ + ω × (i_o ω) + h × a.
            let b = &self.bodies[i];
            let h = b.h;
            forces[i] = add(scale(b.m, a), add(cross(wd, h), cross(w, cross(w, h))));
            moments[i] = add(add(b.i.mul(wd), cross(w, b.i.mul(w))), cross(h, a));
        });
        let mut tau = ArmVector::zeros();
        let mut f = forces[ARM_DOF - 1];
        let mut n = moments[ARM_DOF - 1];
        tau[ARM_DOF - 1] = n[2];
        each_joint!(i in [5 4 3 2 1] {
            // What link i+1 exerts, in link i's axes, about link i's origin.
            let (np, fp) = x[i + 1].force_to_parent(n, f);
            n = add(moments[i], np);
            f = add(forces[i], fp);
            tau[i] = n[2];
        });
        tau[0] = moments[0][2] + x[1].force_to_parent_z(n, f);
        tau
    }

    /// Composite rigid body algorithm: the joint-space mass matrix.
    pub fn mass_matrix(&self, q: &ArmVector) -> ArmMatrix {
        self.mass_matrix_at(&JointFrames::new(self, q))
    }

    /// The mass matrix at the configuration of `frames`.
    #[inline]
    pub fn mass_matrix_at(&self, frames: &JointFrames) -> ArmMatrix {
        let x = &frames.x;
        // Composite inertias, each about its own link origin.
        let mut ic = self.bodies;
        each_joint!(i in [6 5 4 3 2 1] {
            let up = x[i].inertia_to_parent(&ic[i]);
            ic[i - 1].add(&up);
        });
        let mut m = ArmMatrix::zeros();
        each_joint!(i in [0 1 2 3 4 5 6] {
            // The spatial force of a unit rotation about joint i's z axis:
            // moment i_o e_z, force e_z × h.
            let c = &ic[i];
            let mut n = [c.i.xz, c.i.yz, c.i.zz];
            let mut f = [-c.h[1], c.h[0], 0.0];
            m[(i, i)] = n[2];
            for j in (2..=i).rev() {
                (n, f) = x[j].force_to_parent(n, f);
                m[(i, j - 1)] = n[2];
                m[(j - 1, i)] = n[2];
            }
            if i > 0 {
                let z = x[1].force_to_parent_z(n, f);
                m[(i, 0)] = z;
                m[(0, i)] = z;
            }
        });
        m
    }

    /// Gravity torques g(q).
    pub fn gravity(&self, q: &ArmVector) -> ArmVector {
        self.rnea(q, &ArmVector::zeros(), &ArmVector::zeros())
    }

    /// Coriolis and centrifugal torques C(q, q̇) q̇.
    pub fn coriolis(&self, q: &ArmVector, qd: &ArmVector) -> ArmVector {
        self.rnea_at(&JointFrames::new(self, q), qd, &ArmVector::zeros(), 0.0)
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
        let k = self.kinematics(q);
        k.links
            .iter()
            .zip(self.inertials())
            .map(|(pose, l)| l.mass * GRAVITY * pose.apply(&l.com).z)
            .sum()
    }
}
