//! The paper's experiments (Section IV-B and IV-C) in simulation:
//! `mocas sim impedance-demo | follow-me-demo | collision`.

use super::world::{Record, World};
use crate::control::whole_body::Gains;
use nalgebra::{Vector3, Vector6};
use serde::Serialize;
use std::path::Path;

/// A smooth 0 → 1 → 0 profile over `[start, end)`.
fn bump(t: f64, start: f64, end: f64) -> f64 {
    if t < start || t >= end {
        return 0.0;
    }
    (std::f64::consts::PI * (t - start) / (end - start)).sin().powi(2)
}

/// One case of an experiment and what was measured in it.
#[derive(Clone, Debug, Serialize)]
pub struct CaseFigures {
    /// Short name.
    pub case: String,
    /// Start and end, s.
    pub window_s: [f64; 2],
    /// Largest TCP displacement from its position at the case's start, m.
    pub ee_max_deviation_m: f64,
    /// TCP displacement at the peak of the push (x, y), m.
    pub ee_shift_m: [f64; 2],
    /// Largest base displacement in x and y (signed, at the largest |·|), m.
    pub base_shift_m: [f64; 2],
    /// Largest base yaw change (signed), rad.
    pub base_yaw_rad: f64,
    /// Peak measured base wrench (Fx, Fy, Mz; signed at largest |·|).
    pub peak_wrench: [f64; 3],
}

/// A finished run.
pub struct Run {
    /// Everything recorded, every 10 ms.
    pub records: Vec<Record>,
    /// Per-case figures.
    pub cases: Vec<CaseFigures>,
    /// Experiment-wide figures (collision).
    pub extra: serde_json::Map<String, serde_json::Value>,
}

fn signed_peak(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(0.0, |best, v| if v.abs() > best.abs() { v } else { best })
}

/// The figures of `records` over `[start, end)`, the push at its peak at
/// `push_peak`.
pub fn case_figures(name: &str, records: &[Record], start: f64, end: f64, push_peak: f64) -> CaseFigures {
    let window: Vec<&Record> = records.iter().filter(|r| r.t >= start && r.t < end).collect();
    let first = window.first().copied().unwrap_or(&records[0]);
    let ee0 = Vector3::from(first.ee);
    let at_peak = window
        .iter()
        .min_by(|a, b| (a.t - push_peak).abs().total_cmp(&(b.t - push_peak).abs()))
        .copied()
        .unwrap_or(first);
    CaseFigures {
        case: name.into(),
        window_s: [start, end],
        ee_max_deviation_m: window
            .iter()
            .map(|r| (Vector3::from(r.ee) - ee0).norm())
            .fold(0.0, f64::max),
        ee_shift_m: [at_peak.ee[0] - ee0.x, at_peak.ee[1] - ee0.y],
        base_shift_m: [
            signed_peak(window.iter().map(|r| r.base[0] - first.base[0])),
            signed_peak(window.iter().map(|r| r.base[1] - first.base[1])),
        ],
        base_yaw_rad: signed_peak(window.iter().map(|r| r.base[2] - first.base[2])),
        peak_wrench: [
            signed_peak(window.iter().map(|r| r.base_wrench[0])),
            signed_peak(window.iter().map(|r| r.base_wrench[1])),
            signed_peak(window.iter().map(|r| r.base_wrench[2])),
        ],
    }
}

/// A scripted push: where, when and how hard.
struct Push {
    name: &'static str,
    start: f64,
    end: f64,
    /// Force at the TCP, world frame, at the peak.
    ee: [f64; 3],
    /// Taxel pushes (1-based taxel, N at the peak).
    taxels: &'static [(usize, f64)],
}

