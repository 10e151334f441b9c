//! Recording from the simulated board, read back with the mcap crate, and
//! replayed to the same wrench, value for value.
use mocas_host::bridge::Bridge;
use mocas_host::config::Config;
use mocas_host::control::admittance::BaseAdmittance;
use mocas_host::link::PortSpec;
use mocas_host::output::record::{self, Recorder};
use mocas_host::sim::{SimOptions, SimulatedBoard, TouchScript};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn record_read_back_and_replay() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.mcap");
    let board = SimulatedBoard::start(SimOptions {
        script: TouchScript::Demo,
        ..SimOptions::default()
    })
    .unwrap();
    let config = Config::default();
    let recorder = Recorder::create(&path).unwrap();
    let controller = Box::new(BaseAdmittance::new(config.controller.admittance.clone()));
    let bridge = Bridge::start_recording(&config, PortSpec::Path(board.path().into()), controller, Some(recorder));
    // Long enough for the demo's push on T1 (0.5–2.0 s).
    tokio::time::sleep(Duration::from_millis(1800)).await;
    bridge.shutdown().await;
    drop(board);

    // Read back with the mcap crate directly.
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let topics: Vec<(String, String, Option<String>)> = summary
        .channels
        .values()
        .map(|c| {
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                c.schema.as_ref().map(|s| s.encoding.clone()),
            )
        })
        .collect();
    for topic in [
        "/mocas/raw",
        "/mocas/taxel_forces",
        "/mocas/wrench",
        "/mocas/health",
        "/mocas/control",
    ] {
        assert!(topics.iter().any(|(t, _, _)| t == topic), "{topic} missing: {topics:?}");
    }
    assert!(topics
        .iter()
        .filter(|(t, _, _)| t != "/mocas/raw")
        .all(|(_, e, s)| e == "json" && s.as_deref() == Some("jsonschema")));

    let recording = record::read(&path).unwrap();
    assert!(recording.counts["/mocas/wrench"] > 1000, "{:?}", recording.counts);
    assert!(recording.counts["/mocas/control"] > 50, "{:?}", recording.counts);
    // The push on T1 is in the recording.
    assert!(recording.wrenches.iter().any(|w| w.fy < -20.0));

    let mut replay_controller = BaseAdmittance::new(config.controller.admittance.clone());
    let (samples, report) = record::replay(&recording, &config, &mut replay_controller);
    assert_eq!(samples.len(), recording.wrenches.len());
    assert_eq!(report.compared, samples.len());
    assert_eq!(report.mismatches, 0, "{report:?}");
    assert_eq!(report.max_difference, 0.0);
    assert!(
        report.max_base_speed > 0.05,
        "the controller moved the base on the replayed push"
    );
}

#[test]
fn a_damaged_file_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("junk.mcap");
    std::fs::write(&path, b"\x89MCAP0\r\nthis is not a recording").unwrap();
    assert!(record::read(&path).is_err());
    assert!(record::read(&dir.path().join("missing.mcap"))
        .unwrap_err()
        .contains("missing.mcap"));
}
