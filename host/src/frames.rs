//! Bytes → samples: the protocol's de-framer, version check, sequence
//! tracking, calibration and the wrench, with the error counts as health.

use crate::calibration::Calibration;
use crate::geometry::WrenchMap;
use crate::tactile::{FrameErrors, Health, TactileSample, TAXELS};
use mocas_protocol::frame::MAX_DEVICE_BODY_LEN;
use mocas_protocol::{Deframer, DeviceInfo, DeviceMessage, Event, Sample, StatusFlags, PROTOCOL_VERSION, SCHEMA_HASH};
use std::time::Instant;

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

/// The decoding stage.
pub struct FrameDecoder {
    deframer: Deframer<DeviceMessage, MAX_DEVICE_BODY_LEN>,
    calibration: Calibration,
    wrench: WrenchMap,
    last: Option<(u32, u32)>,
    health: Health,
    info: Option<DeviceInfo>,
    rate_window: (Instant, u64),
}

impl FrameDecoder {
    /// A decoder with the given calibration and layout.
    pub fn new(calibration: Calibration, wrench: WrenchMap) -> Self {
        FrameDecoder {
            deframer: Deframer::new(),
            calibration,
            wrench,
            last: None,
            health: Health::default(),
            info: None,
            rate_window: (Instant::now(), 0),
        }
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

    /// Forgets a partial frame and the sequence (after a reconnect).
    pub fn reset_stream(&mut self) {
        self.deframer.reset();
        self.last = None;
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
        let FrameDecoder {
            deframer,
            calibration,
            wrench,
            last,
            health,
            info: device_info,
            ..
        } = self;
        for message in deframer.feed(bytes).flatten() {
            match message {
                DeviceMessage::Sample(sample) => {
                    if health.incompatible {
                        continue;
                    }
                    let s = Self::calibrate(calibration, wrench, &sample, at);
                    track(last, health, &sample);
                    on_sample(s);
                }
                DeviceMessage::Hello(info) => {
                    let ok = info.protocol_version == PROTOCOL_VERSION && info.schema_hash == SCHEMA_HASH;
                    health.incompatible = !ok;
                    if !ok {
                        on_notice(Notice::Incompatible {
                            protocol_version: info.protocol_version,
                            schema_hash: info.schema_hash,
                        });
                    }
                    *device_info = Some(info.clone());
                    on_notice(Notice::Hello(info));
                }
                DeviceMessage::Event(event) => {
                    if matches!(event, Event::BusFault { .. }) {
                        health.bus_faults += 1;
                    }
                    if matches!(event, Event::Boot { .. }) {
                        // A reset restarts the sequence.
                        *last = None;
                    }
                    on_notice(Notice::Event(event));
                }
            }
        }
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
            self.health.frame_rate_hz = (self.health.frames - self.rate_window.1) as f64 / elapsed;
            self.rate_window = (at, self.health.frames);
        }
    }

    /// Calibrates one sample: forces, wrench, validity.
    #[inline]
    pub fn calibrate(calibration: &Calibration, wrench: &WrenchMap, sample: &Sample, at: Instant) -> TactileSample {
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
fn track(last: &mut Option<(u32, u32)>, health: &mut Health, sample: &Sample) {
    health.frames += 1;
    if let Some((seq, dropped)) = *last {
        let gap = u64::from(sample.sequence.wrapping_sub(seq).wrapping_sub(1));
        let device = u64::from(sample.dropped_frames.wrapping_sub(dropped));
        // A huge gap is a device restart we did not see, not a loss.
        if gap < 1 << 20 {
            health.lost += gap.saturating_sub(device);
            health.device_dropped += device;
        }
    }
    *last = Some((sample.sequence, sample.dropped_frames));
}
