//! The Pythons of the virtual environments `cargo xtask setup` makes in the
//! target directory, for the tests whose checks are independent readers
//! written in Python (host/tests/mcap_check.py, mcap_validate.py) and for
//! the tests against stock ROS 2 (rclpy, host/tests/support/rclpy_*.py).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// `$MOCAS_MCAP_PYTHON`, else TARGET/venv/bin/python, the target directory
/// being the one `mocas` (the test's `CARGO_BIN_EXE_mocas`) was built in;
/// `packages` names what the test needs installed there, for the message
/// when it is missing.
pub fn mcap_python(mocas: &str, packages: &str) -> PathBuf {
    venv_python(mocas, "MOCAS_MCAP_PYTHON", "venv", packages)
}

/// `$MOCAS_ROS2_PYTHON`, else TARGET/venv-ros2/bin/python: ROS 2 Jazzy's
/// rclpy on rmw_fastrtps_cpp, from PyPI.
pub fn ros2_python(mocas: &str) -> PathBuf {
    venv_python(
        mocas,
        "MOCAS_ROS2_PYTHON",
        "venv-ros2",
        "ros-jazzy-rclpy[fastrtps] and the message wheels",
    )
}

/// `$VAR`, else TARGET/VENV/bin/python.
fn venv_python(mocas: &str, var: &str, venv: &str, packages: &str) -> PathBuf {
    if let Some(p) = std::env::var_os(var) {
        return PathBuf::from(p);
    }
    let target = Path::new(mocas)
        .parent()
        .and_then(Path::parent)
        .expect("the binary sits in TARGET/PROFILE/");
    let p = target.join(venv).join("bin/python");
    assert!(
        p.exists(),
        "{} is missing: `cargo xtask setup` makes it (python3 -m venv, pip install {packages})",
        p.display()
    );
    p
}
