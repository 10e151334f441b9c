//! The bridge configuration, from TOML. Unknown keys, wrong types, NaN and a
//! wrong taxel count stop the bridge at start with a message that names the
//! file, the key and the problem.

use crate::pipeline::calibration::{Calibration, Model};
use crate::pipeline::geometry::Layout;
use crate::pipeline::tactile::TAXELS;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::ffi::OsString;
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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

pub use crate::control::admittance::AdmittanceConfig;

impl From<&Config> for crate::output::record::ReplaySettings {
    fn from(config: &Config) -> Self {
        crate::output::record::ReplaySettings {
            calibration: config.calibration.clone(),
            geometry: config.geometry.clone(),
            control_rate_hz: config.controller.rate_hz,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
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
            deadband_counts: crate::pipeline::calibration::DEFAULT_DEADBAND_COUNTS,
            max_force_n: 150.0,
            default: Model::default(),
            taxel: Vec::new(),
        }
    }
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ConfigFile {
    link: LinkConfig,
    controller: ControllerConfig,
    calibration: CalibrationFile,
    #[serde(skip_serializing_if = "Option::is_none")]
    geometry: Option<Layout>,
    whole_body: crate::control::whole_body::Gains,
    #[cfg(feature = "ros2")]
    ros2: crate::output::ros2::Ros2Config,
    record: crate::output::record::RecordConfig,
    cover: crate::pipeline::cover::CoverSettings,
    simulation: crate::robot::base_model::SimulationSettings,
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
    /// `[record]`: compression, chunk interval, caps of recordings.
    pub record: crate::output::record::RecordOptions,
    /// `[cover]`: baseline tracking, taxel health, blind speed.
    pub cover: crate::pipeline::cover::CoverSettings,
    /// `[simulation]`: the simulated robot's base response.
    pub simulation: crate::robot::base_model::SimulationSettings,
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
        Config::validate(parse_file(text, file)?, &|_| file.to_path_buf())
    }

