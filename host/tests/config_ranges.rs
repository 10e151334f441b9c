//! Every configuration value has a range; a value outside it stops the
//! bridge at start with the file, the key, the value and the range, and the
//! layers a configuration is read from merge key by key.
use mocas_host::config::{sources, Config, Layered, Source};
use std::ffi::OsString;
use std::path::{Path, PathBuf};

fn error(text: &str) -> String {
    match Config::from_toml_str(text, Path::new("cover.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn values_that_used_to_panic_or_hang_are_refused_with_their_range() {
    for (text, key, value) in [
        ("[controller]\nrate_hz = 1e-300\n", "controller.rate_hz", "1e-300"),
        ("[controller]\nrate_hz = 1e300\n", "controller.rate_hz", "1e300"),
        (
            "[controller]\nstaleness_ms = 1e300\n",
            "controller.staleness_ms",
            "1e300",
        ),
        ("[link]\nbackoff_ms = 18446744073709551615\n", "link.backoff_ms", ""),
        (
            "[link]\nmax_backoff_ms = 100000000\n",
            "link.max_backoff_ms",
            "100000000",
        ),
        (
            "[calibration]\ndeadband_counts = 1e9\n",
            "calibration.deadband_counts",
            "1e9",
        ),
        (
            "[calibration.default]\nmodel = \"linear\"\ngain_n_per_count = -1.19\n",
            "calibration.default.gain_n_per_count",
            "-1.19",
        ),
        ("[whole_body]\neta_base = 1e-300\n", "whole_body.eta_base", "1e-300"),
        (
            "[controller.admittance]\nmax_velocity = [1e300, 1, 1]\n",
            "controller.admittance.max_velocity[0]",
            "1e300",
        ),
    ] {
        let e = error(text);
        assert!(e.starts_with("cover.toml: "), "{e}");
        assert!(e.contains(key), "{text} → {e}");
        assert!(e.contains(value), "{text} → {e}");
        // A u64 beyond the TOML integer range is a parse error; the rest name
        // their range.
        if !value.is_empty() {
            assert!(e.contains("out of range") || e.contains("must"), "{e}");
        }
    }
}

#[test]
fn the_range_is_in_the_message() {
    let e = error("[controller]\nrate_hz = 1e-300\n");
    assert!(e.contains("must be 1 to 10000 Hz"), "{e}");
}

#[test]
fn a_contact_yield_band_must_be_in_order_and_in_range() {
    let e = error("[whole_body]\ncontact_yield_n = [40.0, 10.0]\n");
    assert!(
        e.contains("whole_body.contact_yield_n") && e.contains("must not exceed"),
        "{e}"
    );
    let e = error("[whole_body]\ncontact_yield_n = [-1.0, 10.0]\n");
    assert!(
        e.contains("whole_body.contact_yield_n[0]") && e.contains("out of range"),
        "{e}"
    );
    let e = error("[whole_body]\ncontact_yield_n = [nan, 10.0]\n");
    assert!(e.contains("whole_body.contact_yield_n[0]"), "{e}");
    assert!(Config::from_toml_str("[whole_body]\ncontact_yield_n = [0.0, 0.0]\n", Path::new("c.toml")).is_ok());
}

#[test]
fn the_cover_step_and_joint_limit_keys_are_range_checked() {
    for (text, key, range) in [
        (
            "[cover]\nstep_detect_counts = nan\n",
            "cover.step_detect_counts",
            "must be 0 to 100 counts",
        ),
        (
            "[cover]\nstep_detect_counts = -0.5\n",
            "cover.step_detect_counts",
            "must be 0 to 100 counts",
        ),
        (
            "[cover]\nstep_flat_s = nan\n",
            "cover.step_flat_s",
            "must be 0 to 3600 s",
        ),
        (
            "[cover]\nstep_flat_s = 1e9\n",
            "cover.step_flat_s",
            "must be 0 to 3600 s",
        ),
        (
            "[whole_body]\njoint_limit_margin = nan\n",
            "whole_body.joint_limit_margin",
            "must be 0 to 1 rad",
        ),
        (
            "[whole_body]\njoint_limit_margin = 3.0\n",
            "whole_body.joint_limit_margin",
            "must be 0 to 1 rad",
        ),
        (
            "[whole_body]\njoint_limit_stiffness = -40.0\n",
            "whole_body.joint_limit_stiffness",
            "must be 0 to 100000",
        ),
    ] {
        let e = error(text);
        assert!(e.starts_with(&format!("cover.toml: {key}: ")), "{text} → {e}");
        assert!(e.contains(range), "{text} → {e}");
    }
}

/// Every number under `table` in the defaults, as (the table it sits in,
/// its key, a value out of any range: NaN for a float, one more than any
/// range for an integer, the array with its first element NaN, and the key
/// the error must name).
fn out_of_range_values(table: &str, values: &toml::Table, out: &mut Vec<(String, String, String, String)>) {
    for (k, v) in values {
        let key = format!("{table}.{k}");
        match v {
            toml::Value::Float(_) => out.push((table.into(), k.clone(), "nan".into(), key)),
            toml::Value::Integer(_) => out.push((table.into(), k.clone(), u32::MAX.to_string(), key)),
            toml::Value::Array(a) if a.iter().all(|x| x.is_float() || x.is_integer()) && !a.is_empty() => {
                let rest: Vec<String> = a[1..].iter().map(|x| x.to_string()).collect();
                let array = format!("[nan{}]", rest.iter().map(|x| format!(", {x}")).collect::<String>());
                out.push((table.into(), k.clone(), array, format!("{key}[0]")));
            }
            toml::Value::Table(t) => out_of_range_values(&key, t, out),
            _ => {}
        }
    }
}

#[test]
fn every_number_of_the_cover_and_the_controllers_is_range_checked() {
    // The defaults as the configuration file writes them: every key there
    // is, with its type.
    let defaults = Layered::load(&[]).unwrap().effective;
    let mut cases = Vec::new();
    for table in ["cover", "controller", "whole_body"] {
        let values = defaults[table].as_table().expect(table);
        out_of_range_values(table, values, &mut cases);
    }
    assert!(cases.len() > 40, "{cases:?}");
    for (table, key, value, named) in cases {
        let text = format!("[{table}]\n{key} = {value}\n");
        let e = error(&text);
        assert!(e.starts_with(&format!("cover.toml: {named}: ")), "{text} → {e}");
    }
}

#[test]
fn staleness_shorter_than_a_period_is_refused() {
    let e = error("[controller]\nrate_hz = 100\nstaleness_ms = 5\n");
    assert!(
        e.contains("controller.staleness_ms") && e.contains("one control period"),
        "{e}"
    );
}

#[test]
fn geometry_far_off_the_base_is_refused() {
    let mut text = String::new();
    for i in 0..11 {
        let x = if i == 3 { "1e308" } else { "0.1" };
        text.push_str(&format!(
            "[[geometry.taxel]]\nname = \"T{}\"\nx_m = {x}\ny_m = 0.2\nangle_deg = 0\n",
            i + 1
        ));
    }
    let e = error(&text);
    assert!(e.contains("geometry.taxel[3].x_m") && e.contains("1e308"), "{e}");
}

#[test]
fn fixed_size_arrays_have_their_exact_length_and_type() {
    for text in [
        "[controller.admittance]\nmass = [50, 50, 10, 7]\n",
        "[controller.admittance]\nmass = [50, 50, 10, \"x\"]\n",
        "[controller.admittance]\nmass = [50, 50]\n",
        "[whole_body]\nstiffness = [1, 2, 3, 4, 5, 6, true]\n",
    ] {
        let e = error(text);
        assert!(e.contains("cover.toml"), "{text} → {e}");
    }
}

#[test]
fn decreasing_calibrations_are_refused() {
    let e = error("[calibration.default]\nmodel = \"polynomial\"\ncoefficients = [0, 2, -0.01]\n");
    assert!(
        e.contains("calibration.default.coefficients") && e.contains("decreases"),
        "{e}"
    );
    let e = error("[calibration.default]\nmodel = \"piecewise-linear\"\npoints = [[0, 0], [50, 60], [100, 40]]\n");
    assert!(e.contains("decreases"), "{e}");
    // Increasing up to the clamp and flat beyond it is fine.
    Config::from_toml_str(
        "[calibration.default]\nmodel = \"piecewise-linear\"\npoints = [[0, 0], [100, 120], [200, 150]]\n",
        Path::new("ok.toml"),
    )
    .unwrap();
}

fn env<'a>(pairs: &'a [(&'a str, &'a Path)]) -> impl Fn(&str) -> Option<OsString> + 'a {
    move |name| {
        pairs
            .iter()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v.as_os_str().to_owned())
    }
}

