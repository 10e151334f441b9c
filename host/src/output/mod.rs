//! Where the bridge's data goes besides the controller: logs, recordings,
//! the terminal view and ROS 2.

#[cfg(feature = "foxglove")]
pub mod foxglove;
pub mod log;
pub mod monitor;
pub mod record;
pub mod render;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod scene;