    /// Checks every value of a parsed configuration; `file_of` names the
    /// file a key came from.
    fn validate(raw: ConfigFile, file_of: &dyn Fn(&str) -> PathBuf) -> Result<Config, ConfigError> {
        let err = |key: String, problem: String| ConfigError {
            file: file_of(&key),
            key,
            problem,
        };
        let check = Ranges { err: &err };
        check.f64("controller.rate_hz", raw.controller.rate_hz, RATE_HZ)?;
        check.f64("controller.staleness_ms", raw.controller.staleness_ms, STALENESS_MS)?;
        let period_ms = 1000.0 / raw.controller.rate_hz;
        if raw.controller.staleness_ms < period_ms {
            return Err(err(
                "controller.staleness_ms".into(),
                format!(
                    "{} ms is shorter than one control period ({period_ms} ms at controller.rate_hz = {})",
                    raw.controller.staleness_ms, raw.controller.rate_hz
                ),
            ));
        }
        check.base("controller.admittance", &raw.controller.admittance)?;
        check.u64("link.baud", u64::from(raw.link.baud), BAUD)?;
        check.u64("link.heartbeat_timeout_ms", raw.link.heartbeat_timeout_ms, HEARTBEAT_MS)?;
        check.u64("link.backoff_ms", raw.link.backoff_ms, BACKOFF_MS)?;
        check.u64("link.max_backoff_ms", raw.link.max_backoff_ms, BACKOFF_MS)?;
        if raw.link.max_backoff_ms < raw.link.backoff_ms {
            return Err(err(
                "link.max_backoff_ms".into(),
                format!(
                    "{} is less than link.backoff_ms = {}",
                    raw.link.max_backoff_ms, raw.link.backoff_ms
                ),
            ));
        }
        if let Some(port) = &raw.link.port {
            if port.is_empty() || port.contains('\0') {
                return Err(err("link.port".into(), format!("{port:?} is not a device path")));
            }
        }

        let c = &raw.calibration;
        check.f64("calibration.deadband_counts", c.deadband_counts, DEADBAND_COUNTS)?;
        check.f64("calibration.max_force_n", c.max_force_n, MAX_FORCE_N)?;
        c.default
            .validate_for(c.max_force_n)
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
            model
                .validate_for(c.max_force_n)
                .map_err(|(k, p)| err(format!("{key}.{k}"), p))?;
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
            check.f64(&format!("geometry.taxel[{i}].x_m"), t.x_m, POSITION_M)?;
            check.f64(&format!("geometry.taxel[{i}].y_m"), t.y_m, POSITION_M)?;
            check.f64(&format!("geometry.taxel[{i}].angle_deg"), t.angle_deg, ANGLE_DEG)?;
        }
        let g = &raw.whole_body;
        for (i, v) in g.stiffness.iter().enumerate() {
            check.f64(&format!("whole_body.stiffness[{i}]"), *v, STIFFNESS)?;
        }
        for (i, v) in g.damping.iter().flatten().enumerate() {
            check.f64(&format!("whole_body.damping[{i}]"), *v, DAMPING)?;
        }
        check.f64("whole_body.eta_base", g.eta_base, ETA)?;
        check.f64("whole_body.eta_arm", g.eta_arm, ETA)?;
        check.f64("whole_body.nullspace_stiffness", g.nullspace_stiffness, STIFFNESS)?;
        if let Some(d) = g.nullspace_damping {
            check.f64("whole_body.nullspace_damping", d, DAMPING)?;
        }
        check.base("whole_body.base", &g.base)?;
        check.f64("whole_body.heading_stiffness", g.heading_stiffness, STIFFNESS)?;
        check.f64("whole_body.heading_margin", g.heading_margin, HEADING_MARGIN)?;
        g.base_lag
            .validate()
            .map_err(|(k, p)| err(format!("whole_body.base_lag.{k}"), p))?;
        let [full, none] = g.contact_yield_n;
        check.f64("whole_body.contact_yield_n[0]", full, CONTACT_YIELD_N)?;
        check.f64("whole_body.contact_yield_n[1]", none, CONTACT_YIELD_N)?;
        if full > none {
            return Err(err(
                "whole_body.contact_yield_n".into(),
                format!("[{full}, {none}]: the first force must not exceed the second"),
            ));
        }
        #[cfg(feature = "ros2")]
        {
            // DDS binds its sockets to this one address (RustDDS listens on
            // IPv4 only, and one socket binds to one address; see
            // host/vendor/rustdds/README.md).
            if !matches!(raw.ros2.networks.as_slice(), [std::net::IpAddr::V4(_)]) {
                return Err(err(
                    "ros2.networks".into(),
                    format!(
                        "{:?}: must name exactly one IPv4 address: 127.0.0.1 for this machine only, \
                         the robot's interface address for a fleet, 0.0.0.0 for every interface",
                        raw.ros2.networks
                    ),
                ));
            }
            // DDS maps the domain to UDP ports 7400 + 250·domain + …: above
            // 232 they leave the 16-bit range (DDSI-RTPS 2.3, 9.6.1.1).
            check.u64("ros2.domain_id", u64::from(raw.ros2.domain_id), DOMAIN_ID)?;
            check.u64(
                "ros2.realtime_priority",
                u64::from(raw.ros2.realtime_priority),
                FIFO_PRIORITY,
            )?;
        }
        let record = raw.record.options().map_err(|e| match e {
            crate::output::record::RecordError::Option { key, value, problem } => {
                err(key, format!("{value}: {problem}"))
            }
            other => err("record".into(), other.to_string()),
        })?;
        check.cover(&raw.cover)?;
        raw.simulation.validate().map_err(|(k, p)| err(k, p))?;
        Ok(Config {
            simulation: raw.simulation,
            cover: raw.cover,
            record,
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

/// Where a configuration layer comes from, in increasing precedence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Source {
    /// The file.
    pub path: PathBuf,
    /// How it was found: `/etc`, `$XDG_CONFIG_HOME`, `$MOCAS_CONFIG` or
    /// `--config`.
    pub found_by: &'static str,
    /// Whether it must exist (named explicitly) or is read only if present.
    pub required: bool,
}

/// The files a configuration is read from, lowest precedence first:
/// `/etc/mocas/config.toml`, `$XDG_CONFIG_HOME/mocas/config.toml` (or
/// `~/.config/...`), `$MOCAS_CONFIG`, then `--config`. `var` reads the
/// environment (a parameter so tests can give their own).
pub fn sources(explicit: Option<&Path>, var: &dyn Fn(&str) -> Option<OsString>) -> Vec<Source> {
    let mut out = vec![Source {
        path: PathBuf::from("/etc/mocas/config.toml"),
        found_by: "/etc",
        required: false,
    }];
    let xdg = var("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| {
            var("HOME")
                .filter(|v| !v.is_empty())
                .map(|h| PathBuf::from(h).join(".config"))
        });
    if let Some(dir) = xdg {
        out.push(Source {
            path: dir.join("mocas").join("config.toml"),
            found_by: "$XDG_CONFIG_HOME",
            required: false,
        });
    }
    if let Some(p) = var("MOCAS_CONFIG").filter(|v| !v.is_empty()) {
        out.push(Source {
            path: PathBuf::from(p),
            found_by: "$MOCAS_CONFIG",
            required: true,
        });
    }
    if let Some(p) = explicit {
        out.push(Source {
            path: p.to_path_buf(),
            found_by: "--config",
            required: true,
        });
    }
    out
}

/// A configuration merged from its layers, with where each key came from.
#[derive(Clone, Debug)]
pub struct Layered {
    /// The validated result.
    pub config: Config,
    /// The files that were read, lowest precedence first.
    pub files: Vec<Source>,
    /// The effective configuration as TOML values (defaults included).
    pub effective: toml::Table,
    /// For each dotted key set by a file, the file (index into `files`).
    pub origin: BTreeMap<String, usize>,
}

impl Layered {
    /// Reads every layer that exists and merges them key by key: a key set
    /// in a later layer replaces the same key of an earlier one (tables
    /// merge, arrays and values replace). Each file must be valid on its
    /// own; the merged whole is validated again.
    pub fn load(sources: &[Source]) -> Result<Layered, ConfigError> {
        let mut files = Vec::new();
        let mut merged = toml::Table::new();
        let mut origin = BTreeMap::new();
        for source in sources {
            let text = match std::fs::read_to_string(&source.path) {
                Ok(t) => t,
                Err(e) if !source.required && e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => {
                    return Err(ConfigError {
                        file: source.path.clone(),
                        key: String::new(),
                        problem: format!("cannot read ({}): {e}", source.found_by),
                    })
                }
            };
            // On its own first, for messages with the file's line numbers.
            Config::from_toml_str(&text, &source.path)?;
            let table: toml::Table = text.parse().map_err(|e: toml::de::Error| ConfigError {
                file: source.path.clone(),
                key: String::new(),
                problem: e.message().to_string(),
            })?;
            merge(&mut merged, table, "", files.len(), &mut origin);
            files.push(source.clone());
        }
        let raw: ConfigFile = toml::Value::Table(merged.clone())
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError {
                file: files
                    .last()
                    .map(|s| s.path.clone())
                    .unwrap_or_else(|| "<built-in>".into()),
                key: String::new(),
                problem: e.message().to_string(),
            })?;
        let file_of = |key: &str| {
            // "a.b[2].c" is set by whichever file set "a.b" or "a.b[2].c".
            let mut k = key.to_string();
            loop {
                if let Some(i) = origin.get(&k) {
                    return files[*i].path.clone();
                }
                match k.rfind(['.', '[']) {
                    Some(cut) => k.truncate(cut),
                    None => return PathBuf::from("<built-in>"),
                }
            }
        };
        let config = Config::validate(raw, &file_of)?;
        let mut effective = defaults_table();
        let mut ignored = BTreeMap::new();
        merge(&mut effective, merged, "", 0, &mut ignored);
        Ok(Layered {
            config,
            files,
            effective,
            origin,
        })
    }

