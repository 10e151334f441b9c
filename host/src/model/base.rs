//! The base: a Robotnik SUMMIT-XL STEEL, and the limits its driver
//! accepts. The one place for them: [`crate::robot::control::BaseLimits`]
//! and the admittances' defaults take them from here.
//!
//! Source: Robotnik's controller configuration for the SUMMIT-XL STEEL,
//! RobotnikAutomation/robotnik_simulation,
//! common/robotnik_simulation_robots/rbsummit_steel/control/rbsummit_steel_ros2_control.yaml
//! (`robotnik_base_control.base`: linear x and y velocity ±1.0 m/s,
//! acceleration max 1.5 / min −3.0 m/s²; angular z velocity ±1.5 rad/s,
//! acceleration ±7.5 rad/s²).

use super::BASE_DOF;

/// Velocity limits, |vx|, |vy| (m/s) and |wz| (rad/s).
pub const MAX_VELOCITY: [f64; BASE_DOF] = [1.0, 1.0, 1.5];
/// Acceleration limits speeding up: m/s², m/s², rad/s².
pub const MAX_ACCELERATION: [f64; BASE_DOF] = [1.5, 1.5, 7.5];
/// Acceleration limits slowing down (the file's minimum, −3.0 m/s², and
/// the same ±7.5 rad/s² in yaw): m/s², m/s², rad/s².
pub const MAX_DECELERATION: [f64; BASE_DOF] = [3.0, 3.0, 7.5];
