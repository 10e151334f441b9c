//! MCAP recording, salvage and replay.
//!
//! Channels: the same topics and schemas as the Foxglove live view
//! ([`super::foxglove`]), so a recording opened in Foxglove draws the same
//! 3D view with the same layout (`docs/foxglove-layout.json`), plus the raw
//! bytes for replay. Foxglove's well-known schemas are protobuf (the
//! schema a `FileDescriptorSet`, as the Foxglove SDK writes them); ours are
//! JSON with complete JSON Schemas (every field the writer emits, no
//! other: `additionalProperties: false`).
//!
//! | topic | schema | rate |
//! |---|---|---|
//! | `/mocas/raw` | the bytes read from the serial port, as read (`mocas-frames`: the wire protocol of docs/protocol.md) | as read |
//! | `/mocas/taxels` | JSON `mocas.TaxelForces`: sequence, device time, deltas, forces per taxel, the base wrench | every sample (1 kHz) |
//! | `/tf` | protobuf `foxglove.FrameTransforms`: `odom` → `base_link`, and the arm's links when a robot is attached | 50 Hz |
//! | `/mocas/cover` | protobuf `foxglove.SceneUpdate`: the cover, each taxel coloured by its force, the wrench arrow | 50 Hz |
//! | `/mocas/joints` | JSON `mocas.JointState`: the arm's joints and the base pose (with a robot) | 50 Hz |
//! | `/mocas/health` | JSON `mocas.Health`: link, sensor and cover health | 1 Hz |
//! | `/mocas/control` | JSON `mocas.Control`: the controller's output | 100 Hz |
//!
//! Files of the earlier formats (`/mocas/taxel_forces` and `/mocas/wrench`
//! instead of `/mocas/taxels`, no scene) replay the same way: the recorded
//! wrench is read from whichever is there.
//!
//! What a lab needs of a recording it leaves running:
//! - **Chunks close on a clock** ([`RecordOptions::chunk_interval`], 500 ms
//!   by default): everything before the open chunk is on disk as complete,
//!   CRC-checked chunks, so `kill -9` or a power cut loses at most the open
//!   chunk, and [`recover`] copies every complete chunk into a valid file.
//!   With [`RecordOptions::sync`] each closed chunk is also `fdatasync`ed.
//! - **Off the bridge's path**: a [`Recorder`] serialises and queues; a
//!   thread of its own compresses and writes, so a slow disk never holds
//!   up the bridge.
//! - **zstd chunk compression** (single-threaded, level 6) and no
//!   per-message index records (uncompressed, they were 40 % of a
//!   compressed file; readers find messages through the chunk index).
//! - **Caps with rotation**: with a size or duration cap the recording is a
//!   series `STEM_0.mcap`, `STEM_1.mcap`, … (rosbag2's naming), each a
//!   complete MCAP file with all channels.
//! - **Finishing is cheap**: [`Recorder::finish`] (and dropping a
//!   [`Recorder`]) closes the open chunk and writes the summary, so any stop
//!   path that drops or finishes the recorder leaves a valid file.
//!
//! [`replay_file`] streams a file (memory bounded by one chunk, not the file)
//! and feeds `/mocas/raw` back through the decoder, calibration, wrench and
//! a controller, so it reproduces the recorded wrench value for value with
//! the same configuration. Files written before chunks were compressed
//! (one uncompressed chunk a megabyte) read the same way.

use super::scene::{self, JointStateJson, TaxelForces};
use crate::control::ControlOutput;
use crate::pipeline::tactile::{Health, TactileSample};
use foxglove::messages::{FrameTransforms, SceneUpdate};
use mcap::records::op;
use mcap::sans_io::LinearReaderOptions;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Topic of the raw serial bytes.
pub const RAW_TOPIC: &str = "/mocas/raw";
/// Topic of the per-taxel forces and the wrench, one message a sample.
pub const TAXELS_TOPIC: &str = "/mocas/taxels";
/// Topic of the robot's frames.
pub const TF_TOPIC: &str = "/tf";
/// Topic of the cover's scene.
pub const COVER_TOPIC: &str = "/mocas/cover";
/// Topic of the arm's joints.
pub const JOINTS_TOPIC: &str = "/mocas/joints";
/// Topic of the health.
pub const HEALTH_TOPIC: &str = "/mocas/health";
/// Topic of the controller output.
pub const CONTROL_TOPIC: &str = "/mocas/control";
/// The per-taxel forces in files of the earlier formats.
pub const FORCES_TOPIC: &str = "/mocas/taxel_forces";
/// The wrench in files of the earlier formats.
pub const WRENCH_TOPIC: &str = "/mocas/wrench";

/// The recording format this build writes (metadata `format`): 2 has the
/// live view's channels; files without the key are of the earlier ones.
pub const FORMAT: &str = "2";

/// zstd level of the chunks.
const ZSTD_LEVEL: u32 = 6;

/// Name of the metadata record that says how a file was written.
pub const METADATA_NAME: &str = "mocas.recording";
/// Its key for the chunk interval, ms.
pub const CHUNK_INTERVAL_KEY: &str = "chunk_interval_ms";

/// The largest record a reader accepts (our chunks are about 200 KB; a
/// damaged length field must not make a reader buffer gigabytes).
const RECORD_LIMIT: usize = 64 << 20;
/// The most a salvage decompresses of an unfinished chunk.
const UNFINISHED_LIMIT: usize = 64 << 20;

/// Nanoseconds since the Unix epoch (MCAP's log time).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// What can go wrong recording, salvaging or reading.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Creating, writing or reading a file.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        error: io::Error,
    },
    /// The MCAP writer refused.
    #[error("{}: {}", path.display(), mcap_text(error))]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        error: mcap::McapError,
    },
    /// The file does not start like an MCAP file.
    #[error("{}: not an MCAP file", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// Reading stopped at a damaged or missing part.
    #[error(
        "{}: damaged or unfinished after {messages} messages: {} \
         (`mocas record --recover` salvages its complete chunks)",
        path.display(),
        mcap_text(error)
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Messages read before it.
        messages: u64,
        /// The reader's error.
        error: mcap::McapError,
    },
    /// A message that does not parse.
    #[error("{}: bad {topic} message: {error}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: &'static str,
        /// Why.
        error: serde_json::Error,
    },
    /// A recording option out of its range.
    #[error("{key} = {value}: {problem}")]
    Option {
        /// The option (`record.max_size`, `--max-size`, …).
        key: String,
        /// The value given.
        value: String,
        /// The range.
        problem: String,
    },
}

