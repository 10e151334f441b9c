//! Where the bridge's data goes besides the controller: recordings.

pub mod monitor;
pub mod record;
#[cfg(feature = "ros2")]
pub mod ros2;
