//! The phase lock in the firmware itself: against the data-sheet chip model
//! with its oscillator off by −2000 to +2000 ppm, at different phases (the
//! seed sets it) and with each conversion up to 0, 10 or 20 µs off the
//! chip's grid, the sample read starts soon after the conversion it
//! returns, the rate follows the chip and no period is lost. (The lock's
//! logic alone is run over a wider range in firmware/logic/tests/phase_lock.rs.)
use mocas_firmware::pipeline::phase::RELOCK_DELAY_US;
use mocas_firmware::sim::{ChipBehaviour, SimSensor, DEFAULT_NOISE_COUNTS};
use mocas_hil::board::SimTarget;
use mocas_hil::scenarios;

#[test]
fn locked_sample_age_over_chip_clock_errors() {
    // Beyond the re-lock delay: the read's start jitter and the cycles a
    // chance repeat re-locked early (docs/firmware.md, "Phase lock").
    let bound = 2.0 * f64::from(RELOCK_DELAY_US) + 50.0;
    for (ppm, seed, jitter_us) in [
        (-2000.0, 5, 0.0),
        (-300.0, 6, 0.0),
        (0.0, 7, 0.0),
        (300.0, 8, 0.0),
        (2000.0, 9, 0.0),
        (-2000.0, 10, 20.0),
        (300.0, 11, 10.0),
        (2000.0, 12, 20.0),
    ] {
        let behaviour = ChipBehaviour::default()
            .with_clock_error_ppm(ppm)
            .with_conversion_jitter_us(jitter_us);
        let mut target = SimTarget::with_sensor(SimSensor::with_behaviour(DEFAULT_NOISE_COUNTS, seed, behaviour));
        scenarios::settle(&mut target, 2000);
        // Time for the lock to close in from the fast side.
        target.sim.run_ms(1500);
        let (rate, cpu) = scenarios::measure_sim(&mut target, 4.0);
        let case = format!("chip {ppm:+} ppm, conversions up to {jitter_us} µs late");
        println!(
            "{case}: age p50 {:.0} µs, p99 {:.0} µs; {:.2} frames/s",
            cpu.sample_age_p50_us, cpu.sample_age_p99_us, rate.frames_per_s
        );
        assert!(
            cpu.sample_age_p99_us <= bound + jitter_us,
            "{case}: age p99 {:.0} µs",
            cpu.sample_age_p99_us
        );
        assert!(
            cpu.sample_age_p50_us <= f64::from(RELOCK_DELAY_US),
            "{case}: age p50 {:.0} µs",
            cpu.sample_age_p50_us
        );
        assert_eq!(rate.dropped, 0, "{case}: sequence gaps");
        // The rate is the chip's: 1000 frames/s scaled by its clock error.
        let expected = 1000.0 * (1.0 + ppm * 1e-6);
        assert!(
            (rate.frames_per_s - expected).abs() < 0.5,
            "{case}: {} frames/s",
            rate.frames_per_s
        );
    }
}
