//! Conversion timing of the data-sheet MPR121 model: one conversion every
//! ESI on the chip's own oscillator (rate error and phase against the
//! simulation clock), a configurable first-conversion delay after the
//! stop→run write, data held until then.

mod model_bus;

use mocas_firmware::sim::ChipBehaviour;
use model_bus::*;

/// Steps 1 µs at a time and records when the published data changes
/// instant (the model's conversion time), over `span_us`.
fn conversion_instants(bus: &mut Bus, span_us: u64) -> Vec<f64> {
    let mut seen = Vec::new();
    let end = bus.now_us + span_us;
    let mut last = bus.chip.last_conversion_at_us();
    while bus.now_us < end {
        bus.advance_us(1);
        let now = bus.chip.last_conversion_at_us();
        if now != last {
            seen.push(now.unwrap());
            last = now;
        }
    }
    seen
}

#[test]
fn the_first_conversion_comes_after_the_configured_delay() {
    for delay_us in [100u64, 250, 500, 1000, 1500, 2000] {
        let b = ChipBehaviour::default().with_first_conversion_us(delay_us as f64);
        let mut bus = Bus::new(150.0, b);
        bus.configure(0x00);
        bus.advance_us(777);
        let start = bus.now_us;
        assert!(bus.write1(ECR, 0x4C));
        while bus.now_us < start + delay_us - 1 {
            bus.advance_us(1);
            assert_eq!(
                bus.chip.conversions,
                0,
                "delay {delay_us}: converted early at +{}",
                bus.now_us - start
            );
            assert_eq!(bus.data(3), 0);
        }
        bus.advance_us(1);
        assert_eq!(bus.chip.conversions, 1, "delay {delay_us}");
        assert!((bus.chip.last_conversion_at_us().unwrap() - (start + delay_us) as f64).abs() < 1e-6);
        assert_ne!(bus.data(3), 0);
    }
}

#[test]
fn by_default_the_first_conversion_is_one_esi_after_the_chips_next_tick() {
    // Phase 300 µs, no rate error, ESI 1 ms: ticks at 300, 1300, 2300, …
    let b = ChipBehaviour::default().with_clock_error_ppm(0.0).with_phase_us(300.0);
    let mut bus = Bus::new(150.0, b);
    bus.configure(0x00);
    bus.advance_us(1_700);
    assert!(bus.write1(ECR, 0x4C));
    let seen = conversion_instants(&mut bus, 5_000);
    // Next tick after 1700 is 2300; the first result one ESI later.
    assert_eq!(seen[..4], [3300.0, 4300.0, 5300.0, 6300.0]);
}

#[test]
fn the_sample_interval_follows_afe2() {
    for (esi_code, esi_us) in [(0u8, 1000.0), (1, 2000.0), (2, 4000.0), (4, 16000.0)] {
        let mut bus = Bus::new(
            150.0,
            ChipBehaviour::default()
                .with_clock_error_ppm(0.0)
                .with_first_conversion_us(10.0),
        );
        assert!(bus.write1(AFE2, 0x20 | esi_code));
        assert_eq!(bus.chip.sample_interval_us() as f64, esi_us);
        assert!(bus.write1(ECR, 0x41));
        let seen = conversion_instants(&mut bus, 5 * esi_us as u64 + 20);
        assert!(seen.len() >= 5, "ESI {esi_us}: {seen:?}");
        for w in seen.windows(2) {
            assert!((w[1] - w[0] - esi_us).abs() < 1e-6, "ESI {esi_us}: {seen:?}");
        }
    }
}

#[test]
fn conversion_instants_drift_at_the_configured_rate_error() {
    for ppm in [-2000.0, -300.0, 0.0, 300.0, 5000.0] {
        let b = ChipBehaviour::default()
            .with_clock_error_ppm(ppm)
            .with_first_conversion_us(1000.0);
        let mut bus = Bus::new(150.0, b);
        bus.configure(0x00);
        assert!(bus.write1(ECR, 0x4C));
        bus.advance_us(1000);
        let first = bus.chip.last_conversion_at_us().unwrap();
        // Run 2000 conversions in 100 µs steps, as a polling driver would.
        for _ in 0..20_000 {
            bus.advance_us(100);
        }
        let n = bus.chip.conversions - 1;
        let last = bus.chip.last_conversion_at_us().unwrap();
        let period = (last - first) / n as f64;
        let measured_ppm = (1000.0 / period - 1.0) * 1e6;
        assert!(
            (measured_ppm - ppm).abs() < 1.0,
            "configured {ppm} ppm, measured {measured_ppm}"
        );
        // Against a 1 kHz timer the conversions slip by ppm · 1 µs per ms.
        let expected_conversions = 2_000_000.0 * (1.0 + ppm * 1e-6) / 1000.0;
        assert!(
            (n as f64 - expected_conversions).abs() <= 1.0,
            "{ppm} ppm: {n} conversions"
        );
    }
}

