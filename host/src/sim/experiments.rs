//! The paper's demo experiments (Section IV-B) in simulation:
//! `mocas sim impedance-demo | follow-me-demo` (the collision is
//! `sim::collision`'s).

use super::world::{Record, World};
use crate::control::whole_body::{Gains, LawKind};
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

/// What the paper's figure shows for one case, read off the plot
/// (docs/experiments.md says how): the base's motion over the case in the
/// base frame at the case's start (the paper's base starts some cases
/// turned; our cases all start at yaw 0, so world and base frame agree).
#[derive(Clone, Debug, Serialize)]
pub struct PaperCase {
    /// The figure and its time window.
    pub figure: &'static str,
    /// Base displacement (x, y), m.
    pub base_shift_m: [f64; 2],
    /// Base yaw change, rad.
    pub base_yaw_rad: f64,
}

/// One case of an experiment and what was measured in it.
#[derive(Clone, Debug, Serialize)]
pub struct CaseFigures {
    /// Short name.
    pub case: String,
    /// Start and end, s.
    pub window_s: [f64; 2],
    /// The push: peak force and how long it lasts (the paper's, where the
    /// case is the paper's).
    pub push: String,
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
    /// Peak force at the TCP (x, y; signed at largest |·|), N: the push's,
    /// or what a hand holding the TCP gave.
    pub peak_ee_force_n: [f64; 2],
    /// What the paper's figure shows for the case.
    pub paper: Option<PaperCase>,
}

/// A finished run, with the experiment's own figures `F` beside the
/// per-case ones (`mocas sim <experiment> --json` prints them as keys of
/// its summary).
pub struct Run<F = NoFigures> {
    /// Everything recorded, every 10 ms.
    pub records: Vec<Record>,
    /// Per-case figures.
    pub cases: Vec<CaseFigures>,
    /// Experiment-wide figures (the collision's
    /// [`super::collision::CollisionFigures`]).
    pub figures: F,
}

/// The figures of an experiment that has none beyond its cases (the
/// impedance and follow-me demos): an empty JSON object.
#[derive(Clone, Debug, Default, Serialize)]
pub struct NoFigures {}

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
        push: String::new(),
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
        peak_ee_force_n: [
            signed_peak(window.iter().map(|r| r.ee_force[0])),
            signed_peak(window.iter().map(|r| r.ee_force[1])),
        ],
        paper: None,
    }
}

/// A scripted push: where, when, how hard and how long.
pub struct Push {
    /// Short name.
    pub name: &'static str,
    /// Contact duration, s: the force rises and falls as sin² over it.
    pub duration_s: f64,
    /// Force at the TCP, world frame, at the peak.
    pub ee: [f64; 3],
    /// Taxel pushes (1-based taxel, N at the peak).
    pub taxels: &'static [(usize, f64)],
    /// A hand holds the TCP where it was at the case's start: a spring of
    /// this stiffness (N/m, with critical damping for 1 kg) in x and y.
    pub hand_n_per_m: Option<f64>,
    /// What the paper shows for the case.
    pub paper: Option<PaperCase>,
}

/// Lead-in before each push, s.
const LEAD_S: f64 = 0.5;
/// Time after each push for the robot to settle, s.
const SETTLE_S: f64 = 3.0;