/// Runs each case from the same initial state (Franka's ready pose, base at
/// the origin), one after the other on one time line: a case then shows
/// its own effect, not what the previous push left behind.
fn run_pushes(gains: &Gains, follow_me: bool, pushes: &[Push]) -> Run {
    let mut records: Vec<Record> = Vec::new();
    for p in pushes {
        let mut world = World::new(follow_me, gains.clone(), 7);
        world.t = p.start;
        while world.t < p.end - 1e-9 {
            let k = bump(world.t, p.start + 0.5, p.end - 1.5);
            let mut taxels = [0.0; 11];
            for &(taxel, f) in p.taxels {
                taxels[taxel - 1] += f * k;
            }
            world.ee_wrench = Vector6::new(p.ee[0] * k, p.ee[1] * k, p.ee[2] * k, 0.0, 0.0, 0.0);
            world.taxel_push = taxels;
            let r = world.step();
            if records.last().is_none_or(|x| r.t - x.t >= 0.00999) {
                records.push(r);
            }
        }
    }
    let cases = pushes
        .iter()
        .map(|p| case_figures(p.name, &records, p.start, p.end, 0.5 * (p.start + 0.5 + p.end - 1.5)))
        .collect();
    Run {
        records,
        cases,
        extra: Default::default(),
    }
}

/// Section IV-B, the expanded whole-body Cartesian impedance controller.
pub fn impedance_demo(gains: &Gains) -> Run {
    let pushes = [
        Push {
            name: "push at the end effector (-x)",
            start: 1.0,
            end: 6.0,
            ee: [-15.0, 0.0, 0.0],
            taxels: &[],
        },
        Push {
            name: "push at side taxel T1",
            start: 6.0,
            end: 11.0,
            ee: [0.0; 3],
            taxels: &[(1, 40.0)],
        },
        Push {
            name: "push at front taxel T6",
            start: 11.0,
            end: 16.0,
            ee: [0.0; 3],
            taxels: &[(6, 40.0)],
        },
        Push {
            name: "T4 and T8 together (yaw)",
            start: 16.0,
            end: 21.0,
            ee: [0.0; 3],
            taxels: &[(4, 30.0), (8, 30.0)],
        },
    ];
    run_pushes(gains, false, &pushes)
}

/// Section IV-B, the expanded follow-me controller.
pub fn follow_me_demo(gains: &Gains) -> Run {
    let pushes = [
        Push {
            name: "pull at the end effector (+x)",
            start: 1.0,
            end: 6.0,
            ee: [15.0, 0.0, 0.0],
            taxels: &[],
        },
        Push {
            name: "push at left taxels T2, T3",
            start: 6.0,
            end: 11.0,
            ee: [0.0; 3],
            taxels: &[(2, 20.0), (3, 20.0)],
        },
        Push {
            name: "same direction at arm and base (T10, +y)",
            start: 11.0,
            end: 16.0,
            ee: [0.0, 10.0, 0.0],
            taxels: &[(10, 20.0)],
        },
        Push {
            name: "opposite at arm (+x) and base (T6)",
            start: 16.0,
            end: 21.0,
            ee: [20.0, 0.0, 0.0],
            taxels: &[(6, 20.0)],
        },
    ];
    run_pushes(gains, true, &pushes)
}

/// Section IV-C as the paper ran it: the TCP target moves along +y at
/// 0.2 m/s, about 2 m in 10 s, and keeps moving through the contact with a
/// person standing by T1 (`sim::collision`).
pub fn collision(gains: &Gains) -> Result<Run, String> {
    super::collision::paper_run(gains)
}

/// Writes the records as CSV.
pub fn write_csv(path: &Path, records: &[Record]) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(f, "t_s,ee_x,ee_y,ee_z,target_x,target_y,target_z,base_x,base_y,base_yaw,ee_fx,ee_fy,ee_fz,wrench_fx,wrench_fy,wrench_mz")?;
    for i in 1..=11 {
        write!(f, ",T{i}_n")?;
    }
    writeln!(f, ",cmd_vx,cmd_vy,cmd_wz,person_n")?;
    for r in records {
        let mut row = vec![r.t];
        row.extend(r.ee);
        row.extend(r.ee_target);
        row.extend(r.base);
        row.extend(r.ee_force);
        row.extend(r.base_wrench);
        row.extend(r.taxel_forces);
        row.extend(r.base_velocity);
        row.push(r.person_force);
        let line: Vec<String> = row.iter().map(|v| format!("{v:.5}")).collect();
        writeln!(f, "{}", line.join(","))?;
    }
    f.flush()
}
