//! The arm's forward kinematics and the geometric Jacobian of its TCP.

use super::arm::ArmModel;
use super::arm::JointFrames;
use super::joint::each_joint;
use super::joint::{add, scale};
use super::spatial::Pose;
use super::{ArmJacobian, ArmVector, ARM_DOF};
use nalgebra::{Matrix3, Vector3};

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

/// Every joint frame and the TCP in the arm base frame.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Joint frames 1..7 in the base (each turns about its own z).
    pub links: [Pose; ARM_DOF],
    /// The TCP in the base.
    pub tcp: Pose,
}

impl Kinematics {
    /// Forward kinematics of `model` at `q`.
    pub fn new(model: &ArmModel, q: &ArmVector) -> Self {
        Kinematics::at(&JointFrames::new(model, q))
    }

    /// Forward kinematics at the configuration of `frames`.
    #[inline]
    pub fn at(frames: &JointFrames) -> Self {
        let mut links = [Pose::identity(); ARM_DOF];
        // The running frame: its axes (columns) and origin in the base.
        let mut r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut o = [0.0; 3];
        each_joint!(i in [0 1 2 3 4 5 6] {
            let f = &frames.x[i];
            let p = f.shape.p;
            // o += R p.
            o = add(o, add(scale(p[0], r[0]), add(scale(p[1], r[1]), scale(p[2], r[2]))));
            r = f.compose(&r);
            links[i] = pose(&r, o);
        });
        // The TCP: R · R_tcp and o + R p_tcp.
        let t = &frames.model.tcp;
        let (e, p) = (&t.rotation, &t.origin);
        let col = |j: usize| {
            add(
                scale(e[(0, j)], r[0]),
                add(scale(e[(1, j)], r[1]), scale(e[(2, j)], r[2])),
            )
        };
        let tcp_r = [col(0), col(1), col(2)];
        let tcp_o = add(o, add(scale(p.x, r[0]), add(scale(p.y, r[1]), scale(p.z, r[2]))));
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
    use crate::model::spatial::rot_z;

    #[test]
    fn forward_kinematics_is_the_product_of_the_joint_poses() {
        for model in [ArmModel::panda(), ArmModel::fr3()] {
            let q = ArmVector::from_column_slice(&[0.3, -1.1, 2.0, -2.2, -0.7, 1.9, -2.5]);
            let k = Kinematics::new(&model, &q);
            let mut t = Pose::identity();
            for i in 0..ARM_DOF {
                let s = &model.shapes[i];
                let fixed = Pose {
                    rotation: s.rotation(),
                    origin: Vector3::from(s.p),
                };
                let turn = Pose {
                    rotation: rot_z(q[i]),
                    origin: Vector3::zeros(),
                };
                t = t.then(&fixed).then(&turn);
                assert!((k.links[i].rotation - t.rotation).abs().max() < 1e-14);
                assert!((k.links[i].origin - t.origin).abs().max() < 1e-14);
            }
            let tcp = t.then(model.tcp_in_link7());
            assert!((k.tcp.rotation - tcp.rotation).abs().max() < 1e-14);
            assert!((k.tcp.origin - tcp.origin).abs().max() < 1e-14);
        }
    }
}
