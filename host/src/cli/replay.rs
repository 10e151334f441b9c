//! `mocas replay`: a recording back through calibration, wrench and
//! controller.

use super::common::{load_config, make_controller};
use super::ControllerKind;
use anyhow::{bail, Context, Result};
use mocas_host::output::record;
use std::io::Write;
use std::path::Path;

/// Replays `file`; fails when the replayed wrenches differ from the
/// recorded ones.
pub fn replay(file: &Path, config: Option<&Path>, controller: ControllerKind, json: bool) -> Result<()> {
    let config = load_config(config)?;
    let mut controller = make_controller(controller, &config).controller;
    let mut out = std::io::stdout().lock();
    let mut printing = json;
    // Streamed: each sample is printed as it is replayed.
    let report = record::replay_file(file, &config, controller.as_mut(), |s| {
        if !printing {
            return;
        }
        let line = serde_json::json!({
            "sequence": s.sequence,
            "device_time_us": s.device_time_us,
            "forces_n": s.forces_n,
            "wrench": s.wrench.to_array(),
            "invalid": s.invalid,
        });
        // The reader went away (a closed pipe): stop printing, finish the
        // comparison.
        printing = writeln!(out, "{line}").is_ok();
    })
    .with_context(|| format!("cannot replay {}", file.display()))?;
    if printing {
        let _ = writeln!(out, "{}", serde_json::to_string(&report)?);
    }
    eprintln!(
        "{}: {} samples replayed; {} recorded wrenches compared, {} differ (largest difference {:.3e}); \
         {} controller steps, largest base speed {:.3} m/s; topics {:?}",
        file.display(),
        report.samples,
        report.compared,
        report.mismatches,
        report.max_difference,
        report.control_steps,
        report.max_base_speed,
        report.topics
    );
    if report.samples == 0 && report.incompatible {
        bail!(
            "the recorded device speaks protocol {} and this mocas protocol {}: none of its samples can be replayed",
            report.device_protocol.unwrap_or_default(),
            mocas_protocol::PROTOCOL_VERSION
        );
    }
    if report.samples == 0 && report.no_hello {
        bail!(
            "the recording holds no hello this mocas (protocol {}) can decode, so none of its samples is used \
             (a device of an older protocol, or a recording cut before the hello)",
            mocas_protocol::PROTOCOL_VERSION
        );
    }
    if report.mismatches > 0 {
        bail!(
            "{} replayed wrenches differ from the recording (was it made with another configuration?)",
            report.mismatches
        );
    }
    Ok(())
}
