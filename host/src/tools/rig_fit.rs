//! The offline rig fit behind `mocas calibrate`: calibrating a cover from
//! force-rig data, as the paper's Section IV-A does. Per taxel, fit raw
//! counts against a reference force and report the fit the way Table I
//! does, then write the calibration `mocas run` reads (applied at run time
//! by [`crate::pipeline::calibration`]).
//!
//! Input CSV: a header `trial,taxel,force_n,counts` (any column order), one
//! row per reading, taxels numbered 1–11.

use crate::pipeline::calibration::Model;
use crate::pipeline::tactile::TAXELS;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// One reading from the rig.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reading {
    /// Repetition number.
    pub trial: u32,
    /// Taxel, 1-based.
    pub taxel: usize,
    /// Reference force, N.
    pub force_n: f64,
    /// Raw delta, counts.
    pub counts: f64,
}

/// A problem with the input, naming the line.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvError {
    /// File name as given.
    pub file: String,
    /// 1-based line, 0 for the file as a whole.
    pub line: usize,
    /// What is wrong.
    pub problem: String,
}

impl std::fmt::Display for CsvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.file, self.problem)
        } else {
            write!(f, "{}:{}: {}", self.file, self.line, self.problem)
        }
    }
}

impl std::error::Error for CsvError {}

/// Parses rig CSV text; `file` names it in errors.
pub fn parse_csv(text: &str, file: &str) -> Result<Vec<Reading>, CsvError> {
    let err = |line: usize, problem: String| CsvError {
        file: file.into(),
        line,
        problem,
    };
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| err(0, "empty file".into()))?;
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_ascii_lowercase()).collect();
    let column = |name: &str| {
        names.iter().position(|n| n == name).ok_or_else(|| {
            err(
                1,
                format!("missing column `{name}` (header must have trial,taxel,force_n,counts)"),
            )
        })
    };
    let (ct, cx, cf, cc) = (
        column("trial")?,
        column("taxel")?,
        column("force_n")?,
        column("counts")?,
    );
    let mut out = Vec::new();
    for (i, line) in lines {
        let n = i + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(err(
                n,
                format!("{} fields, the header has {}", cells.len(), names.len()),
            ));
        }
        let number = |c: usize, name: &str| -> Result<f64, CsvError> {
            let v: f64 = cells[c]
                .parse()
                .map_err(|_| err(n, format!("{name}: `{}` is not a number", cells[c])))?;
            if !v.is_finite() {
                return Err(err(n, format!("{name}: `{}` is not a finite number", cells[c])));
            }
            Ok(v)
        };
        let trial = number(ct, "trial")?;
        let taxel = number(cx, "taxel")?;
        if taxel.fract() != 0.0 || !(1.0..=TAXELS as f64).contains(&taxel) {
            return Err(err(
                n,
                format!("taxel: `{}` is not a taxel number (1..={TAXELS})", cells[cx]),
            ));
        }
        if trial.fract() != 0.0 || trial < 0.0 {
            return Err(err(n, format!("trial: `{}` is not a trial number", cells[ct])));
        }
        let force_n = number(cf, "force_n")?;
        if force_n < 0.0 {
            return Err(err(n, format!("force_n: {force_n} is negative")));
        }
        if force_n > MAX_RIG_FORCE_N {
            return Err(err(
                n,
                format!("force_n: {force_n} is out of range: a rig force is 0 to {MAX_RIG_FORCE_N} N"),
            ));
        }
        if trial > f64::from(u32::MAX) {
            return Err(err(n, format!("trial: `{}` is not a trial number", cells[ct])));
        }
        let counts = number(cc, "counts")?;
        if counts.abs() > MAX_COUNTS {
            return Err(err(
                n,
                format!("counts: {counts} is out of range: the MPR121's deltas are within ±{MAX_COUNTS}"),
            ));
        }
        out.push(Reading {
            trial: trial as u32,
            taxel: taxel as usize,
            force_n,
            counts,
        });
    }
    if out.is_empty() {
        return Err(err(0, "no readings".into()));
    }
    Ok(out)
}

/// The largest delta magnitude a reading may have: the MPR121's filtered
/// data and baseline are 10-bit (data sheet, section 5.3), so a delta is
/// within ±1023 counts; averaged captures stay inside it too.
pub const MAX_COUNTS: f64 = 1023.0;

/// The largest reference force a rig reading may have, N (the paper's rig
/// goes to 100 N; ten times that is no cover's range).
pub const MAX_RIG_FORCE_N: f64 = 1000.0;

