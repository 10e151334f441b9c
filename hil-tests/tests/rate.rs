//! 10 s of simulated time at ESI 1 ms: 1 kHz, no gap, honest timestamps.
use mocas_hil::board::SimTarget;
use mocas_hil::scenarios;

#[test]
fn ten_seconds_at_one_kilohertz() {
    let mut target = SimTarget::boot(11);
    scenarios::settle(&mut target, 2000);
    let (rate, cpu) = scenarios::measure_sim(&mut target, 10.0);
    println!("{rate:?}\n{cpu:?}");
    assert!(rate.frames >= 9_990, "{} frames in 10 s", rate.frames);
    assert!(
        (rate.frames_per_s - 1000.0).abs() < 10.0,
        "{} frames/s",
        rate.frames_per_s
    );
    assert_eq!(rate.dropped, 0, "gaps in the sequence");
    assert_eq!(rate.device_dropped, 0);
    assert!(
        rate.timestamp_error.abs() < 0.01,
        "timestamp error {}",
        rate.timestamp_error
    );
    // One period in a few hundred is stretched by the phase lock's re-lock
    // delay (the sample time moves to just after the chip's conversion).
    let relock_ms = f64::from(mocas_firmware::pipeline::phase::RELOCK_DELAY_US) / 1000.0;
    assert!(rate.max_gap_ms < 1.5 + relock_ms, "max gap {} ms", rate.max_gap_ms);
    assert!(cpu.cpu_headroom >= 0.30, "headroom {}", cpu.cpu_headroom);
}