#[test]
fn sources_in_order_of_precedence() {
    let xdg = PathBuf::from("/x");
    let home = PathBuf::from("/home/u");
    let named = PathBuf::from("/m.toml");
    let found = sources(
        Some(Path::new("c.toml")),
        &env(&[("XDG_CONFIG_HOME", &xdg), ("HOME", &home), ("MOCAS_CONFIG", &named)]),
    );
    let paths: Vec<_> = found.iter().map(|s| s.path.clone()).collect();
    assert_eq!(
        paths,
        [
            PathBuf::from("/etc/mocas/config.toml"),
            PathBuf::from("/x/mocas/config.toml"),
            PathBuf::from("/m.toml"),
            PathBuf::from("c.toml")
        ]
    );
    assert!(!found[0].required && !found[1].required && found[2].required && found[3].required);
    // Without XDG_CONFIG_HOME, ~/.config.
    let found = sources(None, &env(&[("HOME", &home)]));
    assert_eq!(found[1].path, PathBuf::from("/home/u/.config/mocas/config.toml"));
}

#[test]
fn layers_merge_key_by_key_and_name_the_file_of_a_bad_key() {
    let dir = tempfile::tempdir().unwrap();
    let low = dir.path().join("low.toml");
    let high = dir.path().join("high.toml");
    std::fs::write(
        &low,
        "[controller]\nrate_hz = 500\nstaleness_ms = 30\n[link]\nbaud = 115200\n",
    )
    .unwrap();
    std::fs::write(&high, "[controller]\nstaleness_ms = 25\n").unwrap();
    let layers = |paths: &[&Path]| -> Vec<Source> {
        paths
            .iter()
            .map(|p| Source {
                path: p.to_path_buf(),
                found_by: "test",
                required: true,
            })
            .collect()
    };
    let merged = Layered::load(&layers(&[&low, &high])).unwrap();
    assert_eq!(merged.config.controller.rate_hz, 500.0);
    assert_eq!(merged.config.controller.staleness_ms, 25.0);
    assert_eq!(merged.config.link.baud, 115_200);
    let shown = merged.annotated();
    assert!(
        shown.contains(&format!("staleness_ms = 25  # {}", high.display())),
        "{shown}"
    );
    assert!(
        shown.contains(&format!("rate_hz = 500  # {}", low.display())),
        "{shown}"
    );
    assert!(shown.contains("heartbeat_timeout_ms = 250  # built-in"), "{shown}");
    // The shown configuration is itself a loadable file.
    let body: String = shown
        .lines()
        .filter(|l| !l.starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n");
    Config::from_toml_str(&body, Path::new("shown.toml")).unwrap();

    // Each file valid alone, the whole not: the error names the file that
    // set the key.
    std::fs::write(&high, "[controller]\nstaleness_ms = 1.5\n").unwrap();
    let e = Layered::load(&layers(&[&low, &high])).unwrap_err().to_string();
    assert!(
        e.starts_with(&high.display().to_string()) && e.contains("controller.staleness_ms"),
        "{e}"
    );

    // A missing optional layer is skipped; a missing required one is an error.
    let optional = Source {
        path: dir.path().join("absent.toml"),
        found_by: "/etc",
        required: false,
    };
    assert!(Layered::load(std::slice::from_ref(&optional)).unwrap().files.is_empty());
    let required = Source {
        required: true,
        ..optional
    };
    let e = Layered::load(&[required]).unwrap_err().to_string();
    assert!(e.contains("absent.toml") && e.contains("cannot read"), "{e}");
}
