//! A working day of the cover in fast simulated time: the virtual MPR121
//! with drift, creep and electrode faults → the firmware's `App` → protocol
//! frames → the host's decoder with its baseline tracking and taxel health
//! → the control loop (base admittance with the blind-speed limit). The
//! chain is the bridge's, run as fast as the machine allows instead of in
//! real time; commands the host sends (a baseline recapture) go back to the
//! firmware.
//!
//! The drift is generated from a seed and ranges ([`DriftRanges`]), not
//! from the tracker's parameters: tests run it over a range of them.

use crate::config::AdmittanceConfig;
use crate::control::admittance::BaseAdmittance;
use crate::control::{fail_safe_step, ControlSettings};
use crate::pipeline::calibration::{Calibration, Model};
use crate::pipeline::cover::{BlindLimit, CoverSettings};
use crate::pipeline::frames::FrameDecoder;
use crate::pipeline::geometry::{Layout, WrenchMap};
use crate::pipeline::tactile::{TactileSample, TactileState, TaxelCondition, TAXELS};
use mocas_firmware::mpr121::Config as Mpr121Config;
use mocas_firmware::sim::Wire;
use mocas_firmware::sim::{Creep, DriftModel, ElectrodeDrift, ElectrodeFault, SimSensor, DEFAULT_NOISE_COUNTS};
use mocas_firmware::App;
use mocas_protocol::{Command, ResetCause};
use serde::Serialize;
use std::time::{Duration, Instant};

/// Ranges the per-taxel drift is drawn from.
#[derive(Clone, Debug, PartialEq)]
pub struct DriftRanges {
    /// Largest slow swing, counts: each taxel gets 50–100 % of it, either
    /// sign (the reading moves up to twice this from its start).
    pub amplitude_counts: f64,
    /// Shortest and longest period of the swing, s.
    pub period_s: [f64; 2],
    /// Largest linear ramp, counts a minute, either sign.
    pub ramp_counts_per_min: f64,
    /// Steps per taxel over the run.
    pub steps_per_taxel: usize,
    /// Largest step, counts, either sign (each 50–100 % of it).
    pub step_counts: f64,
}

impl Default for DriftRanges {
    fn default() -> Self {
        // Ours: a swing of 5–10 counts each way (so a range of up to 20
        // counts, issue 16's ±20 with the ramp and the step) over 20–60 min,
        // about 3 counts a minute at its steepest, plus a ramp.
        DriftRanges {
            amplitude_counts: 10.0,
            period_s: [1200.0, 3600.0],
            ramp_counts_per_min: 0.2,
            steps_per_taxel: 1,
            step_counts: 1.5,
        }
    }
}

/// splitmix64: a small seeded generator, so the scenario needs no crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn sign(&mut self) -> f64 {
        if self.next() < 0.5 {
            -1.0
        } else {
            1.0
        }
    }
}

impl DriftRanges {
    /// Per-taxel drift for a run of `duration_s`, drawn from `seed`.
    pub fn generate(&self, seed: u64, duration_s: f64) -> DriftModel {
        let mut rng = Rng(seed ^ 0x6D6F_6361_7364_7269);
        let mut model = DriftModel::default();
        for d in model.electrodes.iter_mut().take(TAXELS) {
            let period = self.period_s[0] + (self.period_s[1] - self.period_s[0]).max(0.0) * rng.next();
            *d = ElectrodeDrift {
                ramp_counts_per_min: self.ramp_counts_per_min * (2.0 * rng.next() - 1.0),
                wave_amplitude_counts: rng.sign() * self.amplitude_counts * (0.5 + 0.5 * rng.next()),
                wave_period_s: period,
                wave_phase_rad: 2.0 * std::f64::consts::PI * rng.next(),
                steps: (0..self.steps_per_taxel)
                    .map(|_| {
                        (
                            duration_s * (0.05 + 0.9 * rng.next()),
                            rng.sign() * self.step_counts * (0.5 + 0.5 * rng.next()),
                        )
                    })
                    .collect(),
            };
        }
        model
    }
}

