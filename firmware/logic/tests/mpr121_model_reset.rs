//! Power-on and soft reset of the data-sheet MPR121 model: registers at
//! their reset values, stop mode, and zero data until the first conversion.

mod model_bus;

use embedded_hal::i2c::I2c;
use mocas_firmware::sim::{BusFaultMode, ChipBehaviour, SimSensor};
use model_bus::*;

/// Data sheet Table 1: after reset AFE1 = 0x10, AFE2 = 0x24, every other
/// register 0.
fn assert_reset_values(bus: &mut Bus) {
    let all = bus.read(0x00, 0x2B).unwrap();
    assert!(all.iter().all(|&b| b == 0), "data block after reset: {all:02x?}");
    let config = bus.read(0x2B, 0x80 - 0x2B).unwrap();
    for (i, &v) in config.iter().enumerate() {
        let r = 0x2B + i;
        let expected = match r {
            0x5C => 0x10,
            0x5D => 0x24,
            _ => 0x00,
        };
        assert_eq!(v, expected, "register {r:#04x}");
    }
    assert_eq!(bus.chip.running_electrodes(), 0, "stop mode");
    assert!(!bus.chip.is_running());
}

#[test]
fn power_on_values_match_the_data_sheet() {
    let mut bus = Bus::exact(150.0);
    assert_reset_values(&mut bus);
    // Nothing converts in stop mode, however long we wait.
    bus.advance_us(100_000);
    assert_eq!(bus.chip.conversions, 0);
    assert_eq!(bus.burst(), [0; 12]);
}

#[test]
fn filtered_data_and_baseline_read_zero_until_the_first_conversion() {
    let mut bus = Bus::new(
        150.0,
        ChipBehaviour::default()
            .with_clock_error_ppm(0.0)
            .with_first_conversion_us(1500.0),
    );
    bus.configure(0x00);
    // CL = 11 (baseline loaded with the first data), 12 electrodes.
    assert!(bus.write1(ECR, 0xCC));
    for _ in 0..14 {
        bus.advance_us(100);
        assert_eq!(bus.burst(), [0; 12], "at {} µs", bus.now_us);
        assert_eq!(bus.read(BASELINE0, 12).unwrap(), vec![0; 12]);
    }
    bus.advance_us(100); // 1.5 ms: the first conversion
    let data = bus.burst();
    assert!(data.iter().all(|&d| d > 0), "{data:?}");
    // CL = 11: baseline = the first data's upper 8 bits.
    let baseline = bus.read(BASELINE0, 12).unwrap();
    for e in 0..12 {
        assert_eq!(baseline[e], (data[e] >> 2) as u8);
    }
}

#[test]
fn soft_reset_returns_every_register_to_its_reset_value() {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x0B);
    assert!(bus.write(0x2B, &[1, 2, 3, 4, 5, 6, 7, 8]));
    assert!(bus.write1(AFE1, 0x3F));
    assert!(bus.write1(0x41, 12));
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(30_000);
    assert!(bus.chip.conversions > 0);
    assert_ne!(bus.data(0), 0);
    assert_ne!(bus.read1(CDC0), 0, "auto-configured");

    bus.soft_reset();
    assert_reset_values(&mut bus);
    // Still stopped afterwards: no conversion ever comes.
    let conversions = bus.chip.conversions;
    bus.advance_us(50_000);
    assert_eq!(bus.chip.conversions, conversions);
    assert_eq!(bus.burst(), [0; 12]);
}

#[test]
fn soft_reset_needs_0x63() {
    let mut bus = Bus::exact(150.0);
    assert!(bus.write1(AFE1, 0x22));
    assert!(bus.write1(0x80, 0x62));
    assert_eq!(bus.read1(AFE1), 0x22, "0x62 is not a reset");
    assert!(bus.chip.ignored_writes.contains(&(0x80, 0x62)));
    bus.soft_reset();
    assert_eq!(bus.read1(AFE1), 0x10);
}

#[test]
fn soft_reset_works_in_run_mode_and_stops_the_electrodes() {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(5_000);
    assert!(bus.chip.is_running());
    bus.soft_reset();
    assert!(!bus.chip.is_running());
    assert_eq!(bus.read1(ECR), 0);
    assert_eq!(bus.burst(), [0; 12]);
}

#[test]
fn a_chip_that_was_gone_comes_back_at_power_on_values() {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(5_000);
    bus.chip.set_fault(BusFaultMode::Gone);
    assert!(bus.read(0x00, 1).is_none(), "a gone chip does not acknowledge");
    bus.advance_us(5_000);
    bus.chip.set_fault(BusFaultMode::None);
    assert_reset_values(&mut bus);
}

#[test]
fn the_embedded_hal_interface_sees_the_same_reset_state() {
    let mut sensor = SimSensor::with_behaviour(0.0, 3, ChipBehaviour::default());
    let mut afe = [0u8; 2];
    sensor.write_read(0x5C, &[0x5C], &mut afe).unwrap();
    assert_eq!(afe, [0x10, 0x24]);
    let mut data = [0xAAu8; 24];
    sensor.write_read(0x5C, &[0x04], &mut data).unwrap();
    assert_eq!(data, [0; 24]);
    // Soft reset through embedded-hal after changing AFE1.
    sensor.write(0x5C, &[0x5C, 0x3F]).unwrap();
    sensor.write(0x5C, &[0x80, 0x63]).unwrap();
    sensor.write_read(0x5C, &[0x5C], &mut afe[..1]).unwrap();
    assert_eq!(afe[0], 0x10);
    // Another address is not acknowledged.
    assert!(sensor.write_read(0x5A, &[0x5C], &mut afe).is_err());
}