/// Reads and parses a rig CSV file.
pub fn read_csv(path: &Path) -> Result<Vec<Reading>, CsvError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| CsvError {
        file: name.clone(),
        line: 0,
        problem: format!("cannot read: {e}"),
    })?;
    parse_csv(&text, &name)
}

/// Least squares polynomial `y = Σ cᵢ xⁱ` of `degree`. The abscissa is
/// scaled to ±1 for the solve (powers of raw counts up to 1023⁶ would
/// leave the SVD ill-conditioned) and the coefficients scaled back; `None`
/// when the fit is not finite.
fn polyfit(x: &[f64], y: &[f64], degree: usize) -> Option<Vec<f64>> {
    let n = x.len();
    if n <= degree {
        return None;
    }
    let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let scale = if scale > 0.0 { scale } else { 1.0 };
    let a = DMatrix::from_fn(n, degree + 1, |r, c| (x[r] / scale).powi(c as i32));
    let b = DVector::from_column_slice(y);
    let svd = a.svd(true, true);
    let c = svd.solve(&b, 1e-12).ok()?;
    let coefficients: Vec<f64> = c.iter().enumerate().map(|(i, v)| v / scale.powi(i as i32)).collect();
    coefficients.iter().all(|v| v.is_finite()).then_some(coefficients)
}

fn rmse(pred: impl Iterator<Item = f64>, actual: &[f64]) -> f64 {
    let (sum, n) = pred
        .zip(actual)
        .fold((0.0, 0usize), |(s, n), (p, a)| (s + (p - a).powi(2), n + 1));
    (sum / n.max(1) as f64).sqrt()
}

/// The fits of one taxel.
#[derive(Clone, Debug, Serialize)]
pub struct TaxelFit {
    /// 1-based.
    pub taxel: usize,
    /// Readings used.
    pub readings: usize,
    /// Largest mean counts at one force level (Table I's Δs).
    pub max_counts: f64,
    /// Largest reference force.
    pub max_force_n: f64,
    /// Table I's linear model of counts against force: counts per newton.
    pub counts_per_n: f64,
    /// Its RMSE in counts (Table I's RMSE_Δs).
    pub rmse_counts: f64,
    /// The linear calibration force = gain · counts + offset: N per count.
    pub gain_n_per_count: f64,
    /// Its offset, N.
    pub offset_n: f64,
    /// RMSE of the linear calibration, N.
    pub rmse_linear_n: f64,
    /// Polynomial calibration coefficients (constant first).
    pub polynomial: Vec<f64>,
    /// Its RMSE, N.
    pub rmse_polynomial_n: f64,
    /// Piecewise-linear calibration points (counts, N): means per force level.
    pub piecewise: Vec<[f64; 2]>,
    /// Its RMSE, N.
    pub rmse_piecewise_n: f64,
    /// Per force level: (force, mean, min, max counts over trials).
    pub levels: Vec<[f64; 4]>,
}

impl TaxelFit {
    /// The model of the given kind.
    pub fn model(&self, kind: &str) -> Model {
        match kind {
            "polynomial" => Model::Polynomial {
                coefficients: self.polynomial.clone(),
            },
            "piecewise-linear" => Model::PiecewiseLinear {
                points: self.piecewise.clone(),
            },
            _ => Model::Linear {
                gain_n_per_count: self.gain_n_per_count,
                offset_n: self.offset_n,
            },
        }
    }
}

/// Why the readings could not be fitted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    /// A taxel's readings are all at one force.
    #[error("T{taxel}: needs readings at two or more forces")]
    OneForce {
        /// The taxel, 1-based.
        taxel: usize,
    },
    /// The least-squares system of a fit has no solution.
    #[error("T{taxel}: {fit} fit failed")]
    Singular {
        /// The taxel, 1-based.
        taxel: usize,
        /// Which fit: `linear` or `polynomial`.
        fit: &'static str,
    },
    /// A taxel's counts fall as the force grows.
    #[error(
        "T{taxel}: the counts do not grow with the force (slope {slope:.4} counts/N): a taxel whose delta \
         falls under load is wired or baselined wrongly; check it before calibrating"
    )]
    Falling {
        /// The taxel, 1-based.
        taxel: usize,
        /// The fitted slope, counts/N.
        slope: f64,
    },
    /// No reading names a taxel of the cover.
    #[error("no taxel has readings")]
    NoReadings,
}

