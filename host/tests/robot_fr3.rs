//! `mocas drive` with the FR3 over FCI v10 against franka-sim and the base
//! over ROS 2 against a base double, all in one network namespace this test
//! makes (host/tests/support/franka_sim.rs): loopback only, nothing on a
//! real interface. franka-sim falls behind real time on a loaded machine, so
//! the figures asked for are loose. Needs root, iproute2 and
//! TARGET/venv-franka (`cargo xtask setup`).
//!
//! `robot_report` (ignored; `cargo xtask robot-report` runs it) is the
//! 10 s scripted run whose last line is the report's JSON object.
#![cfg(feature = "ros2")]

#[path = "support/franka_sim.rs"]
mod franka_sim;

#[path = "support/base_double.rs"]
mod base_double;

use base_double::{max_decel, speed, write_config, DoubleSpec, Drive, Received};
use franka_sim::FrankaSim;
use std::time::Duration;

/// The base double (host/tests/support/base_double.rs): runs only when a
/// test re-runs this binary as it.
#[test]
fn base_double_process() {
    base_double::serve_if_asked();
}

struct Run {
    twists: Vec<Received>,
    lines: Vec<serde_json::Value>,
    fci: Option<serde_json::Value>,
    status: std::process::ExitStatus,
    stderr: String,
    sim_log: String,
}

/// franka-sim, the double and `mocas drive --robot` (FR3 at 127.0.0.1) in
/// one namespace for `drive_s`; `kill_arm_at` kills franka-sim then (s
/// after the drive started). `rate` is the drive's JSON lines per second.
fn run(tag: &str, robot: &str, drive_s: f64, kill_arm_at: Option<f64>, rate: u32) -> Run {
    let mut sim = FrankaSim::start();
    let dir = tempfile::tempdir().unwrap();
    let domain = 120 + (std::process::id() % 80) as u16 + tag.len() as u16;
    let config = write_config(dir.path(), domain);
    let robot_toml = dir.path().join("robot.toml");
    std::fs::write(&robot_toml, robot).unwrap();
    let spec = DoubleSpec {
        config: config.clone(),
        stamped: true,
        duration_s: drive_s + 4.0,
        odometry_for_s: f64::INFINITY,
        out: dir.path().join("twists.jsonl"),
        enable_at_s: None,
    };
    let mut double = spec.spawn(sim.ns.command(std::env::current_exe().unwrap()));
    std::thread::sleep(Duration::from_millis(300));
    let args: Vec<String> = [
        "--enable",
        "--json",
        "--rate",
        &rate.to_string(),
        "--duration",
        &format!("{drive_s}"),
    ]
    .map(String::from)
    .into();
    let drive = Drive::spawn(sim.ns.command(env!("CARGO_BIN_EXE_mocas")), &args, &config, &robot_toml);
    let mut killed = false;
    let end = drive.wait(
        Duration::from_secs_f64(drive_s + 15.0),
        Duration::from_millis(20),
        &mut double,
        |elapsed| {
            if let Some(at) = kill_arm_at {
                if !killed && elapsed.as_secs_f64() >= at {
                    sim.kill();
                    killed = true;
                }
            }
        },
    );
    let _ = double.wait();
    let mut lines = end.lines();
    let fci = lines
        .iter()
        .position(|l| l.get("fci").is_some())
        .map(|i| lines.remove(i)["fci"].clone());
    Run {
        twists: spec.twists(),
        lines,
        fci,
        status: end.status,
        stderr: end.stderr,
        sim_log: sim.log_text(),
    }
}

fn robot_toml(push: &str, extra: &str) -> String {
    format!(
        "[arm]\naddress = \"127.0.0.1\"\nprotocol = \"fr3\"\n[base]\nstamped = true\n\
         [controller]\nlaw = \"follow-me\"\n[simulation]\n{extra}\n[simulation.push]\n{push}\n"
    )
}

fn safety_of(l: &serde_json::Value) -> (String, String) {
    (
        l["safety"]["state"].as_str().unwrap_or("").to_string(),
        l["safety"]["cause"].as_str().unwrap_or("").to_string(),
    )
}

