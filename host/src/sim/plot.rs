//! PNG plots laid out like the paper's Figs. 5–7: TCP position, base pose,
//! TCP force, base wrench and per-taxel forces over time, stacked.

use super::world::Record;
use plotters::prelude::*;
use std::path::Path;

use crate::output::render::register_font;
pub use crate::output::render::PlotError;

type Series<'a> = (&'a str, RGBColor, Box<dyn Fn(&Record) -> f64 + 'a>);

fn panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    records: &[Record],
    title: &str,
    unit: &str,
    series: Vec<Series<'_>>,
) -> Result<(), PlotError> {
    let t_end = records.last().map(|r| r.t).unwrap_or(1.0);
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, _, f) in &series {
        for r in records {
            let v = f(r);
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        lo = -1.0;
        hi = 1.0;
    }
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(unit)
        .label_style(("sans-serif", 12))
        .draw()?;
    for (name, color, f) in series {
        chart
            .draw_series(LineSeries::new(
                records.iter().map(|r| (r.t, f(r))),
                color.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    Ok(())
}

const PALETTE: [RGBColor; 11] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
];

/// Whether the taxel panel also draws the modelled contact force (the
/// experiments with a person, whose force the model knows).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactTrace {
    /// Only the taxels' forces.
    Omitted,
    /// The taxels' forces and the modelled contact force.
    Drawn,
}

/// Draws the five stacked panels into `path`.
pub fn plot(path: &Path, title: &str, records: &[Record], contact: ContactTrace) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1100, 1500)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 24))?;
    let areas = root.split_evenly((5, 1));
    let [c0, c1, c2, c3, ..] = PALETTE;
    panel(
        &areas[0],
        records,
        "end-effector position (world)",
        "m",
        vec![
            ("x", c0, Box::new(|r| r.ee[0])),
            ("y", c1, Box::new(|r| r.ee[1])),
            ("x desired", c2, Box::new(|r| r.ee_target[0])),
            ("y desired", c3, Box::new(|r| r.ee_target[1])),
        ],
    )?;
    panel(
        &areas[1],
        records,
        "base pose",
        "m, rad",
        vec![
            ("x [m]", c0, Box::new(|r| r.base[0])),
            ("y [m]", c1, Box::new(|r| r.base[1])),
            ("yaw [rad]", c2, Box::new(|r| r.base[2])),
        ],
    )?;
    panel(
        &areas[2],
        records,
        "force applied at the end effector (world)",
        "N",
        vec![
            ("Fx", c0, Box::new(|r| r.ee_force[0])),
            ("Fy", c1, Box::new(|r| r.ee_force[1])),
            ("Fz", c2, Box::new(|r| r.ee_force[2])),
        ],
    )?;
    panel(
        &areas[3],
        records,
        "base wrench measured by the cover (base frame)",
        "N, N·m",
        vec![
            ("Fx [N]", c0, Box::new(|r| r.base_wrench[0])),
            ("Fy [N]", c1, Box::new(|r| r.base_wrench[1])),
            ("Mz [N·m]", c2, Box::new(|r| r.base_wrench[2])),
        ],
    )?;
    let mut taxels: Vec<Series<'_>> = Vec::new();
    const NAMES: [&str; 11] = ["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9", "T10", "T11"];
    for (i, name) in NAMES.iter().enumerate() {
        if records.iter().any(|r| r.taxel_forces[i] > 0.5) || i == 0 {
            taxels.push((name, PALETTE[i], Box::new(move |r: &Record| r.taxel_forces[i])));
        }
    }
    if contact == ContactTrace::Drawn {
        taxels.push((
            "contact (model)",
            RGBColor(0, 0, 0),
            Box::new(|r: &Record| r.person_force),
        ));
    }
    panel(&areas[4], records, "taxel forces", "N", taxels)?;
    root.present()?;
    Ok(())
}

/// A plot like the paper's Fig. 4: raw counts against the reference force
/// per taxel, the band of repeated trials, and the linear fit.
pub fn plot_calibration(path: &Path, fits: &[crate::tools::rig_fit::TaxelFit]) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let max_f = fits.iter().map(|f| f.max_force_n).fold(1.0, f64::max);
    let max_c = fits
        .iter()
        .flat_map(|f| f.levels.iter().map(|l| l[3]))
        .fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Taxel calibration: raw counts against reference force",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_f * 1.05, -2.0..max_c * 1.1)?;
    chart
        .configure_mesh()
        .x_desc("force [N]")
        .y_desc("Δs [counts]")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (k, f) in fits.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        // The band: min..max over trials at each force level.
        let mut band: Vec<(f64, f64)> = f.levels.iter().map(|l| (l[0], l[3])).collect();
        band.extend(f.levels.iter().rev().map(|l| (l[0], l[2])));
        chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.2))))?;
        chart.draw_series(f.levels.iter().map(|l| Circle::new((l[0], l[1]), 3, color.filled())))?;
        let fit = [(0.0, f.offset_n), (max_f, max_f)].map(|(x, _)| x);
        chart
            .draw_series(LineSeries::new(
                fit.iter()
                    .map(|&force| (force, (force - f.offset_n) / f.gain_n_per_count)),
                color.stroke_width(2),
            ))?
            .label(format!(
                "T{}: {:.3} N/count, RMSE {:.2} counts",
                f.taxel, f.gain_n_per_count, f.rmse_counts
            ))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    root.present()?;
    Ok(())
}
