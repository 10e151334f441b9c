//! Recordings as a service manager stops them: SIGTERM and SIGHUP on
//! `mocas run --record` leave a complete file, checked by an independent
//! reader (Foxglove's `mcap` Python package, with CRC validation, from the
//! virtual environment `cargo xtask setup` makes in the target directory);
//! `kill -9` on `mocas record` loses at most the last second, counted after
//! `mocas record --recover`.
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const MOCAS: &str = env!("CARGO_BIN_EXE_mocas");

#[path = "support/python.rs"]
mod python;

fn python() -> PathBuf {
    python::mcap_python(MOCAS, "mcap")
}

/// The independent check: the file's contents as JSON, or the reader's
/// error.
fn check(file: &Path) -> Result<serde_json::Value, String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mcap_check.py");
    let out = Command::new(python()).arg(script).arg(file).output().unwrap();
    if out.status.success() {
        Ok(serde_json::from_slice(&out.stdout).unwrap())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "kill -{name}");
}

/// Waits until `file` holds at least `bytes` (the bridge is up and
/// recording), at most 20 s.
fn wait_for_data(file: &Path, bytes: u64) {
    let started = Instant::now();
    while std::fs::metadata(file).map(|m| m.len()).unwrap_or(0) < bytes {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "{} never grew",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

#[test]
fn sigterm_and_sighup_on_run_record_leave_a_complete_file() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["TERM", "HUP"] {
        let file = dir.path().join(format!("{name}.mcap"));
        let child = Command::new(MOCAS)
            .args(["run", "--json", "--rate", "10", "--record"])
            .arg(&file)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut child = Running(child);
        // A few chunks in.
        wait_for_data(&file, 60_000);
        std::thread::sleep(Duration::from_millis(700));
        let before = std::fs::metadata(&file).unwrap().len();
        let sent = Instant::now();
        signal(&child.0, name);
        let status = child.0.wait().unwrap();
        let took = sent.elapsed();
        let mut stderr = String::new();
        std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
        println!("SIG{name}: exit {status} after {took:?}");
        assert!(status.success(), "SIG{name}: {status}\n{stderr}");
        assert!(took < Duration::from_secs(3), "SIG{name}: {took:?} to stop");
        let report = check(&file).unwrap_or_else(|e| panic!("SIG{name}: not a valid MCAP file: {e}\n{stderr}"));
        println!("{report}");
        // Everything written, and the summary agrees with the messages.
        assert_eq!(report["messages"], report["statistics_messages"], "{report}");
        assert!(report["topics"]["/mocas/raw"].as_u64().unwrap() > 200, "{report}");
        assert!(report["topics"]["/mocas/control"].as_u64().unwrap() > 50, "{report}");
        assert_eq!(report["compression"], serde_json::json!(["zstd"]), "{report}");
        assert!(std::fs::metadata(&file).unwrap().len() >= before);
    }
}

#[test]
fn kill_9_on_record_loses_at_most_the_last_second() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("killed.mcap");
    let child = Command::new(MOCAS)
        .arg("record")
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = Running(child);
    wait_for_data(&file, 100_000);
    std::thread::sleep(Duration::from_millis(1300));
    let killed_at = now_ns();
    child.0.kill().unwrap();
    child.0.wait().unwrap();
    // Not a complete file: no summary, no end magic.
    assert!(check(&file).is_err());
    let out_file = dir.path().join("recovered.mcap");
    let out = Command::new(MOCAS)
        .args(["record", "--recover"])
        .arg(&file)
        .arg(&out_file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("lost: the unfinished chunk"), "{stderr}");
    assert!(stderr.contains("at most 500 ms"), "{stderr}");
    let report = check(&out_file).unwrap_or_else(|e| panic!("the recovered file is not valid: {e}"));
    println!("{report}");
    let last = report["log_time_last"].as_u64().unwrap();
    let lost_s = (killed_at as f64 - last as f64) / 1e9;
    println!("newest recovered message {lost_s:.3} s before the kill");
    assert!(lost_s < 1.0, "{lost_s} s lost: {report}");
    assert!(report["topics"]["/mocas/taxels"].as_u64().unwrap() > 500, "{report}");
    // Nothing in the middle is missing: the recorder numbers its messages.
    let (first, last_seq) = (
        report["sequence_first"].as_u64().unwrap(),
        report["sequence_last"].as_u64().unwrap(),
    );
    assert_eq!(first, 1);
    assert_eq!(last_seq, report["messages"].as_u64().unwrap(), "{report}");
}

#[test]
fn caps_on_the_command_line_rotate_into_valid_files() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("capped.mcap");
    let out = Command::new(MOCAS)
        .args(["record", "--duration", "2.6", "--max-duration", "1"])
        .arg(&base)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("capped_0.mcap"), "{stderr}");
    assert!(!base.exists());
    let mut total = 0;
    let mut n = 0;
    let mut health = 0;
    while dir.path().join(format!("capped_{n}.mcap")).exists() {
        let report = check(&dir.path().join(format!("capped_{n}.mcap"))).unwrap();
        // Every file carries the data; health is written once a second, so
        // a file shorter than that may hold none.
        let topics = report["topics"].as_object().unwrap();
        for topic in ["/mocas/raw", "/mocas/taxels", "/mocas/control", "/tf", "/mocas/cover"] {
            assert!(topics.contains_key(topic), "{topic} missing: {report}");
        }
        health += topics.get("/mocas/health").and_then(|v| v.as_u64()).unwrap_or(0);
        total += report["messages"].as_u64().unwrap();
        n += 1;
    }
    assert!(health >= 1, "no health message in any file");
    // 0–1 s, 1–2 s, 2–2.6 s, give or take where the board's start falls.
    assert!((2..=4).contains(&n), "{n} files");
    assert!(total > 1000, "{total}");
    // A cap out of range is a usage error naming the option and its range.
    let out = Command::new(MOCAS)
        .args(["record", "--max-size", "10k"])
        .arg(&base)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--max-size = 10k") && stderr.contains("64 KiB"),
        "{stderr}"
    );
}
