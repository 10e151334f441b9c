//! Counts → newtons.
use mocas_tactile::calibration::{
    Calibration, Model, DEFAULT_DEADBAND_COUNTS, PAPER_GAIN_N_PER_COUNT, TABLE_I_FIT_COUNTS_PER_N,
    TABLE_I_FIT_INTERCEPT_COUNTS,
};
use mocas_tactile::tactile::TAXELS;

/// The default is Table I's fitted line (counts = 0.837 F + 1.76), not the
/// line through zero and the 100 N point: 84 counts (Table I's Δs at
/// 100 N) read 98.2 N, and a light touch reads less than the two-point line
/// would say.
#[test]
fn default_is_the_papers_linear_foam() {
    let c = Calibration::default();
    let mut d = [0i16; TAXELS];
    d[5] = 84;
    d[6] = 10;
    let f = c.forces(&d);
    let expect = |counts: f64| (counts - TABLE_I_FIT_INTERCEPT_COUNTS) / TABLE_I_FIT_COUNTS_PER_N;
    assert!((f[5] - expect(84.0)).abs() < 1e-9, "84 counts read {} N", f[5]);
    assert!((f[5] - 98.24).abs() < 0.01, "84 counts read {} N", f[5]);
    assert!((f[6] - 9.84).abs() < 0.01, "10 counts read {} N", f[6]);
    assert!(f[6] < 10.0 * PAPER_GAIN_N_PER_COUNT - 1.0);
    assert!((PAPER_GAIN_N_PER_COUNT - 1.190_476).abs() < 1e-6);
    assert_eq!(c.deadband_counts, DEFAULT_DEADBAND_COUNTS);
    assert_eq!(DEFAULT_DEADBAND_COUNTS, 3.0);
}

#[test]
fn deadband_and_clamping() {
    let c = Calibration::default();
    let mut d = [0i16; TAXELS];
    d[0] = 3; // inside the ±3 count deadband
    d[1] = -40; // a pull reads as no force
    d[2] = 1000; // saturated: clamped
    d[3] = 4; // the first delta out of the deadband
    let f = c.forces(&d);
    assert_eq!(f[0], 0.0);
    assert_eq!(f[1], 0.0);
    assert_eq!(f[2], 150.0);
    let first = (4.0 - TABLE_I_FIT_INTERCEPT_COUNTS) / TABLE_I_FIT_COUNTS_PER_N;
    assert!((f[3] - first).abs() < 1e-12);
    assert!((f[3] - 2.67).abs() < 0.01, "the first non-zero reading is {} N", f[3]);
}

#[test]
fn polynomial_and_piecewise_models() {
    let poly = Model::Polynomial {
        coefficients: vec![1.0, 2.0, 0.5],
    };
    assert_eq!(poly.eval(4.0), 1.0 + 8.0 + 8.0);
    let pw = Model::PiecewiseLinear {
        points: vec![[0.0, 0.0], [10.0, 20.0], [30.0, 30.0]],
    };
    assert_eq!(pw.eval(5.0), 10.0);
    assert_eq!(pw.eval(20.0), 25.0);
    assert_eq!(pw.eval(40.0), 35.0, "extrapolates the last segment");
    assert_eq!(pw.eval(-5.0), -10.0, "and the first");
    let mut models = vec![Model::default(); TAXELS];
    models[4] = pw;
    let c = Calibration::new(models, 0.0, 1000.0);
    let mut d = [0i16; TAXELS];
    d[4] = 20;
    d[0] = 20;
    let f = c.forces(&d);
    assert_eq!(f[4], 25.0);
    assert!((f[0] - (20.0 - TABLE_I_FIT_INTERCEPT_COUNTS) / TABLE_I_FIT_COUNTS_PER_N).abs() < 1e-12);
}

#[test]
fn invalid_models_are_refused() {
    assert!(Model::Linear {
        gain_n_per_count: f64::NAN,
        offset_n: 0.0
    }
    .validate()
    .is_err());
    assert!(Model::Polynomial { coefficients: vec![] }.validate().is_err());
    assert!(Model::PiecewiseLinear {
        points: vec![[0.0, 0.0], [0.0, 1.0]]
    }
    .validate()
    .is_err());
    assert!(Model::PiecewiseLinear {
        points: vec![[0.0, 0.0]]
    }
    .validate()
    .is_err());
}
