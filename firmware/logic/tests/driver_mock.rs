//! The driver against recorded bus transactions (embedded-hal-mock).
use embedded_hal::i2c::ErrorKind;
use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use mocas_firmware::mpr121::{registers as reg, Config, Error, Mpr121, TOUCH_BOARD_ADDRESS as A};

fn expected_config_writes(config: &Config) -> Vec<Transaction> {
    let mut t = vec![Transaction::write(A, vec![reg::ECR, 0])];
    config
        .for_each_write(|r, v| {
            t.push(Transaction::write(A, vec![r, v]));
            Ok::<(), ()>(())
        })
        .unwrap();
    t.push(Transaction::write_read(
        A,
        vec![reg::AFE1],
        vec![config.afe1(), config.afe2(), config.ecr_run()],
    ));
    t
}

#[test]
fn soft_reset_checks_power_on_values() {
    let expectations = [
        Transaction::write(A, vec![0x80, 0x63]),
        Transaction::write_read(A, vec![0x5C], vec![0x10, 0x24]),
    ];
    let mut bus = Mock::new(&expectations);
    Mpr121::new(&mut bus, A).soft_reset().unwrap();
    bus.done();
}

#[test]
fn soft_reset_refuses_wrong_power_on_values() {
    let expectations = [
        Transaction::write(A, vec![0x80, 0x63]),
        Transaction::write_read(A, vec![0x5C], vec![0x10, 0x00]),
    ];
    let mut bus = Mock::new(&expectations);
    let err = Mpr121::new(&mut bus, A).soft_reset().unwrap_err();
    assert_eq!(err, Error::NotReset { afe1: 0x10, afe2: 0x00 });
    bus.done();
}

#[test]
fn configuration_is_written_in_stop_mode_with_ecr_last() {
    let config = Config::default();
    let expectations = expected_config_writes(&config);
    // The sequence itself: stop first, ECR with CL = 01 (tracking off) last.
    assert_eq!(expectations.len(), 1 + 22 + 24 + 1 + 2 + 3 + 1 + 1 + 1);
    let mut bus = Mock::new(&expectations);
    Mpr121::new(&mut bus, A).configure(&config).unwrap();
    bus.done();

    let mut writes = Vec::new();
    config
        .for_each_write(|r, v| {
            writes.push((r, v));
            Ok::<(), ()>(())
        })
        .unwrap();
    assert_eq!(writes.last(), Some(&(reg::ECR, 0b0100_1011)), "CL=01, 11 electrodes");
    assert_eq!(writes.iter().filter(|(r, _)| *r == reg::ECR).count(), 1);
    // ESI 1 ms, SFI 4, CDT 0.5 µs; FFI 6, CDC 16 µA.
    assert!(writes.contains(&(reg::AFE2, 0b0010_0000)));
    assert!(writes.contains(&(reg::AFE1, 0b00_010000)));
    // Auto-configuration limits for 3.3 V (AN3944): USL 201, TL 180, LSL 130.
    assert!(writes.contains(&(reg::USL, 201)));
    assert!(writes.contains(&(reg::TL, 180)));
    assert!(writes.contains(&(reg::LSL, 130)));
    // ACE + ARE, BVA = 01 to match CL, retry 2, FFI 6.
    assert!(writes.contains(&(reg::ACCR0, 0b0001_0111)));
}

#[test]
fn fixed_charge_configuration_writes_cdc_and_cdt() {
    let mut config = Config {
        auto_config: None,
        ..Config::default()
    };
    config.electrode_current_ua[0] = 42;
    config.electrode_charge_time[0] = 4;
    config.electrode_charge_time[1] = 5;
    let mut writes = Vec::new();
    config
        .for_each_write(|r, v| {
            writes.push((r, v));
            Ok::<(), ()>(())
        })
        .unwrap();
    assert!(writes.contains(&(reg::CDC0, 42)));
    assert!(writes.contains(&(reg::CDT0, 0x54)));
    assert!(writes.contains(&(reg::ACCR0, 0)));
    assert!(!writes.iter().any(|(r, _)| *r == reg::USL));
}

