//! Auto-configuration of the data-sheet MPR121 model (data sheet 5.11,
//! 5.12, AN3889): it takes time, publishes no data meanwhile, lands each
//! electrode's counts within LSL..USL near TL, and fails visibly (OOR,
//! ACFF, CDC 0) where nothing lands in range.

mod model_bus;

use mocas_firmware::sim::{ChipBehaviour, SimSensor, VirtualMpr121};
use model_bus::*;

/// ACCR0: FFI 00, RETRY 00, BVA 10, ARE 0, ACE 1.
const ACE_ONLY: u8 = 0x09;

fn cdc(bus: &mut Bus, e: u8) -> u8 {
    bus.read1(CDC0 + e)
}

fn cdt(bus: &mut Bus, e: u8) -> u8 {
    (bus.read1(CDT0 + e / 2) >> (4 * (e % 2))) & 0x07
}

fn oor(bus: &mut Bus) -> (u16, u8) {
    let b = bus.read(OOR_L, 2).unwrap();
    (u16::from(b[0]) | (u16::from(b[1] & 0x1F) << 8), b[1] & 0xC0)
}

fn autoconfigured(pf: f64, autoconfig_us: f64, first_us: f64) -> Bus {
    let b = ChipBehaviour::default()
        .with_autoconfig_us(autoconfig_us)
        .with_first_conversion_us(first_us);
    let mut bus = Bus::new(pf, b);
    bus.configure(ACE_ONLY);
    bus
}

#[test]
fn autoconfig_completes_after_the_configured_time_with_no_data_meanwhile() {
    for autoconfig_us in [0u64, 2_000, 5_000, 20_000] {
        let first_us = 300;
        let mut bus = autoconfigured(150.0, autoconfig_us as f64, first_us as f64);
        assert!(bus.write1(ECR, 0x8C));
        let done = autoconfig_us + first_us;
        while bus.now_us + 100 < done {
            bus.advance_us(100);
            assert_eq!(
                bus.burst(),
                [0; 12],
                "autoconfig {autoconfig_us} µs: data at {} µs",
                bus.now_us
            );
            if bus.now_us < autoconfig_us {
                assert!(bus.chip.is_auto_configuring());
                assert_eq!(cdc(&mut bus, 0), 0, "CDC before completion");
            }
        }
        bus.advance_us(done - bus.now_us);
        assert!(!bus.chip.is_auto_configuring());
        assert_eq!(bus.chip.conversions, 1, "autoconfig {autoconfig_us} µs");
        assert!(bus.burst().iter().all(|&d| d > 0));
    }
}

#[test]
fn autoconfig_lands_counts_between_lsl_and_usl_near_tl() {
    // From a small to a large electrode (at 3.3 V the largest that can
    // reach LSL is 1024 · 63 µA · 32 µs / (524 · 3.3 V) ≈ 1190 pF).
    for pf in [20.0, 60.0, 144.0, 300.0, 800.0, 1150.0] {
        let mut bus = autoconfigured(pf, 3000.0, 500.0);
        assert!(bus.write1(ECR, 0x8C));
        bus.advance_us(3_500 + 10_000);
        let (oor_bits, flags) = oor(&mut bus);
        assert_eq!((oor_bits, flags), (0, 0), "{pf} pF: OOR/ACFF");
        for e in 0..12 {
            let d = bus.data(e);
            let lsl = u16::from(LSL_3V3) * 4;
            let usl = u16::from(USL_3V3) * 4;
            assert!(
                (lsl..=usl).contains(&d),
                "{pf} pF, electrode {e}: {d} outside {lsl}..{usl}"
            );
            // Near TL: within a CDC step of the target.
            let tl = f64::from(TL_3V3) * 4.0;
            let c = cdc(&mut bus, e);
            assert!(c > 0 && cdt(&mut bus, e) > 0, "{pf} pF: CDC/CDT set");
            let step = f64::from(d) / f64::from(c);
            let full_charge = c == 63 && cdt(&mut bus, e) == 7;
            assert!(
                full_charge || (f64::from(d) - tl).abs() <= step.max(8.0),
                "{pf} pF: {d} far from TL {tl} (CDC {c})"
            );
            // And what the chip reports for its charge matches the data sheet
            // physics: counts = 1024 · I · T / (C · VDD).
            let (i, t) = bus.chip.charge(e as usize);
            let ideal = VirtualMpr121::ideal_counts(i, t, pf);
            assert!((ideal - f64::from(d)).abs() <= 1.0, "{pf} pF: {d} vs {ideal}");
        }
    }
}

