//! `mocas sim`: one of the paper's experiments in simulation.

use super::common::load_config;
use super::Experiment;
use anyhow::{Context, Result};
use mocas_host::sim::{experiments, plot};
use std::path::Path;
use std::time::Instant;

/// Runs `experiment`, writes its CSV and plot into `out`, prints the
/// figures (to stderr; with `json`, one JSON document on stdout).
pub fn sim(experiment: Experiment, config: Option<&Path>, out: &Path, json: bool) -> Result<()> {
    let name = experiment.name();
    let config = load_config(config)?;
    let gains = &config.whole_body;
    let started = Instant::now();
    let (run, title) = match experiment {
        Experiment::ImpedanceDemo => (
            experiments::impedance_demo(gains),
            "Expanded whole-body Cartesian impedance controller",
        ),
        Experiment::FollowMeDemo => (experiments::follow_me_demo(gains), "Expanded follow-me controller"),
        Experiment::Collision => (experiments::collision(gains), "Unexpected collision at T1"),
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let csv = out.join(format!("{name}.csv"));
    let png = out.join(format!("{name}.png"));
    experiments::write_csv(&csv, &run.records).with_context(|| format!("cannot write {}", csv.display()))?;
    plot::plot(&png, title, &run.records, experiment == Experiment::Collision)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("cannot draw {}", png.display()))?;
    eprintln!(
        "{name}: {:.1} s simulated in {:.2} s; wrote {} and {}",
        run.records.last().map(|r| r.t).unwrap_or(0.0),
        started.elapsed().as_secs_f64(),
        csv.display(),
        png.display()
    );
    for c in &run.cases {
        eprintln!(
            "  {:<44} ee max dev {:.4} m, ee shift ({:+.4}, {:+.4}) m, base shift ({:+.4}, {:+.4}) m, yaw {:+.4} rad, peak wrench ({:+.1} N, {:+.1} N, {:+.2} N·m)",
            c.case, c.ee_max_deviation_m, c.ee_shift_m[0], c.ee_shift_m[1], c.base_shift_m[0], c.base_shift_m[1], c.base_yaw_rad, c.peak_wrench[0], c.peak_wrench[1], c.peak_wrench[2]
        );
    }
    for (k, v) in &run.extra {
        eprintln!("  {k}: {v}");
    }
    let mut summary = run.extra.clone();
    summary.insert("experiment".into(), name.into());
    summary.insert("cases".into(), serde_json::to_value(&run.cases)?);
    summary.insert("csv".into(), csv.display().to_string().into());
    summary.insert("png".into(), png.display().to_string().into());
    if json {
        println!("{}", serde_json::Value::Object(summary));
    }
    Ok(())
}