/// A person leaning on a taxel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Lean {
    /// Taxel, 0-based.
    pub taxel: usize,
    /// Start, s.
    pub start_s: f64,
    /// How long it is held, s (plus 0.2 s rise and fall).
    pub hold_s: f64,
    /// Force, N.
    pub force_n: f64,
}

impl Lean {
    /// The force at `t`: a 0.2 s ramp, the hold with a person's sway
    /// (ours: a few per cent at 0.4 and 1.3 Hz), a 0.2 s release.
    pub fn force(&self, t: f64) -> f64 {
        let rise = 0.2;
        let u = t - self.start_s;
        if u <= 0.0 || u >= self.hold_s + 2.0 * rise {
            return 0.0;
        }
        let envelope = if u < rise {
            u / rise
        } else if u > self.hold_s + rise {
            (self.hold_s + 2.0 * rise - u) / rise
        } else {
            1.0
        };
        let w = 2.0 * std::f64::consts::PI;
        self.force_n * envelope * (1.0 + 0.04 * (w * 0.4 * u).sin() + 0.02 * (w * 1.3 * u + 1.0).sin())
    }

    /// Whether it is in its hold at `t`.
    pub fn is_holding(&self, t: f64) -> bool {
        let u = t - self.start_s;
        u > 0.2 && u < self.hold_s + 0.2
    }
}

/// An electrode fault from `start_s` to `end_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultWindow {
    /// Taxel, 0-based.
    pub taxel: usize,
    /// The fault.
    pub fault: ElectrodeFault,
    /// From, s.
    pub start_s: f64,
    /// To, s.
    pub end_s: f64,
}

/// A whole run.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Simulated time, s.
    pub duration_s: f64,
    /// Seed of the chip's noise and the drift.
    pub seed: u64,
    /// The chip's noise, counts.
    pub noise_counts: f64,
    /// The drift (see [`DriftRanges::generate`]).
    pub drift: DriftModel,
    /// Foam creep.
    pub creep: Creep,
    /// People leaning on the cover (one at `start_s` 0 is on it at start).
    pub leans: Vec<Lean>,
    /// Electrode faults.
    pub faults: Vec<FaultWindow>,
    /// Tracking and health settings.
    pub cover: CoverSettings,
}

impl Scenario {
    /// Issue 16's day: 30 min of drift of ±20 counts, a 20 N lean held for
    /// 60 s on T6 and on T3, then an unplugged, a shorted, a stuck and a
    /// noisy taxel, with a push that drives the base towards the unplugged
    /// one.
    pub fn working_day(seed: u64, ranges: &DriftRanges, creep: Creep) -> Self {
        Self::compressed(seed, ranges, creep, 1800.0)
    }

    /// The same day in `duration_s` (the events scale with it; at least
    /// 200 s so the 60 s leans fit).
    pub fn compressed(seed: u64, ranges: &DriftRanges, creep: Creep, duration_s: f64) -> Self {
        let d = duration_s.max(200.0);
        let at = |f: f64| d * f;
        Scenario {
            duration_s: d,
            seed,
            noise_counts: DEFAULT_NOISE_COUNTS,
            drift: ranges.generate(seed, d),
            creep,
            leans: vec![
                Lean {
                    taxel: 5,
                    start_s: at(0.25),
                    hold_s: 60.0,
                    force_n: 20.0,
                },
                Lean {
                    taxel: 2,
                    start_s: at(0.55),
                    hold_s: 60.0,
                    force_n: 20.0,
                },
                // Pushes on T10 (right) drive the base to the left, towards
                // the unplugged T2.
                Lean {
                    taxel: 9,
                    start_s: at(0.82) + 2.0,
                    hold_s: 5.0,
                    force_n: 30.0,
                },
            ],
            faults: vec![
                FaultWindow {
                    taxel: 1,
                    fault: ElectrodeFault::Open { pf: 8.0 },
                    start_s: at(0.82),
                    end_s: at(0.82) + 15.0,
                },
                FaultWindow {
                    taxel: 8,
                    fault: ElectrodeFault::ShortToGround,
                    start_s: at(0.86),
                    end_s: at(0.86) + 10.0,
                },
                FaultWindow {
                    taxel: 4,
                    fault: ElectrodeFault::Stuck,
                    start_s: at(0.90),
                    end_s: at(0.90) + 10.0,
                },
                FaultWindow {
                    taxel: 10,
                    fault: ElectrodeFault::Noisy { counts: 4.0 },
                    start_s: at(0.94),
                    end_s: at(0.94) + 10.0,
                },
            ],
            cover: CoverSettings::default(),
        }
    }

