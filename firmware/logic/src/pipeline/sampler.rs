//! From a burst read to a [`Sample`]: baseline, delta, filter, saturation,
//! sequence number and drop count.

use super::baseline::{BaselineCapture, CaptureStep};
use super::filter::LowPass;
use crate::mpr121::RawReading;
use mocas_protocol::{Event, Sample, StatusFlags, MAX_ELECTRODES};

/// The MPR121's filtered data is 10 bits.
pub const DATA_MAX: u16 = 1023;

/// Pipeline settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SamplerConfig {
    /// Electrodes in use (1..=12).
    pub electrodes: u8,
    /// Readings averaged into a baseline (64 = 64 ms at 1 kHz).
    pub baseline_readings: u16,
    /// Largest max−min an electrode may show during a capture, in counts.
    /// The at-rest noise of the cover is ±1–2 counts; a touch is tens.
    pub baseline_max_spread: u16,
    /// Low-pass shift (0 = off).
    pub filter_shift: u8,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        SamplerConfig {
            electrodes: 11,
            baseline_readings: 64,
            baseline_max_spread: 8,
            filter_shift: 0,
        }
    }
}

/// The sampling pipeline state.
#[derive(Clone, Debug)]
pub struct Sampler {
    electrodes: usize,
    baseline: [u16; MAX_ELECTRODES],
    /// The capture, reused in place (it is about a hundred bytes: moving
    /// an `Option` of it costs the AVR RAM and code).
    capture: BaselineCapture,
    capturing: bool,
    filter: LowPass,
    sequence: u32,
    dropped: u32,
    last_deltas: [i16; MAX_ELECTRODES],
    not_at_rest: bool,
}

impl Sampler {
    /// A pipeline that starts with a baseline capture.
    pub fn new(config: SamplerConfig) -> Self {
        let capture = BaselineCapture::new(config.baseline_readings, config.baseline_max_spread);
        Sampler {
            electrodes: usize::from(config.electrodes.clamp(1, 12)),
            baseline: [0; MAX_ELECTRODES],
            capture,
            capturing: true,
            filter: LowPass::new(config.filter_shift),
            sequence: 0,
            dropped: 0,
            last_deltas: [0; MAX_ELECTRODES],
            not_at_rest: false,
        }
    }

    /// Starts a new baseline capture; deltas read zero until it locks.
    pub fn recapture_baseline(&mut self) {
        self.capture.restart();
        self.capturing = true;
    }

    /// Whether a capture is running.
    pub fn capturing(&self) -> bool {
        self.capturing
    }

    /// The locked baseline (zeros before the first capture ends).
    pub fn baseline(&self) -> &[u16; MAX_ELECTRODES] {
        &self.baseline
    }

    /// The low-pass filter.
    pub fn filter_mut(&mut self) -> &mut LowPass {
        &mut self.filter
    }

    /// The low-pass shift in force.
    pub fn filter_shift(&self) -> u8 {
        self.filter.shift()
    }

    /// Counts a sample the transport could not take.
    pub fn count_dropped(&mut self) {
        self.dropped = self.dropped.wrapping_add(1);
    }

    /// Counts a sample period that produced no reading at all (the board
    /// could not start its read): the sequence number moves on and the drop
    /// count with it, so the host sees an explained gap.
    pub fn skip(&mut self) {
        self.sequence = self.sequence.wrapping_add(1);
        self.count_dropped();
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }

    /// Turns one reading (or `None` when the bus failed) taken at
    /// `timestamp_us` into a sample, and an event when a capture ended or
    /// was refused.
    pub fn process(&mut self, reading: Option<&RawReading>, timestamp_us: u32) -> (Sample, Option<Event>) {
        let mut sample = Sample::default();
        let event = self.process_into(reading, timestamp_us, &mut sample);
        (sample, event)
    }

    /// [`Sampler::process`] writing into `out`, so that the firmware's hot
    /// path builds the sample where it is encoded instead of moving it.
    pub fn process_into(&mut self, reading: Option<&RawReading>, timestamp_us: u32, out: &mut Sample) -> Option<Event> {
        let mut status = StatusFlags::empty();
        let mut event = None;
        match reading {
            None => {
                status.insert(StatusFlags::I2C_ERROR);
                out.deltas = self.last_deltas;
            }
            Some(reading) => {
                status.set(StatusFlags::OVER_CURRENT, reading.over_current);
                status.set(StatusFlags::OUT_OF_RANGE, reading.out_of_range != 0);
                let n = self.electrodes;
                let saturated = reading.filtered[..n].iter().any(|&v| v == 0 || v >= DATA_MAX);
                status.set(StatusFlags::SATURATED, saturated);
                if self.capturing {
                    match self.capture.add(&reading.filtered, n) {
                        CaptureStep::InProgress => {}
                        CaptureStep::NotAtRest { spread, electrode } => {
                            self.not_at_rest = true;
                            event = Some(Event::BaselineNotAtRest { spread, electrode });
                        }
                        CaptureStep::Locked { baseline, spread } => {
                            self.baseline = baseline;
                            self.capturing = false;
                            self.not_at_rest = false;
                            self.filter.reset();
                            event = Some(Event::BaselineCaptured { baseline, spread });
                        }
                    }
                }
                out.deltas = [0; MAX_ELECTRODES];
                if !self.capturing {
                    for e in 0..n {
                        // Both are 10-bit, so the difference fits an i16.
                        out.deltas[e] = self.baseline[e] as i16 - reading.filtered[e] as i16;
                    }
                    self.filter.apply(&mut out.deltas);
                }
                self.last_deltas = out.deltas;
            }
        }
        status.set(StatusFlags::BASELINE_CAPTURING, self.capturing);
        status.set(StatusFlags::NOT_AT_REST, self.not_at_rest);
        status.set(StatusFlags::FILTERED, self.filter.shift() > 0);
        out.sequence = self.sequence;
        out.timestamp_us = timestamp_us;
        out.status = status;
        out.dropped_frames = self.dropped;
        self.sequence = self.sequence.wrapping_add(1);
        event
    }
}