    /// The effective configuration as TOML, each key followed by a comment
    /// naming its file (or `built-in`).
    pub fn annotated(&self) -> String {
        let mut out = String::from("# Effective mocas configuration; layers read, lowest precedence first:\n");
        if self.files.is_empty() {
            out.push_str("#   (none: built-in defaults)\n");
        }
        for s in &self.files {
            out.push_str(&format!("#   {} ({})\n", s.path.display(), s.found_by));
        }
        write_table(&mut out, &self.effective, "", &|key| match self.origin.get(key) {
            Some(i) => self.files[*i].path.display().to_string(),
            None => "built-in".to_string(),
        });
        out
    }
}

/// The defaults as a TOML table.
fn defaults_table() -> toml::Table {
    let defaults = ConfigFile {
        geometry: Some(Layout::default()),
        ..ConfigFile::default()
    };
    match toml::Table::try_from(defaults) {
        Ok(t) => t,
        Err(_) => toml::Table::new(),
    }
}

fn merge(into: &mut toml::Table, from: toml::Table, prefix: &str, layer: usize, origin: &mut BTreeMap<String, usize>) {
    for (key, value) in from {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match (into.get_mut(&key), value) {
            (Some(toml::Value::Table(existing)), toml::Value::Table(table)) => {
                merge(existing, table, &path, layer, origin);
            }
            (_, toml::Value::Table(table)) => {
                let mut fresh = toml::Table::new();
                merge(&mut fresh, table, &path, layer, origin);
                into.insert(key, toml::Value::Table(fresh));
            }
            (_, value) => {
                // A replaced array's old per-element origins no longer hold.
                let stale: Vec<String> = origin
                    .range(path.clone()..)
                    .take_while(|(k, _)| k.starts_with(&path))
                    .map(|(k, _)| k.clone())
                    .filter(|k| k.len() > path.len() && k[path.len()..].starts_with(['.', '[']))
                    .collect();
                for k in stale {
                    origin.remove(&k);
                }
                origin.insert(path, layer);
                into.insert(key, value);
            }
        }
    }
}

fn write_table(out: &mut String, table: &toml::Table, prefix: &str, origin: &dyn Fn(&str) -> String) {
    let mut subtables = Vec::new();
    for (key, value) in table {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            toml::Value::Table(t) => subtables.push((path, t)),
            v => out.push_str(&format!("{key} = {v}  # {}\n", origin(&path))),
        }
    }
    for (path, t) in subtables {
        out.push_str(&format!("\n[{path}]\n"));
        write_table(out, t, &path, origin);
    }
}