    /// A short start with a hand (20 N, swaying) on `taxel` from the start
    /// until `release_s`, and no drift.
    pub fn hand_at_start(seed: u64, taxel: usize, release_s: f64, duration_s: f64) -> Self {
        Scenario {
            duration_s,
            seed,
            noise_counts: DEFAULT_NOISE_COUNTS,
            drift: DriftModel::default(),
            creep: Creep::default(),
            leans: vec![Lean {
                taxel,
                start_s: -1.0,
                hold_s: release_s + 0.8,
                force_n: 20.0,
            }],
            faults: Vec::new(),
            cover: CoverSettings::default(),
        }
    }
}

/// Detection of one injected fault.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultReport {
    /// "T2", …
    pub taxel: String,
    /// The fault injected.
    pub fault: String,
    /// What the host reported first (`None`: never).
    pub reported: Option<String>,
    /// From injection to the report, ms.
    pub detect_ms: Option<f64>,
    /// Fastest base speed towards the taxel while it was blind, m/s.
    pub max_speed_towards_m_s: f64,
    /// Back to healthy after the fault ended, ms (`None`: not by the end).
    pub clear_ms: Option<f64>,
}

/// A lean's reading at the end of its hold.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LeanReport {
    /// "T6", …
    pub taxel: String,
    /// Applied at the end of the hold (mean of the last 100 ms), N.
    pub applied_n: f64,
    /// Read by the host then, N.
    pub read_n: f64,
    /// |read − applied| / applied, %.
    pub error_pct: f64,
}

/// What a run measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Largest |drift| of any taxel's reading during the run, counts.
    pub max_drift_counts: f64,
    /// Largest force read on a taxel nobody touched and that was not
    /// faulty, N.
    pub max_phantom_force_n: f64,
    /// Where and when it was read (`None`: never above 0).
    pub max_phantom_at: Option<(String, f64)>,
    /// The largest single-sample force on such a taxel, N: the chip's noise
    /// crossing the calibration's deadband for a sample.
    pub max_phantom_sample_n: f64,
    /// Samples (taxel × sample) with any force on such a taxel.
    pub phantom_samples: u64,
    /// Largest base speed while nobody touched the cover for 5 s and no
    /// fault was injected, m/s.
    pub max_rest_base_speed_m_s: f64,
    /// How far the base moved meanwhile, m (path length).
    pub rest_base_travel_m: f64,
    /// Worst held-push error, %.
    pub held_push_error_pct: f64,
    /// Each lean.
    pub leans: Vec<LeanReport>,
    /// Slowest fault report, ms.
    pub fault_detect_ms_max: Option<f64>,
    /// Each injected fault.
    pub faults: Vec<FaultReport>,
    /// Taxels reported unhealthy with no fault injected on them.
    pub false_fault_reports: u32,
    /// Base speed limit towards a blind side, m/s.
    pub blind_speed_m_s: f64,
    /// Fastest base speed towards any blind taxel, m/s.
    pub max_speed_towards_blind_m_s: f64,
    /// Recaptures the host asked for.
    pub recaptures_requested: u32,
    /// Level shifts taken into offsets.
    pub rezeros: u32,
    /// When the host first reported a taxel touched at start, s.
    pub touched_at_start_reported_s: Option<f64>,
    /// Largest |offset| the tracker held at the end, counts.
    pub max_offset_counts: f64,
    /// Samples the host decoded.
    pub samples: u64,
    /// Samples lost or dropped on the way.
    pub lost: u64,
}

