//! What a cover does over a working day that a fresh one does not: slow
//! drift of each electrode's reading (temperature, humidity), occasional
//! steps (a cable moved), and electrode faults (unplugged, shorted, stuck,
//! noisy). Foam creep under a held load is the foam's, in
//! [`crate::sim::SimSensor`].
//!
//! Every parameter is ours: no data sheet or paper gives a drift rate for
//! this cover. They are inputs, so a test can run a tracker over a range of
//! them rather than over one point chosen to suit it.

/// Drift of one electrode's reading, in ADC counts added to the chip's
/// noise-free reading before filtering and clamping (positive: the reading
/// rises, which the firmware's `baseline − data` turns into a negative
/// delta).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ElectrodeDrift {
    /// Linear ramp, counts a minute (a temperature ramp).
    pub ramp_counts_per_min: f64,
    /// A slow swing: amplitude in counts …
    pub wave_amplitude_counts: f64,
    /// … its period, s (0 or less: no swing) …
    pub wave_period_s: f64,
    /// … and its phase, rad.
    pub wave_phase_rad: f64,
    /// Steps: at `.0` s the reading moves by `.1` counts for good.
    pub steps: Vec<(f64, f64)>,
}

impl ElectrodeDrift {
    /// The offset in counts at time `t_s` (simulation time, s).
    pub fn offset_counts(&self, t_s: f64) -> f64 {
        let mut c = self.ramp_counts_per_min * t_s / 60.0;
        if self.wave_period_s > 0.0 {
            let w = 2.0 * core::f64::consts::PI / self.wave_period_s;
            // Starts at 0: sin(wt + φ) − sin(φ).
            c += self.wave_amplitude_counts * ((w * t_s + self.wave_phase_rad).sin() - self.wave_phase_rad.sin());
        }
        for &(at, size) in &self.steps {
            if t_s >= at {
                c += size;
            }
        }
        if c.is_finite() {
            c
        } else {
            0.0
        }
    }
}

/// A fault of one electrode or its cable.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum ElectrodeFault {
    /// Works.
    #[default]
    None,
    /// Unplugged or broken: only `pf` of board-side capacitance is left
    /// (the reading shoots up, to the ADC's end for a small `pf`).
    Open {
        /// Capacitance left on the pin, pF.
        pf: f64,
    },
    /// Shorted to ground: the electrode never charges, the reading is 0.
    ShortToGround,
    /// The channel's result no longer changes: the filtered data holds its
    /// last value.
    Stuck,
    /// Extra noise (a loose connector, interference), standard deviation in
    /// counts, on top of the chip's own.
    Noisy {
        /// Added standard deviation, counts.
        counts: f64,
    },
}

/// The drift and faults of all twelve electrodes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DriftModel {
    /// Per electrode, ELE0 first.
    pub electrodes: [ElectrodeDrift; 12],
}

impl DriftModel {
    /// Offset of electrode `e` at `t_s`, counts (0 for `e` ≥ 12).
    pub fn offset_counts(&self, e: usize, t_s: f64) -> f64 {
        self.electrodes.get(e).map_or(0.0, |d| d.offset_counts(t_s))
    }

    /// Whether any electrode drifts at all.
    pub fn is_quiet(&self) -> bool {
        self.electrodes.iter().all(|d| {
            d.ramp_counts_per_min == 0.0
                && (d.wave_amplitude_counts == 0.0 || d.wave_period_s <= 0.0)
                && d.steps.is_empty()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_follow_ramp_wave_and_steps() {
        let d = ElectrodeDrift {
            ramp_counts_per_min: 6.0,
            wave_amplitude_counts: 10.0,
            wave_period_s: 600.0,
            wave_phase_rad: 0.3,
            steps: vec![(100.0, -4.0)],
        };
        assert_eq!(d.offset_counts(0.0), 0.0);
        // A quarter period of the swing: its amplitude, less its start.
        let expected = 6.0 * 150.0 / 60.0 + 10.0 * ((core::f64::consts::FRAC_PI_2 + 0.3).sin() - 0.3f64.sin()) - 4.0;
        assert!((d.offset_counts(150.0) - expected).abs() < 1e-9);
        assert!((d.offset_counts(99.999) - d.offset_counts(100.0) - 4.0).abs() < 1e-3);
        assert!(DriftModel::default().is_quiet());
        assert_eq!(DriftModel::default().offset_counts(20, 5.0), 0.0);
    }
}
