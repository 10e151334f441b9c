//! The bridge configuration, from TOML. Unknown keys, wrong types, NaN and a
//! wrong taxel count stop the bridge at start with a message that names the
//! file, the key and the problem.

use crate::calibration::{Calibration, Model};
use crate::geometry::Layout;
use crate::tactile::TAXELS;
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// A configuration problem.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file (or `<built-in>`).
    pub file: PathBuf,
    /// Dotted key path, empty when the file itself is the problem.
    pub key: String,
    /// What is wrong.
    pub problem: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.problem)
        } else {
            write!(f, "{}: {}: {}", self.file.display(), self.key, self.problem)
        }
    }
}

impl std::error::Error for ConfigError {}

/// `[link]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Serial device; absent means the simulated Touch Board.
    pub port: Option<String>,
    /// Baud rate (USART1 runs at 1 Mbaud; USB CDC ignores it).
    pub baud: u32,
    /// No byte for this long counts as a disconnect.
    pub heartbeat_timeout_ms: u64,
    /// First reconnect delay; doubles up to `max_backoff_ms`.
    pub backoff_ms: u64,
    /// Longest reconnect delay.
    pub max_backoff_ms: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            port: None,
            baud: 1_000_000,
            heartbeat_timeout_ms: 250,
            backoff_ms: 50,
            max_backoff_ms: 1000,
        }
    }
}

/// `[controller]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Control rate.
    pub rate_hz: f64,
    /// Older samples count as stale and the base stops.
    pub staleness_ms: f64,
    /// `[controller.admittance]`.
    pub admittance: AdmittanceConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            rate_hz: 1000.0,
            staleness_ms: 20.0,
            admittance: AdmittanceConfig::default(),
        }
    }
}

/// The base admittance `M_v q̈ + D_v q̇ = τ_v` (paper eq. 2) and the
/// SUMMIT-XL STEEL's limits.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdmittanceConfig {
    /// Virtual mass (x, y: kg; yaw: kg·m²).
    pub mass: [f64; 3],
    /// Virtual damping (x, y: N·s/m; yaw: N·m·s/rad).
    pub damping: [f64; 3],
    /// Velocity limits (m/s, m/s, rad/s): about 1.5 m/s and 3 rad/s for the
    /// SUMMIT-XL STEEL.
    pub max_velocity: [f64; 3],
    /// Acceleration limits (m/s², m/s², rad/s²): about 3 m/s².
    pub max_acceleration: [f64; 3],
}

impl Default for AdmittanceConfig {
    fn default() -> Self {
        // Ours: 30 N on a taxel settles at 0.3 m/s with a 0.5 s time constant.
        AdmittanceConfig {
            mass: [50.0, 50.0, 10.0],
            damping: [100.0, 100.0, 20.0],
            max_velocity: [1.5, 1.5, 3.0],
            max_acceleration: [3.0, 3.0, 3.0],
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct CalibrationFile {
    deadband_counts: f64,
    max_force_n: f64,
    default: Model,
    /// Per-taxel models: each a table with `taxel = N` and a model's keys.
    /// Kept as raw tables because serde cannot combine `flatten` with
    /// `deny_unknown_fields`; they are split and checked below.
    taxel: Vec<toml::Table>,
}

impl Default for CalibrationFile {
    fn default() -> Self {
        CalibrationFile {
            deadband_counts: 2.0,
            max_force_n: 150.0,
            default: Model::default(),
            taxel: Vec::new(),
        }
    }
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ConfigFile {
    link: LinkConfig,
    controller: ControllerConfig,
    calibration: CalibrationFile,
    geometry: Option<Layout>,
    whole_body: crate::control::whole_body::Gains,
    #[cfg(feature = "ros2")]
    ros2: crate::output::ros2::Ros2Config,
}

/// The validated configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// `[link]`.
    pub link: LinkConfig,
    /// `[controller]`.
    pub controller: ControllerConfig,
    /// `[calibration]`.
    pub calibration: Calibration,
    /// `[geometry]`.
    pub geometry: Layout,
    /// `[whole_body]`: gains of the whole-body controllers.
    pub whole_body: crate::control::whole_body::Gains,
    /// `[ros2]`: topics, domain and networks for `--ros2`.
    #[cfg(feature = "ros2")]
    pub ros2: crate::output::ros2::Ros2Config,
}

impl Default for Config {
    fn default() -> Self {
        Config::from_toml_str("", Path::new("<built-in>")).expect("the defaults are valid")
    }
}

impl Config {
    /// Reads and validates a file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            key: String::new(),
            problem: format!("cannot read: {e}"),
        })?;
        Config::from_toml_str(&text, path)
    }

    /// Parses and validates TOML text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Config, ConfigError> {
        let err = |key: String, problem: String| ConfigError {
            file: file.to_path_buf(),
            key,
            problem,
        };
        let raw: ConfigFile = toml::from_str(text).map_err(|e| {
            let before = e.span().map(|s| &text[..s.start.min(text.len())]);
            let line = before.map(|b| b.matches('\n').count() + 1);
            let message = e.message().to_string();
            let key = match (unknown_key(&message), before) {
                (Some(k), Some(b)) => match table_header(b) {
                    Some(h) => format!("{h}.{k}"),
                    None => k,
                },
                (Some(k), None) => k,
                (None, _) => String::new(),
            };
            let where_ = line.map(|l| format!("line {l}: ")).unwrap_or_default();
            err(key, format!("{where_}{message}"))
        })?;

