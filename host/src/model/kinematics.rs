//! Panda forward kinematics and the geometric Jacobian.

use super::joint::{add, scale};
use super::joint::{each_joint, JointFrames};
use super::panda::{DhRow, FLANGE_D, HAND_TCP_D, HAND_YAW};
use super::spatial::{rot_x, rot_z, Pose};
use super::{ArmJacobian, ArmVector, ARM_DOF};
use nalgebra::{Matrix3, Vector3};

/// `(sin, cos)` of [`HAND_YAW`] (−π/4), checked against it by a test.
pub(crate) const HAND_YAW_SIN_COS: (f64, f64) = (-std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2);

/// A pose from its axes (columns) and origin.
#[inline(always)]
fn pose(r: &[[f64; 3]; 3], o: [f64; 3]) -> Pose {
    Pose {
        rotation: Matrix3::new(
            r[0][0], r[1][0], r[2][0], r[0][1], r[1][1], r[2][1], r[0][2], r[1][2], r[2][2],
        ),
        origin: Vector3::from(o),
    }
}

/// Joint `i`'s frame in link `i−1`'s at angle `q`: `Rx(α)·Tx(a)·Rz(q)·Tz(d)`.
#[inline]
pub fn joint_pose(row: &DhRow, q: f64) -> Pose {
    let rx = rot_x(row.alpha);
    Pose {
        rotation: rx * rot_z(q),
        origin: Vector3::new(row.a, 0.0, 0.0) + rx * Vector3::new(0.0, 0.0, row.d),
    }
}

/// The TCP in link 7's frame.
pub fn tcp_in_link7() -> Pose {
    Pose {
        rotation: rot_z(HAND_YAW),
        origin: Vector3::new(0.0, 0.0, FLANGE_D + HAND_TCP_D),
    }
}

/// Every joint frame and the TCP in the arm base frame.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Link frames 1..7 in the base.
    pub links: [Pose; ARM_DOF],
    /// The TCP in the base.
    pub tcp: Pose,
}

impl Kinematics {
    /// Forward kinematics at `q`.
    pub fn new(q: &ArmVector) -> Self {
        Kinematics::at(&JointFrames::new(q))
    }

    /// Forward kinematics at the configuration of `frames`.
    #[inline]
    pub fn at(frames: &JointFrames) -> Self {
        let mut links = [Pose::identity(); ARM_DOF];
        // The running frame: its axes (columns) and origin in the base.
        let mut r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut o = [0.0; 3];
        each_joint!(i in [0 1 2 3 4 5 6] {
            let f = &frames.0[i];
            // o += R p.
            o = add(o, add(scale(f.p[0], r[0]), add(scale(f.p[1], r[1]), scale(f.p[2], r[2]))));
            r = f.compose(&r);
            links[i] = pose(&r, o);
        });
        // The TCP: −45° about z and FLANGE_D + HAND_TCP_D along z of link 7.
        let (s, c) = HAND_YAW_SIN_COS;
        let tcp_r = [
            add(scale(c, r[0]), scale(s, r[1])),
            add(scale(-s, r[0]), scale(c, r[1])),
            r[2],
        ];
        let tcp_o = add(o, scale(FLANGE_D + HAND_TCP_D, r[2]));
        Kinematics {
            links,
            tcp: pose(&tcp_r, tcp_o),
        }
    }

    /// The geometric Jacobian of the TCP in the base frame, linear rows
    /// first: column i is `[zᵢ × (p − oᵢ); zᵢ]`.
    pub fn jacobian(&self) -> ArmJacobian {
        let mut j = ArmJacobian::zeros();
        let p = self.tcp.origin;
        for (i, link) in self.links.iter().enumerate() {
            let z = link.rotation.column(2).into_owned();
            let lin = z.cross(&(p - link.origin));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::panda::DH;

    #[test]
    fn hand_yaw_sin_cos_is_the_hand_yaw() {
        let (s, c) = HAND_YAW.sin_cos();
        // Within an ulp or two (sin(−π/4) rounds one ulp away from −1/√2).
        assert!((s - HAND_YAW_SIN_COS.0).abs() < 3e-16 && (c - HAND_YAW_SIN_COS.1).abs() < 3e-16);
    }

    #[test]
    fn forward_kinematics_is_the_product_of_the_joint_poses() {
        let q = ArmVector::from_column_slice(&[0.3, -1.1, 2.0, -2.2, -0.7, 1.9, -2.5]);
        let k = Kinematics::new(&q);
        let mut t = Pose::identity();
        for i in 0..ARM_DOF {
            t = t.then(&joint_pose(&DH[i], q[i]));
            assert!((k.links[i].rotation - t.rotation).abs().max() < 1e-14);
            assert!((k.links[i].origin - t.origin).abs().max() < 1e-14);
        }
        let tcp = t.then(&tcp_in_link7());
        assert!((k.tcp.rotation - tcp.rotation).abs().max() < 1e-14);
        assert!((k.tcp.origin - tcp.origin).abs().max() < 1e-14);
    }
}