/// An MCAP error with the I/O error inside it spelled out (the crate's own
/// text for it says only "I/O error").
fn mcap_text(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> RecordError + '_ {
    move |error| RecordError::Io {
        path: path.to_path_buf(),
        error,
    }
}

fn write_err(path: &Path) -> impl FnOnce(mcap::McapError) -> RecordError + '_ {
    move |error| RecordError::Write {
        path: path.to_path_buf(),
        error,
    }
}

/// Chunk compression.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// zstd, the default level, one thread.
    #[default]
    Zstd,
    /// Uncompressed chunks (about 5× larger).
    None,
}

/// `[record]` in the configuration.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// `"zstd"` (default) or `"none"`.
    pub compression: Compression,
    /// Longest a chunk stays open, ms (10–1000): a crash loses at most this.
    pub chunk_interval_ms: u64,
    /// `fdatasync` each closed chunk, so that a power cut loses no more than
    /// a crash does.
    pub sync: bool,
    /// Size cap of one file, e.g. `"512M"`, `"2GiB"`: rotate past it.
    pub max_size: Option<String>,
    /// Duration cap of one file, e.g. `"3600"`, `"30min"`, `"1h"`.
    pub max_duration: Option<String>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            compression: Compression::Zstd,
            chunk_interval_ms: 500,
            sync: true,
            max_size: None,
            max_duration: None,
        }
    }
}

impl RecordConfig {
    /// Checks the ranges and gives the options.
    pub fn options(&self) -> Result<RecordOptions, RecordError> {
        if !(10..=1000).contains(&self.chunk_interval_ms) {
            return Err(RecordError::Option {
                key: "record.chunk_interval_ms".into(),
                value: self.chunk_interval_ms.to_string(),
                problem: "must be between 10 and 1000 ms".into(),
            });
        }
        Ok(RecordOptions {
            compression: self.compression,
            chunk_interval: Duration::from_millis(self.chunk_interval_ms),
            sync: self.sync,
            max_bytes: self
                .max_size
                .as_deref()
                .map(|s| parse_size("record.max_size", s))
                .transpose()?,
            max_duration: self
                .max_duration
                .as_deref()
                .map(|s| parse_duration("record.max_duration", s))
                .transpose()?,
        })
    }
}

/// The smallest size cap: below it every file would hold a chunk or two.
pub const MIN_SIZE_CAP: u64 = 64 * 1024;
/// The shortest duration cap.
pub const MIN_DURATION_CAP: Duration = Duration::from_secs(1);
/// The longest duration cap (a year; also keeps `Duration` arithmetic far
/// from overflow).
pub const MAX_DURATION_CAP: Duration = Duration::from_secs(366 * 24 * 3600);

/// Parses a size: bytes, or a number with `k`/`M`/`G` (powers of 1000) or
/// `KiB`/`MiB`/`GiB` (powers of 1024), optionally followed by `B`.
/// `key` names the option in the error.
pub fn parse_size(key: &str, text: &str) -> Result<u64, RecordError> {
    let bad = |problem: &str| RecordError::Option {
        key: key.into(),
        value: text.into(),
        problem: problem.into(),
    };
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let factor: f64 = match unit.trim() {
        "" | "B" => 1.0,
        "k" | "K" | "kB" | "KB" => 1e3,
        "M" | "MB" => 1e6,
        "G" | "GB" => 1e9,
        "KiB" => 1024.0,
        "MiB" => 1024.0 * 1024.0,
        "GiB" => 1024.0 * 1024.0 * 1024.0,
        _ => return Err(bad("unknown unit (use k, M, G, KiB, MiB or GiB)")),
    };
    let n: f64 = number.parse().map_err(|_| bad("not a size (e.g. 512M, 2GiB)"))?;
    let bytes = n * factor;
    // 2^63: far beyond any disk, and exactly representable.
    if !(bytes.is_finite() && bytes >= MIN_SIZE_CAP as f64 && bytes <= 9.223_372_036_854_776e18) {
        return Err(bad(&format!("must be between {} KiB and 8 EiB", MIN_SIZE_CAP / 1024)));
    }
    Ok(bytes as u64)
}

/// Parses a duration: seconds, or a number with `s`, `min` or `h`.
pub fn parse_duration(key: &str, text: &str) -> Result<Duration, RecordError> {
    let bad = |problem: &str| RecordError::Option {
        key: key.into(),
        value: text.into(),
        problem: problem.into(),
    };
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let factor = match unit.trim() {
        "" | "s" => 1.0,
        "min" | "m" => 60.0,
        "h" => 3600.0,
        _ => return Err(bad("unknown unit (use s, min or h)")),
    };
    let n: f64 = number
        .parse()
        .map_err(|_| bad("not a duration (e.g. 600, 30min, 1h)"))?;
    let s = n * factor;
    if !(s.is_finite() && s >= MIN_DURATION_CAP.as_secs_f64() && s <= MAX_DURATION_CAP.as_secs_f64()) {
        return Err(bad("must be between 1 s and 366 days"));
    }
    Ok(Duration::from_secs_f64(s))
}

/// How a [`Recorder`] writes.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// Longest a chunk stays open.
    pub chunk_interval: Duration,
    /// `fdatasync` each closed chunk.
    pub sync: bool,
    /// Rotate when a file reaches this many bytes (checked as each chunk
    /// closes, so a file ends at most one chunk past it).
    pub max_bytes: Option<u64>,
    /// Rotate when a file has been open this long.
    pub max_duration: Option<Duration>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordConfig::default().options().expect("the defaults are valid")
    }
}

