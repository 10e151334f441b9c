//! Counts → newtons.
use mocas_host::calibration::{Calibration, Model, PAPER_GAIN_N_PER_COUNT};
use mocas_host::tactile::TAXELS;

#[test]
fn default_is_the_papers_linear_foam() {
    let c = Calibration::default();
    let mut d = [0i16; TAXELS];
    d[5] = 84;
    let f = c.forces(&d);
    assert!((f[5] - 100.0).abs() < 1e-9, "84 counts should be 100 N, got {}", f[5]);
    assert!((PAPER_GAIN_N_PER_COUNT - 1.190_476).abs() < 1e-6);
}

#[test]
fn deadband_and_clamping() {
    let c = Calibration::default();
    let mut d = [0i16; TAXELS];
    d[0] = 2; // inside the ±2 count deadband
    d[1] = -40; // a pull reads as no force
    d[2] = 1000; // saturated: clamped
    d[3] = 3;
    let f = c.forces(&d);
    assert_eq!(f[0], 0.0);
    assert_eq!(f[1], 0.0);
    assert_eq!(f[2], 150.0);
    assert!((f[3] - 3.0 * PAPER_GAIN_N_PER_COUNT).abs() < 1e-12);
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
    assert!((f[0] - 20.0 * PAPER_GAIN_N_PER_COUNT).abs() < 1e-12);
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
