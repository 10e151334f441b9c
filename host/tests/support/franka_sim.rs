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
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// A network namespace with loopback up; deleted on drop.
pub struct Namespace(pub String);

impl Namespace {
    pub fn create(tag: &str) -> Namespace {
        static N: AtomicU32 = AtomicU32::new(0);
        let name = format!(
            "mocas-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        );
        let ip = |args: &[&str]| {
            let out = Command::new("ip")
                .args(args)
                .output()
                .expect("iproute2's `ip` must be installed");
            assert!(
                out.status.success(),
                "ip {args:?}: {} (this test needs root)",
                String::from_utf8_lossy(&out.stderr)
            );
        };
        ip(&["netns", "add", &name]);
        let ns = Namespace(name.clone());
        ip(&["netns", "exec", &name, "ip", "link", "set", "lo", "up"]);
        ip(&["netns", "exec", &name, "ip", "link", "set", "lo", "multicast", "on"]);
        ip(&["netns", "exec", &name, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"]);
        ns
    }

    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.0]).arg(program);
        c
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.0]).status();
    }
}

/// Runs `f` on a new thread inside namespace `ns` and returns its result.
pub fn in_namespace<T: Send + 'static>(ns: &str, f: impl FnOnce() -> T + Send + 'static) -> std::thread::JoinHandle<T> {
    let path = format!("/var/run/netns/{ns}");
    std::thread::spawn(move || {
        let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        use std::os::fd::AsRawFd;
        // SAFETY: a valid fd; setns changes only this thread's namespace.
        let rc = unsafe { libc::setns(file.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(rc, 0, "setns {path}: {}", std::io::Error::last_os_error());
        f()
    })
}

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

/// One franka-sim at a time per test binary: MuJoCo at 1 kHz takes most of
/// a core, and two at once on a small machine fall far behind real time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A running franka-sim FR3 server in its own namespace.
pub struct FrankaSim {
    pub ns: Namespace,
    _turn: std::sync::MutexGuard<'static, ()>,
    child: Option<Child>,
    pub log: PathBuf,
    _dir: tempfile::TempDir,
}

impl FrankaSim {
    /// Starts the server and waits (≤ 30 s) until it listens.
    pub fn start() -> FrankaSim {
        // A test that failed while holding the turn poisons it; the next
        // may still run.
        let turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let venv = venv();
        let dir = tempfile::tempdir().unwrap();
        let mjcf = build_mjcf(&venv, dir.path());
        let ns = Namespace::create("fci");
        let log = dir.path().join("franka-sim.log");
        let file = std::fs::File::create(&log).unwrap();
        let child = ns
            .command(venv.join("bin/run-franka-sim-server"))
            .arg("--no-gripper")
            .env("FR3_MJCF", &mjcf)
            .env("PYTHONUNBUFFERED", "1")
            .stdin(Stdio::null())
            .stdout(file.try_clone().unwrap())
            .stderr(file)
            .spawn()
            .expect("start franka-sim");
        let sim = FrankaSim {
            ns,
            _turn: turn,
            child: Some(child),
            log,
            _dir: dir,
        };
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let text = std::fs::read_to_string(&sim.log).unwrap_or_default();
            if text.contains("Server ready for new client connection") {
                break;
            }
            assert!(Instant::now() < deadline, "franka-sim did not start:\n{text}");
            std::thread::sleep(Duration::from_millis(100));
        }
        sim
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
}

impl Drop for FrankaSim {
    fn drop(&mut self) {
        self.kill();
    }
}
