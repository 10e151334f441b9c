//! Bad configuration stops at start with file, key and problem.
use mocas_host::config::Config;
use std::path::Path;

fn error(text: &str) -> String {
    Config::from_toml_str(text, Path::new("cover.toml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn defaults_load() {
    let c = Config::from_toml_str("", Path::new("empty.toml")).unwrap();
    assert_eq!(c.geometry.taxel.len(), 11);
    assert_eq!(c.controller.staleness_ms, 20.0);
    assert_eq!(c.controller.rate_hz, 1000.0);
}

#[test]
fn full_file_loads() {
    let text = r#"
        [link]
        port = "/dev/mocas-touchboard"
        [controller]
        rate_hz = 500
        staleness_ms = 30
        [controller.admittance]
        mass = [60, 60, 12]
        [calibration]
        deadband_counts = 3
        default = { model = "linear", gain_n_per_count = 1.1 }
        [[calibration.taxel]]
        taxel = 6
        model = "polynomial"
        coefficients = [0.0, 1.0, 0.002]
    "#;
    let c = Config::from_toml_str(text, Path::new("cover.toml")).unwrap();
    assert_eq!(c.link.port.as_deref(), Some("/dev/mocas-touchboard"));
    assert_eq!(c.controller.rate_hz, 500.0);
    assert_eq!(c.controller.admittance.mass, [60.0, 60.0, 12.0]);
    assert!(matches!(
        c.calibration.model(5),
        Some(mocas_host::pipeline::calibration::Model::Polynomial { .. })
    ));
}

#[test]
fn unknown_key_is_named() {
    let e = error("[controller]\nrate_hz = 100\nstaleness = 5\n");
    assert!(e.starts_with("cover.toml: controller.staleness: line 3"), "{e}");
    assert!(e.contains("unknown field"), "{e}");
}

#[test]
fn nan_is_named() {
    let e = error("[calibration]\ndefault = { model = \"linear\", gain_n_per_count = nan }\n");
    assert_eq!(
        e,
        "cover.toml: calibration.default.gain_n_per_count: NaN is not a finite number"
    );
    let e = error("[controller]\nstaleness_ms = nan\n");
    assert!(e.starts_with("cover.toml: controller.staleness_ms: NaN"), "{e}");
}

#[test]
fn wrong_taxel_count_is_named() {
    let e = error("[[geometry.taxel]]\nname = \"T1\"\nx_m = 0.1\ny_m = 0.2\nangle_deg = 90\n");
    assert_eq!(e, "cover.toml: geometry.taxel: has 1 taxels, the cover has 11");
    let e = error("[[calibration.taxel]]\ntaxel = 12\nmodel = \"linear\"\ngain_n_per_count = 1.0\n");
    assert!(
        e.starts_with("cover.toml: calibration.taxel[0].taxel: 12 is not a taxel number"),
        "{e}"
    );
}

#[test]
fn wrong_type_and_missing_file() {
    let e = error("[link]\nbaud = \"fast\"\n");
    assert!(e.starts_with("cover.toml:") && e.contains("line 2"), "{e}");
    let e = Config::load(Path::new("/nonexistent/mocas.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("/nonexistent/mocas.toml: cannot read:"), "{e}");
}

#[cfg(feature = "ros2")]
#[test]
fn ros2_realtime_priority_is_fifo_40_by_default_off_at_zero_and_range_checked() {
    let c = Config::from_toml_str("", Path::new("empty.toml")).unwrap();
    assert_eq!(c.ros2.realtime_priority, 40);
    let c = Config::from_toml_str("[ros2]\nrealtime_priority = 0\n", Path::new("r.toml")).unwrap();
    assert_eq!(c.ros2.realtime_priority, 0);
    let e = error("[ros2]\nrealtime_priority = 100\n");
    assert!(e.contains("ros2.realtime_priority") && e.contains("100"), "{e}");
}

#[cfg(feature = "ros2")]
#[test]
fn ros2_stream_reliability_is_chosen_by_name() {
    use mocas_host::output::ros2::StreamReliability;
    let c = Config::from_toml_str("", Path::new("empty.toml")).unwrap();
    assert_eq!(c.ros2.reliability, StreamReliability::BestEffort);
    let c = Config::from_toml_str("[ros2]\nreliability = \"reliable\"\n", Path::new("r.toml")).unwrap();
    assert_eq!(c.ros2.reliability, StreamReliability::Reliable);
    let e = error("[ros2]\nreliability = \"sometimes\"\n");
    assert!(
        e.contains("cover.toml") && e.contains("sometimes") && e.contains("best_effort"),
        "{e}"
    );
}
