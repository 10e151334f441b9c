//! `mocas drive` against a base double: a second process (this test
//! binary, re-run as the double) in a network namespace the test makes
//! (loopback only, multicast on), so no traffic reaches a real interface.
//! The double subscribes to the twist and publishes the odometry of a
//! kinematic base. Needs root and iproute2.
#![cfg(feature = "ros2")]

use mocas_host::output::ros2::Time;
use mocas_host::robot::ros2::{base_qos, name, Odometry, SetBoolRequest, SetBoolResponse, Twist, TwistStamped};
use ros2_client::MessageTypeName;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

struct Namespace(String);

impl Namespace {
    fn create(tag: &str) -> Namespace {
        let name = format!("mocas-base-{tag}-{}", std::process::id());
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

    fn command(&self, program: &Path) -> Command {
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

/// One twist as the double received it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct Received {
    /// Received, s after the double started.
    t: f64,
    /// The header stamp (TwistStamped), s since the Unix epoch.
    stamp: Option<f64>,
    /// vx, vy, wz.
    v: [f64; 3],
}

fn seconds(t: &Time) -> f64 {
    t.sec as f64 + t.nanosec as f64 * 1e-9
}

/// The double itself: runs only when the test re-runs this binary with
/// MOCAS_BASE_DOUBLE set (`config;stamped;duration_s;odometry_for_s;out;enable_at_s`,
/// the last negative for never: then it calls the drive's enable service).
#[test]
fn base_double_process() {
    let Ok(spec) = std::env::var("MOCAS_BASE_DOUBLE") else {
        return;
    };
    let parts: Vec<&str> = spec.split(';').collect();
    let config = mocas_host::config::Config::load(Path::new(parts[0])).unwrap().ros2;
    let stamped = parts[1] == "stamped";
    let duration: f64 = parts[2].parse().unwrap();
    let odometry_for: f64 = parts[3].parse().unwrap();
    let out = parts[4].to_string();
    let enable_at: f64 = parts[5].parse().unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async move {
        let (_context, mut node) = mocas_host::output::ros2::node(&config, "_base_double").unwrap();
        let spinner = node.spinner().unwrap();
        tokio::spawn(spinner.spin());
        let defaults = mocas_host::robot::ros2::Ros2BaseConfig::default();
        let twist_topic = node
            .create_topic(
                &name(&defaults.twist_topic, "/").unwrap(),
                MessageTypeName::new("geometry_msgs", if stamped { "TwistStamped" } else { "Twist" }),
                &base_qos(),
            )
            .unwrap();
        let odom_topic = node
            .create_topic(
                &name(&defaults.odometry_topic, "/").unwrap(),
                MessageTypeName::new("nav_msgs", "Odometry"),
                &base_qos(),
            )
            .unwrap();
        let odom = node.create_publisher::<Odometry>(&odom_topic, None).unwrap();
        let plain = (!stamped).then(|| node.create_subscription::<Twist>(&twist_topic, None).unwrap());
        let timed = stamped.then(|| node.create_subscription::<TwistStamped>(&twist_topic, None).unwrap());
        let client = node
            .create_client::<SetBoolRequest, SetBoolResponse>(
                ros2_client::ServiceMapping::Enhanced,
                &name("enable", "/mocas").unwrap(),
                &ros2_client::ServiceTypeName::new("std_srvs", "SetBool"),
                ros2_client::QosProfile::publisher_default(),
                ros2_client::QosProfile::publisher_default(),
            )
            .unwrap();
        let enable_call = async {
            if enable_at < 0.0 {
                return std::future::pending().await;
            }
            tokio::time::sleep(Duration::from_secs_f64(enable_at)).await;
            let t = Instant::now();
            let r = tokio::time::timeout(
                Duration::from_secs(2),
                client.async_call_service(SetBoolRequest { data: true }),
            )
            .await;
            (t, r.ok().and_then(|r| r.ok()))
        };
        tokio::pin!(enable_call);
        let mut enabled: Option<serde_json::Value> = None;
        let started = Instant::now();
        let mut pose = [0.0f64; 3];
        let mut v = [0.0f64; 3];
        let mut last = Instant::now();
        let mut received = Vec::new();
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        while started.elapsed().as_secs_f64() < duration {
            tokio::select! {
                _ = tick.tick() => {
                    // The kinematic base: it does what it was told last.
                    let dt = last.elapsed().as_secs_f64();
                    last = Instant::now();
                    let (s, c) = pose[2].sin_cos();
                    pose[0] += (c * v[0] - s * v[1]) * dt;
                    pose[1] += (s * v[0] + c * v[1]) * dt;
                    pose[2] += v[2] * dt;
                    if started.elapsed().as_secs_f64() < odometry_for {
                        let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
                        let stamp = Time { sec: d.as_secs() as i32, nanosec: d.subsec_nanos() };
                        let _ = odom.publish(Odometry::from_planar(pose, v, stamp));
                    }
                }
                (t, response) = &mut enable_call, if enabled.is_none() => {
                    enabled = Some(serde_json::json!({
                        "called_at": (t - started).as_secs_f64(),
                        "success": response.as_ref().map(|r| r.success),
                        "message": response.as_ref().map(|r| r.message.clone()),
                    }));
                }
                m = async { plain.as_ref().unwrap().async_take().await }, if plain.is_some() => {
                    if let Ok((t, _)) = m {
                        v = [t.linear.x, t.linear.y, t.angular.z];
                        received.push(Received { t: started.elapsed().as_secs_f64(), stamp: None, v });
                    }
                }
                m = async { timed.as_ref().unwrap().async_take().await }, if timed.is_some() => {
                    if let Ok((t, _)) = m {
                        v = [t.twist.linear.x, t.twist.linear.y, t.twist.angular.z];
                        received.push(Received {
                            t: started.elapsed().as_secs_f64(),
                            stamp: Some(seconds(&t.header.stamp)),
                            v,
                        });
                    }
                }
            }
        }
        if let Some(e) = &enabled {
            std::fs::write(format!("{out}.enable"), e.to_string()).unwrap();
        }
        let mut f = std::fs::File::create(&out).unwrap();
        for r in &received {
            writeln!(f, "{}", serde_json::to_string(r).unwrap()).unwrap();
        }
    });
}

struct Run {
    twists: Vec<Received>,
    enable: Option<serde_json::Value>,
    drive_lines: Vec<serde_json::Value>,
    drive_status: std::process::ExitStatus,
    drive_stderr: String,
    /// With `--ros2`: what `mocas ros2-listen` received meanwhile.
    listened: Option<serde_json::Value>,
    /// With `--foxglove`: what a client of the live view received.
    viewed: Option<Viewed>,
}

/// What a Foxglove client saw of `drive --foxglove`.
#[cfg(feature = "foxglove")]
#[derive(Debug, Default)]
struct Viewed {
    /// parent>child of every transform on /tf.
    edges: std::collections::BTreeSet<String>,
    /// The joint positions of each /mocas/joints message.
    joints: Vec<Vec<f64>>,
}

#[cfg(not(feature = "foxglove"))]
#[derive(Debug, Default)]
struct Viewed;

/// The view client itself: runs only when the test re-runs this binary
/// with MOCAS_VIEW_CLIENT set (`address;seconds;out`), writing what it saw
/// to `out` as JSON.
#[cfg(feature = "foxglove")]
#[test]
fn view_client_process() {
    let Ok(spec) = std::env::var("MOCAS_VIEW_CLIENT") else {
        return;
    };
    let parts: Vec<&str> = spec.split(';').collect();
    let seen = view(parts[0], parts[1].parse().unwrap());
    let json = serde_json::json!({"edges": seen.edges, "joints": seen.joints});
    std::fs::write(parts[2], json.to_string()).unwrap();
}

/// Connects to the live view at `address` (Foxglove WebSocket protocol,
/// subprotocol `foxglove.sdk.v1`), subscribes to /tf and /mocas/joints and
/// collects them for `seconds`.
#[cfg(feature = "foxglove")]
fn view(address: &str, seconds: f64) -> Viewed {
    use foxglove::messages::FrameTransforms;
    use foxglove::Decode;
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::Message;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async move {
        let mut request = format!("ws://{address}").into_client_request().unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, _) = tokio_tungstenite::connect_async(request).await.expect("connect");
        let mut ids = std::collections::HashMap::new();
        let started = Instant::now();
        while ids.len() < 2 && started.elapsed() < Duration::from_secs(10) {
            let Some(Ok(Message::Text(text))) = ws.next().await else {
                continue;
            };
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    let topic = c["topic"].as_str().unwrap();
                    if topic == "/tf" || topic == "/mocas/joints" {
                        ids.insert(topic.to_string(), c["id"].as_u64().unwrap());
                    }
                }
            }
        }
        let subscribe = serde_json::json!({
            "op": "subscribe",
            "subscriptions": [{"id": 1, "channelId": ids["/tf"]}, {"id": 2, "channelId": ids["/mocas/joints"]}],
        });
        ws.send(Message::Text(subscribe.to_string().into())).await.unwrap();
        let mut seen = Viewed::default();
        let deadline = Instant::now() + Duration::from_secs_f64(seconds);
        while Instant::now() < deadline {
            let Ok(Some(Ok(Message::Binary(data)))) = tokio::time::timeout(Duration::from_millis(200), ws.next()).await
            else {
                continue;
            };
            let payload = &data[13..];
            match u32::from_le_bytes(data[1..5].try_into().unwrap()) {
                1 => {
                    for t in FrameTransforms::decode(payload).unwrap().transforms {
                        seen.edges.insert(format!("{}>{}", t.parent_frame_id, t.child_frame_id));
                    }
                }
                _ => {
                    let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
                    seen.joints.push(
                        v["position"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|q| q.as_f64().unwrap())
                            .collect(),
                    );
                }
            }
        }
        let _ = ws.close(None).await;
        seen
    })
}

