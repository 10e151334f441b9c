//! The Foxglove live view, seen by a WebSocket client written from the
//! Foxglove WebSocket protocol (v1, spec github.com/foxglove/ws-protocol docs/spec.md: subprotocol `foxglove.sdk.v1`,
//! JSON `serverInfo` / `advertise` / `subscribe`, binary message data as
//! opcode 1, subscription id u32 LE, timestamp u64 LE, payload). The
//! simulated board runs the demo script, which pushes T1 (left side) with
//! up to 40 N from 0.5 s to 2 s: the force channel and the scene must show
//! that push on T1 and nowhere else, and the wrench arrow must point to −y.
#![cfg(feature = "foxglove")]

use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::Decode;
use futures_util::{SinkExt, StreamExt};
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// Starts `mocas run --foxglove` on a free port and returns the process
/// and the address it printed.
fn start_view(seconds: u32) -> (std::process::Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mocas"))
        .args([
            "run",
            "--foxglove",
            "127.0.0.1:0",
            "--json",
            "--rate",
            "1",
            "--duration",
        ])
        .arg(seconds.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix("Foxglove: ws://") {
                let _ = tx.send(rest.split_whitespace().next().unwrap_or_default().to_string());
            }
        }
    });
    let address = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("the view never said where it listens");
    (child, address)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_websocket_client_sees_the_push_on_t1() {
    let (mut child, address) = start_view(5);
    assert!(address.starts_with("127.0.0.1:"), "{address}");
    let mut request = format!("ws://{address}").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, response) = tokio_tungstenite::connect_async(request).await.expect("connect");
    assert_eq!(
        response
            .headers()
            .get("Sec-WebSocket-Protocol")
            .map(|v| v.to_str().unwrap()),
        Some("foxglove.sdk.v1")
    );
    // serverInfo, then the advertisements.
    let mut channels: HashMap<String, (u64, String, String)> = HashMap::new();
    let mut server_name = None;
    let started = Instant::now();
    while channels.len() < 6 && started.elapsed() < Duration::from_secs(10) {
        let Some(Ok(Message::Text(text))) = ws.next().await else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => server_name = v["name"].as_str().map(str::to_string),
            Some("advertise") => {
                for c in v["channels"].as_array().unwrap() {
                    channels.insert(
                        c["topic"].as_str().unwrap().to_string(),
                        (
                            c["id"].as_u64().unwrap(),
                            c["encoding"].as_str().unwrap().to_string(),
                            c["schemaName"].as_str().unwrap().to_string(),
                        ),
                    );
                }
            }
            _ => {}
        }
    }
    assert_eq!(server_name.as_deref(), Some("mocas"));
    let scene = &channels["/mocas/cover"];
    assert_eq!(
        (scene.1.as_str(), scene.2.as_str()),
        ("protobuf", "foxglove.SceneUpdate")
    );
    assert_eq!(channels["/tf"].2, "foxglove.FrameTransforms");
    let taxels = &channels["/mocas/taxels"];
    assert_eq!(taxels.1, "json");
    assert!(channels.contains_key("/mocas/control") && channels.contains_key("/mocas/health"));
    assert_eq!(channels["/mocas/joints"].2, "mocas.JointState");
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            {"id": 1, "channelId": scene.0},
            {"id": 2, "channelId": taxels.0},
            {"id": 3, "channelId": channels["/tf"].0},
        ],
    });
    ws.send(Message::Text(subscribe.to_string().into())).await.unwrap();

    // Until the push has come and gone.
    let mut peak_t1: f64 = 0.0;
    let mut peak_elsewhere: f64 = 0.0; // on the other taxels while T1 is pushed
    let mut peak_t6: f64 = 0.0;
    let mut scenes = 0;
    let mut hottest_patch: Option<(f64, f64)> = None; // (red, green) of T1's patch at its peak
    let mut arrow_direction = None;
    let mut force_messages = 0;
    // The frames: parent>child edges, and the arm's mount on the base.
    let mut edges = std::collections::BTreeSet::new();
    let mut mount = None;
    let mut tf_messages = 0;
    let deadline = Instant::now() + Duration::from_secs(4);
    while Instant::now() < deadline {
        let Ok(Some(Ok(message))) = tokio::time::timeout(Duration::from_millis(500), ws.next()).await else {
            continue;
        };
        let Message::Binary(data) = message else { continue };
        assert_eq!(data[0], 1, "message data opcode");
        let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap());
        let payload = &data[13..];
        match subscription {
            2 => {
                force_messages += 1;
                let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
                let forces: Vec<f64> = v["forces_n"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|f| f.as_f64().unwrap())
                    .collect();
                assert_eq!(forces.len(), 11);
                assert_eq!(v["names"][0], "T1");
                peak_t1 = peak_t1.max(forces[0]);
                peak_t6 = peak_t6.max(forces[5]);
                if forces[0] > 5.0 {
                    peak_elsewhere = forces[1..].iter().copied().fold(peak_elsewhere, f64::max);
                }
            }
            1 => {
                scenes += 1;
                let update = SceneUpdate::decode(payload).expect("a SceneUpdate");
                let entity = &update.entities[0];
                assert_eq!(entity.frame_id, "base_link");
                // The outline and eleven patches.
                assert_eq!(entity.cubes.len(), 12);
                let t1_text = &entity.texts[0].text;
                let t1_force: f64 = t1_text
                    .trim_start_matches("T1 ")
                    .trim_end_matches(" N")
                    .parse()
                    .unwrap();
                if t1_force > 30.0 {
                    let c = entity.cubes[1].color.unwrap();
                    hottest_patch = Some((c.r, c.g));
                    if let Some(arrow) = entity.arrows.first() {
                        let q = arrow.pose.unwrap().orientation.unwrap();
                        arrow_direction = Some(2.0 * q.z.atan2(q.w));
                    }
                }
            }
            3 => {
                tf_messages += 1;
                let frames = FrameTransforms::decode(payload).expect("a FrameTransforms");
                for t in &frames.transforms {
                    edges.insert(format!("{}>{}", t.parent_frame_id, t.child_frame_id));
                    if t.child_frame_id == "panda_link0" {
                        let v = t.translation.unwrap();
                        mount = Some([v.x, v.y, v.z]);
                    }
                }
            }
            other => panic!("a message for subscription {other}, never asked for"),
        }
    }
    let _ = ws.close(None).await;
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    println!(
        "{force_messages} force messages, {scenes} scenes; T1 peak {peak_t1:.1} N, elsewhere {peak_elsewhere:.1} N, \
         T6 peak {peak_t6:.1} N; T1 patch at its peak {hottest_patch:?}, arrow {arrow_direction:?} rad"
    );
    // 50 Hz each for about four seconds.
    assert!(
        force_messages > 100 && scenes > 100,
        "{force_messages} force messages, {scenes} scenes"
    );
    // The arm from the robot seam (the simulated MOCA of `mocas run`): every
    // link on /tf, in one chain from odom to the TCP, the arm on its mount
    // (0.2 m ahead of the base centre, 0.4 m up: the default `Mount`).
    assert!(tf_messages > 100, "{tf_messages} transforms");
    let mut chain = vec!["odom>base_link".to_string(), "base_link>panda_link0".to_string()];
    chain.extend((1..=7).map(|i| format!("panda_link{}>panda_link{i}", i - 1)));
    chain.push("panda_link7>panda_hand_tcp".into());
    assert_eq!(edges, chain.into_iter().collect(), "the frames on /tf");
    let mount = mount.unwrap();
    assert!(
        (mount[0] - 0.2).abs() < 1e-9 && mount[1].abs() < 1e-9 && (mount[2] - 0.4).abs() < 1e-9,
        "{mount:?}"
    );
    // The demo's pushes: 40 N on T1 (the calibration maps the foam's counts
    // back to within a few newtons) with nothing elsewhere meanwhile, then
    // 50 N on T6 (from 2.5 s).
    assert!(peak_t1 > 30.0 && peak_t1 < 50.0, "T1 peak {peak_t1}");
    assert!(
        peak_elsewhere < 3.0,
        "other taxels up to {peak_elsewhere} N while T1 was pushed"
    );
    assert!(peak_t6 > 35.0 && peak_t6 < 60.0, "T6 peak {peak_t6}");
    let (red, green) = hottest_patch.expect("T1's patch was never shown pushed");
    // 30 N and more is past the middle of the scale: more red than green.
    assert!(
        red > 0.9 && green < 0.85,
        "T1's patch at 30+ N: red {red}, green {green}"
    );
    // A push on the left side pushes the base to the right: −y, −π/2.
    let direction = arrow_direction.expect("no wrench arrow during the push");
    assert!(
        (direction + std::f64::consts::FRAC_PI_2).abs() < 0.2,
        "arrow at {direction} rad"
    );
}

