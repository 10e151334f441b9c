//! ROS 2 publishing, received by a second process through the same client,
//! inside a network namespace this test creates (loopback only, multicast
//! on), so no traffic reaches a real interface. Needs root and iproute2.
#![cfg(feature = "ros2")]

use std::process::{Command, Stdio};
use std::time::Duration;

struct Namespace(String);

impl Namespace {
    fn create() -> Namespace {
        let name = format!("mocas-ros2-{}", std::process::id());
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

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.0, program]);
        c
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.0]).status();
    }
}

#[test]
fn topics_reach_a_second_process() {
    let ns = Namespace::create();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ros2.toml");
    // Its own domain, on loopback.
    std::fs::write(
        &config,
        "[ros2]\ndomain_id = 47\nframe_id = \"moca_base\"\nnetworks = [\"127.0.0.1\"]\n",
    )
    .unwrap();
    let mocas = env!("CARGO_BIN_EXE_mocas");
    let mut publisher = ns
        .command(mocas)
        .args(["run", "--ros2", "--duration", "6", "--json", "--rate", "1", "--config"])
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    let out = ns
        .command(mocas)
        .args(["ros2-listen", "--duration", "4", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let _ = publisher.wait();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    println!("{report}");
    // The 1 kHz streams arrive as streams (best effort: a loaded machine
    // drops some; an idle one receives about 998 a second).
    assert!(report["wrench_rate_hz"].as_f64().unwrap() > 300.0, "{report}");
    assert!(report["forces_messages"].as_u64().unwrap() > 1000, "{report}");
    // The values follow the demo script: T1 pushed (−y force on the base).
    assert!(report["min_wrench_fy"].as_f64().unwrap() < -20.0, "{report}");
    assert!(report["max_taxel_force"].as_f64().unwrap() > 20.0, "{report}");
    assert_eq!(report["frame_id"], "moca_base");
    assert_eq!(report["layout_label"], "taxels:T1,T2,T3,T4,T5,T6,T7,T8,T9,T10,T11");
    // Diagnostics at 1 Hz, healthy.
    assert!(report["diagnostics_messages"].as_u64().unwrap() >= 2, "{report}");
    assert_eq!(report["diagnostic_message"], "ok");
}
