//! The driver against the register-level virtual MPR121.
use mocas_firmware::mpr121::{registers as reg, Config, Mpr121, TOUCH_BOARD_ADDRESS};
use mocas_firmware::sim::SimSensor;

fn configured(config: &Config) -> Mpr121<SimSensor> {
    let mut chip = Mpr121::new(SimSensor::new(0.0, 1), TOUCH_BOARD_ADDRESS);
    chip.init(config).unwrap();
    chip
}

#[test]
fn every_configuration_register_lands_in_the_chip() {
    let config = Config::default();
    let mut chip = configured(&config);
    let sensor = chip.bus_mut();
    assert!(
        sensor.chip().ignored_writes.is_empty(),
        "{:?}",
        sensor.chip().ignored_writes
    );
    config
        .for_each_write(|r, v| {
            assert_eq!(sensor.chip().register(r), v, "register {r:#04x}");
            Ok::<(), ()>(())
        })
        .unwrap();
}

#[test]
fn baseline_tracking_is_off_after_init() {
    let mut chip = configured(&Config::default());
    assert!(chip.tracking_off().unwrap());
    assert!(!chip.bus_mut().chip().baseline_tracking());
}

#[test]
fn writes_in_run_mode_are_ignored_by_the_chip() {
    let mut chip = configured(&Config::default());
    chip.write_register(reg::AFE1, 0x3F).unwrap();
    assert_ne!(chip.read_register(reg::AFE1).unwrap(), 0x3F);
    assert_eq!(chip.bus_mut().chip().ignored_writes, vec![(reg::AFE1, 0x3F)]);
    // The driver's own configure goes through stop mode and is accepted.
    let config = Config {
        charge_current_ua: 20,
        ..Config::default()
    };
    chip.configure(&config).unwrap();
    assert_eq!(chip.read_register(reg::AFE1).unwrap(), config.afe1());
}

#[test]
fn auto_configuration_centres_the_data() {
    let mut chip = configured(&Config::default());
    chip.bus_mut().advance_to(10_000);
    let reading = chip.read(11).unwrap();
    // TL = 180 → 720 counts in 10 bits.
    for e in 0..11 {
        assert!(
            (690..=760).contains(&reading.filtered[e]),
            "electrode {e}: {}",
            reading.filtered[e]
        );
    }
    let read_back = chip.read_config().unwrap();
    assert!(read_back.cdc[..11].iter().all(|&c| c > 0), "{:?}", read_back.cdc);
}

/// What the chip's own baseline does during a 30 s push: with tracking on it
/// follows the push (and so would eat a delta computed from it), with our
/// configuration it stays. The push (25 N, about 20 counts at the foam's
/// ≈1.2 N a count, paper Table I) stays below the
/// touch threshold (40): above it the chip's touched-state filter (AN3891,
/// NHDT = 0) holds the baseline, but a light push is the case that matters.
fn chip_baseline_drift(tracking: bool) -> i32 {
    let config = Config {
        baseline_tracking: tracking,
        ..Config::default()
    };
    let mut chip = configured(&config);
    let mut t = 0;
    let mut step = |chip: &mut Mpr121<SimSensor>, ms: u64| {
        t += ms * 1000;
        chip.bus_mut().advance_to(t);
    };
    step(&mut chip, 100);
    let mut before = [0u8; 12];
    chip.read_baselines(&mut before).unwrap();
    chip.bus_mut().set_force(5, 25.0);
    step(&mut chip, 30_000);
    let mut after = [0u8; 12];
    chip.read_baselines(&mut after).unwrap();
    i32::from(before[5]) - i32::from(after[5])
}

#[test]
fn tracking_left_on_would_eat_a_sustained_push() {
    let with_tracking = chip_baseline_drift(true);
    let without = chip_baseline_drift(false);
    // About 20 counts of push = 5 in the 8-bit baseline register.
    assert!(with_tracking >= 3, "tracking on moved the baseline by {with_tracking}");
    assert_eq!(without, 0);
}

#[test]
fn soft_reset_restores_power_on_values() {
    let mut chip = configured(&Config::default());
    chip.soft_reset().unwrap();
    assert_eq!(chip.read_register(reg::ECR).unwrap(), 0);
    assert_eq!(chip.read_register(reg::ACCR0).unwrap(), 0);
}