/// Runs each case from the same initial state (Franka's ready pose, base at
/// the origin), one after the other on one time line: a case then shows
/// its own effect, not what the previous push left behind.
pub fn run_pushes(gains: &Gains, law: LawKind, pushes: &[Push]) -> Run {
    let mut records: Vec<Record> = Vec::new();
    let mut windows = Vec::new();
    let mut start = 1.0;
    for p in pushes {
        let end = start + LEAD_S + p.duration_s + SETTLE_S;
        windows.push((start, end));
        let mut world = World::new(law, gains.clone(), 7);
        world.t = start;
        // The hand: where the TCP was at the start, and its last two
        // positions (for the hand's damping).
        let mut hand: Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> = None;
        while world.t < end - 1e-9 {
            let k = bump(world.t, start + LEAD_S, start + LEAD_S + p.duration_s);
            let mut taxels = [0.0; 11];
            for &(taxel, f) in p.taxels {
                taxels[taxel - 1] += f * k;
            }
            let mut f = Vector3::new(p.ee[0] * k, p.ee[1] * k, p.ee[2] * k);
            if let (Some(stiffness), Some((at, previous, now))) = (p.hand_n_per_m, hand) {
                let damping = 2.0 * stiffness.sqrt();
                let mut h = -(now - at) * stiffness - (now - previous) / super::world::DT * damping;
                h.z = 0.0;
                f += h;
            }
            world.ee_wrench = Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0);
            world.taxel_push = taxels;
            let r = world.step();
            let ee = Vector3::from(r.ee);
            hand = Some(hand.map_or((ee, ee, ee), |(at, _, now)| (at, now, ee)));
            if records.last().is_none_or(|x| r.t - x.t >= 0.00999) {
                records.push(r);
            }
        }
        start = end;
    }
    let cases = pushes
        .iter()
        .zip(&windows)
        .map(|(p, &(start, end))| {
            let mut c = case_figures(p.name, &records, start, end, start + LEAD_S + 0.5 * p.duration_s);
            c.push = describe(p);
            c.paper = p.paper.clone();
            c
        })
        .collect();
    Run {
        records,
        cases,
        figures: NoFigures {},
    }
}

fn describe(p: &Push) -> String {
    let mut parts: Vec<String> = p.taxels.iter().map(|(t, f)| format!("T{t} {f} N")).collect();
    if p.ee != [0.0; 3] {
        parts.push(format!("TCP ({}, {}) N", p.ee[0], p.ee[1]));
    }
    if let Some(k) = p.hand_n_per_m {
        parts.push(format!("TCP held ({k} N/m)"));
    }
    format!("{} for {} s", parts.join(" + "), p.duration_s)
}
/// The impedance demo's base damping (eq. 2), x, y (N·s/m) and yaw
/// (N·m·s/rad), with [`IMPEDANCE_DEMO_ETA_BASE`] and
/// [`IMPEDANCE_DEMO_NULLSPACE_STIFFNESS`]. Ours: the paper gives no gains;
/// these are fitted so that the paper's pushes (peak forces and durations
/// read off Fig. 5) move the base about as far as Fig. 5 shows, each case
/// within a factor of 1.5 (docs/experiments.md).
pub const IMPEDANCE_DEMO_BASE_DAMPING: [f64; 3] = [70.0, 250.0, 75.0];
/// The impedance demo's η_B (eq. 9). Ours, fitted with the base damping:
/// the default 4 keeps the base out of the end-effector task, and a push at
/// the end effector then hardly moves it (under 1 cm in the fitting runs),
/// where Fig. 5 shows 4.7 cm.
pub const IMPEDANCE_DEMO_ETA_BASE: f64 = 2.0;
/// The impedance demo's null-space posture stiffness K₀ (eq. 11), N·m/rad.
/// Ours, fitted with the rest: the posture task is what carries the base
/// along with a push at the end effector.
pub const IMPEDANCE_DEMO_NULLSPACE_STIFFNESS: f64 = 60.0;
/// The follow-me demo's base damping, fitted to Fig. 6 (ours, as above);
/// every other gain as configured.
pub const FOLLOW_ME_DEMO_BASE_DAMPING: [f64; 3] = [100.0, 100.0, 24.0];
/// The base's virtual mass both demos were fitted with (x, y: kg; yaw:
/// kg·m²). The configuration's default is lighter (13 kg, so the base
/// gives way to a chest within a collision's first instants:
/// docs/controllers.md); the demos keep the mass their damping was fitted
/// against, as the paper's experiments each ran their own settings.
pub const DEMO_BASE_MASS: [f64; 3] = [20.0, 20.0, 5.0];

/// The gains a demo runs with: `gains` (the configuration's
/// `[whole_body]`) with the demo's fitted values in place
/// ([`IMPEDANCE_DEMO_BASE_DAMPING`], [`IMPEDANCE_DEMO_ETA_BASE`],
/// [`IMPEDANCE_DEMO_NULLSPACE_STIFFNESS`]; [`FOLLOW_ME_DEMO_BASE_DAMPING`];
/// [`DEMO_BASE_MASS`]); the base's limits and every other gain as
/// configured.
pub fn demo_gains(gains: &Gains, law: LawKind) -> Gains {
    let mut g = gains.clone();
    g.base.mass = DEMO_BASE_MASS;
    if law == LawKind::FollowMe {
        g.base.damping = FOLLOW_ME_DEMO_BASE_DAMPING;
    } else {
        g.base.damping = IMPEDANCE_DEMO_BASE_DAMPING;
        g.eta_base = IMPEDANCE_DEMO_ETA_BASE;
        g.nullspace_stiffness = IMPEDANCE_DEMO_NULLSPACE_STIFFNESS;
    }
    g
}

