//! The report's figures from a stream whose losses are known: no simulator,
//! just samples as the host would receive them.
use mocas_hil::scenarios::rate_figures;
use mocas_protocol::Sample;

fn sample(sequence: u32, dropped_frames: u32) -> (f64, Sample) {
    let at = f64::from(sequence) * 1000.0;
    (
        at,
        Sample {
            sequence,
            timestamp_us: sequence * 1000,
            dropped_frames,
            ..Sample::default()
        },
    )
}

#[test]
fn a_device_drop_is_one_lost_period_not_two() {
    // Sequence 0, 1, 3, 4: period 2 was dropped by the device (its counter
    // moved from 0 to 1), and so it is also the gap in the sequence.
    let samples = [sample(0, 0), sample(1, 0), sample(3, 1), sample(4, 1)];
    let rate = rate_figures(&samples);
    assert_eq!(rate.dropped, 1, "sequence gaps");
    assert_eq!(rate.device_dropped, 1, "the device's own count");
    assert_eq!(rate.lost(), 1, "one period lost, counted once");
}

#[test]
fn a_link_loss_is_a_lost_period_the_device_does_not_count() {
    let samples = [sample(0, 0), sample(1, 0), sample(3, 0), sample(4, 0)];
    let rate = rate_figures(&samples);
    assert_eq!(rate.device_dropped, 0);
    assert_eq!(rate.lost(), 1);
}

#[test]
fn an_unbroken_stream_loses_nothing() {
    let samples: Vec<_> = (0..100).map(|s| sample(s, 7)).collect();
    let rate = rate_figures(&samples);
    assert_eq!(rate.lost(), 0);
    assert!((rate.frames_per_s - 1000.0).abs() < 1e-9);
}
