//! Bytes → samples: the protocol's de-framer, version check, sequence
//! tracking, calibration and the wrench, with the error counts as health.

use crate::calibration::Calibration;
use crate::clock::{Arrival, ClockMap, ClockSettings};
use crate::cover::{Cover, CoverSettings};
use crate::geometry::WrenchMap;
use crate::tactile::{FrameErrors, Health, TactileSample, TAXELS};
use mocas_protocol::frame::MAX_DEVICE_BODY_LEN;
use mocas_protocol::{
    schema_hash_accepted, Deframer, DeviceInfo, DeviceMessage, Event, Sample, StatusFlags, PROTOCOL_VERSION,
};
use std::time::{Duration, Instant};

/// What a chunk of bytes produced besides samples.
#[derive(Clone, Debug, PartialEq)]
pub enum Notice {
    /// The device said hello.
    Hello(DeviceInfo),
    /// The device reported an event.
    Event(Event),
    /// The device runs another protocol; its samples are ignored.
    Incompatible {
        /// Its protocol version.
        protocol_version: u16,
        /// Its schema hash.
        schema_hash: u32,
    },
}

/// How long a sample may go unseen in the sequence before a run of lower
/// sequence numbers counts as a restart of the numbering.
const SEQUENCE_RESTART_RUN: u32 = 1000;

/// The decoding stage.
pub struct FrameDecoder {
    deframer: Deframer<DeviceMessage, MAX_DEVICE_BODY_LEN>,
    calibration: Calibration,
    wrench: WrenchMap,
    sequence: Sequence,
    health: Health,
    info: Option<DeviceInfo>,
    /// A compatible hello has come since the stream (re)started.
    hello: bool,
    clock: ClockMap,
    /// Restarts inferred by the clock map and counted in the health.
    inferred_restarts: u64,
    epoch: Instant,
    staleness: Duration,
    rate_window: (Instant, u64),
    cover: Cover,
}

impl FrameDecoder {
    /// A decoder with the given calibration and layout, judging samples
    /// older than 20 ms stale (see [`FrameDecoder::set_staleness`]).
    pub fn new(calibration: Calibration, wrench: WrenchMap) -> Self {
        let now = Instant::now();
        FrameDecoder {
            deframer: Deframer::new(),
            calibration,
            wrench,
            sequence: Sequence::default(),
            health: Health {
                awaiting_hello: true,
                ..Health::default()
            },
            info: None,
            hello: false,
            clock: ClockMap::new(ClockSettings::default()),
            inferred_restarts: 0,
            epoch: now,
            staleness: Duration::from_millis(20),
            rate_window: (now, 0),
            cover: Cover::new(CoverSettings::default()),
        }
    }

    /// Baseline tracking and taxel health with these settings (default:
    /// [`CoverSettings::default`]).
    pub fn set_cover(&mut self, settings: CoverSettings) {
        self.cover = Cover::new(settings);
    }

    /// Replaces the calibration.
    pub fn set_calibration(&mut self, calibration: Calibration) {
        self.calibration = calibration;
    }

    /// Whether the cover stage wants a new baseline capture (the cover was
    /// not at rest after one); asking clears it. The caller sends
    /// `RecaptureBaseline`.
    pub fn take_recapture_request(&mut self) -> bool {
        self.cover.take_recapture_request()
    }

    /// Samples older than this when decoded count as
    /// [`Health::stale_dropped`].
    pub fn set_staleness(&mut self, staleness: Duration) {
        self.staleness = staleness;
    }

    /// Health so far (link fields are the link's to set).
    pub fn health(&self) -> &Health {
        &self.health
    }

    /// Mutable health, for the link state.
    pub fn health_mut(&mut self) -> &mut Health {
        &mut self.health
    }

    /// The device's last hello.
    pub fn device_info(&self) -> Option<&DeviceInfo> {
        self.info.as_ref()
    }

    /// No compatible hello has come since the stream started: samples are
    /// being ignored and the device should be asked for one.
    pub fn needs_hello(&self) -> bool {
        !self.hello
    }

    /// Forgets a partial frame, the sequence, the clock map and the hello
    /// (after a reconnect: it may be another board).
    pub fn reset_stream(&mut self) {
        self.deframer.reset();
        self.restart();
    }

    fn restart(&mut self) {
        self.cover.reset();
        self.sequence = Sequence::default();
        self.clock.reset();
        self.hello = false;
        self.health.awaiting_hello = true;
        self.health.clock_synced = false;
        self.health.sample_age_ms = None;
    }