impl RecordOptions {
    /// Whether the recording is a numbered series of files.
    pub fn rotates(&self) -> bool {
        self.max_bytes.is_some() || self.max_duration.is_some()
    }
}

/// The file of part `index` of a recording asked for at `base`: `base`
/// itself without rotation, `STEM_INDEX.EXT` (rosbag2's naming) with it.
pub fn part_path(base: &Path, index: u32, rotating: bool) -> PathBuf {
    if !rotating {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match base.extension() {
        Some(ext) => format!("{stem}_{index}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{index}"),
    };
    base.with_file_name(name)
}

/// One open file of a recording.
struct Part {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// The same open file, for its size and for `fdatasync`.
    handle: File,
    opened: Instant,
    raw: u16,
    taxels: u16,
    tf: u16,
    cover: u16,
    joints: u16,
    health: u16,
    control: u16,
}

impl Part {
    fn create(path: &Path, options: &RecordOptions) -> Result<Part, RecordError> {
        let file = File::create(path).map_err(io_err(path))?;
        let handle = file.try_clone().map_err(io_err(path))?;
        let compression = match options.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::None => None,
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(compression)
            // Measured on the 1 kHz stream (docs/integration.md): level 6
            // shrinks chunks 6.5× (the default, 3: 5.6×) for 0.2 % of a core.
            .compression_level(ZSTD_LEVEL)
            // One thread: the machine has cores to spare for the bridge,
            // not for a 0.4 MB/s stream.
            .compression_threads(0)
            // A 16-byte index entry per message, uncompressed, outside the
            // chunks, was 40 % of a compressed file; readers find messages
            // by the chunk index (half a second a chunk) without them.
            .emit_message_indexes(false)
            .profile("")
            .library(concat!("mocas ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(write_err(path))?;
        let meta = BTreeMap::new();
        let ids = (|| {
            let mut json = |topic: &str, name: &str, schema: &str| -> Result<u16, mcap::McapError> {
                let id = writer.add_schema(name, "jsonschema", schema.as_bytes())?;
                writer.add_channel(id, topic, "json", &meta)
            };
            let taxels = json(TAXELS_TOPIC, "mocas.TaxelForces", scene::TAXELS_SCHEMA)?;
            let joints = json(JOINTS_TOPIC, "mocas.JointState", scene::JOINTS_SCHEMA)?;
            let health = json(HEALTH_TOPIC, "mocas.Health", scene::HEALTH_SCHEMA)?;
            let control = json(CONTROL_TOPIC, "mocas.Control", scene::CONTROL_SCHEMA)?;
            let mut known = |topic: &str, schema: Option<foxglove::Schema>, encoding: String| {
                let id = match schema {
                    Some(s) => writer.add_schema(&s.name, &s.encoding, &s.data)?,
                    None => 0,
                };
                writer.add_channel(id, topic, &encoding, &meta)
            };
            use foxglove::Encode;
            let tf = known(
                TF_TOPIC,
                FrameTransforms::get_schema(),
                FrameTransforms::get_message_encoding(),
            )?;
            let cover = known(
                COVER_TOPIC,
                SceneUpdate::get_schema(),
                SceneUpdate::get_message_encoding(),
            )?;
            Ok::<_, mcap::McapError>((taxels, tf, cover, joints, health, control))
        })()
        .map_err(write_err(path))?;
        let raw = writer
            .add_channel(0, RAW_TOPIC, "mocas-frames", &meta)
            .map_err(write_err(path))?;
        // How the file was written, for a salvage to say how much a cut
        // can have lost.
        let about = mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata: BTreeMap::from([
                (
                    CHUNK_INTERVAL_KEY.to_string(),
                    options.chunk_interval.as_millis().to_string(),
                ),
                (
                    "compression".to_string(),
                    format!("{:?}", options.compression).to_lowercase(),
                ),
                ("format".to_string(), FORMAT.to_string()),
            ]),
        };
        writer.write_metadata(&about).map_err(write_err(path))?;
        Ok(Part {
            path: path.to_path_buf(),
            writer,
            handle,
            opened: Instant::now(),
            raw,
            taxels: ids.0,
            tf: ids.1,
            cover: ids.2,
            joints: ids.3,
            health: ids.4,
            control: ids.5,
        })
    }
}

/// What a writer thread writes: one file, or a series of them with a cap.
struct FileWriter {
    base: PathBuf,
    options: RecordOptions,
    part: Option<Part>,
    index: u32,
    /// When the open chunk got its first message.
    chunk_opened: Option<Instant>,
    sequence: u32,
    finished: Vec<PathBuf>,
}

/// The channel of a message, looked up in the file it goes to.
type ChannelOf = fn(&Part) -> u16;

impl FileWriter {
    fn create(path: &Path, options: RecordOptions) -> Result<FileWriter, RecordError> {
        let first = part_path(path, 0, options.rotates());
        let part = Part::create(&first, &options)?;
        Ok(FileWriter {
            base: path.to_path_buf(),
            options,
            part: Some(part),
            index: 0,
            chunk_opened: None,
            sequence: 0,
            finished: Vec::new(),
        })
    }

    fn part<'a>(part: &'a mut Option<Part>, base: &Path) -> Result<&'a mut Part, RecordError> {
        match part.as_mut() {
            Some(p) => Ok(p),
            None => Err(RecordError::Write {
                path: base.to_path_buf(),
                error: mcap::McapError::AttemptedWriteAfterFailure,
            }),
        }
    }

    fn write(&mut self, channel: ChannelOf, time_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        self.rotate_if_due()?;
        self.sequence = self.sequence.wrapping_add(1);
        let sequence = self.sequence;
        let part = FileWriter::part(&mut self.part, &self.base)?;
        let header = mcap::records::MessageHeader {
            channel_id: channel(part),
            sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        part.writer
            .write_to_known_channel(&header, data)
            .map_err(write_err(&part.path))?;
        let opened = *self.chunk_opened.get_or_insert_with(Instant::now);
        if opened.elapsed() >= self.options.chunk_interval {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// How long the thread may wait for a message before it must close a
    /// chunk or rotate.
    fn idle_limit(&self) -> Duration {
        let mut limit = self.options.chunk_interval;
        if let Some(t) = self.chunk_opened {
            limit = limit.min((t + self.options.chunk_interval).saturating_duration_since(Instant::now()));
        }
        if let (Some(cap), Some(p)) = (self.options.max_duration, &self.part) {
            limit = limit.min((p.opened + cap).saturating_duration_since(Instant::now()));
        }
        limit
    }

    /// Closes the open chunk (if any), hands it to the OS and `fdatasync`s
    /// it; rotates if the file is past its size cap.
    fn close_chunk(&mut self) -> Result<(), RecordError> {
        self.chunk_opened = None;
        let part = FileWriter::part(&mut self.part, &self.base)?;
        part.writer.flush().map_err(write_err(&part.path))?;
        if self.options.sync {
            if let Err(e) = part.handle.sync_data() {
                tracing::warn!("recording: fdatasync {}: {e}", part.path.display());
            }
        }
        if let Some(cap) = self.options.max_bytes {
            let len = part.handle.metadata().map_err(io_err(&part.path))?.len();
            if len >= cap {
                self.rotate()?;
            }
        }
        Ok(())
    }

    /// Closes a chunk open for the chunk interval and rotates a file at its
    /// duration cap, even when no message comes.
    fn tick(&mut self) -> Result<(), RecordError> {
        if self
            .chunk_opened
            .is_some_and(|t| t.elapsed() >= self.options.chunk_interval)
        {
            self.close_chunk()?;
        }
        self.rotate_if_due()
    }

    fn rotate_if_due(&mut self) -> Result<(), RecordError> {
        let due = match (self.options.max_duration, &self.part) {
            (Some(cap), Some(p)) => p.opened.elapsed() >= cap,
            _ => false,
        };
        if due {
            self.rotate()?;
        }
        Ok(())
    }

    /// Finishes the current file and starts the next.
    fn rotate(&mut self) -> Result<(), RecordError> {
        self.finish_part()?;
        self.index += 1;
        let next = part_path(&self.base, self.index, self.options.rotates());
        tracing::info!("recording: continuing in {}", next.display());
        self.part = Some(Part::create(&next, &self.options)?);
        Ok(())
    }

    fn finish_part(&mut self) -> Result<(), RecordError> {
        self.chunk_opened = None;
        let Some(mut part) = self.part.take() else {
            return Ok(());
        };
        part.writer.finish().map_err(write_err(&part.path))?;
        // `finish` wrote through the BufWriter's buffer; flush it.
        let mut inner = part.writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(io_err(&part.path))?;
        if self.options.sync {
            inner.get_ref().sync_data().map_err(io_err(&part.path))?;
        }
        self.finished.push(part.path);
        Ok(())
    }

    /// The writer thread: messages in until the recorder finishes or goes
    /// away, chunks closed on the clock in between.
    fn run(mut self, rx: mpsc::Receiver<Op>) -> Result<Vec<PathBuf>, RecordError> {
        loop {
            match rx.recv_timeout(self.idle_limit()) {
                Ok(Op::Message { channel, time_ns, data }) => self.write(channel, time_ns, &data)?,
                Err(mpsc::RecvTimeoutError::Timeout) => self.tick()?,
                Ok(Op::Finish) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        self.finish_part()?;
        Ok(self.finished)
    }
}

enum Op {
    Message {
        channel: ChannelOf,
        time_ns: u64,
        data: Vec<u8>,
    },
    Finish,
}

/// Messages a recorder holds for its writer thread before it drops new ones
/// (tens of seconds at 1 kHz: the raw bytes and the forces of each sample,
/// the controller output at 100 Hz, the scene, frames and joints at 50 Hz).
pub const QUEUE_MESSAGES: usize = 100_000;

/// An open recording: one file, or a series of them with a cap.
///
/// The file is written on a thread of its own, so the disk (a slow card,
/// `fdatasync`, the page cache pushing back) never holds up the bridge: the
/// methods only serialise and queue. A message that finds the queue full
/// ([`QUEUE_MESSAGES`]) is dropped and counted ([`Recorder::dropped`]). An
/// error on the thread ends the recording and is returned by the next call.
pub struct Recorder {
    tx: Option<mpsc::SyncSender<Op>>,
    thread: Option<std::thread::JoinHandle<Result<Vec<PathBuf>, RecordError>>>,
    first: PathBuf,
    dropped: u64,
}

impl Recorder {
    /// Creates `path` and its channels, with the default options (zstd,
    /// chunks closed every 500 ms, synced, no cap).
    pub fn create(path: &Path) -> Result<Recorder, RecordError> {
        Recorder::create_with(path, RecordOptions::default())
    }

    /// Creates the recording's first file (`path`, or `STEM_0.EXT` with a
    /// cap; see [`part_path`]) and its writer thread.
    pub fn create_with(path: &Path, options: RecordOptions) -> Result<Recorder, RecordError> {
        let writer = FileWriter::create(path, options)?;
        let first = writer.part.as_ref().map(|p| p.path.clone()).unwrap_or_default();
        let (tx, rx) = mpsc::sync_channel(QUEUE_MESSAGES);
        let thread = std::thread::Builder::new()
            .name("mocas-record".into())
            .spawn(move || writer.run(rx))
            .map_err(io_err(&first))?;
        Ok(Recorder {
            tx: Some(tx),
            thread: Some(thread),
            first,
            dropped: 0,
        })
    }

    /// The recording's first file.
    pub fn first_path(&self) -> &Path {
        &self.first
    }

    /// Messages dropped because the writer thread fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The writer thread's result, once it has stopped.
    fn stopped(&mut self) -> RecordError {
        self.tx = None;
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => RecordError::Write {
                path: self.first.clone(),
                error: mcap::McapError::AttemptedWriteAfterFailure,
            },
            _ => RecordError::Write {
                path: self.first.clone(),
                error: mcap::McapError::AttemptedWriteAfterFailure,
            },
        }
    }

    fn send(&mut self, channel: ChannelOf, time_ns: u64, data: Vec<u8>) -> Result<(), RecordError> {
        let Some(tx) = &self.tx else {
            return Err(self.stopped());
        };
        match tx.try_send(Op::Message { channel, time_ns, data }) {
            Ok(()) => Ok(()),
            Err(mpsc::TrySendError::Full(_)) => {
                if self.dropped == 0 {
                    tracing::warn!("recording: the disk is behind; dropping messages until it catches up");
                }
                self.dropped += 1;
                Ok(())
            }
            Err(mpsc::TrySendError::Disconnected(_)) => Err(self.stopped()),
        }
    }

    /// Bytes as read from the port.
    pub fn raw(&mut self, time_ns: u64, bytes: &[u8]) -> Result<(), RecordError> {
        self.send(|p| p.raw, time_ns, bytes.to_vec())
    }

    /// One calibrated sample: its forces and wrench.
    pub fn sample(&mut self, time_ns: u64, s: &TactileSample) -> Result<(), RecordError> {
        let data = serde_json::to_vec(&TaxelForces::of(s, None)).expect("numbers and arrays serialise");
        self.send(|p| p.taxels, time_ns, data)
    }

    /// The robot's frames.
    pub fn transforms(&mut self, time_ns: u64, frames: &FrameTransforms) -> Result<(), RecordError> {
        self.send(|p| p.tf, time_ns, scene::encode(frames))
    }

    /// The cover's scene.
    pub fn scene(&mut self, time_ns: u64, update: &SceneUpdate) -> Result<(), RecordError> {
        self.send(|p| p.cover, time_ns, scene::encode(update))
    }

    /// The arm's joints.
    pub fn joints(&mut self, time_ns: u64, joints: &JointStateJson) -> Result<(), RecordError> {
        let data = serde_json::to_vec(joints).expect("numbers serialise");
        self.send(|p| p.joints, time_ns, data)
    }

    /// The health.
    pub fn health(&mut self, time_ns: u64, h: &Health) -> Result<(), RecordError> {
        let data = serde_json::to_vec(h).expect("the health serialises");
        self.send(|p| p.health, time_ns, data)
    }

    /// A controller output.
    pub fn control(&mut self, time_ns: u64, c: &ControlOutput) -> Result<(), RecordError> {
        let data = serde_json::to_vec(c).expect("the controller output serialises");
        self.send(|p| p.control, time_ns, data)
    }

    /// Whether the recording is still going (the writer thread closes
    /// chunks and rotates files by itself); its error if it stopped.
    pub fn tick(&mut self) -> Result<(), RecordError> {
        match &self.thread {
            Some(t) if !t.is_finished() => Ok(()),
            _ => Err(self.stopped()),
        }
    }

    /// Writes what is queued, closes the open chunk, writes the summary and
    /// closes the file. Returns every file of the recording.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, RecordError> {
        self.close()
    }

    fn close(&mut self) -> Result<Vec<PathBuf>, RecordError> {
        if let Some(tx) = self.tx.take() {
            // Behind whatever is queued; a full queue waits for room.
            let _ = tx.send(Op::Finish);
        }
        if self.dropped > 0 {
            tracing::warn!("recording: {} messages dropped while the disk was behind", self.dropped);
        }
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(RecordError::Write {
                path: self.first.clone(),
                error: mcap::McapError::AttemptedWriteAfterFailure,
            }),
            None => Ok(Vec::new()),
        }
    }
}

impl Drop for Recorder {
    /// A recorder dropped on any path (an error, a task torn down) still
    /// leaves a complete file.
    fn drop(&mut self) {
        if self.thread.is_some() {
            if let Err(e) = self.close() {
                tracing::error!("recording: {e}");
            }
        }
    }
}

/// A recorded wrench, for comparing a replay with its recording.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
pub struct RecordedWrench {
    /// Device sequence.
    pub sequence: u32,
    /// Force along the base's x axis, N.
    pub fx: f64,
    /// Force along the base's y axis, N.
    pub fy: f64,
    /// Torque about the base's z axis, N·m.
    pub mz: f64,
}

/// What a recording holds, read back into memory (for tests and small
/// files; [`replay_file`] streams instead).
#[derive(Debug)]
pub struct Recording {
    /// `/mocas/raw` chunks with their log times (ns).
    pub raw: Vec<(u64, Vec<u8>)>,
    /// The wrenches as recorded (`/mocas/taxels`, or `/mocas/wrench` in
    /// files of the earlier formats).
    pub wrenches: Vec<RecordedWrench>,
    /// Messages per topic.
    pub counts: BTreeMap<String, usize>,
}

fn reader_options() -> LinearReaderOptions {
    LinearReaderOptions::default()
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(RECORD_LIMIT)
}

/// Streams the messages of `path` to `each` (topic, log time, data) in
/// file order; memory is bounded by a chunk. A file cut short is an error
/// after its last readable message.
pub fn for_each_message(
    path: &Path,
    mut each: impl FnMut(&str, u64, &[u8]) -> Result<(), RecordError>,
) -> Result<u64, RecordError> {
    let mut file = File::open(path).map_err(io_err(path))?;
    let mut magic = [0u8; 8];
    let n = read_up_to(&mut file, &mut magic).map_err(io_err(path))?;
    if n < magic.len() || magic != mcap::MAGIC {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    file.seek(SeekFrom::Start(0)).map_err(io_err(path))?;
    let mut messages = 0u64;
    for message in mcap::io::MessageReader::new_with_options(BufReader::with_capacity(1 << 16, file), reader_options())
    {
        let m = message.map_err(|error| RecordError::Damaged {
            path: path.to_path_buf(),
            messages,
            error,
        })?;
        messages += 1;
        each(&m.channel.topic, m.log_time, &m.data)?;
    }
    Ok(messages)
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Reads a recording into memory.
pub fn read(path: &Path) -> Result<Recording, RecordError> {
    let mut out = Recording {
        raw: Vec::new(),
        wrenches: Vec::new(),
        counts: BTreeMap::new(),
    };
    for_each_message(path, |topic, log_time, data| {
        *out.counts.entry(topic.to_string()).or_default() += 1;
        match topic {
            RAW_TOPIC => out.raw.push((log_time, data.to_vec())),
            WRENCH_TOPIC => out.wrenches.push(parse_wrench(path, data)?),
            TAXELS_TOPIC => out.wrenches.push(parse_taxels(path, data)?),
            _ => {}
        }
        Ok(())
    })?;
    Ok(out)
}

fn parse_wrench(path: &Path, data: &[u8]) -> Result<RecordedWrench, RecordError> {
    serde_json::from_slice(data).map_err(|error| RecordError::BadMessage {
        path: path.to_path_buf(),
        topic: WRENCH_TOPIC,
        error,
    })
}

/// The wrench of a `/mocas/taxels` message.
fn parse_taxels(path: &Path, data: &[u8]) -> Result<RecordedWrench, RecordError> {
    #[derive(Deserialize)]
    struct Taxels {
        sequence: u32,
        wrench: scene::WrenchJson,
    }
    let t: Taxels = serde_json::from_slice(data).map_err(|error| RecordError::BadMessage {
        path: path.to_path_buf(),
        topic: TAXELS_TOPIC,
        error,
    })?;
    Ok(RecordedWrench {
        sequence: t.sequence,
        fx: t.wrench.fx,
        fy: t.wrench.fy,
        mz: t.wrench.mz,
    })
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
    /// Messages per topic.
    pub topics: BTreeMap<String, usize>,
    /// The protocol version the recorded device's hello named.
    pub device_protocol: Option<u16>,
    /// That protocol is not this build's: the bridge used none of its
    /// samples live, and replay decodes none either.
    pub incompatible: bool,
    /// No hello this build can decode was recorded (a device of an older
    /// protocol, or a recording cut before it): no sample is used without
    /// one, live or in replay.
    pub no_hello: bool,
}

/// What a replay decodes with: the calibration and the cover's layout, and
/// the control rate its controller steps at. `From<&Config>` (in
/// `config`) takes them from a configuration.
#[derive(Clone, Debug)]
pub struct ReplaySettings {
    /// Counts to newtons.
    pub calibration: crate::pipeline::calibration::Calibration,
    /// Where the taxels are (for the wrench).
    pub geometry: crate::pipeline::geometry::Layout,
    /// The controller's step rate, Hz.
    pub control_rate_hz: f64,
}

/// A replay in progress: raw bytes in, samples and a comparison out.
struct Replayer<'a> {
    decoder: crate::pipeline::frames::FrameDecoder,
    controller: &'a mut dyn crate::control::Controller,
    dt: f64,
    now: Instant,
    /// Replayed (sequence, wrench) not yet compared.
    replayed: VecDeque<(u32, [f64; 3])>,
    /// Recorded wrenches not yet compared.
    recorded: VecDeque<RecordedWrench>,
    report: ReplayReport,
}

impl<'a> Replayer<'a> {
    fn new(settings: ReplaySettings, controller: &'a mut dyn crate::control::Controller) -> Replayer<'a> {
        use crate::pipeline::frames::FrameDecoder;
        use crate::pipeline::geometry::WrenchMap;
        Replayer {
            decoder: FrameDecoder::new(settings.calibration, WrenchMap::new(&settings.geometry)),
            controller,
            dt: 1.0 / settings.control_rate_hz,
            now: Instant::now(),
            replayed: VecDeque::new(),
            recorded: VecDeque::new(),
            report: ReplayReport::default(),
        }
    }

    fn raw(&mut self, bytes: &[u8], on_sample: &mut dyn FnMut(&TactileSample)) {
        let mut samples = Vec::new();
        self.decoder.feed(bytes, self.now, |s| samples.push(s), |_| {});
        self.report.incompatible = self.decoder.health().incompatible;
        self.report.no_hello = self.decoder.device_info().is_none();
        if let Some(info) = self.decoder.device_info() {
            self.report.device_protocol = Some(info.protocol_version);
        }
        for s in samples {
            self.report.samples += 1;
            self.step(&s);
            self.replayed.push_back((s.sequence, s.wrench.to_array()));
            on_sample(&s);
        }
        self.compare();
    }

    fn recorded(&mut self, w: RecordedWrench) {
        self.recorded.push_back(w);
        self.compare();
    }

    fn compare(&mut self) {
        while !self.replayed.is_empty() && !self.recorded.is_empty() {
            let (sequence, [fx, fy, mz]) = self.replayed.pop_front().expect("not empty");
            let recorded = self.recorded.pop_front().expect("not empty");
            self.report.compared += 1;
            let d = (fx - recorded.fx)
                .abs()
                .max((fy - recorded.fy).abs())
                .max((mz - recorded.mz).abs());
            if d != 0.0 || sequence != recorded.sequence {
                self.report.mismatches += 1;
            }
            self.report.max_difference = self.report.max_difference.max(d);
        }
    }

    fn step(&mut self, s: &TactileSample) {
        use crate::control::ControlInput;
        let out = if s.invalid {
            self.controller.halt();
            ControlOutput {
                stale: true,
                ..ControlOutput::default()
            }
        } else {
            let input = ControlInput {
                wrench: s.wrench,
                forces_n: s.forces_n,
                age: Duration::ZERO,
            };
            self.controller.step(&input, self.dt)
        };
        self.report.control_steps += 1;
        let v = out.base_velocity;
        self.report.max_base_speed = self.report.max_base_speed.max((v[0] * v[0] + v[1] * v[1]).sqrt());
    }
}

/// Feeds a recording's raw bytes through decoding, calibration
/// (`settings`, or a `&Config`) and `controller` (one step a sample);
/// returns the replayed samples and a comparison with the recorded wrench.
pub fn replay(
    recording: &Recording,
    settings: impl Into<ReplaySettings>,
    controller: &mut dyn crate::control::Controller,
) -> (Vec<TactileSample>, ReplayReport) {
    let mut r = Replayer::new(settings.into(), controller);
    let mut samples = Vec::new();
    for w in &recording.wrenches {
        r.recorded.push_back(*w);
    }
    for (_, bytes) in &recording.raw {
        r.raw(bytes, &mut |s| samples.push(s.clone()));
    }
    r.report.topics = recording.counts.clone();
    (samples, r.report)
}

/// Replays the file at `path` as it streams past (memory bounded by a
/// chunk, whatever the file's length): each replayed sample goes to
/// `on_sample`, and the report compares them with the recorded wrenches.
pub fn replay_file(
    path: &Path,
    settings: impl Into<ReplaySettings>,
    controller: &mut dyn crate::control::Controller,
    mut on_sample: impl FnMut(&TactileSample),
) -> Result<ReplayReport, RecordError> {
    let mut r = Replayer::new(settings.into(), controller);
    let mut topics = BTreeMap::new();
    for_each_message(path, |topic, _, data| {
        *topics.entry(topic.to_string()).or_default() += 1;
        match topic {
            RAW_TOPIC => r.raw(data, &mut on_sample),
            WRENCH_TOPIC => r.recorded(parse_wrench(path, data)?),
            TAXELS_TOPIC => r.recorded(parse_taxels(path, data)?),
            _ => {}
        }
        Ok(())
    })?;
    r.report.topics = topics;
    Ok(r.report)
}

/// The unfinished chunk at the end of a file cut short.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct UnfinishedChunk {
    /// Where it starts in the file.
    pub offset: u64,
    /// Bytes of it in the file.
    pub bytes: u64,
    /// Complete messages that could be decoded from what was written of it
    /// (lost: nothing checks them, so they are not copied).
    pub messages: u64,
    /// Log times of the first and last of them, ns.
    pub log_times: Option<(u64, u64)>,
}

/// What [`recover`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RecoverReport {
    /// Messages copied.
    pub recovered: u64,
    /// Of them, per topic.
    pub topics: BTreeMap<String, u64>,
    /// Log times of the first and last copied message, ns.
    pub log_times: Option<(u64, u64)>,
    /// Complete chunks in the input.
    pub chunks: u64,
    /// The input was a complete file (summary and end magic): nothing lost.
    pub complete: bool,
    /// Why reading stopped, when it stopped early.
    pub stopped: Option<String>,
    /// The chunk that was being written when the file was cut.
    pub unfinished: Option<UnfinishedChunk>,
    /// Bytes after the last complete record (the unfinished chunk included).
    pub unread_bytes: u64,
    /// The writer's chunk interval (its metadata), ms: the most of the
    /// recording the unfinished chunk can hold.
    pub chunk_interval_ms: Option<u64>,
}

impl RecoverReport {
    /// Messages known lost: those in the unfinished chunk.
    pub fn lost(&self) -> u64 {
        self.unfinished.as_ref().map_or(0, |u| u.messages)
    }
}

impl std::fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} messages recovered from {} complete chunks",
            self.recovered, self.chunks
        )?;
        if let Some((a, b)) = self.log_times {
            write!(f, " ({:.3} s)", (b - a) as f64 / 1e9)?;
        }
        if self.complete {
            return write!(f, "; the input was complete, nothing lost");
        }
        match &self.unfinished {
            Some(u) => {
                write!(
                    f,
                    "; lost: the unfinished chunk at byte {} ({} bytes",
                    u.offset, u.bytes
                )?;
                if let Some(ms) = self.chunk_interval_ms {
                    write!(f, ", at most {ms} ms of recording: chunks closed every {ms} ms")?;
                }
                write!(f, "; {} of its messages decodable", u.messages)?;
                if let Some((a, b)) = u.log_times {
                    write!(f, ", spanning {:.3} s", (b - a) as f64 / 1e9)?;
                }
                write!(f, ")")?;
                let rest = self.unread_bytes - u.bytes;
                if rest > 0 {
                    write!(f, " and {rest} bytes after it")?;
                }
            }
            None if self.unread_bytes > 0 => write!(f, "; {} bytes at the end unreadable", self.unread_bytes)?,
            None => write!(f, "; the file ends after a complete record (no summary): nothing lost")?,
        }
        if let Some(why) = &self.stopped {
            write!(f, "; reading stopped at: {why}")?;
        }
        Ok(())
    }
}

