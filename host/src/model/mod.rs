//! The MOCA robot: a Franka arm (Panda or FR3) on a 3-DoF omnidirectional
//! base.
//!
//! - [`urdf`]: the arm's model read from its description (URDF);
//! - [`arm`]: that model as the loop uses it, its end effector, and the
//!   shipped descriptions of both arms (`host/robots/`);
//! - [`base`]: the SUMMIT-XL STEEL base's driver limits;
//! - [`panda`]: what the descriptions do not hold (the ready pose, the
//!   torque rate limit);
//! - [`kinematics`]: forward kinematics and the geometric Jacobian;
//! - [`dynamics`]: mass matrix (CRBA) and inverse dynamics (RNEA);
//! - [`whole_body`]: the 10-DoF model the controllers use: base virtual
//!   mass, the arm, and the 6×10 whole-body Jacobian.

pub mod arm;
pub mod base;
pub mod dynamics;
pub mod joint;
pub mod kinematics;
pub mod panda;
pub mod spatial;
pub mod urdf;
pub mod whole_body;

/// Arm joints.
pub const ARM_DOF: usize = 7;
/// Base degrees of freedom (x, y, yaw).
pub const BASE_DOF: usize = 3;
/// Whole-body degrees of freedom.
pub const DOF: usize = ARM_DOF + BASE_DOF;

/// 7-vectors.
pub type ArmVector = nalgebra::SVector<f64, ARM_DOF>;
/// 7×7 matrices.
pub type ArmMatrix = nalgebra::SMatrix<f64, ARM_DOF, ARM_DOF>;
/// 6×7 arm Jacobians (linear rows first).
pub type ArmJacobian = nalgebra::SMatrix<f64, 6, ARM_DOF>;