#[test]
fn fr3_push_moves_the_base_away_with_the_arm_on_fci() {
    let robot = robot_toml("taxel = 1\nforce_n = 40.0\nduring_s = [2.0, 4.0]", "");
    let r = run("push", &robot, 6.0, None, 50);
    assert!(r.status.success(), "{}\n{}", r.stderr, r.sim_log);
    let fci = r.fci.as_ref().unwrap_or_else(|| panic!("no FCI summary: {}", r.stderr));
    let cycles = fci["cycles"].as_u64().unwrap();
    println!("FCI: {fci}");
    // 6 s at 1 kHz is 6000; franka-sim under load runs slower.
    assert!(cycles > 2000, "{cycles} FCI cycles");
    // The robot loop ran on the arm's clock: its cycle count is the FCI's
    // (give or take the periods after the last line).
    let loop_cycles = r.lines.iter().filter_map(|l| l["cycles"].as_u64()).max().unwrap();
    assert!(
        loop_cycles + 200 >= cycles && loop_cycles <= cycles + 2000,
        "{loop_cycles} vs {cycles}"
    );
    // The arm state is franka-sim's FR3 (its start pose has q4 = −1.57, the
    // simulated Panda's −2.356) and the torques are computed from it.
    let q4: Vec<f64> = r.lines.iter().map(|l| l["q"][3].as_f64().unwrap()).collect();
    assert!(q4.iter().any(|q| (q + 1.57).abs() < 0.05), "{q4:?}");
    assert!(q4.iter().all(|q| (q + 2.356).abs() > 0.3), "{q4:?}");
    // T1 is on the base's left (+y): pushed, the base yields to −y.
    let t = &r.twists;
    assert!(t.len() > 100, "{} twists; {}", t.len(), r.stderr);
    let min_vy = t.iter().map(|r| r.v[1]).fold(f64::INFINITY, f64::min);
    println!("{} twists, vy down to {min_vy:.3} m/s", t.len());
    assert!(min_vy < -0.05, "the base did not yield: {min_vy}");
    assert!(r.lines.iter().any(|l| safety_of(l).0 == "active"), "{}", r.stderr);
    // Released at 4 s: the last twists are zeros.
    assert!(t.iter().rev().take(10).all(|r| r.v == [0.0; 3]));
}

#[test]
fn killing_the_arm_server_stops_the_base() {
    // Pushed from 1.5 s (board time) on; franka-sim killed 4.0 s after the
    // drive started.
    let robot = robot_toml("taxel = 1\nforce_n = 60.0\nduring_s = [1.5, 20.0]", "");
    let r = run("kill", &robot, 7.0, Some(4.0), 50);
    // The drive ends with the arm's fault as its error, after its clean stop.
    assert!(!r.status.success(), "a lost arm must fail the drive: {}", r.stderr);
    assert!(r.stderr.contains("ConnectionLost"), "{}", r.stderr);
    assert!(r.lines.iter().any(|l| safety_of(l).0 == "done"), "{}", r.stderr);
    let lost = r
        .lines
        .iter()
        .any(|l| safety_of(l) == ("stopped".to_string(), "arm_lost".to_string()));
    assert!(
        lost,
        "no arm_lost: {:?}\n{}",
        r.lines.iter().map(safety_of).collect::<Vec<_>>(),
        r.stderr
    );
    let t = &r.twists;
    let peak = t.iter().map(speed).fold(0.0, f64::max);
    let decel = max_decel(t);
    println!("peak {peak:.3} m/s, largest deceleration {decel:.3} m/s²");
    assert!(peak > 0.05, "the base never moved: {peak}");
    assert!(decel <= 3.0 * 1.05, "{decel}");
    // Stopped for good while still pushed: the last twists are zeros.
    assert!(
        t.iter().rev().take(10).all(|r| r.v == [0.0; 3]),
        "{:?}",
        &t[t.len().saturating_sub(10)..]
    );
}