#[test]
fn an_address_in_use_is_a_clear_error() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let out = Command::new(env!("CARGO_BIN_EXE_mocas"))
        .args([
            "run",
            "--foxglove",
            &format!("127.0.0.1:{port}"),
            "--duration",
            "2",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("Foxglove") && stderr.contains(&port.to_string()),
        "{stderr}"
    );
}

#[test]
fn the_shipped_layout_shows_what_the_view_publishes() {
    // docs/foxglove-layout.json: its panels name only topics the view
    // publishes, and the plot covers all eleven taxels.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove-layout.json")).unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let published = [
        "/tf",
        "/mocas/cover",
        "/mocas/taxels",
        "/mocas/control",
        "/mocas/health",
        "/mocas/joints",
    ];
    let panels = layout["configById"].as_object().unwrap();
    let three_d = panels.iter().find(|(k, _)| k.starts_with("3D!")).expect("a 3D panel").1;
    for topic in three_d["topics"].as_object().unwrap().keys() {
        assert!(published.contains(&topic.as_str()), "the 3D panel shows {topic}");
    }
    assert_eq!(three_d["followTf"], "base_link");
    let forces = panels
        .iter()
        .find(|(k, _)| k.starts_with("Plot!forces"))
        .expect("a force plot")
        .1;
    let paths: Vec<&str> = forces["paths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["value"].as_str().unwrap())
        .collect();
    assert_eq!(paths.len(), 11);
    for (i, path) in paths.iter().enumerate() {
        assert_eq!(*path, format!("/mocas/taxels.forces_n[{i}]"));
    }
    let health = panels
        .iter()
        .find(|(k, _)| k.starts_with("RawMessages!"))
        .expect("a health panel")
        .1;
    assert_eq!(health["topicPath"], "/mocas/health");
    // Every panel the layout tree names is configured.
    fn leaves(node: &serde_json::Value, out: &mut Vec<String>) {
        match node {
            serde_json::Value::String(id) => out.push(id.clone()),
            serde_json::Value::Object(o) => {
                leaves(&o["first"], out);
                leaves(&o["second"], out);
            }
            _ => panic!("unexpected layout node {node}"),
        }
    }
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    assert_eq!(ids.len(), panels.len());
    for id in ids {
        assert!(panels.contains_key(&id), "{id} is in the tree but not configured");
    }
}
