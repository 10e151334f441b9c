//! Register access rules of the data-sheet MPR121 model: configuration
//! writable in stop mode only (ECR, GPIO, OVCF clear and soft reset
//! exempt), read-only status and data, pointer auto-increment and its wrap.

mod model_bus;

use model_bus::*;

fn running_bus() -> Bus {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(2_000);
    assert!(bus.chip.is_running());
    bus
}

#[test]
fn configuration_writes_in_run_mode_are_ignored() {
    let mut bus = running_bus();
    let cases: [(u8, u8); 8] = [
        (AFE1, 0x3F),
        (AFE2, 0x00),
        (0x2B, 7),    // MHDR
        (0x41, 40),   // touch threshold 0
        (0x5B, 0x11), // debounce
        (CDC0, 20),
        (CDT0, 0x33),
        (ACCR0, 0x0B),
    ];
    for (r, v) in cases {
        let before = bus.read1(r);
        assert!(bus.write1(r, v), "the chip still acknowledges");
        assert_eq!(bus.read1(r), before, "register {r:#04x} changed in run mode");
        assert!(bus.chip.ignored_writes.contains(&(r, v)));
    }
    // Baseline registers too.
    let b = bus.read1(BASELINE0);
    assert!(bus.write1(BASELINE0, b.wrapping_add(9)));
    assert_eq!(bus.read1(BASELINE0), b);
}

#[test]
fn the_same_writes_land_in_stop_mode() {
    let mut bus = running_bus();
    assert!(bus.write1(ECR, 0x00));
    for (r, v) in [
        (AFE1, 0x3Fu8),
        (0x2B, 7),
        (0x41, 40),
        (0x5B, 0x11),
        (CDC0, 20),
        (CDT0, 0x33),
        (ACCR0, 0x0B),
        (BASELINE0, 99),
    ] {
        assert!(bus.write1(r, v));
        assert_eq!(bus.read1(r), v, "register {r:#04x}");
    }
}

#[test]
fn ecr_and_gpio_are_writable_in_run_mode() {
    let mut bus = running_bus();
    // ECR run → run (tracking off).
    assert!(bus.write1(ECR, 0x4C));
    assert_eq!(bus.read1(ECR), 0x4C);
    // GPIO: enable, direction, set / clear / toggle act on the data register.
    assert!(bus.write1(0x77, 0xF0));
    assert_eq!(bus.read1(0x77), 0xF0);
    assert!(bus.write1(0x76, 0xF0));
    assert!(bus.write1(0x78, 0x30));
    assert_eq!(bus.read1(0x75), 0x30);
    assert!(bus.write1(0x7A, 0x50));
    assert_eq!(bus.read1(0x75), 0x60);
    assert!(bus.write1(0x79, 0x20));
    assert_eq!(bus.read1(0x75), 0x40);
    // ECR to stop works, and stops conversions.
    assert!(bus.write1(ECR, 0x00));
    assert!(!bus.chip.is_running());
}

#[test]
fn status_and_data_registers_are_read_only() {
    let mut bus = running_bus();
    assert!(bus.write1(ECR, 0x00));
    let data = bus.read(0x00, 0x1E).unwrap();
    for r in 0x00u8..0x1E {
        assert!(bus.write1(r, 0x5A));
    }
    assert_eq!(bus.read(0x00, 0x1E).unwrap(), data);
}

#[test]
fn reads_wrap_from_0x2a_to_0x00_and_from_0x7f_to_0x2b() {
    let mut bus = running_bus();
    assert!(bus.write1(ECR, 0x00));
    // Mark the first configuration registers.
    assert!(bus.write(0x2B, &[0x11, 0x22, 0x33]));
    // Data block: 0x29, 0x2A, then 0x00, 0x01, …
    let all = bus.read(0x00, 0x2B).unwrap();
    let wrapped = bus.read(0x29, 5).unwrap();
    assert_eq!(wrapped, vec![all[0x29], all[0x2A], all[0x00], all[0x01], all[0x02]]);
    // A read of the whole data block twice over.
    let twice = bus.read(0x00, 2 * 0x2B).unwrap();
    assert_eq!(twice[..0x2B], twice[0x2B..]);
    // Configuration block: 0x7E, 0x7F, then 0x2B, 0x2C, 0x2D.
    let wrapped = bus.read(0x7E, 5).unwrap();
    assert_eq!(wrapped, vec![LSL_3V3, TL_3V3, 0x11, 0x22, 0x33]);
}

#[test]
fn burst_writes_auto_increment_and_wrap_at_0x7f() {
    let mut bus = Bus::exact(150.0);
    assert!(bus.write(0x41, &[10, 5, 11, 6, 12, 7]));
    assert_eq!(bus.read(0x41, 6).unwrap(), vec![10, 5, 11, 6, 12, 7]);
    assert!(bus.write(0x7E, &[1, 2, 3, 4]));
    assert_eq!(bus.read1(0x7E), 1);
    assert_eq!(bus.read1(0x7F), 2);
    assert_eq!(bus.read1(0x2B), 3);
    assert_eq!(bus.read1(0x2C), 4);
}

#[test]
fn a_pointer_only_write_sets_the_read_address() {
    let mut bus = Bus::exact(150.0);
    // Write with the command byte only, STOP, then a plain read (data
    // sheet "Write format with command byte only").
    assert!(bus.chip.bus_start(ADDRESS, false) && bus.chip.bus_write(AFE2));
    bus.chip.bus_stop();
    assert!(bus.chip.bus_start(ADDRESS, true));
    assert_eq!(bus.chip.bus_read(), 0x24);
    assert_eq!(bus.chip.bus_read(), 0x00, "ECR follows AFE2");
    bus.chip.bus_stop();
    assert_eq!(bus.chip.accepted_writes, vec![]);
}

#[test]
fn other_addresses_are_not_acknowledged() {
    let mut bus = Bus::exact(150.0);
    for a in [0x5A, 0x5B, 0x5D, 0x00, 0x7F] {
        assert!(!bus.chip.bus_start(a, false), "address {a:#04x}");
        bus.chip.bus_stop();
    }
    assert_eq!(bus.chip.transactions, 0);
}
