//! Mirrors of the standard ROS 2 messages the bridge publishes and the
//! listener reads, field for field in the order of their definitions, so
//! that their CDR encoding (serde, through `ros2-client`) is the ROS one.
//! The definitions, with each field's meaning:
//!
//! - `builtin_interfaces/Time`: <https://github.com/ros2/rcl_interfaces/blob/rolling/builtin_interfaces/msg/Time.msg>
//! - `std_msgs/Header`, `MultiArrayDimension`, `MultiArrayLayout`, `Float32MultiArray`:
//!   <https://github.com/ros2/common_interfaces/tree/rolling/std_msgs/msg>
//! - `geometry_msgs/Vector3`, `Quaternion`, `Wrench`, `WrenchStamped`, `Transform`, `TransformStamped`:
//!   <https://github.com/ros2/common_interfaces/tree/rolling/geometry_msgs/msg>
//! - `diagnostic_msgs/KeyValue`, `DiagnosticStatus`, `DiagnosticArray`:
//!   <https://github.com/ros2/common_interfaces/tree/rolling/diagnostic_msgs/msg>
//! - `sensor_msgs/JointState`: <https://github.com/ros2/common_interfaces/blob/rolling/sensor_msgs/msg/JointState.msg>
//! - `tf2_msgs/TFMessage`: <https://github.com/ros2/geometry2/blob/rolling/tf2_msgs/msg/TFMessage.msg>
//!
//! Each type is named as its message; units are the messages' own (SI:
//! N, N·m, m, rad).
#![allow(missing_docs)]

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N·m.
    pub torque: Vector3,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    pub header: Header,
    pub wrench: Wrench,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    pub dim: Vec<MultiArrayDimension>,
    pub data_offset: u32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Float32MultiArray {
    pub layout: MultiArrayLayout,
    pub data: Vec<f32>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// 0 OK, 1 WARN, 2 ERROR, 3 STALE.
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Header: stamp and parent frame.
    pub header: Header,
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    /// Positions, rad.
    pub position: Vec<f64>,
    /// Velocities, rad/s (empty: not reported).
    pub velocity: Vec<f64>,
    /// Efforts, N·m (empty: not reported).
    pub effort: Vec<f64>,
}
