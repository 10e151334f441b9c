//! The controller feed's fail-safe and the base admittance, with exact times.
use mocas_host::config::AdmittanceConfig;
use mocas_host::control::admittance::BaseAdmittance;
use mocas_host::control::{feed_step, Controller, FeedSettings, UNSEEN_LINK_LATENCY};
use mocas_host::tactile::{Health, TactileSample, TactileState, Wrench};
use std::time::{Duration, Instant};

fn state(received: Instant, fx: f64, link_up: bool, invalid: bool) -> TactileState {
    TactileState {
        sample: Some(TactileSample {
            sequence: 1,
            device_time_us: 0,
            received,
            taken: Some(received),
            behind: false,
            deltas: [0; 11],
            forces_n: [0.0; 11],
            wrench: Wrench { fx, fy: 0.0, mz: 0.0 },
            invalid,
            status: 0,
        }),
        health: Health {
            link_up,
            ..Health::default()
        },
    }
}

const SETTINGS: FeedSettings = FeedSettings {
    period: Duration::from_millis(1),
    staleness: Duration::from_millis(20),
    blind: None,
};

#[test]
fn stale_within_the_limit_plus_one_period() {
    let mut c = BaseAdmittance::new(AdmittanceConfig::default());
    let t0 = Instant::now();
    let s = state(t0, -30.0, true, false);
    // Fresh samples keep the base moving.
    let mut out = Default::default();
    for k in 0..20u64 {
        out = feed_step(&mut c, &s, &SETTINGS, t0 + Duration::from_millis(k), k);
    }
    assert!(!out.stale && out.base_velocity[0] < 0.0);
    // At exactly the limit, the link's unseen latency counted, the sample
    // still counts…
    let limit = SETTINGS.staleness - UNSEEN_LINK_LATENCY;
    let out = feed_step(&mut c, &s, &SETTINGS, t0 + limit, 20);
    assert!(!out.stale);
    // …one period later it does not: stale, zero command, motion forgotten.
    let out = feed_step(&mut c, &s, &SETTINGS, t0 + limit + SETTINGS.period, 21);
    assert!(out.stale);
    assert_eq!(out.base_velocity, [0.0; 3]);
    assert_eq!(c.velocity(), [0.0; 3]);
}

#[test]
fn link_down_invalid_or_missing_data_stops_the_base() {
    let mut c = BaseAdmittance::new(AdmittanceConfig::default());
    let now = Instant::now();
    assert!(feed_step(&mut c, &state(now, -30.0, false, false), &SETTINGS, now, 0).stale);
    assert!(feed_step(&mut c, &state(now, -30.0, true, true), &SETTINGS, now, 0).stale);
    assert!(feed_step(&mut c, &TactileState::default(), &SETTINGS, now, 0).stale);
    let mut incompatible = state(now, -30.0, true, false);
    incompatible.health.incompatible = true;
    assert!(feed_step(&mut c, &incompatible, &SETTINGS, now, 0).stale);
}

#[test]
fn admittance_settles_at_force_over_damping() {
    let config = AdmittanceConfig::default();
    let mut c = BaseAdmittance::new(config.clone());
    let input = mocas_host::control::ControlInput {
        wrench: Wrench {
            fx: -30.0,
            fy: 0.0,
            mz: 5.0,
        },
        forces_n: [0.0; 11],
        age: Duration::ZERO,
    };
    let mut v = [0.0; 3];
    for _ in 0..10_000 {
        v = c.step(&input, 0.001).base_velocity;
    }
    assert!((v[0] - (-30.0 / config.damping[0])).abs() < 1e-6, "{v:?}");
    assert!((v[2] - 5.0 / config.damping[2]).abs() < 1e-6, "{v:?}");
    assert_eq!(v[1], 0.0);
}

#[test]
fn admittance_respects_velocity_and_acceleration_limits() {
    let config = AdmittanceConfig::default();
    let mut c = BaseAdmittance::new(config.clone());
    let v1 = c.integrate([10_000.0, -10_000.0, 10_000.0], 0.001);
    for i in 0..3 {
        assert!(
            (v1[i].abs() - config.max_acceleration[i] * 0.001).abs() < 1e-12,
            "{v1:?}"
        );
    }
    let mut v = v1;
    for _ in 0..5_000 {
        v = c.integrate([10_000.0, -10_000.0, 10_000.0], 0.001);
    }
    assert_eq!(
        v,
        [config.max_velocity[0], -config.max_velocity[1], config.max_velocity[2]]
    );
}

