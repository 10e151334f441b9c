//! `mocas` as a service manager runs it: signals are honoured within a
//! bounded time, bad arguments and unusable ports are reported plainly,
//! and `--json` keeps stdout to JSON.
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `mocas` with no configuration from the machine it runs on.
fn mocas(home: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mocas"));
    c.env("XDG_CONFIG_HOME", home)
        .env("HOME", home)
        .env_remove("MOCAS_CONFIG")
        .env_remove("MOCAS_LOG");
    c
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([format!("-{name}"), child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{name}");
}

/// Waits for the child's exit, at most `limit`.
fn wait(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let until = Instant::now() + limit;
    while Instant::now() < until {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    None
}

/// Starts `run --json --rate 1000` and returns once its output flows.
fn running(home: &Path) -> Child {
    let mut child = mocas(home)
        .args(["run", "--json", "--rate", "1000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("a first line").unwrap();
    assert!(first.starts_with('{'), "{first}");
    // Keep draining so the pipe never blocks the process.
    std::thread::spawn(move || for _ in lines {});
    child
}

#[test]
fn every_stop_signal_ends_a_busy_run_cleanly_and_promptly() {
    let home = tempfile::tempdir().unwrap();
    let mut signals = vec!["INT"; 8];
    signals.extend(["TERM", "HUP"]);
    for name in signals {
        let mut child = running(home.path());
        // Let the output loop run at full rate for a moment.
        std::thread::sleep(Duration::from_millis(300));
        signal(&child, name);
        let status = wait(&mut child, Duration::from_secs(10)).unwrap_or_else(|| panic!("SIG{name} was not honoured"));
        assert!(status.success(), "SIG{name}: {status}");
    }
}

fn stderr_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn durations_are_checked_with_a_clear_message() {
    let home = tempfile::tempdir().unwrap();
    for (args, value) in [
        (vec!["run", "--duration", "-1"], "-1"),
        (vec!["record", "x.mcap", "--duration", "1e20"], "1e20"),
        (vec!["run", "--duration", "nan"], "nan"),
        (vec!["run", "--rate", "0"], "0"),
    ] {
        let out = mocas(home.path()).args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = stderr_of(&out);
        assert!(
            err.contains(value) && err.contains("range") || err.contains("not a number"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
}

#[test]
fn a_port_that_cannot_be_opened_is_reported_and_fails_the_run() {
    let home = tempfile::tempdir().unwrap();
    let started = Instant::now();
    let out = mocas(home.path())
        .args(["run", "--json", "--port", "/dev/mocas-no-such-port", "--duration", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert!(err.contains("cannot open /dev/mocas-no-such-port"), "{err}");
    assert!(err.contains("never connected"), "{err}");
    assert!(err.contains("mocas devices"), "{err}");
    // Piped stderr carries no colour codes.
    assert!(!err.contains('\u{1b}'), "{err:?}");
    assert!(started.elapsed() < Duration::from_secs(20));

    let out = mocas(home.path())
        .args(["info", "--port", "/dev/mocas-no-such-port"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert!(err.contains("cannot open /dev/mocas-no-such-port"), "{err}");
}

#[test]
fn config_shows_each_key_with_its_file() {
    let home = tempfile::tempdir().unwrap();
    let user = home.path().join("mocas");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("config.toml"), "[controller]\nrate_hz = 500\n").unwrap();
    let named = home.path().join("named.toml");
    std::fs::write(&named, "[link]\nbaud = 115200\n").unwrap();
    let out = mocas(home.path())
        .env("MOCAS_CONFIG", &named)
        .arg("config")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr_of(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&format!("rate_hz = 500  # {}", user.join("config.toml").display())),
        "{text}"
    );
    assert!(
        text.contains(&format!("baud = 115200  # {}", named.display())),
        "{text}"
    );
    assert!(text.contains("staleness_ms = 20.0  # built-in"), "{text}");

    // A bad value in the user's file stops `run` and names that file.
    std::fs::write(user.join("config.toml"), "[controller]\nrate_hz = 1e-300\n").unwrap();
    let out = mocas(home.path()).args(["run", "--duration", "1"]).output().unwrap();
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert!(
        err.contains("config.toml: controller.rate_hz: 1e-300 is out of range"),
        "{err}"
    );
}

#[test]
fn completions_and_man_page_come_from_the_arguments() {
    let home = tempfile::tempdir().unwrap();
    for shell in ["bash", "zsh", "fish"] {
        let out = mocas(home.path()).args(["completions", shell]).output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("mocas") && text.contains("rebaseline"), "{shell}");
    }
    let out = mocas(home.path()).arg("man").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with(".ie") || text.contains(".TH mocas"),
        "{}",
        &text[..text.len().min(200)]
    );
}

#[test]
fn calibrate_json_is_one_document_and_bounds_hold() {
    let home = tempfile::tempdir().unwrap();
    let dir = home.path();
    let rig = dir.join("rig.csv");
    let out = mocas(dir)
        .args(["calibrate", "example", "--trials", "4294967295", "--out"])
        .arg(&rig)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(stderr_of(&out).contains("4294967295"), "{}", stderr_of(&out));
    let out = mocas(dir)
        .args(["calibrate", "example", "--out"])
        .arg(&rig)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr_of(&out));
    let out = mocas(dir)
        .arg("calibrate")
        .arg(&rig)
        .arg("--json")
        .arg("--out")
        .arg(dir.join("c.toml"))
        .arg("--plot")
        .arg(dir.join("c.png"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr_of(&out));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON document");
    assert_eq!(doc.as_array().map(Vec::len), Some(11));

    // Counts that fall as force grows give no calibration, not a negative gain.
    std::fs::write(&rig, "trial,taxel,force_n,counts\n1,3,0,80\n1,3,50,40\n1,3,100,0\n").unwrap();
    let out = mocas(dir)
        .arg("calibrate")
        .arg(&rig)
        .arg("--out")
        .arg(dir.join("d.toml"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        stderr_of(&out).contains("T3: the counts do not grow"),
        "{}",
        stderr_of(&out)
    );
    assert!(!dir.join("d.toml").exists());

    // Finite but huge counts are refused by line, not fitted into NaN.
    std::fs::write(&rig, "trial,taxel,force_n,counts\n1,3,0,0\n1,3,50,1e300\n").unwrap();
    let out = mocas(dir).arg("calibrate").arg(&rig).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr_of(&out).contains("rig.csv:3: counts"), "{}", stderr_of(&out));
}