        let finite_positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(key.into(), format!("{v} must be a positive finite number")))
            }
        };
        finite_positive("controller.rate_hz", raw.controller.rate_hz)?;
        finite_positive("controller.staleness_ms", raw.controller.staleness_ms)?;
        let a = &raw.controller.admittance;
        for (name, values) in [
            ("mass", a.mass),
            ("damping", a.damping),
            ("max_velocity", a.max_velocity),
            ("max_acceleration", a.max_acceleration),
        ] {
            for (i, v) in values.iter().enumerate() {
                finite_positive(&format!("controller.admittance.{name}[{i}]"), *v)?;
            }
        }
        if raw.link.baud == 0 {
            return Err(err("link.baud".into(), "must be positive".into()));
        }
        if raw.link.heartbeat_timeout_ms == 0 {
            return Err(err("link.heartbeat_timeout_ms".into(), "must be positive".into()));
        }

        let c = &raw.calibration;
        if !(c.deadband_counts.is_finite() && c.deadband_counts >= 0.0) {
            return Err(err(
                "calibration.deadband_counts".into(),
                format!("{} must be ≥ 0", c.deadband_counts),
            ));
        }
        finite_positive("calibration.max_force_n", c.max_force_n)?;
        c.default
            .validate()
            .map_err(|(k, p)| err(format!("calibration.default.{k}"), p))?;
        let mut models = vec![c.default.clone(); TAXELS];
        let mut seen = [false; TAXELS];
        for (i, table) in c.taxel.iter().enumerate() {
            let key = format!("calibration.taxel[{i}]");
            let mut table = table.clone();
            let number = match table.remove("taxel") {
                Some(toml::Value::Integer(n)) => n,
                Some(other) => return Err(err(format!("{key}.taxel"), format!("{other:?} is not a taxel number"))),
                None => {
                    return Err(err(
                        format!("{key}.taxel"),
                        "missing: which taxel (1..=11) this is".into(),
                    ))
                }
            };
            if !(1..=TAXELS as i64).contains(&number) {
                return Err(err(
                    format!("{key}.taxel"),
                    format!("{number} is not a taxel number (1..={TAXELS})"),
                ));
            }
            let index = number as usize - 1;
            if std::mem::replace(&mut seen[index], true) {
                return Err(err(format!("{key}.taxel"), format!("T{number} is calibrated twice")));
            }
            let model: Model = toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| err(key.clone(), e.message().to_string()))?;
            model.validate().map_err(|(k, p)| err(format!("{key}.{k}"), p))?;
            models[index] = model;
        }

        let geometry = raw.geometry.unwrap_or_default();
        if geometry.taxel.len() != TAXELS {
            return Err(err(
                "geometry.taxel".into(),
                format!("has {} taxels, the cover has {TAXELS}", geometry.taxel.len()),
            ));
        }
        for (i, t) in geometry.taxel.iter().enumerate() {
            for (name, v) in [("x_m", t.x_m), ("y_m", t.y_m), ("angle_deg", t.angle_deg)] {
                if !v.is_finite() {
                    return Err(err(
                        format!("geometry.taxel[{i}].{name}"),
                        format!("{v} is not a finite number"),
                    ));
                }
            }
        }
        let g = &raw.whole_body;
        for (i, v) in g.stiffness.iter().chain(g.damping.iter().flatten()).enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(err(
                    format!("whole_body.stiffness/damping[{i}]"),
                    format!("{v} must be a finite number ≥ 0"),
                ));
            }
        }
        finite_positive("whole_body.eta_base", g.eta_base)?;
        finite_positive("whole_body.eta_arm", g.eta_arm)?;
        if !(g.nullspace_stiffness.is_finite() && g.nullspace_stiffness >= 0.0) {
            return Err(err(
                "whole_body.nullspace_stiffness".into(),
                format!("{} must be ≥ 0", g.nullspace_stiffness),
            ));
        }
        for (name, values) in [
            ("mass", g.base.mass),
            ("damping", g.base.damping),
            ("max_velocity", g.base.max_velocity),
            ("max_acceleration", g.base.max_acceleration),
        ] {
            for (i, v) in values.iter().enumerate() {
                finite_positive(&format!("whole_body.base.{name}[{i}]"), *v)?;
            }
        }
        #[cfg(feature = "ros2")]
        if raw.ros2.networks.is_empty() {
            return Err(err(
                "ros2.networks".into(),
                "needs at least one address (127.0.0.1 for this machine only)".into(),
            ));
        }
        Ok(Config {
            #[cfg(feature = "ros2")]
            ros2: raw.ros2,
            whole_body: raw.whole_body,
            link: raw.link,
            controller: raw.controller,
            calibration: Calibration::new(models, c.deadband_counts, c.max_force_n),
            geometry,
        })
    }
}

/// The key in toml's "unknown field `x`" message.
fn unknown_key(message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    Some(rest[..rest.find('`')?].to_string())
}

/// The `[table]` or `[[array]]` header in force at the end of `before`.
fn table_header(before: &str) -> Option<String> {
    before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_start_matches('[').trim_end_matches(']').trim().to_string())
}