/// Runs the double and `mocas drive` in a fresh namespace. `robot` is the
/// robot.toml text; `sigterm_at` sends SIGTERM to the drive then (s after
/// its start) instead of letting `--duration` end it.
fn run(tag: &str, robot: &str, stamped: bool, odometry_for: f64, drive_s: f64, sigterm_at: Option<f64>) -> Run {
    let extras = Extras {
        sigterm_at,
        ..Extras::default()
    };
    run_with(tag, robot, stamped, odometry_for, drive_s, extras)
}

/// What a run may add: SIGTERM at a time instead of `--duration`, a hold
/// until the double calls the enable service, `--ros2` with a listener.
#[derive(Default)]
struct Extras {
    sigterm_at: Option<f64>,
    enable_at: Option<f64>,
    ros2: bool,
    foxglove: bool,
}

/// The same with `extras`: with `enable_at`, the drive starts in hold and
/// the double enables it through the service then (s of its clock); with
/// `ros2`, `drive --ros2` and `mocas ros2-listen` for 3 s from 1 s in.
/// One drive and base double at a time: each run is timed in real time
/// (a push at 1.5 s, an enable call at 2.5 s), and several of them at once
/// on a small machine let a run miss its own timing.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn run_with(tag: &str, robot: &str, stamped: bool, odometry_for: f64, drive_s: f64, extras: Extras) -> Run {
    let Extras {
        sigterm_at,
        enable_at,
        ros2,
        foxglove,
    } = extras;
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let ns = Namespace::create(tag);
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("mocas.toml");
    let domain = 60 + (std::process::id() % 100) as u16 + tag.bytes().map(u16::from).sum::<u16>() % 64;
    std::fs::write(
        &config,
        format!("[ros2]\ndomain_id = {domain}\nnetworks = [\"127.0.0.1\"]\n"),
    )
    .unwrap();
    let robot_toml = dir.path().join("robot.toml");
    std::fs::write(&robot_toml, robot).unwrap();
    let out = dir.path().join("twists.jsonl");
    let me = std::env::current_exe().unwrap();
    let double_s = drive_s + 3.0;
    let mut double = ns
        .command(&me)
        .args(["--exact", "base_double_process", "--nocapture", "--test-threads=1"])
        .env(
            "MOCAS_BASE_DOUBLE",
            format!(
                "{};{};{double_s};{odometry_for};{};{}",
                config.display(),
                if stamped { "stamped" } else { "plain" },
                out.display(),
                enable_at.unwrap_or(-1.0)
            ),
        )
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let mut args = vec!["drive".to_string(), "--json".into(), "--rate".into(), "50".into()];
    if enable_at.is_none() {
        args.push("--enable".into());
    }
    if sigterm_at.is_none() {
        args.extend(["--duration".into(), format!("{drive_s}")]);
    }
    if ros2 {
        args.push("--ros2".into());
    }
    if foxglove {
        args.extend(["--foxglove".into(), "127.0.0.1:0".into()]);
    }
    let mut drive = ns
        .command(Path::new(env!("CARGO_BIN_EXE_mocas")))
        .args(&args)
        .arg("--config")
        .arg(&config)
        .arg("--robot")
        .arg(&robot_toml)
        .env("MOCAS_LOG", "warn,mocas=info,mocas_host=info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = drive.stdout.take().unwrap();
    let mut stderr = drive.stderr.take().unwrap();
    let out_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut s);
        s
    });
    // Where the live view listens, once the drive says it.
    let (address_tx, address) = std::sync::mpsc::channel();
    let err_reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut s = String::new();
        for line in std::io::BufReader::new(&mut stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix("Foxglove: ws://") {
                let _ = address_tx.send(rest.split_whitespace().next().unwrap_or_default().to_string());
            }
            s.push_str(&line);
            s.push('\n');
        }
        s
    });
    // The client runs in the namespace too (the view is on its loopback):
    // this test binary again, as `view_client_process`.
    #[cfg(feature = "foxglove")]
    let viewed = foxglove.then(|| {
        let address = address
            .recv_timeout(Duration::from_secs(20))
            .expect("the drive never said where its view listens");
        let seen = dir.path().join("viewed.json");
        let status = ns
            .command(&me)
            .args(["--exact", "view_client_process", "--nocapture", "--test-threads=1"])
            .env("MOCAS_VIEW_CLIENT", format!("{address};2.0;{}", seen.display()))
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success(), "the view client failed");
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&seen).unwrap()).unwrap();
        Viewed {
            edges: v["edges"]
                .as_array()
                .unwrap()
                .iter()
                .map(|e| e.as_str().unwrap().to_string())
                .collect(),
            joints: v["joints"]
                .as_array()
                .unwrap()
                .iter()
                .map(|q| q.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
                .collect(),
        }
    });
    #[cfg(not(feature = "foxglove"))]
    let viewed = {
        let _ = (foxglove, address);
        None
    };
    // The drive's own topics, heard by a second process while it runs.
    let listened = ros2.then(|| {
        std::thread::sleep(Duration::from_millis(1000));
        let out = ns
            .command(Path::new(env!("CARGO_BIN_EXE_mocas")))
            .args(["ros2-listen", "--duration", "3", "--config"])
            .arg(&config)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    });
    if let Some(at) = sigterm_at {
        std::thread::sleep(Duration::from_secs_f64(at));
        // `ip netns exec` runs the program in its own process (exec), so
        // this pid is mocas's.
        let status = Command::new("kill")
            .args(["-TERM", &drive.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }
    let started = Instant::now();
    let status = loop {
        if let Some(status) = drive.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs_f64(drive_s + 10.0) {
            let _ = drive.kill();
            let _ = double.kill();
            panic!("mocas drive did not end: {}", err_reader.join().unwrap());
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let output = std::process::Output {
        status,
        stdout: out_reader.join().unwrap().into_bytes(),
        stderr: err_reader.join().unwrap().into_bytes(),
    };
    let double_status = double.wait().unwrap();
    assert!(double_status.success(), "the base double failed");
    let twists = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let drive_lines = String::from_utf8_lossy(&output.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let enable = std::fs::read_to_string(format!("{}.enable", out.display()))
        .ok()
        .map(|t| serde_json::from_str(&t).unwrap());
    Run {
        twists,
        enable,
        drive_lines,
        drive_status: output.status,
        drive_stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        listened,
        viewed,
    }
}

fn robot_toml(push: &str, extra: &str, stamped: bool) -> String {
    format!("[base]\nstamped = {stamped}\n[simulation]\n{extra}\n[simulation.push]\n{push}\n")
}

/// The largest deceleration between consecutive stamped twists (by the
/// loop's own stamps), m/s² of the planar speed.
fn max_decel(twists: &[Received]) -> f64 {
    let mut worst = 0.0f64;
    for w in twists.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (Some(ta), Some(tb)) = (a.stamp, b.stamp) else {
            continue;
        };
        let dt = tb - ta;
        if dt <= 0.0 {
            continue;
        }
        let sa = a.v[0].hypot(a.v[1]);
        let sb = b.v[0].hypot(b.v[1]);
        if sb < sa {
            worst = worst.max((sa - sb) / dt);
        }
    }
    worst
}

fn speed(r: &Received) -> f64 {
    r.v[0].hypot(r.v[1])
}

#[test]
fn a_push_moves_the_base_away_and_release_brings_it_to_rest() {
    // T1 is on the base's left (+y): pushed, the base yields to −y. The
    // follow-me law: its base admittance alone carries the push, so the
    // release lets it come to rest (under the whole-body impedance the base
    // also creeps back towards the end-effector's world target).
    let robot = format!(
        "[controller]\nlaw = \"follow-me\"\n{}",
        robot_toml("taxel = 1\nforce_n = 40.0\nduring_s = [1.5, 3.0]", "", false)
    );
    let r = run("push", &robot, false, 100.0, 5.5, None);
    assert!(r.drive_status.success(), "{}", r.drive_stderr);
    let t = &r.twists;
    assert!(t.len() > 100, "{} twists; {}", t.len(), r.drive_stderr);
    // Twists at the configured rate (50 Hz) while it ran.
    let span = t.last().unwrap().t - t[0].t;
    let rate = t.len() as f64 / span;
    println!("{} twists over {span:.2} s: {rate:.1} Hz", t.len());
    assert!(rate > 35.0 && rate < 60.0, "{rate}");
    let min_vy = t.iter().map(|r| r.v[1]).fold(f64::INFINITY, f64::min);
    let max_vy = t.iter().map(|r| r.v[1]).fold(f64::NEG_INFINITY, f64::max);
    println!("vy from {min_vy:.3} to {max_vy:.3} m/s");
    assert!(min_vy < -0.05, "the base did not yield: {min_vy}");
    // After the release the whole-body impedance brings the base back
    // towards its end-effector target a little; it never goes the push's
    // way with anything like the yield.
    assert!(max_vy < 0.25 * -min_vy, "the base moved towards the push: {max_vy}");
    // Limits hold: ±1.0 m/s.
    assert!(t
        .iter()
        .all(|r| r.v[0].abs() <= 1.0 && r.v[1].abs() <= 1.0 && r.v[2].abs() <= 1.5));
    // Released at 3.0 s (board time): at rest well before the end.
    let moving_last = t.iter().filter(|r| speed(r) > 0.005).map(|r| r.t).fold(0.0, f64::max);
    let first_moving = t.iter().find(|r| speed(r) > 0.005).map(|r| r.t).unwrap();
    println!("moving from {first_moving:.2} s to {moving_last:.2} s (double's clock)");
    assert!(moving_last - first_moving < 3.2, "still moving long after the release");
    // The last twists are zeros, and the drive said it was active.
    assert!(
        t.iter().rev().take(10).all(|r| r.v == [0.0; 3]),
        "{:?}",
        &t[t.len() - 10..]
    );
    assert!(r.drive_lines.iter().any(|l| l["safety"]["state"] == "active"));
    // The arm's state went through the loop: the simulated Panda holds its
    // ready pose (q4 = −3π/4) while the base moves.
    let q4: Vec<f64> = r.drive_lines.iter().map(|l| l["q"][3].as_f64().unwrap()).collect();
    assert!(q4.iter().all(|q| (q + 2.356).abs() < 0.01), "{q4:?}");
}

#[test]
fn the_driven_arm_reaches_ros2_as_joint_states_and_tf() {
    // `drive --ros2`: the arm of the robot loop (simulated here; the push
    // moves it under the whole-body impedance) on joint_states and /tf,
    // from the loop's reports.
    let robot = robot_toml("taxel = 1\nforce_n = 40.0\nduring_s = [1.5, 3.0]", "", false);
    let extras = Extras {
        ros2: true,
        ..Extras::default()
    };
    let r = run_with("arm", &robot, false, 100.0, 5.0, extras);
    assert!(r.drive_status.success(), "{}", r.drive_stderr);
    let report = r.listened.unwrap();
    println!("{report}");
    let names: Vec<&str> = report["joint_names"]
        .as_array()
        .unwrap_or_else(|| panic!("no joint state: {report}"))
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 7, "{report}");
    assert_eq!((names[0], names[6]), ("panda_joint1", "panda_joint7"));
    let rate = report["joint_state_rate_hz"].as_f64().unwrap();
    assert!((45.0..=55.0).contains(&rate), "joint states at {rate:.1} Hz: {report}");
    let q: Vec<f64> = report["joint_positions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    // The joints are the loop's: the drive's own report (its --json lines,
    // 50 a second) has the same angles at some moment.
    let closest = r
        .drive_lines
        .iter()
        .filter_map(|l| l["q"].as_array())
        .map(|line| {
            line.iter()
                .zip(&q)
                .map(|(a, b)| (a.as_f64().unwrap() - b).abs())
                .fold(0.0, f64::max)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(closest < 0.01, "no drive report within {closest} rad of {q:?}");
    let edges: Vec<&str> = report["tf_edges"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap())
        .collect();
    for e in [
        "odom>base_link",
        "base_link>panda_link0",
        "panda_link6>panda_link7",
        "panda_link7>panda_hand_tcp",
    ] {
        assert!(edges.contains(&e), "{e} not on /tf: {edges:?}");
    }
}

/// `drive --foxglove`: the live view draws the robot this loop drives: its
/// links on /tf, its joints on /mocas/joints, angles the loop reported.
#[cfg(feature = "foxglove")]
#[test]
fn the_driven_arm_is_in_the_live_view() {
    let robot = robot_toml("taxel = 1\nforce_n = 40.0\nduring_s = [1.5, 3.0]", "", false);
    let extras = Extras {
        foxglove: true,
        ..Extras::default()
    };
    let r = run_with("view", &robot, false, 100.0, 5.0, extras);
    assert!(r.drive_status.success(), "{}", r.drive_stderr);
    let seen = r.viewed.unwrap();
    let mut chain = vec!["odom>base_link".to_string(), "base_link>panda_link0".to_string()];
    chain.extend((1..=7).map(|i| format!("panda_link{}>panda_link{i}", i - 1)));
    chain.push("panda_link7>panda_hand_tcp".into());
    assert_eq!(seen.edges, chain.into_iter().collect(), "the frames on /tf");
    // 50 Hz for 2 s.
    assert!(seen.joints.len() > 60, "{} joint messages", seen.joints.len());
    let last = seen.joints.last().unwrap();
    assert_eq!(last.len(), 7);
    let closest = r
        .drive_lines
        .iter()
        .filter_map(|l| l["q"].as_array())
        .map(|line| {
            line.iter()
                .zip(last)
                .map(|(a, b)| (a.as_f64().unwrap() - b).abs())
                .fold(0.0, f64::max)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(closest < 0.01, "no drive report within {closest} rad of {last:?}");
}

#[test]
fn stale_tactile_data_ramps_the_base_down() {
    // Pushed from 1.5 s; the board freezes at 3.0 s for 1.5 s.
    let robot = robot_toml(
        "taxel = 1\nforce_n = 60.0\nduring_s = [1.5, 6.0]",
        "tactile_pause_s = [3.0, 4.5]",
        true,
    );
    let r = run("stale", &robot, true, 100.0, 5.0, None);
    assert!(r.drive_status.success(), "{}", r.drive_stderr);
    let t = &r.twists;
    let peak = t.iter().map(speed).fold(0.0, f64::max);
    let decel = max_decel(t);
    println!("peak speed {peak:.3} m/s; largest deceleration between twists {decel:.3} m/s² (configured 3.0)");
    assert!(peak > 0.1, "the base never moved: {peak}");
    assert!(decel <= 3.0 * 1.05, "{decel}");
    // A ramp, not a step: twists strictly between the peak and zero on
    // the way down after the freeze.
    let peak_i = t.iter().position(|r| speed(r) == peak).unwrap();
    let down: Vec<f64> = t[peak_i..].iter().map(speed).take_while(|s| *s > 0.0).collect();
    assert!(down.len() >= 3, "{down:?}");
    assert!(
        r.drive_lines
            .iter()
            .any(|l| l["safety"]["state"] == "stopped" && l["safety"]["cause"] == "tactile_stale"),
        "the drive never reported stale tactile data"
    );
}

#[test]
fn stale_odometry_stops_the_base() {
    // Pushed from 1.5 s; the double's odometry ends at 2.8 s of its clock.
    let robot = robot_toml("taxel = 1\nforce_n = 60.0\nduring_s = [1.5, 6.0]", "", true);
    let r = run("odom", &robot, true, 2.8, 5.0, None);
    assert!(r.drive_status.success(), "{}", r.drive_stderr);
    let t = &r.twists;
    let moving: Vec<&Received> = t.iter().filter(|r| speed(r) > 0.01).collect();
    assert!(!moving.is_empty(), "the base never moved");
    let last_moving = moving.last().unwrap().t;
    println!(
        "last moving twist at {last_moving:.2} s (odometry ended at 2.8 s); decel {:.3}",
        max_decel(t)
    );
    // Odometry times out after 0.2 s, the ramp takes at most 1.0/3.0 s.
    assert!(last_moving < 2.8 + 0.2 + 0.34 + 0.3, "{last_moving}");
    assert!(max_decel(t) <= 3.0 * 1.05);
    assert!(t.iter().filter(|r| r.t > last_moving).all(|r| speed(r) == 0.0));
    assert!(r
        .drive_lines
        .iter()
        .any(|l| l["safety"]["state"] == "stopped" && l["safety"]["cause"] == "odometry_stale"));
}

#[test]
fn sigterm_gives_a_clean_stop_with_zero_twists() {
    let robot = robot_toml("taxel = 1\nforce_n = 60.0\nduring_s = [1.5, 8.0]", "", true);
    let r = run("term", &robot, true, 100.0, 4.0, Some(3.0));
    assert!(r.drive_status.success(), "{:?}: {}", r.drive_status, r.drive_stderr);
    assert!(r.drive_stderr.contains("SIGTERM"), "{}", r.drive_stderr);
    let t = &r.twists;
    let peak = t.iter().map(speed).fold(0.0, f64::max);
    assert!(peak > 0.1, "the base never moved: {peak}");
    assert!(max_decel(t) <= 3.0 * 1.05, "{}", max_decel(t));
    // After the last moving twist: zeros, for the configured 0.5 s (25 at
    // 50 Hz; some may be lost, none is non-zero).
    let last_moving = t.iter().rposition(|r| speed(r) > 0.0).unwrap();
    let zeros = &t[last_moving + 1..];
    println!("{} zero twists after the stop; peak {peak:.3} m/s", zeros.len());
    assert!(zeros.len() >= 10, "{}", zeros.len());
    assert!(zeros.iter().all(|r| r.v == [0.0; 3]));
    assert!(r.drive_lines.iter().any(|l| l["safety"]["state"] == "shutting_down"));
}

#[test]
fn hold_until_the_enable_service_is_called() {
    // Pushed from 1.5 s; the double calls /mocas/enable at 2.5 s.
    let robot = robot_toml("taxel = 1\nforce_n = 40.0\nduring_s = [1.5, 6.0]", "", false);
    let extras = Extras {
        enable_at: Some(2.5),
        ..Extras::default()
    };
    let r = run_with("enable", &robot, false, 100.0, 4.5, extras);
    assert!(r.drive_status.success(), "{}", r.drive_stderr);
    let e = r.enable.expect("the double did not call the service");
    println!("{e}");
    assert_eq!(e["success"], true, "{e}");
    let called = e["called_at"].as_f64().unwrap();
    let t = &r.twists;
    // Nothing moves before the call, although the cover is pushed.
    let before: Vec<&Received> = t.iter().filter(|r| r.t < called && r.v != [0.0; 3]).collect();
    assert!(before.is_empty(), "moved before the enable: {before:?}");
    let first = t.iter().find(|r| speed(r) > 0.01).map(|r| r.t).expect("never moved");
    println!("enabled at {called:.2} s, moving from {first:.2} s");
    assert!(first > called && first < called + 1.5, "{first}");
    let states: Vec<&str> = r
        .drive_lines
        .iter()
        .filter_map(|l| l["safety"]["state"].as_str())
        .collect();
    let hold = states.iter().position(|s| *s == "hold").expect("never in hold");
    let active = states.iter().position(|s| *s == "active").expect("never active");
    assert!(hold < active);
}

/// On a real MOCA: `MOCAS_BASE_NS` is the driver's namespace (e.g.
/// `/robot`), `MOCAS_ROS2_CONFIG` a mocas configuration whose `[ros2]`
/// names the interface and domain of the robot's network. The drive stays
/// in hold (never enabled): the base must report fresh odometry and get
/// only zero twists; the run ends with a clean stop.
#[test]
#[ignore = "needs a SUMMIT-XL STEEL driver: set MOCAS_BASE_NS and MOCAS_ROS2_CONFIG and pass --ignored"]
fn real_base_in_hold() {
    let ns = std::env::var("MOCAS_BASE_NS").expect("MOCAS_BASE_NS");
    let config = std::env::var("MOCAS_ROS2_CONFIG").expect("MOCAS_ROS2_CONFIG");
    let ns = ns.trim_end_matches('/');
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    std::fs::write(
        &robot,
        format!(
            "[base]\ntwist_topic = \"{ns}/robotnik_base_control/cmd_vel_unstamped\"\n\
             odometry_topic = \"{ns}/robotnik_base_control/odom\"\n"
        ),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mocas"))
        .args([
            "drive",
            "--json",
            "--rate",
            "10",
            "--duration",
            "4",
            "--config",
            &config,
            "--robot",
        ])
        .arg(&robot)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert!(
        lines.iter().any(|l| l["odometry_fresh"] == true),
        "no odometry from the driver"
    );
    assert!(lines.iter().any(|l| l["safety"]["state"] == "hold"));
    assert!(lines.iter().all(|l| l["twist"] == serde_json::json!([0.0, 0.0, 0.0])));
}
