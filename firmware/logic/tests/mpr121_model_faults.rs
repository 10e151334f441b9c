//! Over-current and bus faults of the data-sheet MPR121 model.

mod model_bus;

use mocas_firmware::sim::BusFaultMode;
use model_bus::*;

fn running() -> Bus {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(3_000);
    bus
}

#[test]
fn over_current_sets_ovcf_and_stops_the_electrodes_until_cleared() {
    let mut bus = running();
    let data = bus.burst();
    bus.chip.set_over_current(true);
    bus.advance_us(10);
    assert_eq!(bus.read1(0x01) & 0x80, 0x80, "OVCF");
    assert!(!bus.chip.is_running(), "electrodes stopped");
    assert_eq!(bus.read1(ECR), 0);
    let n = bus.chip.conversions;
    bus.advance_us(10_000);
    assert_eq!(bus.chip.conversions, n);
    assert_eq!(bus.burst(), data, "data held");
    // Run mode refused while OVCF is set.
    assert!(bus.write1(ECR, 0x4C));
    assert!(!bus.chip.is_running());
    // Clearing while REXT is still shorted does not hold.
    assert!(bus.write1(0x01, 0x80));
    assert_eq!(bus.read1(0x01) & 0x80, 0x80);
    // Short removed: writing 1 clears OVCF, and the electrodes start again.
    bus.chip.set_over_current(false);
    assert!(bus.write1(0x01, 0x80));
    assert_eq!(bus.read1(0x01) & 0x80, 0);
    assert!(bus.write1(ECR, 0x4C));
    assert!(bus.chip.is_running());
    bus.advance_us(3_000);
    assert!(bus.chip.conversions > n);
}

#[test]
fn writing_zero_to_the_status_register_does_nothing() {
    let mut bus = running();
    bus.chip.set_over_current(true);
    bus.chip.set_over_current(false);
    assert!(bus.write1(0x01, 0x00));
    assert_eq!(bus.read1(0x01) & 0x80, 0x80, "only a 1 clears OVCF");
}

#[test]
fn address_nack_keeps_the_chip_converting() {
    let mut bus = running();
    bus.chip.set_fault(BusFaultMode::AddressNack);
    let n = bus.chip.conversions;
    assert!(bus.read(0x04, 2).is_none());
    assert!(!bus.write1(AFE1, 0x20));
    bus.advance_us(5_000);
    assert!(bus.chip.conversions >= n + 4, "the chip runs on behind the fault");
    bus.chip.set_fault(BusFaultMode::None);
    assert!(bus.chip.is_running());
    assert_ne!(bus.data(0), 0);
}

#[test]
fn data_nack_acknowledges_the_address_only() {
    let mut bus = running();
    bus.chip.set_fault(BusFaultMode::DataNack);
    assert!(bus.chip.bus_start(ADDRESS, false));
    assert!(!bus.chip.bus_write(0x04));
    bus.chip.bus_stop();
    bus.chip.set_fault(BusFaultMode::None);
    assert!(bus.read(0x04, 2).is_some());
}

#[test]
fn a_gone_chip_stops_and_returns_in_stop_mode_with_zero_data() {
    let mut bus = running();
    bus.chip.set_fault(BusFaultMode::Gone);
    let n = bus.chip.conversions;
    bus.advance_us(10_000);
    assert_eq!(bus.chip.conversions, n, "unpowered");
    bus.chip.set_fault(BusFaultMode::None);
    assert!(!bus.chip.is_running());
    assert_eq!(bus.burst(), [0; 12]);
    assert_eq!(bus.read1(AFE2), 0x24);
    // Configured again, it converts again after the first-conversion delay.
    bus.configure(0x00);
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(400);
    assert_eq!(bus.burst(), [0; 12]);
    bus.advance_us(200);
    assert!(bus.burst().iter().all(|&d| d > 0));
}

#[test]
fn sda_stuck_low_answers_nothing() {
    let mut bus = running();
    bus.chip.set_fault(BusFaultMode::SdaStuckLow);
    assert!(!bus.chip.bus_start(ADDRESS, false));
    assert_eq!(bus.chip.bus_read(), 0);
    bus.chip.bus_stop();
    bus.chip.set_fault(BusFaultMode::None);
    assert!(bus.read(0x04, 2).is_some());
}
