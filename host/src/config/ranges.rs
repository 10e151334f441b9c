//! The allowed range of every number in the configuration, and the checks
//! that refuse a value outside it (NaN included) with the key, the value
//! and the range.

use super::{AdmittanceConfig, ConfigError};

/// An allowed closed range of a setting, with its unit for messages.
#[derive(Clone, Copy)]
pub(super) struct Range<T> {
    min: T,
    max: T,
    unit: &'static str,
}

pub(super) const RATE_HZ: Range<f64> = Range {
    min: 1.0,
    max: 10_000.0,
    unit: "Hz",
};
pub(super) const STALENESS_MS: Range<f64> = Range {
    min: 0.1,
    max: 1000.0,
    unit: "ms",
};
pub(super) const BAUD: Range<u64> = Range {
    min: 300,
    max: 4_000_000,
    unit: "baud",
};
pub(super) const HEARTBEAT_MS: Range<u64> = Range {
    min: 10,
    max: 60_000,
    unit: "ms",
};
pub(super) const BACKOFF_MS: Range<u64> = Range {
    min: 1,
    max: 60_000,
    unit: "ms",
};
pub(super) const DEADBAND_COUNTS: Range<f64> = Range {
    min: 0.0,
    max: 100.0,
    unit: "counts",
};
pub(super) const MAX_FORCE_N: Range<f64> = Range {
    min: 1.0,
    max: 2000.0,
    unit: "N",
};
/// Taxel positions: the MOCA-S base is 0.72 × 0.58 m; 5 m allows any
/// mobile base without letting a typo through.
pub(super) const POSITION_M: Range<f64> = Range {
    min: -5.0,
    max: 5.0,
    unit: "m",
};
pub(super) const ANGLE_DEG: Range<f64> = Range {
    min: -360.0,
    max: 360.0,
    unit: "degrees",
};
pub(super) const STIFFNESS: Range<f64> = Range {
    min: 0.0,
    max: 100_000.0,
    unit: "N/m or N·m/rad",
};
pub(super) const DAMPING: Range<f64> = Range {
    min: 0.0,
    max: 10_000.0,
    unit: "N·s/m or N·m·s/rad",
};
pub(super) const HEADING_MARGIN: Range<f64> = Range {
    min: 0.0,
    max: 10.0,
    unit: "rad",
};
/// Joint-limit avoidance's margin inside each limit: joint 4, the narrowest
/// of the FR3 and the Panda, travels about 2.9 rad (host/robots/*.urdf), so
/// a margin beyond 1 rad on each side would leave it almost no free travel.
pub(super) const JOINT_LIMIT_MARGIN: Range<f64> = Range {
    min: 0.0,
    max: 1.0,
    unit: "rad",
};
pub(super) const CONTACT_YIELD_N: Range<f64> = Range {
    min: 0.0,
    max: 1000.0,
    unit: "N",
};
pub(super) const ETA: Range<f64> = Range {
    min: 0.001,
    max: 1000.0,
    unit: "",
};
const MASS: Range<f64> = Range {
    min: 0.01,
    max: 10_000.0,
    unit: "kg or kg·m²",
};
const BASE_DAMPING: Range<f64> = Range {
    min: 0.001,
    max: 100_000.0,
    unit: "N·s/m or N·m·s/rad",
};
/// Base limits: the SUMMIT-XL STEEL driver accepts ±1.0 m/s and ±1.5 rad/s
/// ([`crate::model::base`]); 10 leaves room for other
/// bases while rejecting nonsense.
const BASE_VELOCITY: Range<f64> = Range {
    min: 0.001,
    max: 10.0,
    unit: "m/s or rad/s",
};
const BASE_ACCELERATION: Range<f64> = Range {
    min: 0.001,
    max: 50.0,
    unit: "m/s² or rad/s²",
};
/// Linux's `SCHED_FIFO` priorities are 1–99 (sched(7)); 0 is off.
#[cfg(feature = "ros2")]
pub(super) const FIFO_PRIORITY: Range<u64> = Range {
    min: 0,
    max: 99,
    unit: "",
};
#[cfg(feature = "ros2")]
pub(super) const DOMAIN_ID: Range<u64> = Range {
    min: 0,
    max: 232,
    unit: "",
};

/// Range checks whose messages name the key, the value and the range.
pub(super) struct Ranges<'a, E: Fn(String, String) -> ConfigError> {
    pub(super) err: &'a E,
}

