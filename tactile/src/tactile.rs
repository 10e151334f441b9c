//! The tactile sample and its health: plain data that the link side
//! produces and control, outputs and simulation consume. This module uses
//! nothing else of the crate, so control and model code never reach into
//! the serial link.

use serde::Serialize;
use std::time::{Duration, Instant};

/// Taxels on the MOCA-S cover.
pub const TAXELS: usize = 11;

/// A planar wrench on the mobile base, in the base frame (x forward, y left,
/// z up): forces in newtons, torque in newton-metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Wrench {
    /// Force along x.
    pub fx: f64,
    /// Force along y.
    pub fy: f64,
    /// Torque about z.
    pub mz: f64,
}

impl Wrench {
    /// As an array `[fx, fy, mz]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.fx, self.fy, self.mz]
    }
}

/// Error counts of the byte stream, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FrameErrors {
    /// Invalid COBS.
    pub cobs: u32,
    /// Too short for a payload and CRC.
    pub too_short: u32,
    /// CRC mismatch.
    pub crc: u32,
    /// Good CRC, undecodable payload.
    pub decode: u32,
    /// Longer than any valid frame.
    pub overlong: u32,
}

impl FrameErrors {
    /// All of them.
    pub fn total(&self) -> u32 {
        self.cobs
            .saturating_add(self.too_short)
            .saturating_add(self.crc)
            .saturating_add(self.decode)
            .saturating_add(self.overlong)
    }
}

/// How the link and the sensor are doing.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Health {
    /// A port is open and bytes are arriving.
    pub link_up: bool,
    /// Times the link was (re)opened.
    pub connects: u32,
    /// Sample frames decoded since start.
    pub frames: u64,
    /// Damaged frames by kind.
    pub errors: FrameErrors,
    /// Samples missing from the sequence that the device did not report as
    /// dropped: lost on the link.
    pub lost: u64,
    /// Samples the device reported dropping.
    pub device_dropped: u64,
    /// Bus faults the device reported.
    pub bus_faults: u64,
    /// Frames per second over the last second.
    pub frame_rate_hz: f64,
    /// The device's protocol does not match ours; its samples are ignored.
    pub incompatible: bool,
    /// No hello has come from the device since the link opened or the
    /// device rebooted: its version is unchecked, so its samples are
    /// ignored (the bridge keeps asking for a hello).
    pub awaiting_hello: bool,
    /// Samples ignored because the device was incompatible or had not said
    /// hello. They are neither frames nor losses.
    pub ignored: u64,
    /// Samples numbered or stamped before the newest one already seen
    /// (reordered, repeated, or a restart not yet confirmed): never used as
    /// the newest state, and never counted as losses.
    pub out_of_order: u64,
    /// Times the device's drop counter went down (a reset of the counter,
    /// not 2³² − 1 drops).
    pub counter_resets: u64,
    /// Device restarts seen: `Boot` events, and restarts inferred from the
    /// stamps when the `Boot` event was lost.
    pub device_restarts: u64,
    /// Samples that were already older than the staleness limit when they
    /// were decoded, by the device's clock (a backlog): never acted on.
    pub stale_dropped: u64,
    /// Age of the newest sample when it was decoded, by the device's clock
    /// mapped onto the host's, ms; `None` while the clock map settles.
    pub sample_age_ms: Option<f64>,
    /// The device-to-host clock map has settled.
    pub clock_synced: bool,
    /// The device clock's drift against the host's, ppm (positive: the
    /// device runs slow).
    pub clock_drift_ppm: f64,
    /// Each taxel's health, baseline offset and age.
    pub cover: CoverHealth,
}

/// What is known about one taxel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TaxelCondition {
    /// Healthy: its force is used.
    #[default]
    Ok,
    /// Open or broken electrode, unplugged cable: the reading rose far
    /// above the baseline (a large negative delta) or reached the ADC's top.
    Open,
    /// Shorted: the reading is 0 (or the delta impossibly large).
    Shorted,
    /// At an end of the ADC's range (0 or 1023): its force is a bound only.
    Saturated,
    /// The reading has not changed at all for longer than noise allows.
    Stuck,
    /// Noise far above the level learned at rest.
    Noisy,
    /// The chip reports the electrode out of range (auto-configuration).
    OutOfRange,
    /// The cover was touched while its baseline was captured, and retries
    /// did not help: the baseline may hold a push.
    TouchedAtStart,
}