#[test]
fn bva_10_loads_the_baseline_with_the_autoconfigured_reading() {
    let mut bus = autoconfigured(150.0, 2000.0, 500.0);
    assert!(bus.write1(ECR, 0x8C)); // CL = 10 as well
    bus.advance_us(2_000);
    // Autoconfig done, no conversion yet: baseline = reading with the lower
    // 3 bits of the register cleared.
    let (i, t) = bus.chip.charge(0);
    let reading = VirtualMpr121::ideal_counts(i, t, 150.0).round() as u16;
    assert_eq!(bus.read1(BASELINE0), ((reading & 0x3E0) >> 2) as u8);
    assert_eq!(bus.data(0), 0);
}

#[test]
fn a_failing_electrode_sets_oor_and_acff_and_keeps_cdc_zero() {
    let b = ChipBehaviour::default()
        .with_autoconfig_us(2000.0)
        .with_first_conversion_us(500.0)
        .with_autoconfig_failure(3)
        .with_autoconfig_failure(10);
    let mut bus = Bus::new(150.0, b);
    bus.configure(ACE_ONLY);
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(1_000);
    assert_eq!(oor(&mut bus), (0, 0), "no flags before completion");
    bus.advance_us(5_000);
    let (bits, flags) = oor(&mut bus);
    assert_eq!(bits, (1 << 3) | (1 << 10));
    assert_eq!(flags, 0x80, "ACFF set, ARFF clear (no ARE)");
    for e in 0..12u8 {
        let failed = e == 3 || e == 10;
        assert_eq!(cdc(&mut bus, e) == 0, failed, "electrode {e} CDC");
        assert_eq!(cdt(&mut bus, e) == 0, failed, "electrode {e} CDT");
    }
    // A failed electrode runs on the global charge (16 µA, 0.5 µs): counts
    // far below LSL.
    assert!(bus.data(3) < u16::from(LSL_3V3) * 4);
    assert!(bus.data(4) >= u16::from(LSL_3V3) * 4);
}

#[test]
fn a_capacitance_out_of_reach_fails_naturally() {
    // 5 nF: even 63 µA for 32 µs gives 125 counts, below LSL (524).
    let mut bus = autoconfigured(150.0, 2000.0, 500.0);
    bus.chip.set_capacitance_pf(7, 5000.0);
    // An open electrode: 0.05 pF saturates every charge but the smallest.
    bus.chip.set_capacitance_pf(8, 0.05);
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(4_000);
    let (bits, flags) = oor(&mut bus);
    assert_eq!(bits, (1 << 7) | (1 << 8));
    assert_eq!(flags, 0x80);
    assert_eq!(cdc(&mut bus, 7), 0);
    assert_eq!(cdc(&mut bus, 8), 0);
    assert_ne!(cdc(&mut bus, 6), 0);
}

#[test]
fn retries_lengthen_a_failing_autoconfig() {
    // RETRY = 10: four retries before OOR is set, five tries in all.
    let b = ChipBehaviour::default()
        .with_autoconfig_us(1000.0)
        .with_first_conversion_us(100.0)
        .with_autoconfig_failure(0);
    let mut bus = Bus::new(150.0, b);
    bus.configure(0x29);
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(4_900);
    assert!(bus.chip.is_auto_configuring());
    bus.advance_us(200);
    assert!(!bus.chip.is_auto_configuring());
    assert_eq!(oor(&mut bus).0, 1);
}

#[test]
fn autoconfig_runs_again_at_every_stop_to_run_transition() {
    let mut bus = autoconfigured(150.0, 2000.0, 500.0);
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(10_000);
    let first = cdc(&mut bus, 0);
    assert_eq!(bus.chip.autoconfigs, 1);
    // The electrode grows (more cable): stop, start again.
    assert!(bus.write1(ECR, 0x00));
    for e in 0..12 {
        bus.chip.set_capacitance_pf(e, 300.0);
    }
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(1_000);
    assert!(bus.chip.is_auto_configuring());
    assert_eq!(cdc(&mut bus, 0), first, "CDC holds its old value during the search");
    bus.advance_us(5_000);
    assert_eq!(bus.chip.autoconfigs, 2);
    assert!(cdc(&mut bus, 0) > first || cdt(&mut bus, 0) > 0);
    let d = bus.data(0);
    assert!((u16::from(LSL_3V3) * 4..=u16::from(USL_3V3) * 4).contains(&d), "{d}");
}

