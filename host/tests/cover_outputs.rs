//! The cover's health reaches the recording and `--json` (the monitor and
//! `/diagnostics` are checked in tests/monitor.rs and output::ros2).
use mocas_host::output::record::{self, Recorder, HEALTH_TOPIC};
use mocas_host::pipeline::tactile::{Health, TaxelCondition};

fn faulted() -> Health {
    let mut h = Health {
        link_up: true,
        ..Health::default()
    };
    h.cover.tracking = true;
    h.cover.blind = 1 << 8;
    h.cover.taxels[8].condition = TaxelCondition::Shorted;
    h.cover.taxels[8].offset_counts = 1.5;
    h.cover.taxels[8].offset_age_s = 12.0;
    h
}

#[test]
fn the_recording_holds_each_taxels_health() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cover.mcap");
    let mut recorder = Recorder::create(&path).unwrap();
    recorder.health(1_000_000_000, &faulted()).unwrap();
    recorder.finish().unwrap();
    let mut seen = Vec::new();
    record::for_each_message(&path, |topic, _, data| {
        if topic == HEALTH_TOPIC {
            seen.push(serde_json::from_slice::<serde_json::Value>(data).unwrap());
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(seen.len(), 1);
    let cover = &seen[0]["cover"];
    assert_eq!(cover["blind"], 256);
    assert_eq!(cover["taxels"][8]["condition"], "shorted");
    assert_eq!(cover["taxels"][8]["offset_counts"], 1.5);
    assert_eq!(cover["taxels"][8]["offset_age_s"], 12.0);
    assert_eq!(cover["taxels"][0]["condition"], "ok");
}

#[test]
fn the_json_health_holds_each_taxels_health() {
    let v = serde_json::to_value(faulted()).unwrap();
    assert_eq!(v["cover"]["taxels"].as_array().unwrap().len(), 11);
    assert_eq!(v["cover"]["taxels"][8]["condition"], "shorted");
    assert_eq!(v["cover"]["tracking"], true);
}
