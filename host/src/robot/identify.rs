//! Measuring a base's response (`mocas base identify`): bounded velocity
//! steps on each axis in turn ([`StepPlan`]), the odometry logged beside
//! the twists sent ([`Sample`]), and a fit of the [`BaseResponse`] model
//! (one lag and one dead time for every axis, an acceleration and a
//! deceleration limit per axis) that makes the model's velocity closest to
//! the odometry's in least squares ([`fit`]).
//!
//! What small steps cannot show: the velocity limits (never reached; the
//! fit keeps the ones it is given), and an acceleration limit so high that
//! a step's ramp is much shorter than the lag (the fit then reports about
//! the step over the lag, a lower bound: [`Fit::acceleration_bounded`]).

use super::base_model::{BaseDynamics, BaseResponse};
use super::control::BaseLimits;

/// Why a plan, a log or a response cannot be used: one flat list for
/// `mocas base identify`, each variant with the values that were wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The plan's hold (s) is outside 0.2 to 5, or not a number.
    #[error("hold {0} s: must be 0.2 to 5")]
    Hold(f64),
    /// A step is not above 0 and at most the ceiling (`unit`: m/s on x and
    /// y, rad/s on yaw).
    #[error("step {value} {unit}: must be above 0 and at most {max} {unit}")]
    Step {
        /// The step as planned.
        value: f64,
        /// The ceiling on its axis.
        max: f64,
        /// `m/s` or `rad/s`.
        unit: &'static str,
    },
    /// The plan has no linear or no angular step.
    #[error("the plan needs a step on every axis")]
    NoSteps,
    /// The log has fewer than two samples.
    #[error("the log is too short to fit")]
    ShortLog,
    /// The log's first two times do not increase.
    #[error("the log's times do not increase")]
    Times,
    /// The log has this few odometry samples (at least 50 are needed).
    #[error("{0} odometry samples: too few to fit (at least 50)")]
    TooFewSamples(usize),
    /// On `axis` the odometry never reached a quarter of the largest step.
    #[error("axis {axis}: the odometry peaked at {peak:.4} for a step of {commanded:.4}: the base did not move")]
    DidNotMove {
        /// `x`, `y` or `yaw`.
        axis: &'static str,
        /// The odometry's largest speed on the axis.
        peak: f64,
        /// The largest step sent on the axis.
        commanded: f64,
    },
    /// The response could not be written as TOML.
    #[error("writing the response as TOML: {0}")]
    Toml(#[from] toml::ser::Error),
}

/// One period of the log: the twist sent at `t` and the odometry's
/// velocity read at `t` (base frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// s from the start of the plan.
    pub t: f64,
    /// The twist sent.
    pub command: [f64; 3],
    /// The odometry's velocity (`None`: no new odometry this period).
    pub odometry: Option<[f64; 3]>,
}

/// The steps: on each axis, rest, `+a`, rest, `−a`, rest, then the same
/// with `2a`... for each amplitude.
#[derive(Clone, Debug, PartialEq)]
pub struct StepPlan {
    /// Step sizes on x and y, m/s.
    pub linear_m_s: Vec<f64>,
    /// Step sizes on yaw, rad/s.
    pub angular_rad_s: Vec<f64>,
    /// How long each step and each rest lasts, s.
    pub hold_s: f64,
}

impl Default for StepPlan {
    /// Ours: 5 and 15 cm/s, 0.1 and 0.5 rad/s (2 and 11 cm/s at the
    /// chassis corner, 0.46 m out), 0.8 s each: long against a lag of up to
    /// 150 ms, short enough that a step moves the base at most 12 cm.
    fn default() -> Self {
        StepPlan {
            linear_m_s: vec![0.05, 0.15],
            angular_rad_s: vec![0.1, 0.5],
            hold_s: 0.8,
        }
    }
}

impl StepPlan {
    /// Checks the plan against `ceiling` (m/s on x and y, rad/s on yaw):
    /// every step positive and at most the ceiling.
    pub fn validate(&self, ceiling: [f64; 3]) -> Result<(), IdentifyError> {
        if !(self.hold_s.is_finite() && (0.2..=5.0).contains(&self.hold_s)) {
            return Err(IdentifyError::Hold(self.hold_s));
        }
        for (v, max, unit) in self
            .linear_m_s
            .iter()
            .map(|v| (*v, ceiling[0].min(ceiling[1]), "m/s"))
            .chain(self.angular_rad_s.iter().map(|v| (*v, ceiling[2], "rad/s")))
        {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return Err(IdentifyError::Step { value: v, max, unit });
            }
        }
        if self.linear_m_s.is_empty() || self.angular_rad_s.is_empty() {
            return Err(IdentifyError::NoSteps);
        }
        Ok(())
    }

    /// How long the plan runs, s.
    pub fn duration(&self) -> f64 {
        let steps = 2 * self.linear_m_s.len() + self.angular_rad_s.len();
        // Each step: rest, +a, rest, −a; one rest at the end.
        (steps as f64 * 4.0 + 1.0) * self.hold_s
    }

    /// The twist to send at `t` s (zero after the end).
    pub fn twist(&self, t: f64) -> [f64; 3] {
        let mut out = [0.0; 3];
        if t.is_nan() || t < 0.0 {
            return out;
        }
        let slot = (t / self.hold_s).floor() as usize;
        let (step, phase) = (slot / 4, slot % 4);
        let axes = [(0, &self.linear_m_s), (1, &self.linear_m_s), (2, &self.angular_rad_s)];
        let mut k = step;
        for (axis, amplitudes) in axes {
            if k < amplitudes.len() {
                let a = amplitudes[k];
                out[axis] = match phase {
                    1 => a,
                    3 => -a,
                    _ => 0.0,
                };
                return out;
            }
            k -= amplitudes.len();
        }
        out
    }
}