    /// Decodes `bytes` received at `at`; calls `on_sample` for each sample
    /// and `on_notice` for everything else.
    pub fn feed(
        &mut self,
        bytes: &[u8],
        at: Instant,
        mut on_sample: impl FnMut(TactileSample),
        mut on_notice: impl FnMut(Notice),
    ) {
        let host_ns = i64::try_from(at.saturating_duration_since(self.epoch).as_nanos()).unwrap_or(i64::MAX);
        let mut deframer = std::mem::take(&mut self.deframer);
        for message in deframer.feed(bytes).flatten() {
            match message {
                DeviceMessage::Sample(sample) => {
                    let mapping = self.clock.observe(sample.timestamp_us, host_ns);
                    if mapping.kind == Arrival::Restart && self.clock.restarts() > self.inferred_restarts {
                        // A restart seen in the stamps: its Boot was lost.
                        self.inferred_restarts = self.clock.restarts();
                        self.health.device_restarts += 1;
                        self.sequence = Sequence::default();
                    }
                    if self.health.incompatible || !self.hello {
                        self.health.ignored += 1;
                        self.sequence.skip(&sample);
                        continue;
                    }
                    let taken = mapping.taken_ns.map(|ns| {
                        let back = Duration::from_nanos(host_ns.saturating_sub(ns).max(0) as u64);
                        at.checked_sub(back).unwrap_or(self.epoch)
                    });
                    let behind = self.sequence.track(&mut self.health, &sample) || mapping.kind == Arrival::Behind;
                    let mut s = Self::to_tactile(&self.calibration, &self.wrench, &sample, at);
                    let counts = self.cover.process(&sample, behind);
                    s.forces_n = self.calibration.forces_counts(&counts);
                    s.wrench = self.wrench.wrench(&s.forces_n);
                    s.taken = taken;
                    s.behind = behind;
                    if !behind {
                        let age = s.age(at);
                        self.health.sample_age_ms = age.map(|a| a.as_secs_f64() * 1000.0);
                        if age.is_some_and(|a| a > self.staleness) {
                            self.health.stale_dropped += 1;
                        }
                    }
                    on_sample(s);
                }
                DeviceMessage::Hello(info) => {
                    let ok = info.protocol_version == PROTOCOL_VERSION && schema_hash_accepted(info.schema_hash);
                    self.health.incompatible = !ok;
                    self.hello = ok;
                    self.health.awaiting_hello = false;
                    self.cover.on_out_of_range(info.sensor.out_of_range);
                    if !ok {
                        on_notice(Notice::Incompatible {
                            protocol_version: info.protocol_version,
                            schema_hash: info.schema_hash,
                        });
                    }
                    self.info = Some(info.clone());
                    on_notice(Notice::Hello(info));
                }
                DeviceMessage::Event(event) => {
                    self.cover.on_event(&event);
                    if matches!(event, Event::BusFault { .. }) {
                        self.health.bus_faults += 1;
                    }
                    if matches!(event, Event::Boot { .. }) {
                        // A reset restarts the sequence and the clock, and
                        // the board may have been reflashed: a new hello
                        // is needed (the firmware sends one after Boot).
                        self.health.device_restarts += 1;
                        self.restart();
                    }
                    on_notice(Notice::Event(event));
                }
            }
        }
        self.deframer = deframer;
        self.health.cover.clone_from(self.cover.health());
        self.health.clock_synced = self.clock.synced(host_ns);
        self.health.clock_drift_ppm = self.clock.drift_ppm();
        let stats = self.deframer.stats();
        self.health.errors = FrameErrors {
            cobs: stats.cobs,
            too_short: stats.too_short,
            crc: stats.crc,
            decode: stats.decode,
            overlong: stats.overlong,
        };
        let elapsed = at.saturating_duration_since(self.rate_window.0).as_secs_f64();
        if elapsed >= 1.0 {
            self.health.frame_rate_hz = self.health.frames.saturating_sub(self.rate_window.1) as f64 / elapsed;
            self.rate_window = (at, self.health.frames);
        }
    }

    /// One sample as the tactile state holds it, calibrated: forces, wrench,
    /// validity.
    #[inline]
    pub fn to_tactile(calibration: &Calibration, wrench: &WrenchMap, sample: &Sample, at: Instant) -> TactileSample {
        let mut deltas = [0i16; TAXELS];
        deltas.copy_from_slice(&sample.deltas[..TAXELS]);
        let forces_n = calibration.forces(&deltas);
        let invalid = sample.status.0
            & (StatusFlags::I2C_ERROR | StatusFlags::BASELINE_CAPTURING | StatusFlags::OVER_CURRENT)
            != 0;
        TactileSample {
            sequence: sample.sequence,
            device_time_us: sample.timestamp_us,
            received: at,
            taken: None,
            behind: false,
            deltas,
            forces_n,
            wrench: wrench.wrench(&forces_n),
            invalid,
            status: sample.status.0,
        }
    }
}

/// Sequence bookkeeping: lost frames are gaps the device's drop count does
/// not explain.
#[derive(Clone, Copy, Debug, Default)]
struct Sequence {
    /// Newest sequence number and the device's drop count with it.
    newest: Option<(u32, u32)>,
    /// Samples in a row numbered before the newest.
    behind_run: u32,
}

impl Sequence {
    /// Follows a sample that is not used (incompatible device, no hello):
    /// the next used one is compared with it, so ignored samples are not
    /// counted as lost later.
    fn skip(&mut self, sample: &Sample) {
        self.newest = Some((sample.sequence, sample.dropped_frames));
        self.behind_run = 0;
    }

    /// Counts one sample; `true` if it is numbered at or before the newest
    /// (a repeat, a reorder, or a restart not yet confirmed).
    fn track(&mut self, health: &mut Health, sample: &Sample) -> bool {
        health.frames += 1;
        let Some((seq, dropped)) = self.newest else {
            self.skip(sample);
            return false;
        };
        let step = sample.sequence.wrapping_sub(seq) as i32;
        if step <= 0 {
            health.out_of_order += 1;
            self.behind_run += 1;
            if self.behind_run >= SEQUENCE_RESTART_RUN {
                // The numbering restarted and stayed there: follow it.
                self.skip(sample);
            }
            return true;
        }
        let gap = u64::from(step as u32 - 1);
        let device = match sample.dropped_frames.checked_sub(dropped) {
            Some(d) => u64::from(d),
            None => {
                // The counter went down: it was reset, it did not wrap.
                health.counter_resets += 1;
                0
            }
        };
        // A huge gap is a device restart we did not see, not a loss.
        if gap < 1 << 20 {
            let device = device.min(gap);
            health.lost += gap - device;
            health.device_dropped += device;
        }
        self.skip(sample);
        false
    }
}
