//! MCAP recording and replay.
//!
//! Channels (JSON with JSON Schema, which Foxglove plots without ROS, except
//! the raw bytes):
//!
//! | topic | content |
//! |---|---|
//! | `/mocas/raw` | the bytes read from the serial port, as read (`mocas-frames`: the wire protocol of docs/protocol.md) |
//! | `/mocas/taxel_forces` | sequence, device time, deltas, forces per taxel |
//! | `/mocas/wrench` | the base wrench |
//! | `/mocas/health` | link and sensor health, once a second |
//! | `/mocas/control` | controller output, at 100 Hz |
//!
//! Replay feeds `/mocas/raw` back through the decoder, calibration, wrench
//! and a controller, so it reproduces the recorded wrench value for value
//! with the same configuration.

use crate::control::ControlOutput;
use crate::tactile::{Health, TactileSample};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

/// Topic of the raw serial bytes.
pub const RAW_TOPIC: &str = "/mocas/raw";
/// Topic of the per-taxel forces.
pub const FORCES_TOPIC: &str = "/mocas/taxel_forces";
/// Topic of the wrench.
pub const WRENCH_TOPIC: &str = "/mocas/wrench";
/// Topic of the health.
pub const HEALTH_TOPIC: &str = "/mocas/health";
/// Topic of the controller output.
pub const CONTROL_TOPIC: &str = "/mocas/control";

const FORCES_SCHEMA: &str = r#"{"type":"object","title":"mocas.TaxelForces","properties":{"sequence":{"type":"integer"},"device_time_us":{"type":"integer"},"invalid":{"type":"boolean"},"deltas":{"type":"array","items":{"type":"integer"}},"forces_n":{"type":"array","items":{"type":"number"}}}}"#;
const WRENCH_SCHEMA: &str = r#"{"type":"object","title":"mocas.Wrench","properties":{"sequence":{"type":"integer"},"fx":{"type":"number"},"fy":{"type":"number"},"mz":{"type":"number"}}}"#;
const HEALTH_SCHEMA: &str = r#"{"type":"object","title":"mocas.Health","properties":{"link_up":{"type":"boolean"},"frames":{"type":"integer"},"lost":{"type":"integer"},"device_dropped":{"type":"integer"},"frame_rate_hz":{"type":"number"}}}"#;
const CONTROL_SCHEMA: &str = r#"{"type":"object","title":"mocas.Control","properties":{"base_velocity":{"type":"array","items":{"type":"number"}},"arm_torque":{"type":["array","null"],"items":{"type":"number"}},"stale":{"type":"boolean"}}}"#;

/// Nanoseconds since the Unix epoch (MCAP's log time).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[derive(Serialize)]
struct ForcesMsg<'a> {
    sequence: u32,
    device_time_us: u32,
    invalid: bool,
    deltas: &'a [i16],
    forces_n: &'a [f64],
}

#[derive(Serialize)]
struct WrenchMsg {
    sequence: u32,
    fx: f64,
    fy: f64,
    mz: f64,
}

/// An open recording.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    raw: u16,
    forces: u16,
    wrench: u16,
    health: u16,
    control: u16,
    sequence: u32,
}

/// What can go wrong writing.
pub type RecordError = String;

impl Recorder {
    /// Creates `path` and its channels.
    pub fn create(path: &Path) -> Result<Recorder, RecordError> {
        let file = File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .create(BufWriter::new(file))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let meta = BTreeMap::new();
        let mut json = |topic: &str, name: &str, schema: &str| -> Result<u16, RecordError> {
            let id = writer
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(|e| e.to_string())?;
            writer.add_channel(id, topic, "json", &meta).map_err(|e| e.to_string())
        };
        let forces = json(FORCES_TOPIC, "mocas.TaxelForces", FORCES_SCHEMA)?;
        let wrench = json(WRENCH_TOPIC, "mocas.Wrench", WRENCH_SCHEMA)?;
        let health = json(HEALTH_TOPIC, "mocas.Health", HEALTH_SCHEMA)?;
        let control = json(CONTROL_TOPIC, "mocas.Control", CONTROL_SCHEMA)?;
        let raw = writer
            .add_channel(0, RAW_TOPIC, "mocas-frames", &meta)
            .map_err(|e| e.to_string())?;
        Ok(Recorder {
            writer,
            raw,
            forces,
            wrench,
            health,
            control,
            sequence: 0,
        })
    }

