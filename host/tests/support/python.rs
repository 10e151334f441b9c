//! The Python of the virtual environment `cargo xtask setup` makes in the
//! target directory, for the tests whose checks are independent readers
//! written in Python (host/tests/mcap_check.py, mcap_validate.py).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// `$MOCAS_MCAP_PYTHON`, else TARGET/venv/bin/python, the target directory
/// being the one `mocas` (the test's `CARGO_BIN_EXE_mocas`) was built in;
/// `packages` names what the test needs installed there, for the message
/// when it is missing.
pub fn mcap_python(mocas: &str, packages: &str) -> PathBuf {
    if let Some(p) = std::env::var_os("MOCAS_MCAP_PYTHON") {
        return PathBuf::from(p);
    }
    let target = Path::new(mocas)
        .parent()
        .and_then(Path::parent)
        .expect("the binary sits in TARGET/PROFILE/");
    let p = target.join("venv/bin/python");
    assert!(
        p.exists(),
        "{} is missing: `cargo xtask setup` makes it (python3 -m venv, pip install {packages})",
        p.display()
    );
    p
}