fn name(i: usize) -> String {
    format!("T{}", i + 1)
}

fn fault_name(f: &ElectrodeFault) -> String {
    match f {
        ElectrodeFault::None => "none",
        ElectrodeFault::Open { .. } => "open",
        ElectrodeFault::ShortToGround => "shorted",
        ElectrodeFault::Stuck => "stuck",
        ElectrodeFault::Noisy { .. } => "noisy",
    }
    .into()
}

/// A phantom force is judged on the mean read over this many samples
/// (ms): a push lasts longer, the chip's noise crossing the deadband for a
/// sample does not move the base.
const PHANTOM_WINDOW: usize = 50;

/// When the chain's calibration is fitted to the virtual cover, ms (the
/// chip's charge is auto-configured by then).
const CALIBRATE_AT_MS: u64 = 300;

/// The calibration `mocas calibrate` would fit on a rig for this virtual
/// cover: piecewise-linear through the foam model's noise-free deltas every
/// 10 N, so that the forces read are comparable with the forces applied.
fn fitted_calibration(sensor: &SimSensor) -> Calibration {
    let models = (0..TAXELS)
        .map(|e| {
            let mut points: Vec<[f64; 2]> = Vec::new();
            for f in (0..=150).step_by(10) {
                let counts = sensor.predicted_delta(e, f64::from(f));
                if points.last().is_none_or(|p| counts > p[0]) {
                    points.push([counts, f64::from(f)]);
                }
            }
            if points.len() < 2 {
                Model::default()
            } else {
                Model::PiecewiseLinear { points }
            }
        })
        .collect();
    let default = Calibration::default();
    Calibration::new(models, default.deadband_counts, default.max_force_n)
}