/// Section IV-B, the expanded whole-body Cartesian impedance controller:
/// the paper's five cases (Fig. 5 and its text), each push's peak force
/// and duration as Fig. 5 shows them; the paper's magnitudes with each.
pub fn impedance_demo(gains: &Gains) -> Run {
    let pushes = [
        Push {
            name: "i) push at the end effector (+x)",
            duration_s: 2.0,
            ee: [28.0, 0.0, 0.0],
            taxels: &[],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 5, 2-4 s",
                base_shift_m: [0.047, 0.0],
                base_yaw_rad: 0.0,
            }),
        },
        Push {
            name: "ii) push at side taxel T1",
            duration_s: 2.8,
            ee: [0.0; 3],
            taxels: &[(1, 44.0)],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 5, 15-18 s",
                base_shift_m: [0.041, -0.177],
                base_yaw_rad: 0.21,
            }),
        },
        Push {
            name: "iii) push at front taxel T6",
            duration_s: 2.7,
            ee: [0.0; 3],
            taxels: &[(6, 41.0)],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 5, 20.5-23.5 s",
                base_shift_m: [-0.164, 0.017],
                base_yaw_rad: -0.01,
            }),
        },
        Push {
            name: "iv) T4 and T8 together (yaw -)",
            duration_s: 4.0,
            ee: [0.0; 3],
            taxels: &[(4, 45.0), (8, 40.0)],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 5, 28-33 s",
                base_shift_m: [0.0, 0.0],
                base_yaw_rad: -0.50,
            }),
        },
        Push {
            name: "v) T1 and T11 together (yaw +)",
            duration_s: 4.0,
            ee: [0.0; 3],
            taxels: &[(1, 45.0), (11, 40.0)],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 5, 35-40 s",
                base_shift_m: [0.035, -0.085],
                base_yaw_rad: 0.62,
            }),
        },
    ];
    run_pushes(gains, LawKind::Impedance, &pushes)
}

/// The hand holding the TCP in follow-me case iv, N/m: ours (the paper does
/// not say how the TCP was held); a relaxed human arm is of this order
/// (hand stiffness of a few hundred to a few thousand N/m).
pub const HAND_N_PER_M: f64 = 1000.0;

/// Section IV-B, the expanded follow-me controller: the paper's four cases
/// (Fig. 6 and its text), each push's peak force and duration as Fig. 6
/// shows them.
pub fn follow_me_demo(gains: &Gains) -> Run {
    let pushes = [
        Push {
            name: "i) pull at the end effector (+x)",
            duration_s: 2.0,
            ee: [15.0, 0.0, 0.0],
            taxels: &[],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 6, 0-2.5 s",
                base_shift_m: [0.15, 0.0],
                base_yaw_rad: 0.0,
            }),
        },
        Push {
            name: "ii) push at left taxel T1",
            duration_s: 1.4,
            ee: [0.0; 3],
            taxels: &[(1, 48.0)],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 6, 14.8-17 s",
                base_shift_m: [0.022, -0.30],
                base_yaw_rad: 0.38,
            }),
        },
        Push {
            name: "iii) same direction at arm and base (T10, +y)",
            duration_s: 0.7,
            ee: [0.0, 8.0, 0.0],
            taxels: &[(10, 27.0)],
            hand_n_per_m: None,
            paper: Some(PaperCase {
                figure: "Fig. 6, 26.6-29.5 s",
                base_shift_m: [0.07, 0.155],
                base_yaw_rad: 0.03,
            }),
        },
        Push {
            name: "iv) T10 (+y) with the end effector held",
            duration_s: 0.8,
            ee: [0.0; 3],
            taxels: &[(10, 17.0)],
            hand_n_per_m: Some(HAND_N_PER_M),
            paper: Some(PaperCase {
                figure: "Fig. 6, 32.6-35 s",
                base_shift_m: [0.0, 0.0],
                base_yaw_rad: 0.0,
            }),
        },
    ];
    run_pushes(gains, LawKind::FollowMe, &pushes)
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