/// How the records of a file end: where the last complete one ends, and the
/// record cut short after it.
struct Layout {
    /// The writer's chunk interval, from its metadata record.
    chunk_interval_ms: Option<u64>,
    chunks: u64,
    complete: bool,
    end_of_complete: u64,
    cut: Option<(u64, u8, u64)>,
}

/// Walks the top-level records by their lengths (no decompression).
fn scan(path: &Path) -> Result<Layout, RecordError> {
    let mut file = File::open(path).map_err(io_err(path))?;
    let len = file.metadata().map_err(io_err(path))?.len();
    let mut r = BufReader::new(&mut file);
    let mut magic = [0u8; 8];
    if read_up_to(&mut r, &mut magic).map_err(io_err(path))? < 8 || magic != mcap::MAGIC {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mut at = 8u64;
    let mut layout = Layout {
        chunk_interval_ms: None,
        chunks: 0,
        complete: false,
        end_of_complete: at,
        cut: None,
    };
    loop {
        let mut head = [0u8; 9];
        let n = read_up_to(&mut r, &mut head).map_err(io_err(path))?;
        if n == 0 {
            break;
        }
        let body = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if n < 9 || body > len - at - 9 {
            layout.cut = Some((at, head[0], len - at));
            break;
        }
        match head[0] {
            op::CHUNK => layout.chunks += 1,
            op::FOOTER => {
                layout.complete = true;
            }
            op::METADATA if body < 1 << 16 => {
                let mut record = vec![0u8; body as usize];
                r.read_exact(&mut record).map_err(io_err(path))?;
                if let Some(ms) = metadata_value(&record, METADATA_NAME, CHUNK_INTERVAL_KEY) {
                    layout.chunk_interval_ms = ms.parse().ok();
                }
                at += 9 + body;
                layout.end_of_complete = at;
                continue;
            }
            _ => {}
        }
        at += 9 + body;
        layout.end_of_complete = at;
        r.seek_relative(body as i64).map_err(io_err(path))?;
        if layout.complete {
            break;
        }
    }
    Ok(layout)
}

/// The value of `key` in a metadata record's body named `name`
/// (name: string; metadata: map of string to string; strings are a u32
/// length and UTF-8; the map a u32 byte length and its pairs — MCAP
/// specification, "Metadata (op=0x0C)").
fn metadata_value(body: &[u8], name: &str, key: &str) -> Option<String> {
    fn string(b: &[u8]) -> Option<(&[u8], &[u8])> {
        let n = u32::from_le_bytes(b.get(..4)?.try_into().ok()?) as usize;
        let s = b.get(4..4 + n)?;
        Some((s, &b[4 + n..]))
    }
    let (n, rest) = string(body)?;
    if n != name.as_bytes() {
        return None;
    }
    let len = u32::from_le_bytes(rest.get(..4)?.try_into().ok()?) as usize;
    let mut map = rest.get(4..4 + len)?;
    while !map.is_empty() {
        let (k, after) = string(map)?;
        let (v, after) = string(after)?;
        if k == key.as_bytes() {
            return String::from_utf8(v.to_vec()).ok();
        }
        map = after;
    }
    None
}

/// Counts the complete messages in what was written of a chunk that was
/// cut short (`bytes`: the chunk record from its opcode on).
fn unfinished_chunk(offset: u64, bytes: &[u8]) -> UnfinishedChunk {
    let mut out = UnfinishedChunk {
        offset,
        bytes: bytes.len() as u64,
        ..UnfinishedChunk::default()
    };
    // Chunk: opcode, length u64, start u64, end u64, uncompressed size u64,
    // uncompressed CRC u32, compression string (u32 length), records
    // length u64, records (MCAP specification, "Chunk (op=0x06)").
    let body = bytes.get(9..).unwrap_or_default();
    let Some(name_len) = body
        .get(28..32)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
    else {
        return out;
    };
    let Some(name) = body.get(32..32 + name_len) else {
        return out;
    };
    let Some(data) = body.get(32 + name_len + 8..) else {
        return out;
    };
    let records: Vec<u8> = match name {
        b"" => data.to_vec(),
        b"zstd" => {
            let mut decoded = Vec::new();
            if let Ok(d) = zstd::stream::read::Decoder::new(data) {
                // A cut frame ends in an error; what came before it stands.
                let _ = d.take(UNFINISHED_LIMIT as u64).read_to_end(&mut decoded);
            }
            decoded
        }
        _ => return out,
    };
    let mut rest = records.as_slice();
    while rest.len() >= 9 {
        let len = u64::from_le_bytes(rest[1..9].try_into().expect("8 bytes"));
        if len > (rest.len() - 9) as u64 {
            break;
        }
        let (record, tail) = rest[9..].split_at(len as usize);
        // Message: channel u16, sequence u32, log time u64, …
        if rest[0] == op::MESSAGE && record.len() >= 14 {
            let t = u64::from_le_bytes(record[6..14].try_into().expect("8 bytes"));
            out.messages += 1;
            out.log_times = Some(match out.log_times {
                Some((a, b)) => (a.min(t), b.max(t)),
                None => (t, t),
            });
        }
        rest = tail;
    }
    out
}

/// Salvages a recording cut short (`kill -9`, a power cut, a full disk):
/// copies every message of every complete chunk of `input` into a new,
/// complete file `output` and reports what it could not copy.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecordError> {
    if input == output {
        return Err(RecordError::Option {
            key: "--recover OUT".into(),
            value: output.display().to_string(),
            problem: "must differ from the input".into(),
        });
    }
    let layout = scan(input)?;
    let file = File::open(input).map_err(io_err(input))?;
    let out_file = File::create(output).map_err(io_err(output))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(concat!("mocas ", env!("CARGO_PKG_VERSION"), " (recovered)"))
        .create(BufWriter::new(out_file))
        .map_err(write_err(output))?;
    let mut report = RecoverReport {
        chunk_interval_ms: layout.chunk_interval_ms,
        chunks: layout.chunks,
        complete: layout.complete,
        ..RecoverReport::default()
    };
    // Messages only after their chunk's CRC checks out; no end magic
    // needed.
    let options = reader_options()
        .with_prevalidate_chunk_crcs(true)
        .with_skip_end_magic(true);
    for message in mcap::io::MessageReader::new_with_options(BufReader::with_capacity(1 << 16, file), options) {
        match message {
            Ok(m) => {
                writer.write(&m).map_err(write_err(output))?;
                report.recovered += 1;
                *report.topics.entry(m.channel.topic.clone()).or_default() += 1;
                let t = m.log_time;
                report.log_times = Some(match report.log_times {
                    Some((a, b)) => (a.min(t), b.max(t)),
                    None => (t, t),
                });
            }
            Err(e) => {
                report.stopped = Some(e.to_string());
                break;
            }
        }
    }
    writer.finish().map_err(write_err(output))?;
    let mut inner = writer.into_inner();
    std::io::Write::flush(&mut inner).map_err(io_err(output))?;
    inner.get_ref().sync_data().map_err(io_err(output))?;
    if layout.complete {
        // A complete file reads to its end; anything the reader stopped at
        // is damage, not a cut.
        return Ok(report);
    }
    let len = std::fs::metadata(input).map_err(io_err(input))?.len();
    report.unread_bytes = len - layout.end_of_complete;
    if let Some((offset, op::CHUNK, bytes)) = layout.cut {
        let mut f = File::open(input).map_err(io_err(input))?;
        f.seek(SeekFrom::Start(offset)).map_err(io_err(input))?;
        let mut tail = Vec::new();
        f.take(bytes.min(RECORD_LIMIT as u64))
            .read_to_end(&mut tail)
            .map_err(io_err(input))?;
        report.unfinished = Some(unfinished_chunk(offset, &tail));
    }
    Ok(report)
}