/// The fitted response.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The response: the fitted lag, dead time, accelerations and
    /// decelerations, the velocity limits as given.
    pub response: BaseResponse,
    /// Root-mean-square residual of the odometry's velocity against the
    /// model's, per axis.
    pub rms_residual: [f64; 3],
    /// Odometry samples used.
    pub samples: usize,
    /// Per axis: the acceleration limit came out so high that the steps
    /// cannot tell it (its ramp under a fifth of the lag): a lower bound.
    pub acceleration_bounded: [bool; 3],
}

/// Fits the model to `log` (the plan's twists and the odometry read),
/// starting from and keeping the velocity limits of `limits`.
pub fn fit(log: &[Sample], limits: &BaseLimits) -> Result<Fit, IdentifyError> {
    let dt = match log {
        [a, b, ..] => b.t - a.t,
        _ => return Err(IdentifyError::ShortLog),
    };
    if !(dt.is_finite() && dt > 0.0) {
        return Err(IdentifyError::Times);
    }
    let samples = log.iter().filter(|s| s.odometry.is_some()).count();
    if samples < 50 {
        return Err(IdentifyError::TooFewSamples(samples));
    }
    let mut moved = [0.0f64; 3];
    for s in log {
        for (m, v) in moved.iter_mut().zip(s.odometry.unwrap_or_default()) {
            *m = m.max(v.abs());
        }
    }
    for (i, m) in moved.iter().enumerate() {
        let commanded = log.iter().map(|s| s.command[i].abs()).fold(0.0, f64::max);
        if commanded > 0.0 && *m < 0.25 * commanded {
            return Err(IdentifyError::DidNotMove {
                axis: ["x", "y", "yaw"][i],
                peak: *m,
                commanded,
            });
        }
    }
    // Parameters in logarithms (all positive): lag, dead time, then the
    // accelerations and decelerations of x, y, yaw.
    let start = [
        0.05f64.ln(),
        0.01f64.ln(),
        limits.max_acceleration[0].ln(),
        limits.max_acceleration[1].ln(),
        limits.max_acceleration[2].ln(),
        limits.max_deceleration[0].ln(),
        limits.max_deceleration[1].ln(),
        limits.max_deceleration[2].ln(),
    ];
    let response_of = |p: &[f64; 8]| {
        let e = |x: f64| x.exp();
        BaseResponse {
            lag_s: e(p[0]).clamp(0.0, 1.0),
            dead_time_s: e(p[1]).clamp(0.0, 0.5),
            limits: BaseLimits {
                max_velocity: limits.max_velocity,
                max_acceleration: [e(p[2]), e(p[3]), e(p[4])].map(|v| v.clamp(1e-3, 50.0)),
                max_deceleration: [e(p[5]), e(p[6]), e(p[7])].map(|v| v.clamp(1e-3, 50.0)),
            },
            ..BaseResponse::default()
        }
    };
    let residuals = |p: &[f64; 8]| -> [f64; 3] {
        let mut model = BaseDynamics::new(response_of(p));
        let mut sse = [0.0; 3];
        // The odometry read at `t` is the velocity the base had then: the
        // model's before this period's command acts.
        for s in log {
            if let Some(v) = s.odometry {
                let m = model.velocity();
                for i in 0..3 {
                    sse[i] += (v[i] - m[i]).powi(2);
                }
            }
            model.step(&s.command, dt);
        }
        sse
    };
    // Each axis's residual weighed by its largest step, so yaw (rad/s)
    // and x, y (m/s) count alike.
    let scale: [f64; 3] = std::array::from_fn(|i| {
        let c = log.iter().map(|s| s.command[i].abs()).fold(0.0, f64::max);
        if c > 0.0 {
            1.0 / (c * c)
        } else {
            0.0
        }
    });
    let cost = |p: &[f64; 8]| {
        let r = residuals(p);
        (0..3).map(|i| r[i] * scale[i]).sum::<f64>()
    };
    // Nelder–Mead from two starts (the given limits; a slow, late base),
    // each restarted once from its best point.
    let mut best = (f64::INFINITY, start);
    let mut slow = start;
    slow[0] = 0.15f64.ln();
    slow[1] = 0.03f64.ln();
    for s in [start, slow] {
        let mut p = s;
        for _ in 0..2 {
            let (c, q) = nelder_mead(&cost, p, 0.5, 1500);
            p = q;
            if c < best.0 {
                best = (c, q);
            }
        }
    }
    let p = best.1;
    let response = response_of(&p);
    let sse = residuals(&p);
    let rms_residual = std::array::from_fn(|i| (sse[i] / samples as f64).sqrt());
    let acceleration_bounded = std::array::from_fn(|i| {
        let step = log.iter().map(|s| s.command[i].abs()).fold(0.0, f64::max);
        let ramp = step / response.limits.max_acceleration[i];
        ramp < 0.2 * response.lag_s.max(dt)
    });
    Ok(Fit {
        response,
        rms_residual,
        samples,
        acceleration_bounded,
    })
}