impl TaxelCondition {
    /// Whether the taxel's force can be used.
    pub fn healthy(self) -> bool {
        self == TaxelCondition::Ok
    }

    /// A short label.
    pub fn label(self) -> &'static str {
        match self {
            TaxelCondition::Ok => "ok",
            TaxelCondition::Open => "open",
            TaxelCondition::Shorted => "shorted",
            TaxelCondition::Saturated => "saturated",
            TaxelCondition::Stuck => "stuck",
            TaxelCondition::Noisy => "noisy",
            TaxelCondition::OutOfRange => "out_of_range",
            TaxelCondition::TouchedAtStart => "touched_at_start",
        }
    }
}

/// One taxel's health and baseline tracking.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TaxelHealth {
    /// Its condition.
    pub condition: TaxelCondition,
    /// The host's correction to the device's baseline, counts (subtracted
    /// from the delta; positive: the reading fell since the capture).
    pub offset_counts: f64,
    /// Time since the offset was last corrected at rest, s.
    pub offset_age_s: f64,
    /// The drift rate the tracker follows, counts a minute.
    pub drift_counts_per_min: f64,
    /// Noise now (from sample-to-sample changes), counts.
    pub noise_counts: f64,
    /// The noise learned at rest after the capture, counts (0 until learned).
    pub learned_noise_counts: f64,
    /// Faults reported on this taxel since start.
    pub faults: u32,
}

/// The cover's health: per taxel, and which taxels leave their side blind.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CoverHealth {
    /// T1 first.
    pub taxels: [TaxelHealth; TAXELS],
    /// Bit i: taxel i is not healthy; its force is not used and the base
    /// may move towards it only at the blind speed.
    pub blind: u16,
    /// Baseline tracking is running (a baseline is locked).
    pub tracking: bool,
    /// Baseline recaptures the host asked for because the cover was not at
    /// rest after a capture.
    pub recaptures_requested: u32,
    /// Capture attempts the device discarded because the cover moved.
    pub not_at_rest_captures: u32,
    /// Level shifts taken into the offset (a flat reading off rest).
    pub rezeros: u32,
}

/// One calibrated sample.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TactileSample {
    /// Device sequence number.
    pub sequence: u32,
    /// Device clock, µs (wrapping).
    pub device_time_us: u32,
    /// When the frame was decoded on the host.
    #[serde(skip)]
    pub received: Instant,
    /// When the device took the sample, on the host's clock (the device's
    /// stamp through the clock map); `None` while the map settles, and then
    /// the sample has no known age and is never fresh.
    #[serde(skip)]
    pub taken: Option<Instant>,
    /// Numbered or stamped before a sample already seen: older data, never
    /// the newest state.
    pub behind: bool,
    /// Raw deltas, counts.
    pub deltas: [i16; TAXELS],
    /// Calibrated normal force per taxel, N (T1 first).
    pub forces_n: [f64; TAXELS],
    /// The base wrench of the paper's eq. 4.
    pub wrench: Wrench,
    /// The sample's data is not trustworthy (bus error, baseline capture,
    /// over-current): consumers treat it as missing.
    pub invalid: bool,
    /// The device's raw status bits.
    pub status: u16,
}

impl TactileSample {
    /// Its age at `now` by the device's clock; `None` if unknown.
    pub fn age(&self, now: Instant) -> Option<Duration> {
        self.taken.map(|t| now.saturating_duration_since(t))
    }
}

/// What consumers read: the latest sample (if any) and the health.
#[derive(Clone, Debug, Default)]
pub struct TactileState {
    /// The newest sample.
    pub sample: Option<TactileSample>,
    /// Link and sensor health.
    pub health: Health,
}
