//! The reaction-time figures of `mocas sim reaction` (the cover judged as a
//! tactile protective device) and the calibration and deadband they rest
//! on. Each runs fewer trials than the command's default (10⁴), except the
//! idle trials of the default deadband.

use mocas_host::pipeline::calibration::{Calibration, Model, TABLE_I_FIT_COUNTS_PER_N, TABLE_I_FIT_INTERCEPT_COUNTS};
use mocas_host::pipeline::tactile::TAXELS;
use mocas_host::sim::reaction::{
    predicted_counts, run, ControlMode, ReactionOptions, BURST_READ_US, CONTROL_STEP_US, FIRMWARE_US,
    HIL_READ_TO_HOST_US, HIL_SAMPLE_AGE_US,
};

fn with_deadband(deadband: f64) -> Calibration {
    Calibration::new(vec![Model::default(); TAXELS], deadband, 150.0)
}

/// The default calibration is the least-squares line of counts against
/// force over 0–100 N (Table I's model) of the cover model built from Table
/// I's figures, which gives Table I's 84 counts at 100 N.
#[test]
fn table_i_fit_of_the_cover_model() {
    let forces: Vec<f64> = (0..=100).map(f64::from).collect();
    let counts = predicted_counts(&forces).unwrap();
    assert!(
        (counts[100] - 84.0).abs() < 0.5,
        "Table I: 84 counts at 100 N, model {}",
        counts[100]
    );
    let n = forces.len() as f64;
    let (sf, sc) = (forces.iter().sum::<f64>(), counts.iter().sum::<f64>());
    let sff: f64 = forces.iter().map(|f| f * f).sum();
    let sfc: f64 = forces.iter().zip(&counts).map(|(f, c)| f * c).sum();
    let slope = (n * sfc - sf * sc) / (n * sff - sf * sf);
    let intercept = (sc - slope * sf) / n;
    assert!((slope - TABLE_I_FIT_COUNTS_PER_N).abs() < 5e-4, "slope {slope}");
    assert!(
        (intercept - TABLE_I_FIT_INTERCEPT_COUNTS).abs() < 5e-3,
        "intercept {intercept}"
    );
    let rmse = (forces
        .iter()
        .zip(&counts)
        .map(|(f, c)| (slope * f + intercept - c).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    // Table I's RMSE_Δs for LD30 is 5.96 counts over ten real trials; the
    // model is one smooth curve.
    assert!(rmse > 0.1 && rmse < 5.96, "rmse {rmse}");
    // Noise-free, with the default deadband, a touch is first seen (a delta
    // of 4 counts) between a true delta of 3.5 and 4.5 counts, whatever the
    // baseline's rounding: below 5 N.
    let first_seen = |delta: f64| forces.iter().zip(&counts).find(|(_, c)| **c >= delta).map(|(f, _)| *f);
    assert!(first_seen(3.5).unwrap() >= 3.0 && first_seen(4.5).unwrap() <= 5.0);
}

/// The whole chain with the default settings (the event-driven feed): the
/// figures and where the time goes.
#[test]
fn reaction_through_the_chain() {
    let r = run(&ReactionOptions {
        trials: 300,
        idle_trials: 300,
        ..ReactionOptions::default()
    })
    .unwrap();
    assert_eq!(r.control, ControlMode::Event);
    let chain_ms = (HIL_SAMPLE_AGE_US + HIL_READ_TO_HOST_US) / 1000.0;
    let feed_ms = CONTROL_STEP_US / 1000.0;
    for p in &r.profiles {
        assert_eq!(p.missed, 0, "{}: every trial changes the command", p.profile);
        // The chip's phase (up to 1 ms), the fixed chain and the feed.
        assert!(
            p.first_change.p99_ms <= chain_ms + 1.0 + feed_ms + 1e-6,
            "{}: {:?}",
            p.profile,
            p.first_change
        );
        assert!(p.change_10mmps.p50_ms > p.first_change.p50_ms);
        let b = &p.breakdown;
        let fixed = b.read.p50_ms + b.firmware.p50_ms + b.transport.p50_ms;
        assert!((fixed - chain_ms).abs() < 1e-6, "{}: {fixed} ms", p.profile);
        assert!((b.firmware.p50_ms - FIRMWARE_US / 1000.0).abs() < 1e-9);
        assert!((b.read.p50_ms - (HIL_SAMPLE_AGE_US + BURST_READ_US) / 1000.0).abs() < 1e-9);
        // The step follows the sample's arrival by the feed's cost, always.
        assert!((b.control.min_ms - feed_ms).abs() < 1e-6 && (b.control.max_ms - feed_ms).abs() < 1e-6);
    }
    assert!(r.first_change_p99_ms < 3.0, "{}", r.first_change_p99_ms);
    let step = &r.profiles[0];
    assert!(step.profile.starts_with("step"));
    // A step is seen by the first conversion after it: the chip's phase (0
    // to 1 ms) on top of the fixed chain and the feed, so a median of about
    // 0.5 ms above them.
    assert!(step.breakdown.conversion_wait.min_ms >= 0.0 && step.breakdown.conversion_wait.max_ms <= 1.0 + 1e-9);
    assert!(
        (step.first_change.p50_ms - (chain_ms + feed_ms + 0.5)).abs() < 0.15,
        "{:?}",
        step.first_change
    );
    // 10 mm/s out of 25 N on the 50 kg admittance: about 0.5 N·s of impulse,
    // 20 ms of the force as read, after the first change.
    assert!(
        step.change_10mmps.p50_ms > 18.0 && step.change_10mmps.p50_ms < 30.0,
        "{:?}",
        step.change_10mmps
    );
    // A slower ramp reaches 10 mm/s later.
    assert!(r.profiles[1].change_10mmps.p50_ms > r.profiles[2].change_10mmps.p50_ms);
    // Ramps are seen at 3.7–4.8 N (see the deadband's design), so before or
    // just after they cross 5 N.
    for ramp in &r.profiles[1..] {
        assert!(
            ramp.first_change.p99_ms < 1.0 + chain_ms + 1.0,
            "{:?}",
            ramp.first_change
        );
        assert!(ramp.first_seen_force_n.min_ms > 0.0);
    }
    assert_eq!(r.false_triggers, 0);
}

/// The free-running tick (the feed before it was event-driven) adds a wait
/// of 0 to 1 ms for the tick: about 0.5 ms on the median, and the step's
/// p99 over 3 ms.
#[test]
fn a_free_running_tick_waits_for_its_phase() {
    let options = ReactionOptions {
        trials: 300,
        idle_trials: 100,
        ..ReactionOptions::default()
    };
    let event = run(&options).unwrap();
    let tick = run(&ReactionOptions {
        control: ControlMode::Tick,
        ..options
    })
    .unwrap();
    assert_eq!(tick.control, ControlMode::Tick);
    let chain_ms = (HIL_SAMPLE_AGE_US + HIL_READ_TO_HOST_US) / 1000.0;
    for p in &tick.profiles {
        let c = &p.breakdown.control;
        assert!(c.min_ms >= 0.0 && c.max_ms <= 1.0 + 1e-9, "{}: {c:?}", p.profile);
        assert!(c.max_ms > 0.9 && c.min_ms < 0.1, "{}: {c:?}", p.profile);
    }
    let (e, t) = (&event.profiles[0].first_change, &tick.profiles[0].first_change);
    assert!((t.p50_ms - (chain_ms + 1.0)).abs() < 0.15, "{t:?}");
    assert!(t.p50_ms - e.p50_ms > 0.3, "tick {t:?}, event {e:?}");
    assert!(t.p99_ms > 3.0 && e.p99_ms < 3.0, "tick {t:?}, event {e:?}");
    assert_eq!(tick.false_triggers, 0);
}

/// A longer transport moves the first change by as much.
#[test]
fn transport_delay_moves_the_first_change() {
    let base = ReactionOptions {
        trials: 100,
        idle_trials: 10,
        ..ReactionOptions::default()
    };
    let slow = ReactionOptions {
        read_to_host_us: base.read_to_host_us + 2000.0,
        ..base.clone()
    };
    let (a, b) = (run(&base).unwrap(), run(&slow).unwrap());
    let (fa, fb) = (&a.profiles[0].first_change, &b.profiles[0].first_change);
    assert!((fb.p50_ms - fa.p50_ms - 2.0).abs() < 0.1, "{fa:?} → {fb:?}");
    assert!((fb.p99_ms - fa.p99_ms - 2.0).abs() < 0.15, "{fa:?} → {fb:?}");
    assert!(b.first_change_p99_ms > 3.0 + 1.0);
}

/// Without a deadband the chip's noise moves the base; with the designed
/// one it does not, over 10⁴ idle trials.
#[test]
fn deadband_and_false_triggers() {
    let idle = |deadband: f64, noise: f64, trials: usize| {
        run(&ReactionOptions {
            trials: 1,
            idle_trials: trials,
            noise_counts: noise,
            calibration: with_deadband(deadband),
            ..ReactionOptions::default()
        })
        .unwrap()
    };
    // The fitted line's offset (−2.1 N) already zeroes a delta of 1 count:
    // without a deadband, 2 counts of noise move the base.
    let none = idle(0.0, 0.5, 200);
    assert!(none.false_triggers > 5, "deadband 0: {} of 200", none.false_triggers);
    // The deadband is sized to the noise (3 counts = 6 σ): at twice the
    // noise it no longer holds.
    let loud = idle(Calibration::default().deadband_counts, 1.0, 200);
    assert!(loud.false_triggers > 0, "σ = 1 count: {} of 200", loud.false_triggers);
    assert_eq!(idle(0.0, 0.0, 200).false_triggers, 0, "no noise, no trigger");
    let designed = idle(Calibration::default().deadband_counts, 0.5, 10_000);
    assert_eq!(designed.idle_trials, 10_000);
    assert_eq!(designed.false_triggers, 0);
    assert_eq!(designed.false_trigger_rate, 0.0);
}
