//! `mocas calibrate`: fit rig data, capture it from a board, or make an
//! example from the foam model.

use super::common::{no_answer, open_target, wait_for};
use super::ModelKind;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use mocas_host::bridge::Bridge;
use mocas_host::config::Config;
use mocas_host::pipeline::frames::Notice;
use mocas_host::pipeline::tactile::TAXELS;
use mocas_host::tools::rig_fit;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Most repetitions a capture or an example may have: each is a sweep of
/// every force level on every taxel, so this is already days at the rig.
pub const MAX_TRIALS: u32 = 1000;

/// `mocas calibrate`'s arguments.
#[derive(Args)]
pub struct CalibrateArgs {
    /// Rig data.
    #[arg(required = true)]
    csv: Option<PathBuf>,
    /// The model to write: linear (the paper's), polynomial or piecewise-linear.
    #[arg(long, value_enum, default_value_t = ModelKind::Linear)]
    model: ModelKind,
    /// Polynomial degree (1 to 6).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=6))]
    degree: u8,
    /// Where to write the calibration TOML.
    #[arg(long, default_value = "calibration.toml")]
    out: PathBuf,
    /// Where to draw the plot (like the paper's Fig. 4).
    #[arg(long, default_value = "calibration.png")]
    plot: PathBuf,
    /// Print the fits as one JSON document on stdout (the table goes to
    /// stderr).
    #[arg(long)]
    json: bool,
    #[command(subcommand)]
    action: Option<CalibrateCmd>,
}

#[derive(Subcommand)]
enum CalibrateCmd {
    /// Record rig data from a connected board: at each step, apply the
    /// reference force the prompt names and press Enter.
    Capture {
        /// Serial port (default: a simulated board).
        #[arg(long)]
        port: Option<String>,
        /// CSV to write.
        #[arg(long, default_value = "rig.csv")]
        out: PathBuf,
        /// Taxel being calibrated (1..=11).
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=TAXELS as i64))]
        taxel: u8,
        /// Reference forces, N.
        #[arg(long, value_delimiter = ',', default_value = "0,10,20,30,40,50,60,70,80,90,100")]
        forces: Vec<f64>,
        /// Repetitions of the force sweep.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=MAX_TRIALS as i64))]
        trials: u32,
    },
    /// Write rig data made by the foam model (for trying the tool).
    Example {
        /// CSV to write.
        #[arg(long, default_value = "rig.csv")]
        out: PathBuf,
        /// Repetitions.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=MAX_TRIALS as i64))]
        trials: u32,
    },
}

/// Runs the chosen calibration job.
pub async fn calibrate(args: CalibrateArgs) -> Result<()> {
    match args.action {
        Some(CalibrateCmd::Example { out, trials }) => {
            let readings = rig_fit::foam_model_readings(trials, 5);
            rig_fit::write_csv(&out, &readings).with_context(|| format!("cannot write {}", out.display()))?;
            eprintln!("wrote {} readings to {}", readings.len(), out.display());
            Ok(())
        }
        Some(CalibrateCmd::Capture {
            port,
            out,
            taxel,
            forces,
            trials,
        }) => capture(port, &out, usize::from(taxel), &forces, trials).await,
        None => fit(
            args.csv.as_deref(),
            args.model,
            usize::from(args.degree),
            &args.out,
            &args.plot,
            args.json,
        ),
    }
}

fn fit(csv: Option<&Path>, model: ModelKind, degree: usize, out: &Path, plot: &Path, json: bool) -> Result<()> {
    let Some(csv) = csv else {
        bail!("give the rig CSV (trial,taxel,force_n,counts)");
    };
    let readings = rig_fit::read_csv(csv)?;
    let fits = rig_fit::fit(&readings, degree)?;
    // With --json, stdout holds the one JSON document; the table is for
    // people, on stderr.
    let mut table = String::from(
        "taxel  readings  max Δs  counts/N  RMSE_Δs   N/count  RMSE lin  RMSE poly  RMSE pw   (RMSE_Δs in counts, others in N)\n",
    );
    for f in &fits {
        table.push_str(&format!(
            "T{:<4} {:>9} {:>7.1} {:>9.4} {:>8.2} {:>9.4} {:>9.2} {:>10.2} {:>8.2}\n",
            f.taxel,
            f.readings,
            f.max_counts,
            f.counts_per_n,
            f.rmse_counts,
            f.gain_n_per_count,
            f.rmse_linear_n,
            f.rmse_polynomial_n,
            f.rmse_piecewise_n
        ));
    }
    if json {
        eprint!("{table}");
    } else {
        print!("{table}");
    }
    let toml = rig_fit::to_toml(&fits, model.name(), &csv.display().to_string());
    // The file must load: check it like `mocas run` will.
    Config::from_toml_str(&toml, out).context("the fitted calibration is not usable")?;
    std::fs::write(out, toml).with_context(|| format!("cannot write {}", out.display()))?;
    mocas_host::sim::plot::plot_calibration(plot, &fits).with_context(|| format!("cannot draw {}", plot.display()))?;
    eprintln!("wrote {} ({}) and {}", out.display(), model.name(), plot.display());
    if json {
        println!("{}", serde_json::to_string(&fits)?);
    }
    Ok(())
}

async fn capture(port: Option<String>, out: &Path, taxel: usize, forces: &[f64], trials: u32) -> Result<()> {
    if forces
        .iter()
        .any(|f| !f.is_finite() || *f < 0.0 || *f > rig_fit::MAX_RIG_FORCE_N)
    {
        bail!(
            "--forces: every force must be a number from 0 to {} N",
            rig_fit::MAX_RIG_FORCE_N
        );
    }
    let config = Config::default();
    let (spec, _board) = open_target(port)?;
    let bridge = Bridge::builder(&config, spec).start();
    let mut notices = bridge.notices.subscribe();
    if wait_for(&mut notices, Duration::from_secs(3), |n| {
        matches!(n, Notice::Hello(_)).then_some(())
    })
    .await
    .is_none()
    {
        let link_error = bridge.link_error();
        bridge.shutdown().await;
        return Err(no_answer(link_error, "no hello from the device within 3 s"));
    }
    let mut csv = String::from("trial,taxel,force_n,counts\n");
    let stdin = std::io::stdin();
    let mut lines = stdin.lock().lines();
    for trial in 1..=trials {
        for &force in forces {
            eprintln!("trial {trial}: apply {force} N on T{taxel}, hold it, then press Enter");
            match lines.next() {
                Some(Ok(_)) => {}
                _ => bail!("input ended before the capture did"),
            }
            // Average half a second of samples.
            let mut sum = 0.0;
            let mut n = 0;
            let mut last = None;
            let until = Instant::now() + Duration::from_millis(500);
            while Instant::now() < until {
                tokio::time::sleep(Duration::from_millis(5)).await;
                if let Some(s) = bridge.tactile.borrow().sample.as_ref() {
                    if last != Some(s.sequence) && !s.invalid {
                        sum += f64::from(s.deltas[taxel - 1]);
                        n += 1;
                        last = Some(s.sequence);
                    }
                }
            }
            if n == 0 {
                bail!("no valid samples from the device");
            }
            csv.push_str(&format!("{trial},{taxel},{force},{:.2}\n", sum / n as f64));
        }
    }
    bridge.shutdown().await;
    std::fs::write(out, csv).with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
