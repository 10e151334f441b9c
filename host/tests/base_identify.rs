//! `mocas base identify`'s fit against base doubles whose response is
//! known: the lag and the acceleration limits come back within 10 %.
use mocas_host::robot::base_model::BaseResponse;
use mocas_host::robot::control::BaseLimits;
use mocas_host::robot::identify::{fit, run_on_double, to_toml, IdentifyError, StepPlan};

fn within(got: f64, want: f64, rel: f64) -> bool {
    (got - want).abs() <= rel * want.abs()
}

fn check(double: &BaseResponse, odometry_period_s: f64) {
    let plan = StepPlan::default();
    let log = run_on_double(&plan, double, odometry_period_s, 0.001, 7);
    // The fit starts from the SUMMIT-XL STEEL's limits, not the double's.
    let f = fit(&log, &BaseLimits::default()).unwrap();
    let r = &f.response;
    assert!(
        within(r.lag_s, double.lag_s, 0.10),
        "lag {} for {}",
        r.lag_s,
        double.lag_s
    );
    assert!(
        (r.dead_time_s - double.dead_time_s).abs() < 0.004,
        "dead time {} for {}",
        r.dead_time_s,
        double.dead_time_s
    );
    for i in 0..3 {
        assert!(
            within(r.limits.max_acceleration[i], double.limits.max_acceleration[i], 0.10),
            "axis {i}: acceleration {} for {}",
            r.limits.max_acceleration[i],
            double.limits.max_acceleration[i]
        );
        assert!(
            within(r.limits.max_deceleration[i], double.limits.max_deceleration[i], 0.10),
            "axis {i}: deceleration {} for {}",
            r.limits.max_deceleration[i],
            double.limits.max_deceleration[i]
        );
        assert!(!f.acceleration_bounded[i], "{f:?}");
        // The residual is the odometry's noise, no more.
        assert!(f.rms_residual[i] < 1.5 * double.odometry_noise[i] + 1e-4, "{f:?}");
    }
}

#[test]
fn a_slow_noisy_double_is_recovered_within_ten_percent() {
    let double = BaseResponse {
        lag_s: 0.08,
        dead_time_s: 0.02,
        limits: BaseLimits {
            max_velocity: [1.0, 1.0, 1.5],
            max_acceleration: [1.2, 1.0, 6.0],
            max_deceleration: [2.5, 2.0, 6.5],
        },
        // 2 mm/s and 0.01 rad/s of odometry noise, at 50 Hz.
        odometry_noise: [0.002, 0.002, 0.01],
        ..BaseResponse::default()
    };
    check(&double, 0.02);
}

#[test]
fn a_quick_double_with_the_summit_limits_is_recovered_within_ten_percent() {
    let double = BaseResponse {
        lag_s: 0.03,
        dead_time_s: 0.005,
        odometry_noise: [0.001, 0.001, 0.005],
        ..BaseResponse::default()
    };
    check(&double, 0.01);
}

#[test]
fn a_base_that_does_not_move_is_refused() {
    let plan = StepPlan::default();
    let mut log = run_on_double(&plan, &BaseResponse::default(), 0.02, 0.001, 1);
    for s in &mut log {
        if let Some(v) = s.odometry.as_mut() {
            *v = [0.0; 3];
        }
    }
    let e = fit(&log, &BaseLimits::default()).unwrap_err();
    assert!(matches!(e, IdentifyError::DidNotMove { .. }), "{e:?}");
    assert!(e.to_string().contains("did not move"), "{e}");
}

#[test]
fn the_written_file_is_a_configuration_both_configs_read() {
    let r = BaseResponse::lagging(0.07, 0.015);
    let text = to_toml(&r, "measured on a double").unwrap();
    assert!(text.starts_with("# measured on a double\n"), "{text}");
    let config = mocas_host::config::Config::from_toml_str(&text, std::path::Path::new("base.toml")).unwrap();
    assert_eq!(config.simulation.base, r);
    let robot =
        mocas_host::robot::config::RobotConfig::from_toml_str(&text, std::path::Path::new("base.toml")).unwrap();
    assert_eq!(robot.simulation.base, r);
}
