//! franka-sim (PyPI) in a network namespace this process creates: it binds
//! 0.0.0.0 with no host option, so it runs only where the namespace's
//! loopback is the one interface. Its FR3 model is built offline from the
//! URDF the package ships (host/tests/support/fr3_mjcf.py). The client side
//! reaches it from a thread that joins the namespace ([`in_namespace`]);
//! network namespaces are per thread in Linux, so the rest of the test
//! process stays where it was. Needs root, iproute2, and TARGET/venv-franka
//! (`cargo xtask setup` makes it).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[path = "netns.rs"]
mod netns;

#[allow(unused_imports)] // in_namespace: fci_sim.rs only
pub use netns::{in_namespace, one_at_a_time, Namespace};

/// TARGET/venv-franka (the test binary's target directory), or
/// `$MOCAS_FRANKA_SIM_VENV`.
pub fn venv() -> PathBuf {
    if let Some(p) = std::env::var_os("MOCAS_FRANKA_SIM_VENV") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("test binary path");
    // TARGET/PROFILE/deps/test-HASH
    let target = exe
        .parent()
        .and_then(Path::parent)
        .and_then(Path::parent)
        .expect("the test binary sits in TARGET/PROFILE/deps");
    let venv = target.join("venv-franka");
    assert!(
        venv.join("bin/run-franka-sim-server").exists(),
        "{} has no franka-sim: `cargo xtask setup` makes it (python3 -m venv, pip install franka-sim)",
        venv.display()
    );
    venv
}

/// Builds the offline FR3 MJCF into `dir`; returns its path.
pub fn build_mjcf(venv: &Path, dir: &Path) -> PathBuf {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/fr3_mjcf.py");
    let out = dir.join("fr3.xml");
    let status = Command::new(venv.join("bin/python"))
        .arg(&script)
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .expect("run fr3_mjcf.py");
    assert!(status.success(), "fr3_mjcf.py failed");
    out
}

/// A running franka-sim FR3 server in its own namespace.
pub struct FrankaSim {
    pub ns: Namespace,
    _turn: std::sync::MutexGuard<'static, ()>,
    child: Option<Child>,
    mjcf: PathBuf,
    pub log: PathBuf,
    _dir: tempfile::TempDir,
}

impl FrankaSim {
    /// Starts the server and waits (≤ 30 s) until it listens.
    pub fn start() -> FrankaSim {
        // One franka-sim at a time per test binary: MuJoCo at 1 kHz takes
        // most of a core, and two at once on a small machine fall far
        // behind real time.
        let turn = one_at_a_time();
        let venv = venv();
        let dir = tempfile::tempdir().unwrap();
        let mjcf = build_mjcf(&venv, dir.path());
        let ns = Namespace::create("fci");
        let log = dir.path().join("franka-sim.log");
        let mut sim = FrankaSim {
            ns,
            _turn: turn,
            child: None,
            mjcf,
            log,
            _dir: dir,
        };
        sim.serve();
        sim
    }

    /// Starts the server process (again, after [`FrankaSim::kill`]: a new
    /// server at the same address, as after a robot's restart) and waits
    /// (≤ 30 s) until it listens.
    pub fn serve(&mut self) {
        self.kill();
        let ready_before = self.log_text().matches(READY).count();
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .unwrap();
        let child = self
            .ns
            .command(venv().join("bin/run-franka-sim-server"))
            .arg("--no-gripper")
            .env("FR3_MJCF", &self.mjcf)
            .env("PYTHONUNBUFFERED", "1")
            .stdin(Stdio::null())
            .stdout(file.try_clone().unwrap())
            .stderr(file)
            .spawn()
            .expect("start franka-sim");
        self.child = Some(child);
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let text = self.log_text();
            if text.matches(READY).count() > ready_before {
                break;
            }
            assert!(Instant::now() < deadline, "franka-sim did not start:\n{text}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The server's output so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Kills the server (SIGKILL: as a crash or a pulled cable looks).
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Freezes (SIGSTOP) or thaws (SIGCONT) the server: a link that stalls.
    pub fn freeze(&self, frozen: bool) {
        if let Some(c) = &self.child {
            let signal = if frozen { libc::SIGSTOP } else { libc::SIGCONT };
            // SAFETY: a signal to our own child process.
            unsafe { libc::kill(c.id() as i32, signal) };
        }
    }
}

/// What the server logs once it listens.
const READY: &str = "Server ready for new client connection";

impl Drop for FrankaSim {
    fn drop(&mut self) {
        self.freeze(false);
        self.kill();
    }
}