/// `cargo xtask robot-report`: 10 s of the FR3 on franka-sim and the base
/// double with a scripted push on taxel 1 (+y, 40 N from 3 s to 8 s), the
/// board frozen from 5.0 s to 5.8 s (stale tactile data: the ramp stop),
/// then released. Prints, as its last line after `ROBOT_REPORT `, the
/// report's JSON object.
#[test]
#[ignore = "the 10 s report run; `cargo xtask robot-report`"]
fn robot_report() {
    let robot = robot_toml(
        "taxel = 1\nforce_n = 40.0\nduring_s = [3.0, 8.0]",
        "tactile_pause_s = [5.0, 5.8]",
    );
    let r = run("report", &robot, 10.0, None, 500);
    assert!(r.status.success(), "{}\n{}", r.stderr, r.sim_log);
    let fci = r.fci.clone().unwrap_or_else(|| panic!("no FCI summary: {}", r.stderr));
    let t = &r.twists;
    let span = t.last().map_or(0.0, |l| l.t) - t.first().map_or(0.0, |f| f.t);
    let twist_rate_hz = if span > 0.0 { (t.len() - 1) as f64 / span } else { 0.0 };
    let configured = mocas_host::robot::control::BaseLimits::default().max_deceleration[0];
    let min_vy = t.iter().map(|r| r.v[1]).fold(f64::INFINITY, f64::min);
    let final_y = r
        .lines
        .iter()
        .rev()
        .find_map(|l| l["base_pose"][1].as_f64())
        .unwrap_or(0.0);
    // Away from a push on the +y side is −y: the twist and the odometry
    // both say so.
    let push_moved_base_away = min_vy < -0.05 && final_y < -0.05;
    // From the first line with the taxel's planar force ≥ 5 N to the first
    // line after it whose twist differs from the twist then (the drive's
    // lines at 500 Hz: 2 ms resolution).
    let force = |l: &serde_json::Value| {
        let fx = l["wrench"][0].as_f64().unwrap_or(0.0);
        let fy = l["wrench"][1].as_f64().unwrap_or(0.0);
        fx.hypot(fy)
    };
    // The crossing: below 5 N, then at or above it. The push starts at 3 s
    // so that start-up (odometry and tactile data fresh for 0.5 s) is over:
    // the safety state then is in the report.
    let contact = (1..r.lines.len()).find(|&i| force(&r.lines[i - 1]) < 5.0 && force(&r.lines[i]) >= 5.0);
    let contact_safety = contact.map(|i| safety_of(&r.lines[i]).0);
    let contact_t_s = contact.and_then(|i| r.lines[i]["t_s"].as_f64());
    let contact_to_twist_ms = contact.and_then(|i| {
        let t0 = r.lines[i]["t_s"].as_f64()?;
        let twist0 = r.lines[i]["twist"].clone();
        r.lines[i..]
            .iter()
            .find(|l| l["twist"] != twist0)
            .and_then(|l| l["t_s"].as_f64())
            .map(|t1| ((t1 - t0) * 1000.0).max(0.0))
    });
    let report = serde_json::json!({
        "fci_cycles": fci["cycles"],
        "fci_success_rate": fci["success_rate_mean"],
        "fci_success_rate_min": fci["success_rate_min"],
        "loop_period_p50_us": fci["period_p50_us"],
        "loop_period_p99_us": fci["period_p99_us"],
        "loop_period_max_us": fci["period_max_us"],
        "twist_rate_hz": (twist_rate_hz * 10.0).round() / 10.0,
        "twists": t.len(),
        "stop_decel_max_mps2": (max_decel(t) * 1000.0).round() / 1000.0,
        "configured_decel_mps2": configured,
        "push_moved_base_away": push_moved_base_away,
        "min_vy_mps": (min_vy * 1000.0).round() / 1000.0,
        "final_base_y_m": (final_y * 1000.0).round() / 1000.0,
        "contact_to_twist_ms": contact_to_twist_ms.map(|ms| (ms * 10.0).round() / 10.0),
        "contact_t_s": contact_t_s,
        "contact_safety": contact_safety,
        "ramp_stop_seen": r.lines.iter().any(|l| safety_of(l) == ("stopped".into(), "tactile_stale".into())),
        "realtime": fci["realtime"],
    });
    println!("ROBOT_REPORT {report}");
}