/// Fits every taxel that has readings. `degree` is the polynomial's.
pub fn fit(readings: &[Reading], degree: usize) -> Result<Vec<TaxelFit>, FitError> {
    let mut fits = Vec::new();
    for taxel in 1..=TAXELS {
        let rows: Vec<&Reading> = readings.iter().filter(|r| r.taxel == taxel).collect();
        if rows.is_empty() {
            continue;
        }
        let force: Vec<f64> = rows.iter().map(|r| r.force_n).collect();
        let counts: Vec<f64> = rows.iter().map(|r| r.counts).collect();
        let distinct = {
            let mut f = force.clone();
            f.sort_by(|a, b| a.total_cmp(b));
            f.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
            f
        };
        if distinct.len() < 2 {
            return Err(FitError::OneForce { taxel });
        }
        let singular = |fit| FitError::Singular { taxel, fit };
        let lin_s = polyfit(&force, &counts, 1).ok_or_else(|| singular("linear"))?;
        if lin_s[1] <= 0.0 {
            return Err(FitError::Falling { taxel, slope: lin_s[1] });
        }
        let rmse_counts = rmse(force.iter().map(|f| lin_s[0] + lin_s[1] * f), &counts);
        let lin = polyfit(&counts, &force, 1).ok_or_else(|| singular("linear"))?;
        let rmse_linear_n = rmse(counts.iter().map(|c| lin[0] + lin[1] * c), &force);
        let deg = degree.min(distinct.len() - 1).max(1);
        let poly = polyfit(&counts, &force, deg).ok_or_else(|| singular("polynomial"))?;
        let poly_model = Model::Polynomial {
            coefficients: poly.clone(),
        };
        let rmse_polynomial_n = rmse(counts.iter().map(|c| poly_model.eval(*c)), &force);
        // One pass over the readings sorted by force: each level's mean,
        // minimum and maximum.
        let mut sorted: Vec<(f64, f64)> = force.iter().copied().zip(counts.iter().copied()).collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut levels: Vec<[f64; 4]> = Vec::with_capacity(distinct.len());
        let mut level_n = 0usize;
        for (f, c) in sorted {
            match levels.last_mut() {
                Some(l) if (f - l[0]).abs() < 1e-9 => {
                    level_n += 1;
                    l[1] += (c - l[1]) / level_n as f64;
                    l[2] = l[2].min(c);
                    l[3] = l[3].max(c);
                }
                _ => {
                    level_n = 1;
                    levels.push([f, c, c, c]);
                }
            }
        }
        // Piecewise through the mean counts per level, kept monotonic.
        let mut piecewise: Vec<[f64; 2]> = Vec::new();
        for l in &levels {
            if piecewise.last().is_none_or(|p| l[1] > p[0] + 1e-9) {
                piecewise.push([l[1], l[0]]);
            }
        }
        let pw_model = Model::PiecewiseLinear {
            points: piecewise.clone(),
        };
        let rmse_piecewise_n = if piecewise.len() >= 2 {
            rmse(counts.iter().map(|c| pw_model.eval(*c)), &force)
        } else {
            f64::NAN
        };
        fits.push(TaxelFit {
            taxel,
            readings: rows.len(),
            max_counts: levels.iter().map(|l| l[1]).fold(f64::NEG_INFINITY, f64::max),
            max_force_n: distinct[distinct.len() - 1],
            counts_per_n: lin_s[1],
            rmse_counts,
            gain_n_per_count: lin[1],
            offset_n: lin[0],
            rmse_linear_n,
            polynomial: poly,
            rmse_polynomial_n,
            piecewise,
            rmse_piecewise_n,
            levels,
        });
    }
    if fits.is_empty() {
        return Err(FitError::NoReadings);
    }
    Ok(fits)
}