#[test]
fn a_failed_read_back_is_a_verify_error() {
    let config = Config::default();
    let mut expectations = expected_config_writes(&config);
    let last = expectations.len() - 1;
    expectations[last] = Transaction::write_read(A, vec![reg::AFE1], vec![config.afe1(), config.afe2(), 0x00]);
    let mut bus = Mock::new(&expectations);
    let err = Mpr121::new(&mut bus, A).configure(&config).unwrap_err();
    assert_eq!(
        err,
        Error::Verify {
            register: reg::ECR,
            expected: config.ecr_run(),
            found: 0
        }
    );
    bus.done();
}

#[test]
fn one_burst_read_gets_status_and_all_electrodes() {
    let mut response = vec![0x21, 0x80 | 0x04, 0x00, 0x00];
    for e in 0..11u16 {
        let v = 700 + e;
        response.extend_from_slice(&v.to_le_bytes());
    }
    let expectations = [Transaction::write_read(A, vec![0x00], response)];
    let mut bus = Mock::new(&expectations);
    let reading = Mpr121::new(&mut bus, A).read(11).unwrap();
    bus.done();
    assert!(reading.over_current);
    assert_eq!(reading.touch, 0x0421);
    for e in 0..11 {
        assert_eq!(reading.filtered[e], 700 + e as u16);
    }
    assert_eq!(reading.filtered[11], 0);
}

#[test]
fn bus_errors_are_kept() {
    let expectations = [Transaction::write_read(A, vec![0x00], vec![0; 26]).with_error(ErrorKind::ArbitrationLoss)];
    let mut bus = Mock::new(&expectations);
    let err = Mpr121::new(&mut bus, A).read(11).unwrap_err();
    assert_eq!(err, Error::Bus(ErrorKind::ArbitrationLoss));
    bus.done();
}

#[test]
fn invalid_configurations_are_refused_before_any_write() {
    let mut bus = Mock::new(&[]);
    let mut chip = Mpr121::new(&mut bus, A);
    for bad in [
        Config {
            electrodes: 0,
            ..Config::default()
        },
        Config {
            electrodes: 13,
            ..Config::default()
        },
        Config {
            charge_current_ua: 64,
            ..Config::default()
        },
    ] {
        assert!(matches!(chip.configure(&bad), Err(Error::Config(_))));
    }
    bus.done();
}

#[test]
fn an_all_zero_burst_is_a_stuck_bus() {
    let expectations = [Transaction::write_read(A, vec![0x00], vec![0; 26])];
    let mut bus = Mock::new(&expectations);
    let err = Mpr121::new(&mut bus, A).read(11).unwrap_err();
    assert_eq!(err, Error::StuckLow);
    bus.done();
}

/// The 22 data bytes of a burst (no status) of 11 electrodes at `values`.
fn burst_of(values: [u16; 11]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn readings_that_differ_are_never_taken_for_a_repeat() {
    use mocas_firmware::mpr121::driver::parse_burst;
    use mocas_firmware::mpr121::RawReading;
    // Two readings that a 16-bit rotate-and-XOR digest cannot tell apart:
    // bit 0 of electrode 9 and bit 3 of electrode 10 land on the same
    // digest bit. To the phase lock a repeat means "no conversion since
    // the last read"; these two are different conversions.
    let a = [500u16; 11];
    let mut b = a;
    b[9] ^= 1;
    b[10] ^= 8;
    let mut reading = RawReading::default();
    parse_burst::<ErrorKind>(&burst_of(a), 11, false, &mut reading).unwrap();
    parse_burst::<ErrorKind>(&burst_of(b), 11, false, &mut reading).unwrap();
    assert!(!reading.repeat, "different data reads as a repeat");
    // The same data again is a repeat, and a change in any one electrode
    // is not.
    parse_burst::<ErrorKind>(&burst_of(b), 11, false, &mut reading).unwrap();
    assert!(reading.repeat);
    for e in 0..11 {
        let mut c = b;
        c[e] ^= 1 << (e % 10);
        parse_burst::<ErrorKind>(&burst_of(b), 11, false, &mut reading).unwrap();
        parse_burst::<ErrorKind>(&burst_of(c), 11, false, &mut reading).unwrap();
        assert!(!reading.repeat, "electrode {e} changed");
    }
}