/// Parses one file's TOML into the raw configuration, with the line and
/// key of the first problem.
fn parse_file(text: &str, file: &Path) -> Result<ConfigFile, ConfigError> {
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
    // serde fills a fixed-size array from the first elements and toml lets
    // the rest go unread: compare every array's length with what was read.
    if let (Ok(given), Ok(read)) = (text.parse::<toml::Table>(), toml::Table::try_from(&raw)) {
        same_lengths(&toml::Value::Table(given), &toml::Value::Table(read), "").map_err(|(k, p)| err(k, p))?;
    }
    Ok(raw)
}

/// Finds an array in `given` longer or shorter than the one at the same
/// key in `read`.
fn same_lengths(given: &toml::Value, read: &toml::Value, key: &str) -> Result<(), (String, String)> {
    match (given, read) {
        (toml::Value::Table(g), toml::Value::Table(r)) => {
            for (k, v) in g {
                if let Some(rv) = r.get(k) {
                    let path = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    same_lengths(v, rv, &path)?;
                }
            }
            Ok(())
        }
        (toml::Value::Array(g), toml::Value::Array(r)) => {
            if g.len() != r.len() {
                return Err((
                    key.to_string(),
                    format!("has {} elements; it takes exactly {}", g.len(), r.len()),
                ));
            }
            for (i, (gv, rv)) in g.iter().zip(r).enumerate() {
                same_lengths(gv, rv, &format!("{key}[{i}]"))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// An allowed closed range of a setting, with its unit for messages.
#[derive(Clone, Copy)]
struct Range<T> {
    min: T,
    max: T,
    unit: &'static str,
}

const RATE_HZ: Range<f64> = Range {
    min: 1.0,
    max: 10_000.0,
    unit: "Hz",
};
const STALENESS_MS: Range<f64> = Range {
    min: 0.1,
    max: 1000.0,
    unit: "ms",
};
const BAUD: Range<u64> = Range {
    min: 300,
    max: 4_000_000,
    unit: "baud",
};
const HEARTBEAT_MS: Range<u64> = Range {
    min: 10,
    max: 60_000,
    unit: "ms",
};
const BACKOFF_MS: Range<u64> = Range {
    min: 1,
    max: 60_000,
    unit: "ms",
};
const DEADBAND_COUNTS: Range<f64> = Range {
    min: 0.0,
    max: 100.0,
    unit: "counts",
};
const MAX_FORCE_N: Range<f64> = Range {
    min: 1.0,
    max: 2000.0,
    unit: "N",
};
/// Taxel positions: the MOCA-S base is 0.72 × 0.58 m; 5 m allows any
/// mobile base without letting a typo through.
const POSITION_M: Range<f64> = Range {
    min: -5.0,
    max: 5.0,
    unit: "m",
};
const ANGLE_DEG: Range<f64> = Range {
    min: -360.0,
    max: 360.0,
    unit: "degrees",
};
const STIFFNESS: Range<f64> = Range {
    min: 0.0,
    max: 100_000.0,
    unit: "N/m or N·m/rad",
};
const DAMPING: Range<f64> = Range {
    min: 0.0,
    max: 10_000.0,
    unit: "N·s/m or N·m·s/rad",
};
const HEADING_MARGIN: Range<f64> = Range {
    min: 0.0,
    max: 10.0,
    unit: "rad",
};
const CONTACT_YIELD_N: Range<f64> = Range {
    min: 0.0,
    max: 1000.0,
    unit: "N",
};
const ETA: Range<f64> = Range {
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
/// (Robotnik's rbsummit_steel_ros2_control.yaml); 10 leaves room for other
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
const FIFO_PRIORITY: Range<u64> = Range {
    min: 0,
    max: 99,
    unit: "",
};
#[cfg(feature = "ros2")]
const DOMAIN_ID: Range<u64> = Range {
    min: 0,
    max: 232,
    unit: "",
};

/// Range checks whose messages name the key, the value and the range.
struct Ranges<'a, E: Fn(String, String) -> ConfigError> {
    err: &'a E,
}

impl<E: Fn(String, String) -> ConfigError> Ranges<'_, E> {
    fn f64(&self, key: &str, value: f64, range: Range<f64>) -> Result<(), ConfigError> {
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

    fn cover(&self, c: &crate::pipeline::cover::CoverSettings) -> Result<(), ConfigError> {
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

    fn u64(&self, key: &str, value: u64, range: Range<u64>) -> Result<(), ConfigError> {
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

    fn base(&self, table: &str, a: &AdmittanceConfig) -> Result<(), ConfigError> {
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
