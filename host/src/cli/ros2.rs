//! ROS 2: the publisher `run --ros2` starts, and `mocas ros2-listen`.

use anyhow::Result;
use mocas_host::bridge::Bridge;
use mocas_host::config::Config;
use std::path::Path;

/// Starts the publisher when `on`, as a task of the bridge (its end is a
/// failure of the bridge).
#[cfg(feature = "ros2")]
pub fn start(on: bool, config: &Config, bridge: &mut Bridge) -> Result<()> {
    if !on {
        return Ok(());
    }
    let context = mocas_host::output::ros2::context(&config.ros2)?;
    start_on(context, config, bridge);
    // The bridge's threads and the participant's exist now; those started
    // later inherit the policy.
    mocas_host::realtime::apply_fifo_priority(config.ros2.realtime_priority, "ROS 2 publisher");
    Ok(())
}

/// Starts the publisher on a node of `context`, a participant the
/// process already has; the caller puts the process on real time
/// (`[ros2] realtime_priority`) once its threads exist.
#[cfg(feature = "ros2")]
pub fn start_on(context: ros2_client::Context, config: &Config, bridge: &mut Bridge) {
    let c = config.ros2.clone();
    eprintln!(
        "ROS 2: domain {}, namespace {}, networks {:?}",
        c.domain_id, c.namespace, c.networks
    );
    let tactile = bridge.tactile.clone();
    let samples = bridge.every_sample();
    let robot = bridge.robot.clone();
    bridge.spawn("ROS 2 publisher", async move {
        if let Err(e) = mocas_host::output::ros2::publish_on(context, c, tactile, samples, robot).await {
            tracing::error!("ROS 2: {e}");
        }
    });
}

/// Without the `ros2` feature there is nothing to start.
#[cfg(not(feature = "ros2"))]
pub fn start(on: bool, _: &Config, _: &mut Bridge) -> Result<()> {
    if on {
        anyhow::bail!("this build has no ROS 2 support (cargo feature `ros2`)");
    }
    Ok(())
}

/// The board's sample period at its default 1 kHz, s.
#[cfg(feature = "ros2")]
const SAMPLE_PERIOD_S: f64 = 0.001;