#[test]
fn without_ace_configured_charges_that_overflow_just_clip() {
    // 63 µA for 32 µs on 150 pF is far above full scale: data clips at 1023
    // and, with no auto-configuration, no flag says so (data sheet 5.12:
    // the range is checked after auto-(re)configuration only).
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(AFE1, 0x3F));
    assert!(bus.write1(AFE2, 0xE0));
    assert!(bus.write1(ECR, 0x4C));
    bus.advance_us(10_000);
    assert_eq!(bus.burst(), [1023; 12]);
    assert_eq!(oor(&mut bus), (0, 0));
}

#[test]
fn are_reconfigures_an_electrode_that_leaves_the_range() {
    // ACCR0: BVA 10, ARE 1, ACE 1.
    let mut bus = autoconfigured(150.0, 2000.0, 500.0);
    assert!(bus.write1(ACCR0, 0x0B));
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(10_000);
    let before = (cdc(&mut bus, 2), cdt(&mut bus, 2));
    // Electrode 2's capacitance doubles: its data falls below LSL, and ARE
    // finds it a new charge.
    bus.chip.set_capacitance_pf(2, 300.0);
    bus.advance_us(10_000);
    assert_ne!((cdc(&mut bus, 2), cdt(&mut bus, 2)), before);
    let d = bus.data(2);
    assert!((u16::from(LSL_3V3) * 4..=u16::from(USL_3V3) * 4).contains(&d), "{d}");
    assert_eq!(oor(&mut bus), (0, 0));
    // Out of reach: ARE fails, OOR and ARFF set.
    bus.chip.set_capacitance_pf(5, 5000.0);
    bus.advance_us(10_000);
    let (bits, flags) = oor(&mut bus);
    assert_eq!(bits, 1 << 5);
    assert_eq!(flags & 0x40, 0x40, "ARFF");
    // Back in reach: OOR and ARFF clear again.
    bus.chip.set_capacitance_pf(5, 150.0);
    bus.advance_us(10_000);
    assert_eq!(oor(&mut bus), (0, 0));
}

#[test]
fn scts_keeps_the_charge_time() {
    let mut bus = autoconfigured(150.0, 2000.0, 500.0);
    assert!(bus.write1(ACCR1, 0x80));
    assert!(bus.write1(AFE2, 0xA0)); // global CDT 8 µs (code 5), ESI 1 ms
    assert!(bus.write1(ECR, 0x8C));
    bus.advance_us(10_000);
    for e in 0..12 {
        assert_eq!(cdt(&mut bus, e), 0, "CDTx untouched");
        assert_ne!(cdc(&mut bus, e), 0);
        assert_eq!(bus.chip.charge(e as usize).1, 8.0);
    }
}

#[test]
fn the_foam_sensor_predicts_deltas_from_the_autoconfigured_charge() {
    let b = ChipBehaviour::default()
        .with_autoconfig_us(2000.0)
        .with_first_conversion_us(500.0);
    let mut sensor = SimSensor::with_behaviour(0.0, 9, b);
    use embedded_hal::i2c::I2c;
    sensor.write(0x5C, &[0x5D, 0x20]).unwrap();
    sensor
        .write(0x5C, &[0x7B, ACE_ONLY, 0x00, USL_3V3, LSL_3V3, TL_3V3])
        .unwrap();
    sensor.write(0x5C, &[0x5E, 0x8C]).unwrap();
    sensor.advance_to(20_000);
    let read = |s: &mut SimSensor| {
        let mut b = [0u8; 2];
        s.write_read(0x5C, &[0x04 + 2 * 6], &mut b).unwrap();
        f64::from(u16::from(b[0]) | (u16::from(b[1]) << 8))
    };
    let rest = read(&mut sensor);
    sensor.set_force(6, 50.0);
    sensor.advance_to(40_000);
    let pushed = read(&mut sensor);
    let predicted = sensor.predicted_delta(6, 50.0);
    assert!(predicted > 10.0);
    assert!(
        (rest - pushed - predicted).abs() <= 1.5,
        "{rest} - {pushed} vs {predicted}"
    );
}
