//! Isolation for tests that start DDS participants or robot servers: a
//! network namespace of the test's own (loopback up, multicast on and
//! routed over loopback), so no traffic reaches a real interface, and a
//! lock so such tests of one binary run one at a time. Needs root and
//! iproute2. Included with `#[path]` by the tests that need it.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};

/// A network namespace; deleted on drop.
pub struct Namespace(pub String);

/// Runs `ip ARGS`, failing the test with what `ip` said.
fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("iproute2's `ip` must be installed");
    assert!(
        out.status.success(),
        "ip {args:?}: {} (this test needs root)",
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Namespace {
    /// A new namespace named after this process, `tag` and a counter,
    /// with loopback up and multicast (DDS discovery) on it.
    pub fn create(tag: &str) -> Namespace {
        static N: AtomicU32 = AtomicU32::new(0);
        let name = format!(
            "mocas-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        );
        ip(&["netns", "add", &name]);
        let ns = Namespace(name);
        ns.ip(&["link", "set", "lo", "up"]);
        ns.ip(&["link", "set", "lo", "multicast", "on"]);
        ns.ip(&["route", "add", "224.0.0.0/4", "dev", "lo"]);
        ns
    }

    /// Runs `ip ARGS` inside the namespace.
    pub fn ip(&self, args: &[&str]) {
        let mut full = vec!["netns", "exec", &self.0, "ip"];
        full.extend_from_slice(args);
        ip(&full);
    }

    /// `program` to be run inside the namespace.
    pub fn command(&self, program: impl AsRef<OsStr>) -> Command {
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

/// Runs `f` on a new thread inside namespace `ns` and returns its handle.
/// Network namespaces are per thread in Linux, so the rest of the test
/// process stays where it was.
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

/// Holds the test binary's one turn: the tests that take it run one at a
/// time (each starts real-time or 1 kHz processes that must not share the
/// two cores with another test's). A failed test does not poison it.
pub fn one_at_a_time() -> MutexGuard<'static, ()> {
    static TURN: Mutex<()> = Mutex::new(());
    TURN.lock().unwrap_or_else(|e| e.into_inner())
}