impl<E: Fn(String, String) -> ConfigError> Ranges<'_, E> {
    pub(super) fn f64(&self, key: &str, value: f64, range: Range<f64>) -> Result<(), ConfigError> {
        if value.is_finite() && (range.min..=range.max).contains(&value) {
            return Ok(());
        }
        // 1e300 as 1e300, not as 301 digits.
        let shown = if value != 0.0 && !(1e-4..1e9).contains(&value.abs()) {
            format!("{value:e}")
        } else {
            format!("{value}")
        };
        Err((self.err)(
            key.into(),
            format!(
                "{shown} is out of range: must be {} to {} {}",
                range.min, range.max, range.unit
            )
            .trim_end()
            .to_string(),
        ))
    }

    pub(super) fn cover(&self, c: &crate::pipeline::cover::CoverSettings) -> Result<(), ConfigError> {
        let counts = |max: f64| Range {
            min: 0.0,
            max,
            unit: "counts",
        };
        let seconds = |min: f64, max: f64| Range { min, max, unit: "s" };
        self.f64("cover.rest_band_counts", c.rest_band_counts, counts(100.0))?;
        self.f64(
            "cover.tracking_hz",
            c.tracking_hz,
            Range {
                min: 1e-4,
                max: 10.0,
                unit: "Hz",
            },
        )?;
        self.f64(
            "cover.max_rate_counts_per_s",
            c.max_rate_counts_per_s,
            Range {
                min: 0.0,
                max: 100.0,
                unit: "counts/s",
            },
        )?;
        self.f64(
            "cover.max_extrapolation_counts",
            c.max_extrapolation_counts,
            counts(1023.0),
        )?;
        self.f64(
            "cover.creep_allowance",
            c.creep_allowance,
            Range {
                min: 0.0,
                max: 1.0,
                unit: "",
            },
        )?;
        self.f64(
            "cover.drift_curvature_counts_per_s2",
            c.drift_curvature_counts_per_s2,
            Range {
                min: 0.0,
                max: 100.0,
                unit: "counts/s²",
            },
        )?;
        self.f64(
            "cover.release_rate_counts_per_s",
            c.release_rate_counts_per_s,
            Range {
                min: 0.0,
                max: 1000.0,
                unit: "counts/s",
            },
        )?;
        self.f64("cover.flat_s", c.flat_s, seconds(0.01, 3600.0))?;
        self.f64("cover.flat_band_counts", c.flat_band_counts, counts(100.0))?;
        self.f64("cover.step_max_counts", c.step_max_counts, counts(1023.0))?;
        self.f64("cover.step_detect_counts", c.step_detect_counts, counts(100.0))?;
        self.f64("cover.step_flat_s", c.step_flat_s, seconds(0.0, 3600.0))?;
        self.f64("cover.open_counts", c.open_counts, counts(1023.0))?;
        self.f64("cover.short_counts", c.short_counts, counts(1023.0))?;
        self.u64(
            "cover.fault_samples",
            u64::from(c.fault_samples),
            Range {
                min: 1,
                max: 100_000,
                unit: "samples",
            },
        )?;
        self.u64(
            "cover.stuck_samples",
            u64::from(c.stuck_samples),
            Range {
                min: 2,
                max: 1_000_000,
                unit: "samples",
            },
        )?;
        self.f64("cover.stuck_min_noise_counts", c.stuck_min_noise_counts, counts(100.0))?;
        self.f64("cover.noise_window_s", c.noise_window_s, seconds(0.001, 3600.0))?;
        self.f64(
            "cover.noisy_factor",
            c.noisy_factor,
            Range {
                min: 1.0,
                max: 1000.0,
                unit: "",
            },
        )?;
        self.f64("cover.noisy_min_counts", c.noisy_min_counts, counts(1023.0))?;
        self.f64("cover.learn_s", c.learn_s, seconds(0.01, 3600.0))?;
        self.f64("cover.start_check_s", c.start_check_s, seconds(0.0, 3600.0))?;
        self.f64("cover.start_span_counts", c.start_span_counts, counts(1023.0))?;
        self.u64(
            "cover.start_retries",
            u64::from(c.start_retries),
            Range {
                min: 0,
                max: 100,
                unit: "",
            },
        )?;
        self.f64("cover.start_clear_s", c.start_clear_s, seconds(0.0, 86_400.0))?;
        self.f64("cover.clear_s", c.clear_s, seconds(0.0, 3600.0))?;
        self.f64(
            "cover.blind_speed_m_s",
            c.blind_speed_m_s,
            Range {
                min: 0.0,
                max: 10.0,
                unit: "m/s",
            },
        )
    }

    pub(super) fn u64(&self, key: &str, value: u64, range: Range<u64>) -> Result<(), ConfigError> {
        if (range.min..=range.max).contains(&value) {
            return Ok(());
        }
        Err((self.err)(
            key.into(),
            format!(
                "{value} is out of range: must be {} to {} {}",
                range.min, range.max, range.unit
            )
            .trim_end()
            .to_string(),
        ))
    }

    pub(super) fn base(&self, table: &str, a: &AdmittanceConfig) -> Result<(), ConfigError> {
        for (name, values, range) in [
            ("mass", a.mass, MASS),
            ("damping", a.damping, BASE_DAMPING),
            ("max_velocity", a.max_velocity, BASE_VELOCITY),
            ("max_acceleration", a.max_acceleration, BASE_ACCELERATION),
        ] {
            for (i, v) in values.iter().enumerate() {
                self.f64(&format!("{table}.{name}[{i}]"), *v, range)?;
            }
        }
        Ok(())
    }
}
