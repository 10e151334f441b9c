//! Baseline capture: the at-rest level of each electrode, averaged at the full
//! 10-bit resolution, refused if the cover moved while it was taken.

use mocas_protocol::MAX_ELECTRODES;

/// Result of adding one reading to a capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaptureStep {
    /// More readings needed.
    InProgress,
    /// The capture finished and the cover was at rest.
    Locked {
        /// The baseline per electrode, rounded to the nearest count.
        baseline: [u16; MAX_ELECTRODES],
        /// The largest max−min of one electrode during the capture.
        spread: u16,
    },
    /// The cover moved: the capture was discarded and starts again.
    NotAtRest {
        /// The largest max−min seen.
        spread: u16,
        /// On this electrode (0-based).
        electrode: u8,
    },
}

/// An averaging capture over a fixed number of readings.
#[derive(Clone, Debug)]
pub struct BaselineCapture {
    readings: u16,
    max_spread: u16,
    count: u16,
    sum: [u32; MAX_ELECTRODES],
    min: [u16; MAX_ELECTRODES],
    max: [u16; MAX_ELECTRODES],
}

impl BaselineCapture {
    /// A capture that averages `readings` readings (at least 1, rounded
    /// down to a power of two so that the average is a shift) and rejects
    /// the result if any electrode spans more than `max_spread` counts.
    pub fn new(readings: u16, max_spread: u16) -> Self {
        BaselineCapture {
            readings: 1 << (15 - readings.max(1).leading_zeros()),
            max_spread,
            count: 0,
            sum: [0; MAX_ELECTRODES],
            min: [u16::MAX; MAX_ELECTRODES],
            max: [0; MAX_ELECTRODES],
        }
    }

    /// Starts over with no readings (in place: no copy of the struct).
    pub fn restart(&mut self) {
        self.count = 0;
        self.sum = [0; MAX_ELECTRODES];
        self.min = [u16::MAX; MAX_ELECTRODES];
        self.max = [0; MAX_ELECTRODES];
    }

    /// Adds the filtered data of the first `electrodes` electrodes.
    pub fn add(&mut self, filtered: &[u16; MAX_ELECTRODES], electrodes: usize) -> CaptureStep {
        let n = electrodes.min(MAX_ELECTRODES);
        for e in 0..n {
            let v = filtered[e];
            self.sum[e] += u32::from(v);
            self.min[e] = self.min[e].min(v);
            self.max[e] = self.max[e].max(v);
        }
        self.count += 1;
        let (spread, electrode) = (0..n)
            .map(|e| (self.max[e] - self.min[e], e as u8))
            .fold((0, 0), |best, x| if x.0 > best.0 { x } else { best });
        if spread > self.max_spread {
            self.restart();
            return CaptureStep::NotAtRest { spread, electrode };
        }
        if self.count < self.readings {
            return CaptureStep::InProgress;
        }
        let mut baseline = [0u16; MAX_ELECTRODES];
        // The count is a power of two: the average is a shift. (Eleven long
        // divisions took the AVR about 1.7 ms, and the sample periods of
        // the lock missed their frames.)
        let shift = self.count.trailing_zeros();
        let half = u32::from(self.count) >> 1;
        for e in 0..n {
            baseline[e] = ((self.sum[e] + half) >> shift) as u16;
        }
        self.restart();
        CaptureStep::Locked { baseline, spread }
    }
}