#[test]
fn different_seeds_give_different_phases_and_the_phase_is_reproducible() {
    let first_instant = |seed: u64| {
        let mut bus = Bus {
            chip: mocas_firmware::sim::VirtualMpr121::with_behaviour(150.0, 0.0, seed, ChipBehaviour::default()),
            now_us: 0,
        };
        bus.configure(0x00);
        assert!(bus.write1(ECR, 0x4C));
        conversion_instants(&mut bus, 2100)[0]
    };
    let a = first_instant(1);
    assert_eq!(a, first_instant(1));
    let phases: Vec<f64> = (1..6).map(first_instant).collect();
    assert!(phases.windows(2).any(|w| (w[0] - w[1]).abs() > 1.0), "{phases:?}");
    // Default delay is one ESI plus the phase: between 1 and 2 ESI.
    assert!(phases.iter().all(|&t| (1000.0..=2001.0).contains(&t)), "{phases:?}");
}

#[test]
fn data_holds_between_conversions_and_after_stop() {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(600);
    let d = bus.data(0);
    assert_ne!(d, 0);
    // The capacitance rises (a push): nothing changes before the next
    // conversion at 1500 µs.
    bus.chip.set_capacitance_pf(0, 160.0);
    bus.advance_us(800);
    assert_eq!(bus.data(0), d);
    bus.advance_us(200);
    assert!(bus.data(0) < d, "higher capacitance, fewer counts");
    // Stop: the data stays as it was, conversions end.
    assert!(bus.write1(ECR, 0x00));
    let held = bus.burst();
    let n = bus.chip.conversions;
    bus.chip.set_capacitance_pf(0, 140.0);
    bus.advance_us(10_000);
    assert_eq!(bus.chip.conversions, n);
    assert_eq!(bus.burst(), held);
}

#[test]
fn the_second_filter_averages_sfi_samples() {
    // SFI = 4: after a step the data moves over four conversions.
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(AFE1, 0x3F)); // 63 µA, so a step is many counts
    assert!(bus.write1(ECR, 0x41));
    bus.advance_us(5_500);
    let before = bus.data(0);
    bus.chip.set_capacitance_pf(0, 200.0);
    let mut steps = Vec::new();
    for _ in 0..5 {
        bus.advance_us(1000);
        steps.push(bus.data(0));
    }
    let after = steps[4];
    assert!(after < before);
    // Strictly falling for SFI conversions, then steady.
    assert!(
        steps[0] < before && steps[1] < steps[0] && steps[2] < steps[1] && steps[3] < steps[2],
        "{before} {steps:?}"
    );
    assert_eq!(steps[3], steps[4]);
    // Each step a quarter of the way.
    let quarter = f64::from(before - after) / 4.0;
    assert!(
        (f64::from(before - steps[0]) - quarter).abs() <= 1.0,
        "{before} {steps:?}"
    );
}

#[test]
fn a_burst_read_sees_one_conversion() {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(AFE1, 0x3F));
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(600);
    // Start a burst just before the conversion at 1500 µs, change every
    // electrode and finish the burst after it: every byte is from the
    // older conversion.
    bus.advance_us(890);
    let before = bus.burst();
    assert!(bus.chip.bus_start(ADDRESS, false) && bus.chip.bus_write(DATA0) && bus.chip.bus_start(ADDRESS, true));
    let mut bytes = Vec::new();
    for e in 0..12 {
        bus.chip.set_capacitance_pf(e, 300.0);
    }
    for _ in 0..24 {
        bus.now_us += 1;
        bus.chip.advance_to(bus.now_us);
        bytes.push(bus.chip.bus_read());
    }
    bus.chip.bus_stop();
    assert!(bus.now_us > 1500);
    let read: Vec<u16> = (0..12)
        .map(|e| u16::from(bytes[2 * e]) | (u16::from(bytes[2 * e + 1]) << 8))
        .collect();
    assert_eq!(read, before);
    // After the STOP the new conversion is there.
    assert_ne!(bus.burst(), before);
}

#[test]
fn conversion_jitter_moves_each_conversion_late_within_the_bound() {
    let b = ChipBehaviour::default()
        .with_clock_error_ppm(0.0)
        .with_phase_us(300.0)
        .with_conversion_jitter_us(40.0);
    let mut bus = Bus::new(150.0, b);
    bus.configure(0x00);
    bus.advance_us(1_700);
    assert!(bus.write1(ECR, 0x4C));
    let seen = conversion_instants(&mut bus, 200_000);
    assert!(seen.len() >= 195, "{} conversions", seen.len());
    // Conversion k's place on the grid is 3300 + 1000 k (as without
    // jitter); each comes 0 to 40 µs after it, and not all at one offset.
    let offsets: Vec<f64> = seen
        .iter()
        .enumerate()
        .map(|(k, t)| t - (3300.0 + 1000.0 * k as f64))
        .collect();
    assert!(offsets.iter().all(|&o| (0.0..=40.0).contains(&o)), "{offsets:?}");
    let spread = offsets.iter().cloned().fold(f64::MIN, f64::max) - offsets.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 30.0, "offsets spread only {spread} µs");
}
