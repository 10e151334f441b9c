//! Small rigid-body helpers (Featherstone's spatial notation, motion
//! vectors `[angular; linear]`).

use nalgebra::{Matrix3, Matrix6, Rotation3, Vector3};

/// Skew-symmetric matrix of `v`: `skew(v) · w = v × w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// A child frame in its parent: `rotation` turns child coordinates into
/// parent ones, `origin` is the child origin in parent coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Child → parent rotation.
    pub rotation: Matrix3<f64>,
    /// Child origin in the parent.
    pub origin: Vector3<f64>,
}

impl Pose {
    /// The identity.
    pub fn identity() -> Self {
        Pose {
            rotation: Matrix3::identity(),
            origin: Vector3::zeros(),
        }
    }

    /// `self · child`.
    #[inline]
    pub fn then(&self, child: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * child.rotation,
            origin: self.origin + self.rotation * child.origin,
        }
    }

    /// A point of the child frame in the parent.
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.origin + self.rotation * p
    }

    /// The Plücker transform of motion vectors from parent to child
    /// coordinates: `[E 0; −E[r]× E]` with `E = rotationᵀ`, `r = origin`.
    pub fn motion_to_child(&self) -> Matrix6<f64> {
        let e = self.rotation.transpose();
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&e);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&e);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-e * skew(&self.origin)));
        x
    }
}

/// Rotation about x.
pub fn rot_x(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix()
}

/// Rotation about z.
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// URDF's roll-pitch-yaw: `Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn rpy(rpy: &[f64; 3]) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

/// Spatial inertia about the frame origin of a body with `mass`, centre of
/// mass `c` and inertia `ic` about the centre of mass.
pub fn spatial_inertia(mass: f64, c: &Vector3<f64>, ic: &Matrix3<f64>) -> Matrix6<f64> {
    let cx = skew(c);
    let mut i = Matrix6::zeros();
    i.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(ic + mass * cx * cx.transpose()));
    i.fixed_view_mut::<3, 3>(0, 3).copy_from(&(mass * cx));
    i.fixed_view_mut::<3, 3>(3, 0).copy_from(&(mass * cx.transpose()));
    i.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Matrix3::identity() * mass));
    i
}
