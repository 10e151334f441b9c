//! Panda forward kinematics and the geometric Jacobian.

use super::panda::{DhRow, DH, FLANGE_D, HAND_TCP_D, HAND_YAW};
use super::spatial::{rot_x, rot_z, Pose};
use super::{ArmJacobian, ArmVector, ARM_DOF};
use nalgebra::Vector3;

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
        let mut links = [Pose::identity(); ARM_DOF];
        let mut t = Pose::identity();
        for i in 0..ARM_DOF {
            t = t.then(&joint_pose(&DH[i], q[i]));
            links[i] = t;
        }
        let tcp = t.then(&tcp_in_link7());
        Kinematics { links, tcp }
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