/// Listens to the bridge's topics for `duration` s and prints one JSON
/// document.
#[cfg(feature = "ros2")]
pub async fn listen(config: Option<&Path>, duration: f64) -> Result<()> {
    use anyhow::anyhow;
    use mocas_host::output::ros2::{self, DiagnosticArray, Float32MultiArray, JointState, TFMessage, WrenchStamped};
    use std::time::{Duration, Instant};
    let config = super::common::load_config(config)?.ros2;
    let (_context, mut node) = ros2::node(&config, "_listener").map_err(anyhow::Error::msg)?;
    // A subscriber that must see every sample on a loaded machine runs
    // real time too (this runtime's threads and the participant's).
    let realtime = mocas_host::realtime::apply_fifo_priority(config.realtime_priority, "ROS 2 listener");
    let spinner = node.spinner().map_err(|e| anyhow!("ROS 2 spinner: {e}"))?;
    tokio::spawn(spinner.spin());
    let topics = ros2::Topics::create(&node, &config)?;
    // A deep reader queue (a second of samples): this process may be
    // descheduled for tens of milliseconds on a loaded machine, and a
    // keep-last reader would then lose what arrived meanwhile.
    let deep = ros2::stream_qos(config.reliability).history(ros2_client::qos::History::KeepLast { depth: 1000 });
    let ws = node
        .create_subscription::<WrenchStamped>(&topics.wrench, Some(deep.clone()))
        .map_err(|e| anyhow!("ROS 2 subscription: {e:?}"))?;
    let fs = node
        .create_subscription::<Float32MultiArray>(&topics.forces, Some(deep))
        .map_err(|e| anyhow!("ROS 2 subscription: {e:?}"))?;
    let ds = node
        .create_subscription::<DiagnosticArray>(&topics.diagnostics, None)
        .map_err(|e| anyhow!("ROS 2 subscription: {e:?}"))?;
    let js = node
        .create_subscription::<JointState>(&topics.joint_states, None)
        .map_err(|e| anyhow!("ROS 2 subscription: {e:?}"))?;
    let tfs = node
        .create_subscription::<TFMessage>(&topics.tf, Some(ros2::tf_qos()))
        .map_err(|e| anyhow!("ROS 2 subscription: {e:?}"))?;
    let (mut nj, mut first_j, mut last_j_at, mut last_j) = (0u64, None, None, None);
    let (mut ntf, mut tf_frames) = (0u64, std::collections::BTreeSet::new());
    let started = Instant::now();
    let (mut nw, mut nf, mut nd) = (0u64, 0u64, 0u64);
    let (mut first_w, mut last_w_at) = (None, None);
    let mut min_fy: f64 = 0.0;
    let mut max_f: f32 = 0.0;
    let mut last_w = None;
    let mut layout = None;
    let mut last_diag = None;
    let (mut last_stamp, mut stamp_gaps, mut stamps_back) = (None, 0u64, 0u64);
    let mut max_gap_s: f64 = 0.0;
    // Samples missing between received ones, by their stamps (1 ms apart),
    // and the stamps of the first and the last.
    let (mut missing, mut first_stamp) = (0u64, None::<f64>);
    while started.elapsed().as_secs_f64() < duration {
        let mut idle = true;
        while let Ok(Some((w, _))) = ws.take() {
            idle = false;
            nw += 1;
            let t = started.elapsed().as_secs_f64();
            first_w.get_or_insert(t);
            last_w_at = Some(t);
            min_fy = min_fy.min(w.wrench.force.y);
            // The stamps are the samples' own times: a step of more than
            // 1.5 periods is a sample that did not arrive.
            let stamp = f64::from(w.header.stamp.sec) + f64::from(w.header.stamp.nanosec) * 1e-9;
            if let Some(previous) = last_stamp {
                let step: f64 = stamp - previous;
                max_gap_s = max_gap_s.max(step);
                if step < 0.0 {
                    stamps_back += 1;
                } else if step > 0.0015 {
                    stamp_gaps += 1;
                    missing += ((step / SAMPLE_PERIOD_S).round() as u64).saturating_sub(1);
                }
            }
            first_stamp.get_or_insert(stamp);
            last_stamp = Some(stamp);
            last_w = Some(w);
        }
        while let Ok(Some((f, _))) = fs.take() {
            idle = false;
            nf += 1;
            max_f = f.data.iter().copied().fold(max_f, f32::max);
            layout = Some(f.layout);
        }
        while let Ok(Some((d, _))) = ds.take() {
            idle = false;
            nd += 1;
            last_diag = Some(d);
        }
        while let Ok(Some((j, _))) = js.take() {
            idle = false;
            nj += 1;
            let t = started.elapsed().as_secs_f64();
            first_j.get_or_insert(t);
            last_j_at = Some(t);
            last_j = Some(j);
        }
        while let Ok(Some((m, _))) = tfs.take() {
            idle = false;
            ntf += 1;
            for t in m.transforms {
                tf_frames.insert(format!("{}>{}", t.header.frame_id, t.child_frame_id));
            }
        }
        if idle {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }
    let wrench_rate = match (first_w, last_w_at) {
        (Some(a), Some(b)) if b > a => (nw.saturating_sub(1)) as f64 / (b - a),
        _ => 0.0,
    };
    // The stream's own rate: samples per second of the samples' time, which
    // the listener's wake-ups do not change (the rate above includes them).
    let stamp_rate = match (first_stamp, last_stamp) {
        (Some(a), Some(b)) if b > a => (nw.saturating_sub(1)) as f64 / (b - a),
        _ => 0.0,
    };
    let joint_rate = match (first_j, last_j_at) {
        (Some(a), Some(b)) if b > a => (nj.saturating_sub(1)) as f64 / (b - a),
        _ => 0.0,
    };
    let report = serde_json::json!({
        "joint_state_messages": nj,
        "joint_state_rate_hz": joint_rate,
        "joint_names": last_j.as_ref().map(|j| j.name.clone()),
        "joint_positions": last_j.as_ref().map(|j| j.position.clone()),
        "tf_messages": ntf,
        "tf_edges": tf_frames,
        "wrench_messages": nw,
        "wrench_rate_hz": wrench_rate,
        "wrench_stamp_gaps": stamp_gaps,
        "max_wrench_gap_ms": max_gap_s * 1000.0,
        "wrench_missing": missing,
        "wrench_stamp_rate_hz": stamp_rate,
        "realtime_threads": realtime.as_ref().map(|r| r.raised + r.kept),
        "realtime_refused": realtime.as_ref().map(|r| r.refused),
        "wrench_stamps_back": stamps_back,
        "forces_messages": nf,
        "diagnostics_messages": nd,
        "min_wrench_fy": min_fy,
        "max_taxel_force": max_f,
        "frame_id": last_w.as_ref().map(|w| w.header.frame_id.clone()),
        "layout_label": layout.as_ref().and_then(|l| l.dim.first().map(|d| d.label.clone())),
        "diagnostic_message": last_diag.as_ref().and_then(|d| d.status.first().map(|s| s.message.clone())),
        "diagnostic_values": last_diag.as_ref().and_then(|d| d.status.first().map(|s| s.values.iter().map(|kv| (kv.key.clone(), kv.value.clone())).collect::<std::collections::BTreeMap<_, _>>())),
    });
    println!("{report}");
    Ok(())
}

/// Without the `ros2` feature there is nothing to listen with.
#[cfg(not(feature = "ros2"))]
pub async fn listen(_: Option<&Path>, _: f64) -> Result<()> {
    anyhow::bail!("this build has no ROS 2 support (cargo feature `ros2`)")
}