    fn write(&mut self, channel: u16, time_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| e.to_string())
    }

    /// Bytes as read from the port.
    pub fn raw(&mut self, time_ns: u64, bytes: &[u8]) -> Result<(), RecordError> {
        self.write(self.raw, time_ns, bytes)
    }

    /// One calibrated sample.
    pub fn sample(&mut self, time_ns: u64, s: &TactileSample) -> Result<(), RecordError> {
        let f = serde_json::to_vec(&ForcesMsg {
            sequence: s.sequence,
            device_time_us: s.device_time_us,
            invalid: s.invalid,
            deltas: &s.deltas,
            forces_n: &s.forces_n,
        })
        .map_err(|e| e.to_string())?;
        self.write(self.forces, time_ns, &f)?;
        let w = serde_json::to_vec(&WrenchMsg {
            sequence: s.sequence,
            fx: s.wrench.fx,
            fy: s.wrench.fy,
            mz: s.wrench.mz,
        })
        .map_err(|e| e.to_string())?;
        self.write(self.wrench, time_ns, &w)
    }

    /// The health.
    pub fn health(&mut self, time_ns: u64, h: &Health) -> Result<(), RecordError> {
        let data = serde_json::to_vec(h).map_err(|e| e.to_string())?;
        self.write(self.health, time_ns, &data)
    }

    /// A controller output.
    pub fn control(&mut self, time_ns: u64, c: &ControlOutput) -> Result<(), RecordError> {
        let data = serde_json::to_vec(c).map_err(|e| e.to_string())?;
        self.write(self.control, time_ns, &data)
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer.finish().map_err(|e| e.to_string())?;
        Ok(())
    }
}

/// A recorded wrench, for comparing a replay with its recording.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
pub struct RecordedWrench {
    /// Device sequence.
    pub sequence: u32,
    /// N.
    pub fx: f64,
    /// N.
    pub fy: f64,
    /// N·m.
    pub mz: f64,
}

/// What a recording holds, read back.
#[derive(Debug)]
pub struct Recording {
    /// `/mocas/raw` chunks with their log times (ns).
    pub raw: Vec<(u64, Vec<u8>)>,
    /// `/mocas/wrench` as recorded.
    pub wrenches: Vec<RecordedWrench>,
    /// Messages per topic.
    pub counts: BTreeMap<String, usize>,
}

/// Reads a recording.
pub fn read(path: &Path) -> Result<Recording, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Recording {
        raw: Vec::new(),
        wrenches: Vec::new(),
        counts: BTreeMap::new(),
    };
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?;
    for message in stream {
        let m = message.map_err(|e| format!("{}: damaged: {e}", path.display()))?;
        *out.counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            RAW_TOPIC => out.raw.push((m.log_time, m.data.into_owned())),
            WRENCH_TOPIC => {
                let w: RecordedWrench = serde_json::from_slice(&m.data)
                    .map_err(|e| format!("{}: bad {WRENCH_TOPIC} message: {e}", path.display()))?;
                out.wrenches.push(w);
            }
            _ => {}
        }
    }
    Ok(out)
}

/// What a replay found.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ReplayReport {
    /// Samples decoded from the raw bytes.
    pub samples: usize,
    /// Recorded wrenches compared with the replayed ones.
    pub compared: usize,
    /// Samples whose replayed wrench differs from the recorded one.
    pub mismatches: usize,
    /// The largest difference, N or N·m.
    pub max_difference: f64,
    /// Controller steps run.
    pub control_steps: usize,
    /// Largest base speed the controller commanded, m/s.
    pub max_base_speed: f64,
}

/// Feeds a recording's raw bytes through decoding, calibration (`config`)
/// and `controller` (one step a sample); returns the replayed samples and a
/// comparison with the recorded wrench.
pub fn replay(
    recording: &Recording,
    config: &crate::config::Config,
    controller: &mut dyn crate::control::Controller,
) -> (Vec<TactileSample>, ReplayReport) {
    use crate::control::ControlInput;
    use crate::frames::FrameDecoder;
    use crate::geometry::WrenchMap;
    let mut decoder = FrameDecoder::new(config.calibration.clone(), WrenchMap::new(&config.geometry));
    let mut samples = Vec::new();
    let now = std::time::Instant::now();
    for (_, bytes) in &recording.raw {
        decoder.feed(bytes, now, |s| samples.push(s), |_| {});
    }
    let mut report = ReplayReport {
        samples: samples.len(),
        ..ReplayReport::default()
    };
    for (replayed, recorded) in samples.iter().zip(&recording.wrenches) {
        report.compared += 1;
        let d = (replayed.wrench.fx - recorded.fx)
            .abs()
            .max((replayed.wrench.fy - recorded.fy).abs())
            .max((replayed.wrench.mz - recorded.mz).abs());
        if d != 0.0 || replayed.sequence != recorded.sequence {
            report.mismatches += 1;
        }
        report.max_difference = report.max_difference.max(d);
    }
    let dt = 1.0 / config.controller.rate_hz;
    for s in &samples {
        let out = if s.invalid {
            controller.halt();
            ControlOutput {
                stale: true,
                ..ControlOutput::default()
            }
        } else {
            let input = ControlInput {
                wrench: s.wrench,
                forces_n: s.forces_n,
                age: std::time::Duration::ZERO,
            };
            controller.step(&input, dt)
        };
        report.control_steps += 1;
        let v = out.base_velocity;
        report.max_base_speed = report.max_base_speed.max((v[0] * v[0] + v[1] * v[1]).sqrt());
    }
    (samples, report)
}
