//! The calibration tool: fits recover known parameters, bad files are
//! named by line, the written TOML loads and reproduces the forces.
use mocas_host::config::Config;
use mocas_host::tools::rig_fit::{fit, foam_model_readings, parse_csv, to_toml, Reading};
use std::path::Path;

#[test]
fn linear_fit_recovers_a_known_gain() {
    // force = 1.25 N/count · counts + 0.5 N, with ±0.5 count of noise.
    let mut readings = Vec::new();
    let mut noise = 0.37f64;
    for trial in 1..=3 {
        for step in 0..=10 {
            let force = 10.0 * step as f64;
            noise = (noise * 7.13 + 0.29).fract();
            let counts = (force - 0.5) / 1.25 + (noise - 0.5);
            readings.push(Reading {
                trial,
                taxel: 4,
                force_n: force,
                counts,
            });
        }
    }
    let fits = fit(&readings, 2).unwrap();
    assert_eq!(fits.len(), 1);
    let f = &fits[0];
    assert_eq!(f.taxel, 4);
    assert!(
        (f.gain_n_per_count - 1.25).abs() / 1.25 < 0.02,
        "gain {}",
        f.gain_n_per_count
    );
    assert!((f.offset_n - 0.5).abs() < 1.0, "offset {}", f.offset_n);
    assert!(f.rmse_counts < 0.5, "RMSE {}", f.rmse_counts);
}

#[test]
fn foam_model_slope_is_recovered_within_two_percent() {
    let readings = foam_model_readings(3, 11);
    let fits = fit(&readings, 2).unwrap();
    assert_eq!(fits.len(), 11);
    // The model's own slope: 100 N over its noise-free counts at 100 N.
    let sensor = {
        use mocas_firmware::mpr121::{Config, Mpr121, TOUCH_BOARD_ADDRESS};
        let mut chip = Mpr121::new(mocas_firmware::sim::SimSensor::new(0.0, 1), TOUCH_BOARD_ADDRESS);
        chip.init(&Config::default()).unwrap();
        // Auto-configuration takes the chip time: let it finish, as the
        // readings did.
        chip.bus_mut().advance_to(200_000);
        chip.release()
    };
    for f in &fits {
        let model_slope = 100.0 / sensor.predicted_delta(f.taxel - 1, 100.0);
        let error = (f.gain_n_per_count - model_slope).abs() / model_slope;
        assert!(
            error < 0.02,
            "T{}: fitted {} N/count, model {model_slope}",
            f.taxel,
            f.gain_n_per_count
        );
        // Table I reports 84 counts at 100 N and an RMSE of 5.96 counts for
        // the real foam; the model is of that order, and less noisy.
        assert!((70.0..100.0).contains(&f.max_counts), "{}", f.max_counts);
        assert!(f.rmse_counts < 6.0);
        assert!(f.rmse_piecewise_n <= f.rmse_linear_n + 1e-9);
    }
}

#[test]
fn written_calibration_loads_and_gives_the_forces_back() {
    let readings = foam_model_readings(2, 3);
    let fits = fit(&readings, 2).unwrap();
    for kind in ["linear", "polynomial", "piecewise-linear"] {
        let text = to_toml(&fits, kind, "test");
        let config = Config::from_toml_str(&text, Path::new("cal.toml")).unwrap_or_else(|e| panic!("{kind}: {e}"));
        // 50 N on T6 through the written calibration.
        let level = fits[5].levels.iter().find(|l| (l[0] - 50.0).abs() < 1e-9).unwrap();
        let mut deltas = [0i16; 11];
        deltas[5] = level[1].round() as i16;
        let force = config.calibration.forces(&deltas)[5];
        assert!((force - 50.0).abs() < 3.0, "{kind}: {force} N");
    }
}

#[test]
fn bad_files_name_the_line() {
    let e = parse_csv("trial,taxel,counts\n1,1,3\n", "rig.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "rig.csv:1: missing column `force_n` (header must have trial,taxel,force_n,counts)"
    );
    let e = parse_csv("trial,taxel,force_n,counts\n1,1,10,8\n1,1,ten,9\n", "rig.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "rig.csv:3: force_n: `ten` is not a number");
    let e = parse_csv("trial,taxel,force_n,counts\n1,2,NaN,8\n", "rig.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "rig.csv:2: force_n: `NaN` is not a finite number");
    let e = parse_csv("trial,taxel,force_n,counts\n1,12,10,8\n", "rig.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "rig.csv:2: taxel: `12` is not a taxel number (1..=11)");
    let e = parse_csv("trial,taxel,force_n,counts\n1,2,10\n", "rig.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "rig.csv:2: 3 fields, the header has 4");
    let e = parse_csv("", "rig.csv").unwrap_err().to_string();
    assert_eq!(e, "rig.csv: empty file");
    // Columns in another order are fine.
    let r = parse_csv("counts,force_n,taxel,trial\n8,10,3,1\n", "rig.csv").unwrap();
    assert_eq!(
        r,
        vec![Reading {
            trial: 1,
            taxel: 3,
            force_n: 10.0,
            counts: 8.0
        }]
    );
    // One force level cannot be fitted.
    let one = parse_csv("trial,taxel,force_n,counts\n1,1,10,8\n2,1,10,9\n", "rig.csv").unwrap();
    assert!(fit(&one, 2).is_err());
}

#[test]
fn many_distinct_force_levels_fit_in_one_pass() {
    // A rig that logs a continuous force ramp gives a distinct level per
    // reading; grouping them must not compare every level with every
    // reading (300 000² would take hours).
    let readings: Vec<Reading> = (0..300_000u32)
        .map(|i| {
            let force_n = f64::from(i) * 100.0 / 300_000.0;
            Reading {
                trial: 1,
                taxel: 2,
                force_n,
                counts: force_n * 0.84,
            }
        })
        .collect();
    let fits = fit(&readings, 2).unwrap();
    assert_eq!(fits[0].levels.len(), 300_000);
    assert!(
        (fits[0].gain_n_per_count - 1.0 / 0.84).abs() < 1e-6,
        "{}",
        fits[0].gain_n_per_count
    );
}

#[test]
fn huge_counts_do_not_fit_into_nan() {
    // Within the 10-bit range but far from the rig's: scaled fits stay finite.
    let readings: Vec<Reading> = (0..=10)
        .map(|i| Reading {
            trial: 1,
            taxel: 1,
            force_n: 10.0 * f64::from(i),
            counts: 100.0 * f64::from(i) + 3.0,
        })
        .collect();
    let fits = fit(&readings, 6).unwrap();
    assert!(fits[0].polynomial.iter().all(|c| c.is_finite()));
    assert!(fits[0].rmse_polynomial_n < 1e-6, "{}", fits[0].rmse_polynomial_n);
}