/// Nelder and Mead's simplex search (standard coefficients 1, 2, ½, ½)
/// for the least of `f`, from `x0` with initial steps `step`; at most
/// `evaluations` calls. Returns the least value and where.
fn nelder_mead<const N: usize>(
    f: &dyn Fn(&[f64; N]) -> f64,
    x0: [f64; N],
    step: f64,
    evaluations: usize,
) -> (f64, [f64; N]) {
    let mut simplex: Vec<([f64; N], f64)> = Vec::with_capacity(N + 1);
    simplex.push((x0, f(&x0)));
    for i in 0..N {
        let mut x = x0;
        x[i] += step;
        simplex.push((x, f(&x)));
    }
    let mut used = N + 1;
    let along = |a: &[f64; N], b: &[f64; N], t: f64| -> [f64; N] { std::array::from_fn(|i| a[i] + t * (b[i] - a[i])) };
    while used < evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[N].1);
        if (worst - best).abs() <= 1e-12 * (1.0 + best.abs()) {
            break;
        }
        let mut centroid = [0.0; N];
        for (x, _) in &simplex[..N] {
            for i in 0..N {
                centroid[i] += x[i] / N as f64;
            }
        }
        let w = simplex[N].0;
        let reflected = along(&centroid, &w, -1.0);
        let fr = f(&reflected);
        used += 1;
        if fr < simplex[0].1 {
            let expanded = along(&centroid, &w, -2.0);
            let fe = f(&expanded);
            used += 1;
            simplex[N] = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < simplex[N - 1].1 {
            simplex[N] = (reflected, fr);
        } else {
            let contracted = if fr < simplex[N].1 {
                along(&centroid, &reflected, 0.5)
            } else {
                along(&centroid, &w, 0.5)
            };
            let fc = f(&contracted);
            used += 1;
            if fc < fr.min(simplex[N].1) {
                simplex[N] = (contracted, fc);
            } else {
                let x_best = simplex[0].0;
                for (x, fx) in simplex.iter_mut().skip(1) {
                    *x = along(&x_best, x, 0.5);
                    *fx = f(x);
                }
                used += N;
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    (simplex[0].1, simplex[0].0)
}

/// Runs `plan` on a simulated base (`double`) with odometry every
/// `odometry_period_s`, at the control period `dt`: the log a real run
/// would give, for tests and `mocas base identify --double`.
pub fn run_on_double(
    plan: &StepPlan,
    double: &BaseResponse,
    odometry_period_s: f64,
    dt: f64,
    seed: u64,
) -> Vec<Sample> {
    let mut base = BaseDynamics::new(double.clone()).with_seed(seed);
    let n = (plan.duration() / dt).ceil() as usize;
    let every = (odometry_period_s / dt).round().max(1.0) as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let odometry = (k % every == 0).then(|| base.odometry());
            let command = plan.twist(t);
            base.step(&command, dt);
            Sample { t, command, odometry }
        })
        .collect()
}

/// The `[simulation.base]` table of `response`, as a file the mocas
/// configuration and robot.toml both read.
pub fn to_toml(response: &BaseResponse, note: &str) -> Result<String, IdentifyError> {
    #[derive(serde::Serialize)]
    struct Simulation<'a> {
        base: &'a BaseResponse,
    }
    #[derive(serde::Serialize)]
    struct File<'a> {
        simulation: Simulation<'a>,
    }
    let body = toml::to_string(&File {
        simulation: Simulation { base: response },
    })?;
    let mut out = String::new();
    for line in note.lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    out.push_str(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_steps_each_axis_both_ways_and_ends_at_rest() {
        let plan = StepPlan::default();
        let h = plan.hold_s;
        assert_eq!(plan.twist(0.5 * h), [0.0; 3]);
        assert_eq!(plan.twist(1.5 * h), [0.05, 0.0, 0.0]);
        assert_eq!(plan.twist(3.5 * h), [-0.05, 0.0, 0.0]);
        assert_eq!(plan.twist(5.5 * h), [0.15, 0.0, 0.0]);
        assert_eq!(plan.twist(9.5 * h), [0.0, 0.05, 0.0]);
        assert_eq!(plan.twist(17.5 * h), [0.0, 0.0, 0.1]);
        assert_eq!(plan.twist(23.5 * h), [0.0, 0.0, -0.5]);
        assert_eq!(plan.twist(plan.duration() - 0.01), [0.0; 3]);
        assert!(plan.validate([0.2, 0.2, 1.0]).is_ok());
        assert!(plan.validate([0.1, 0.2, 1.0]).is_err());
    }
}