/// The calibration TOML for `mocas run --config`, with `kind` models
/// (linear, polynomial or piecewise-linear); taxels without data keep the
/// default.
pub fn to_toml(fits: &[TaxelFit], kind: &str, source: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Written by `mocas calibrate` from {source}.");
    let _ = writeln!(s, "[calibration]");
    let _ = writeln!(
        s,
        "deadband_counts = {}",
        crate::pipeline::calibration::DEFAULT_DEADBAND_COUNTS
    );
    let _ = writeln!(s, "max_force_n = 150\n");
    for f in fits {
        let _ = writeln!(s, "[[calibration.taxel]]");
        let _ = writeln!(s, "taxel = {}", f.taxel);
        match f.model(kind) {
            Model::Linear {
                gain_n_per_count,
                offset_n,
            } => {
                let _ = writeln!(
                    s,
                    "model = \"linear\"\ngain_n_per_count = {gain_n_per_count:?}\noffset_n = {offset_n:?}"
                );
            }
            Model::Polynomial { coefficients } => {
                let c: Vec<String> = coefficients.iter().map(|v| format!("{v:?}")).collect();
                let _ = writeln!(s, "model = \"polynomial\"\ncoefficients = [{}]", c.join(", "));
            }
            Model::PiecewiseLinear { points } => {
                let p: Vec<String> = points.iter().map(|[a, b]| format!("[{a:?}, {b:?}]")).collect();
                let _ = writeln!(s, "model = \"piecewise-linear\"\npoints = [{}]", p.join(", "));
            }
        }
        let _ = writeln!(s);
    }
    s
}

/// Rig data from the foam model: the virtual MPR121's counts for each taxel
/// at forces 0, 10, … 100 N, `trials` times with the chip's noise. For
/// trying the tool and for its tests.
pub fn foam_model_readings(trials: u32, seed: u64) -> Vec<Reading> {
    use mocas_firmware::mpr121::{Config, Mpr121, TOUCH_BOARD_ADDRESS};
    use mocas_firmware::sim::SimSensor;
    let mut chip = Mpr121::new(
        SimSensor::new(mocas_firmware::sim::DEFAULT_NOISE_COUNTS, seed),
        TOUCH_BOARD_ADDRESS,
    );
    let mut t = 0u64;
    let mut out = Vec::new();
    if chip.init(&Config::default()).is_err() {
        return out;
    }
    let read = |chip: &mut Mpr121<SimSensor>, t: &mut u64| {
        *t += 1000;
        chip.bus_mut().advance_to(*t);
        chip.read(11).map(|r| r.filtered).unwrap_or([0; 12])
    };
    // The chip converts and auto-configures in its own time after the
    // run-mode write (the data sheet gives no duration; the virtual chip
    // takes a few ms): let 200 sample periods pass first.
    for _ in 0..200 {
        read(&mut chip, &mut t);
    }
    // At-rest baseline, averaged.
    let mut baseline = [0.0; 12];
    for _ in 0..64 {
        let f = read(&mut chip, &mut t);
        for e in 0..12 {
            baseline[e] += f64::from(f[e]) / 64.0;
        }
    }
    for trial in 1..=trials {
        for step in 0..=10 {
            let force = 10.0 * f64::from(step);
            for e in 0..TAXELS {
                chip.bus_mut().set_force(e, force);
            }
            // Settle, then one reading per taxel.
            for _ in 0..5 {
                read(&mut chip, &mut t);
            }
            let f = read(&mut chip, &mut t);
            for e in 0..TAXELS {
                out.push(Reading {
                    trial,
                    taxel: e + 1,
                    force_n: force,
                    counts: baseline[e] - f64::from(f[e]),
                });
            }
        }
    }
    out
}

/// Writes readings as rig CSV.
pub fn write_csv(path: &Path, readings: &[Reading]) -> std::io::Result<()> {
    let mut s = String::from("trial,taxel,force_n,counts\n");
    for r in readings {
        let _ = writeln!(s, "{},{},{},{}", r.trial, r.taxel, r.force_n, r.counts);
    }
    std::fs::write(path, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(taxel: usize, force_n: f64, counts: f64) -> Reading {
        Reading {
            trial: 1,
            taxel,
            force_n,
            counts,
        }
    }

    #[test]
    fn fit_errors_name_the_taxel_and_the_problem() {
        let one = [reading(2, 10.0, 8.0), reading(2, 10.0, 9.0)];
        assert_eq!(fit(&one, 2).unwrap_err(), FitError::OneForce { taxel: 2 });
        let falling = [reading(4, 0.0, 10.0), reading(4, 10.0, 5.0)];
        let e = fit(&falling, 2).unwrap_err();
        assert!(matches!(e, FitError::Falling { taxel: 4, slope } if (slope + 0.5).abs() < 1e-9));
        assert!(e
            .to_string()
            .starts_with("T4: the counts do not grow with the force (slope -0.5000 counts/N)"));
        assert_eq!(fit(&[], 2).unwrap_err(), FitError::NoReadings);
        assert_eq!(fit(&[], 2).unwrap_err().to_string(), "no taxel has readings");
    }
}
