//! Baseline and touch status of the data-sheet MPR121 model: ECR's CL field
//! (data sheet ECR description), the baseline filter (AN3891), thresholds
//! and debounce.

mod model_bus;

use model_bus::*;

/// 1 ms ESI, 63 µA, 0.5 µs charge on every electrode: about 65 counts at
/// 150 pF, big enough steps to see.
fn bus_with_cl() -> Bus {
    let mut bus = Bus::exact(150.0);
    bus.configure(0x00);
    assert!(bus.write1(AFE1, 0x3F));
    bus
}

fn start(bus: &mut Bus, cl: u8) {
    assert!(bus.write1(ECR, (cl << 6) | 0x0C));
}

#[test]
fn cl_11_loads_all_ten_bits_and_cl_10_the_five_high_bits() {
    for (cl, mask) in [(0b11u8, 0x3FFu16), (0b10, 0x3E0)] {
        let mut bus = bus_with_cl();
        assert!(bus.write1(AFE1, 0x3F));
        assert!(bus.write1(AFE2, 0xA0)); // 8 µs: about 1040 → clipped; use 4 µs
        assert!(bus.write1(AFE2, 0x80));
        start(&mut bus, cl);
        bus.advance_us(500);
        let d = bus.data(0);
        assert!(d > 100, "{d}");
        assert_eq!(
            u16::from(bus.read1(BASELINE0)) << 2,
            (d & mask) & !0x3,
            "CL {cl:02b}, data {d}"
        );
    }
}

#[test]
fn cl_01_never_moves_the_baseline() {
    let mut bus = bus_with_cl();
    // Fast tracking settings, which CL = 01 must override.
    assert!(bus.write(0x2B, &[63, 63, 0, 0, 63, 63, 0, 0, 63, 0, 0]));
    assert!(bus.write1(BASELINE0, 40));
    start(&mut bus, 0b01);
    assert!(!bus.chip.baseline_tracking());
    bus.advance_us(50_000);
    bus.chip.set_capacitance_pf(0, 120.0);
    bus.advance_us(50_000);
    assert_eq!(bus.read1(BASELINE0), 40);
}

#[test]
fn cl_00_tracks_from_the_baseline_register() {
    let mut bus = bus_with_cl();
    // Rising: MHD 1, NHD 1, NCL 0, FDL 0; falling the same.
    assert!(bus.write(0x2B, &[1, 1, 0, 0, 1, 1, 0, 0]));
    assert!(bus.write1(BASELINE0, 5)); // 20 counts, well below the data
    start(&mut bus, 0b00);
    assert!(bus.chip.baseline_tracking());
    bus.advance_us(500);
    // The first conversion leaves the baseline where it was written.
    assert_eq!(bus.read1(BASELINE0), 5);
    let d = bus.data(0);
    // Then it climbs 2·NHD = 2 counts a conversion.
    bus.advance_us(5_000);
    let b = u16::from(bus.read1(BASELINE0)) << 2;
    assert!((28..=32).contains(&b), "baseline {b} after 5 steps from 20 toward {d}");
    bus.advance_us(100_000);
    assert_eq!(u16::from(bus.read1(BASELINE0)), d >> 2, "caught up");
}

#[test]
fn tracking_follows_a_held_push_slowly() {
    let mut bus = bus_with_cl();
    // Rising / falling: MHD 1 (±2 counts pass), NHD 1, NCL 10, FDL 2.
    assert!(bus.write(0x2B, &[1, 1, 10, 2, 1, 1, 10, 2]));
    // Thresholds out of reach, so the electrode never counts as touched.
    assert!(bus.write(0x41, &[255, 255]));
    start(&mut bus, 0b11);
    bus.advance_us(10_000);
    let b0 = u16::from(bus.read1(BASELINE0)) << 2;
    // A push of ~40 % more capacitance: data drops by far more than 2·MHD.
    bus.chip.set_capacitance_pf(0, 210.0);
    bus.advance_us(20_000);
    let d = bus.data(0);
    let b1 = u16::from(bus.read1(BASELINE0)) << 2;
    assert!(b0 - d > 10, "a real push: {b0} → {d}");
    assert!(b1 + 8 >= b0, "20 ms of push moves the baseline little: {b0} → {b1}");
    // Held for long, the baseline follows it down (the chip "eats" it).
    bus.advance_us(2_000_000);
    let b2 = u16::from(bus.read1(BASELINE0)) << 2;
    assert!(b2 <= d + 4, "baseline {b2}, data {d}");
}

#[test]
fn a_touched_electrode_uses_the_touched_filter() {
    let mut bus = bus_with_cl();
    // Falling filter very slow (NCL 255, FDL 255: one step in 65 000
    // samples); touched filter fast (NHDT 1, NCLT 0, FDLT 0).
    assert!(bus.write(0x2B, &[1, 1, 0, 0, 1, 1, 255, 255, 1, 0, 0]));
    assert!(bus.write(0x41, &[4, 2]));
    start(&mut bus, 0b11);
    bus.advance_us(10_000);
    let b0 = u16::from(bus.read1(BASELINE0)) << 2;
    bus.chip.set_capacitance_pf(0, 210.0);
    bus.advance_us(6_000);
    assert_eq!(bus.read(0x00, 1).unwrap()[0] & 1, 1, "touched");
    bus.advance_us(200_000);
    // Only the touched filter can have moved it this far this fast; it
    // walks down until the electrode reads as released.
    let b1 = u16::from(bus.read1(BASELINE0)) << 2;
    let d = bus.data(0);
    assert!(b0 > d + 10, "{b0} {d}");
    assert!(b1 <= d + 8, "baseline {b0} → {b1}, data {d}");
    assert_eq!(
        bus.read(0x00, 1).unwrap()[0] & 1,
        0,
        "released once the baseline came down"
    );
}

#[test]
fn touch_status_follows_thresholds_with_debounce() {
    let mut bus = bus_with_cl();
    // Thresholds electrode 5: touch 8, release 4; debounce DT = 2, DR = 1.
    assert!(bus.write(0x41 + 10, &[8, 4]));
    assert!(bus.write1(0x5B, 0x12));
    start(&mut bus, 0b11);
    bus.advance_us(5_000);
    assert!(bus.write1(ECR, 0x4C)); // freeze the loaded baseline (run → run)
    let status = |bus: &mut Bus| {
        let s = bus.read(0x00, 2).unwrap();
        u16::from(s[0]) | (u16::from(s[1] & 0x0F) << 8)
    };
    assert_eq!(status(&mut bus), 0);
    bus.chip.set_capacitance_pf(5, 200.0); // ~16 counts down
                                           // SFI 4 ramps the data over 4 conversions, then DT = 2 needs three
                                           // detections in a row.
    let mut touched_at = None;
    for ms in 1..=10 {
        bus.advance_us(1000);
        if status(&mut bus) == 1 << 5 && touched_at.is_none() {
            touched_at = Some(ms);
        }
    }
    let t = touched_at.expect("touch detected");
    assert!((3..=6).contains(&t), "touch after {t} ms");
    bus.chip.set_capacitance_pf(5, 150.0);
    bus.advance_us(10_000);
    assert_eq!(status(&mut bus), 0, "released");
}