#[test]
fn whole_body_controller_ramps_the_base_down_on_stale_data() {
    use mocas_host::control::whole_body::Gains;
    use mocas_host::robot::control::BaseLimits;
    use mocas_host::robot::simulated::RobotController;
    let mut c = RobotController::new(Gains::default(), false);
    let t0 = Instant::now();
    let s = state(t0, -40.0, true, false);
    let mut out = Default::default();
    for k in 0..20u64 {
        out = feed_step(&mut c, &s, &SETTINGS, t0 + Duration::from_millis(k), k);
    }
    assert!(!out.stale && out.base_velocity[0] < 0.0, "{out:?}");
    assert!(out.arm_torque.is_some());
    // Stale: the base slows at its deceleration, never faster (a ramp, not
    // a step), the arm still commanded; it comes to rest.
    let decel = BaseLimits::default().max_deceleration[0];
    let mut v = out.base_velocity[0];
    let mut k = 21u64;
    loop {
        let out = feed_step(&mut c, &s, &SETTINGS, t0 + Duration::from_millis(k), k);
        assert!(out.stale && out.arm_torque.is_some(), "{out:?}");
        let dv = out.base_velocity[0] - v;
        assert!(dv >= 0.0 && dv <= decel * 0.001 + 1e-12, "{v} → {out:?}");
        v = out.base_velocity[0];
        k += 1;
        if v == 0.0 {
            break;
        }
        assert!(k < 1000, "the base did not stop");
    }
    // Fresh data again starts the base from rest, not from the old speed.
    let fresh = state(t0 + Duration::from_millis(k), -40.0, true, false);
    let out = feed_step(&mut c, &fresh, &SETTINGS, t0 + Duration::from_millis(k), k);
    assert!(!out.stale && out.base_velocity[0].abs() < 0.01, "{out:?}");
}

#[test]
fn age_is_when_the_sample_was_taken_not_when_it_was_read() {
    let mut c = BaseAdmittance::new(AdmittanceConfig::default());
    let now = Instant::now() + Duration::from_secs(1);
    // Read just now, but taken 30 ms ago by the device's clock: a backlog.
    let mut s = state(now, -30.0, true, false);
    s.sample.as_mut().unwrap().taken = Some(now - Duration::from_millis(30));
    let out = feed_step(&mut c, &s, &SETTINGS, now, 0);
    assert!(out.stale, "{out:?}");
    assert_eq!(out.base_velocity, [0.0; 3]);
    assert_eq!(out.data_age_ms, None);
    // Taken 5 ms ago: fresh, and the output says which sample and how old.
    s.sample.as_mut().unwrap().taken = Some(now - Duration::from_millis(5));
    let out = feed_step(&mut c, &s, &SETTINGS, now, 1);
    assert!(!out.stale, "{out:?}");
    assert_eq!(out.sequence, Some(1));
    // The age reported counts the link's unseen latency too.
    let unseen_ms = UNSEEN_LINK_LATENCY.as_secs_f64() * 1000.0;
    assert!((out.data_age_ms.unwrap() - (5.0 + unseen_ms)).abs() < 1e-9, "{out:?}");
    // No known age (the clock map has not settled): stale.
    s.sample.as_mut().unwrap().taken = None;
    assert!(feed_step(&mut c, &s, &SETTINGS, now, 2).stale);
}

#[test]
fn a_device_without_a_hello_is_not_used() {
    let mut c = BaseAdmittance::new(AdmittanceConfig::default());
    let now = Instant::now();
    let mut s = state(now, -30.0, true, false);
    s.health.awaiting_hello = true;
    assert!(feed_step(&mut c, &s, &SETTINGS, now, 0).stale);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_feed_runs_on_any_period_without_panicking() {
    use mocas_host::control::{run_feed, ControlOutput};
    for period in [Duration::ZERO, Duration::from_nanos(1), Duration::MAX] {
        let (_tx, rx) = tokio::sync::watch::channel(TactileState::default());
        let (out_tx, out_rx) = tokio::sync::watch::channel(ControlOutput::default());
        let settings = FeedSettings {
            period,
            staleness: Duration::MAX,
            blind: None,
        };
        let c = Box::new(BaseAdmittance::new(AdmittanceConfig::default()));
        let feed = tokio::spawn(async move { run_feed(c, rx, &out_tx, settings).await });
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert!(!feed.is_finished(), "the feed stopped with period {period:?}");
        // It ran (the first tick is immediate) and said stale: no sample.
        assert!(out_rx.borrow().stale);
        feed.abort();
        assert!(feed.await.unwrap_err().is_cancelled());
    }
}
