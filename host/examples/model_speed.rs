//! Time per call of mocas's arm CRBA, RNEA and TCP Jacobian, measured the
//! way host/benches/pinocchio/arm_bench.cpp measures Pinocchio's: the same
//! joint states (host/benches/pinocchio/configs.txt: the ready pose, then 64
//! random states), batches of 20,000 calls cycling over a set, the median,
//! minimum and maximum ns per call over the batches.
//!
//! cargo run --release -p mocas-host --example model_speed [--arm panda|fr3] [REPETITIONS [ALGO]]
//!
//! The arm's model is read from its shipped description (host/robots/, the
//! default tip and end effector, as `mocas drive` reads it); the Panda by
//! default. ALGO (crba, rnea or jacobian) times that one alone.
//! Output, one line per figure: `mocas ALGO SET median_ns min_ns max_ns`.
//! host/benches/pinocchio/compare.py runs it side by side with Pinocchio.

use mocas_host::model::arm::ArmModel;
use mocas_host::model::kinematics::Kinematics;
use mocas_host::model::ArmVector;
use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

const CONFIGS: &str = include_str!("../benches/pinocchio/configs.txt");
const CALLS: usize = 20_000;

struct State {
    q: ArmVector,
    v: ArmVector,
    a: ArmVector,
}

fn states() -> Result<Vec<State>, String> {
    let mut out = Vec::new();
    for (n, line) in CONFIGS.lines().enumerate() {
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let x: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("configs.txt:{}: {e}", n + 1))?;
        if x.len() != 21 {
            return Err(format!("configs.txt:{}: {} numbers, expected 21", n + 1, x.len()));
        }
        out.push(State {
            q: ArmVector::from_column_slice(&x[0..7]),
            v: ArmVector::from_column_slice(&x[7..14]),
            a: ArmVector::from_column_slice(&x[14..21]),
        });
    }
    if out.len() < 2 {
        return Err("configs.txt: need the ready pose and at least one random state".into());
    }
    Ok(out)
}

fn time_it<R>(algo: &str, set: &str, states: &[State], reps: usize, mut f: impl FnMut(&State) -> R) {
    for i in 0..CALLS / 4 {
        black_box(f(black_box(&states[i % states.len()])));
    }
    let mut ns = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = Instant::now();
        let mut k = 0;
        for _ in 0..CALLS {
            black_box(f(black_box(&states[k])));
            k += 1;
            if k == states.len() {
                k = 0;
            }
        }
        ns.push(t0.elapsed().as_secs_f64() * 1e9 / CALLS as f64);
    }
    ns.sort_by(f64::total_cmp);
    println!(
        "mocas {algo} {set} {:.1} {:.1} {:.1}",
        ns[ns.len() / 2],
        ns[0],
        ns[ns.len() - 1]
    );
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let d = match args.first().map(String::as_str) {
        Some("--arm") => {
            let arm = match args.get(1).map(String::as_str) {
                Some("panda") => ArmModel::panda(),
                Some("fr3") => ArmModel::fr3(),
                _ => {
                    eprintln!("usage: model_speed [--arm panda|fr3] [REPETITIONS [crba|rnea|jacobian]]");
                    return ExitCode::from(2);
                }
            };
            args.drain(..2);
            arm
        }
        _ => ArmModel::panda(),
    };
    let reps = match args.first().map(|s| s.parse::<usize>()) {
        None => 15,
        Some(Ok(n)) if n > 0 => n,
        Some(_) => {
            eprintln!("usage: model_speed [REPETITIONS [crba|rnea|jacobian]], REPETITIONS a positive integer");
            return ExitCode::from(2);
        }
    };
    let only = args.get(1).map(String::as_str);
    if !matches!(only, None | Some("crba" | "rnea" | "jacobian")) || args.len() > 2 {
        eprintln!("usage: model_speed [REPETITIONS [crba|rnea|jacobian]]");
        return ExitCode::from(2);
    }
    let wanted = |algo: &str| only.is_none_or(|o| o == algo);
    let all = match states() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let (ready, random) = all.split_at(1);
    eprintln!(
        "mocas: M00 {:.12}, g1 {:.12} at ready",
        d.mass_matrix(&ready[0].q)[(0, 0)],
        d.gravity(&ready[0].q)[1]
    );
    for (name, set) in [("ready", ready), ("random", random)] {
        if wanted("crba") {
            time_it("crba", name, set, reps, |s| d.mass_matrix(&s.q));
        }
        if wanted("rnea") {
            time_it("rnea", name, set, reps, |s| d.rnea(&s.q, &s.v, &s.a));
        }
        if wanted("jacobian") {
            time_it("jacobian", name, set, reps, |s| Kinematics::new(&d, &s.q).jacobian());
        }
    }
    ExitCode::SUCCESS
}