/// Runs a scenario through the whole chain.
pub fn run(scenario: &Scenario) -> Outcome {
    let mut sensor = SimSensor::new(scenario.noise_counts, scenario.seed);
    sensor.chip_mut().set_drift(scenario.drift.clone());
    sensor.set_creep(scenario.creep);
    let mut app = App::new(sensor, Mpr121Config::default(), 0);
    let mut wire = Wire::default();
    app.start(ResetCause::PowerOn, &mut wire);
    let layout = Layout::default();
    let mut decoder = FrameDecoder::new(Calibration::default(), WrenchMap::new(&layout));
    decoder.set_cover(scenario.cover.clone());
    decoder.health_mut().link_up = true;
    let limit = BlindLimit::new(&layout, scenario.cover.blind_speed_m_s);
    let settings = ControlSettings {
        period: Duration::from_millis(1),
        staleness: Duration::from_millis(20),
        blind: Some(limit),
    };
    let mut controller = BaseAdmittance::new(AdmittanceConfig::default());
    let epoch = Instant::now();

    let mut faults: Vec<FaultReport> = scenario
        .faults
        .iter()
        .map(|f| FaultReport {
            taxel: name(f.taxel),
            fault: fault_name(&f.fault),
            reported: None,
            detect_ms: None,
            max_speed_towards_m_s: 0.0,
            clear_ms: None,
        })
        .collect();
    let mut leans: Vec<(f64, f64, u32)> = vec![(0.0, 0.0, 0); scenario.leans.len()];
    let mut phantom: f64 = 0.0;
    let mut phantom_at = None;
    let mut phantom_sample: f64 = 0.0;
    let mut phantom_samples = 0u64;
    // Per taxel, the read force over the last PHANTOM_WINDOW samples.
    let mut window = [[0.0f64; PHANTOM_WINDOW]; TAXELS];
    let mut window_sum = [0.0f64; TAXELS];
    let mut window_at = 0usize;
    // The last time anyone touched the cover.
    let mut touched_at = f64::NEG_INFINITY;
    // Per taxel, the last sample it was touched (0: never).
    let mut window_touch = [0u64; TAXELS];
    let mut rest_speed: f64 = 0.0;
    let mut rest_travel: f64 = 0.0;
    let mut towards_blind: f64 = 0.0;
    let mut false_reports = 0u32;
    let mut touched_reported: Option<f64> = None;
    let mut max_drift: f64 = 0.0;
    let mut previous_blind = 0u16;
    let mut latest: Option<TactileSample> = None;
    let mut active = [ElectrodeFault::None; TAXELS];

    let steps = (scenario.duration_s * 1000.0).round() as u64;
    for k in 1..=steps {
        let t_us = k * 1000;
        let t = t_us as f64 * 1e-6;
        let mut forces = [0.0; TAXELS];
        for l in &scenario.leans {
            forces[l.taxel] += l.force(t);
        }
        // Faults in force now (the chip's, set before it converts).
        let mut now_faults = [ElectrodeFault::None; TAXELS];
        for f in &scenario.faults {
            if t >= f.start_s && t < f.end_s {
                now_faults[f.taxel] = f.fault;
            }
        }
        {
            let sensor = app.sensor_mut().bus_mut();
            for (e, f) in forces.iter().enumerate() {
                sensor.set_force(e, *f);
            }
            for (e, f) in now_faults.iter().enumerate() {
                if active[e] != *f {
                    sensor.chip_mut().set_electrode_fault(e, *f);
                }
            }
            sensor.advance_to(t_us);
        }
        active = now_faults;
        app.tick(t_us as u32, &mut wire);
        let bytes = std::mem::take(&mut wire.bytes);
        let at = epoch + Duration::from_micros(t_us);
        if k == CALIBRATE_AT_MS {
            decoder.set_calibration(fitted_calibration(app.sensor_mut().bus_mut()));
        }
        decoder.feed(&bytes, at, |s| latest = Some(s), |_| {});
        if decoder.take_recapture_request() {
            let frame = crate::bridge::command_frame(&Command::RecaptureBaseline);
            app.on_bytes(&frame, &mut wire);
        }
        let state = TactileState {
            sample: latest.clone(),
            health: decoder.health().clone(),
        };
        let out = fail_safe_step(&mut controller, &state, &settings, at, k);
        let cover = &state.health.cover;

        if k % 1000 == 0 {
            for d in scenario.drift.electrodes.iter().take(TAXELS) {
                max_drift = max_drift.max(d.offset_counts(t).abs());
            }
        }
        if forces.iter().any(|&f| f != 0.0) {
            touched_at = t;
        }
        for (w, f) in window_touch.iter_mut().zip(&forces) {
            if *f != 0.0 {
                *w = k;
            }
        }
        // At rest: nobody has touched the cover for 5 s (the base has
        // stopped after the last push: 0.5 s time constant).
        let speed = out.base_velocity[0]
            .hypot(out.base_velocity[1])
            .hypot(out.base_velocity[2]);
        let faulty = scenario.faults.iter().any(|f| t >= f.start_s && t < f.end_s + 2.0);
        if t - touched_at > 5.0 && touched_reported.is_none() && !faulty {
            rest_speed = rest_speed.max(speed);
            rest_travel += out.base_velocity[0].hypot(out.base_velocity[1]) * 1e-3;
        }
        if let Some(s) = latest.as_ref().filter(|s| !s.invalid) {
            window_at = (window_at + 1) % PHANTOM_WINDOW;
            for i in 0..TAXELS {
                window_sum[i] += s.forces_n[i] - window[i][window_at];
                window[i][window_at] = s.forces_n[i];
                // Any fault on this taxel, now or within the clearing time.
                let near_fault = scenario
                    .faults
                    .iter()
                    .any(|f| f.taxel == i && t >= f.start_s && t < f.end_s + 2.0);
                let untouched = window_touch[i] + PHANTOM_WINDOW as u64 <= k;
                if untouched && !near_fault && cover.taxels[i].condition.healthy() {
                    let mean = window_sum[i] / PHANTOM_WINDOW as f64;
                    if mean > phantom {
                        phantom = mean;
                        phantom_at = Some((name(i), t));
                    }
                    if s.forces_n[i] > 0.0 {
                        phantom_samples += 1;
                        phantom_sample = phantom_sample.max(s.forces_n[i]);
                    }
                }
            }
        }
        for (j, l) in scenario.leans.iter().enumerate() {
            let end = l.start_s + l.hold_s + 0.2;
            if t > end - 0.1 && t <= end {
                if let Some(s) = latest.as_ref() {
                    leans[j].0 += forces[l.taxel];
                    leans[j].1 += s.forces_n[l.taxel];
                    leans[j].2 += 1;
                }
            }
        }
        let new = cover.blind & !previous_blind;
        for i in 0..TAXELS {
            if new & (1 << i) == 0 {
                continue;
            }
            let condition = cover.taxels[i].condition;
            if condition == TaxelCondition::TouchedAtStart && touched_reported.is_none() {
                touched_reported = Some(t);
            }
            let hit = scenario
                .faults
                .iter()
                .position(|f| f.taxel == i && t >= f.start_s && t < f.end_s + 1.0);
            match hit {
                Some(j) if faults[j].reported.is_none() => {
                    faults[j].reported = Some(condition.label().into());
                    faults[j].detect_ms = Some((t - scenario.faults[j].start_s) * 1000.0);
                }
                Some(_) => {}
                None if condition == TaxelCondition::TouchedAtStart => {}
                None => false_reports += 1,
            }
        }
        for (j, f) in scenario.faults.iter().enumerate() {
            let blind = cover.blind & (1 << f.taxel) != 0;
            if blind && t >= f.start_s {
                let (_, n) = limit.taxels[f.taxel];
                let towards = out.base_velocity[0] * n[0] + out.base_velocity[1] * n[1];
                faults[j].max_speed_towards_m_s = faults[j].max_speed_towards_m_s.max(towards);
                towards_blind = towards_blind.max(towards);
            }
            if !blind && t >= f.end_s && faults[j].clear_ms.is_none() && faults[j].reported.is_some() {
                faults[j].clear_ms = Some((t - f.end_s) * 1000.0);
            }
        }
        previous_blind = cover.blind;
    }

    let health = decoder.health().clone();
    let lean_reports: Vec<LeanReport> = scenario
        .leans
        .iter()
        .zip(&leans)
        .map(|(l, (applied, read, n))| {
            let n = f64::from((*n).max(1));
            let (applied, read) = (applied / n, read / n);
            LeanReport {
                taxel: name(l.taxel),
                applied_n: applied,
                read_n: read,
                error_pct: if applied > 0.0 {
                    (read - applied).abs() / applied * 100.0
                } else {
                    0.0
                },
            }
        })
        .collect();
    // Held pushes: the 60 s leans (the short pushes drive the base only).
    let held = lean_reports
        .iter()
        .zip(&scenario.leans)
        .filter(|(_, l)| l.hold_s >= 60.0 && l.start_s > 0.0)
        .map(|(r, _)| r.error_pct)
        .fold(0.0, f64::max);
    let detect = faults
        .iter()
        .filter_map(|f| f.detect_ms)
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
    let undetected = faults.iter().any(|f| f.detect_ms.is_none());
    Outcome {
        simulated_s: scenario.duration_s,
        max_drift_counts: max_drift,
        max_phantom_force_n: phantom,
        max_phantom_at: phantom_at,
        max_phantom_sample_n: phantom_sample,
        phantom_samples,
        max_rest_base_speed_m_s: rest_speed,
        rest_base_travel_m: rest_travel,
        held_push_error_pct: held,
        leans: lean_reports,
        fault_detect_ms_max: if undetected { None } else { detect },
        faults,
        false_fault_reports: false_reports,
        blind_speed_m_s: scenario.cover.blind_speed_m_s,
        max_speed_towards_blind_m_s: towards_blind,
        recaptures_requested: health.cover.recaptures_requested,
        rezeros: health.cover.rezeros,
        touched_at_start_reported_s: touched_reported,
        max_offset_counts: health
            .cover
            .taxels
            .iter()
            .map(|t| t.offset_counts.abs())
            .fold(0.0, f64::max),
        samples: health.frames,
        lost: health.lost + health.device_dropped,
    }
}
