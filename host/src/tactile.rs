//! The tactile sample and its health: plain data that the link side
//! produces and control, outputs and simulation consume. This module uses
//! nothing else of the crate, so control and model code never reach into
//! the serial link.

use serde::Serialize;
use std::time::Instant;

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
        self.cobs + self.too_short + self.crc + self.decode + self.overlong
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

/// What consumers read: the latest sample (if any) and the health.
#[derive(Clone, Debug, Default)]
pub struct TactileState {
    /// The newest sample.
    pub sample: Option<TactileSample>,
    /// Link and sensor health.
    pub health: Health,
}
