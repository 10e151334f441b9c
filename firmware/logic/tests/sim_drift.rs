//! The virtual chip's drift, electrode faults and the foam's creep, read
//! through the driver as the firmware reads them.
use mocas_firmware::mpr121::{Config, Mpr121, TOUCH_BOARD_ADDRESS};
use mocas_firmware::sim::{Creep, DriftModel, ElectrodeDrift, ElectrodeFault, SimSensor};

fn running(noise: f64) -> Mpr121<SimSensor> {
    let mut chip = Mpr121::new(SimSensor::new(noise, 3), TOUCH_BOARD_ADDRESS);
    chip.init(&Config::default()).unwrap();
    chip.bus_mut().advance_to(20_000);
    chip
}

fn read_at(chip: &mut Mpr121<SimSensor>, t_us: u64) -> [u16; 12] {
    chip.bus_mut().advance_to(t_us);
    chip.read(11).unwrap().filtered
}

#[test]
fn drift_moves_each_electrode_by_its_own_offset() {
    let mut chip = running(0.0);
    let before = read_at(&mut chip, 30_000);
    let mut drift = DriftModel::default();
    drift.electrodes[0] = ElectrodeDrift {
        ramp_counts_per_min: 60.0,
        ..ElectrodeDrift::default()
    };
    drift.electrodes[3].steps = vec![(0.5, -7.0)];
    chip.bus_mut().chip_mut().set_drift(drift);
    // 10 s later: electrode 0 up by 10 counts, 3 down by 7, the rest still.
    let after = read_at(&mut chip, 10_030_000);
    assert_eq!(i32::from(after[0]) - i32::from(before[0]), 10);
    assert_eq!(i32::from(after[3]) - i32::from(before[3]), -7);
    for e in [1, 2, 4, 10] {
        assert_eq!(after[e], before[e], "electrode {e}");
    }
}

#[test]
fn electrode_faults_show_in_the_data() {
    let mut chip = running(0.5);
    let rest = read_at(&mut chip, 30_000);
    let sim = chip.bus_mut().chip_mut();
    sim.set_electrode_fault(1, ElectrodeFault::Open { pf: 8.0 });
    sim.set_electrode_fault(2, ElectrodeFault::ShortToGround);
    sim.set_electrode_fault(3, ElectrodeFault::Stuck);
    sim.set_electrode_fault(4, ElectrodeFault::Noisy { counts: 6.0 });
    let mut fourth = Vec::new();
    let mut third = Vec::new();
    let mut last = [0u16; 12];
    for k in 0..200u64 {
        last = read_at(&mut chip, 40_000 + k * 1000);
        third.push(last[3]);
        fourth.push(f64::from(last[4]));
    }
    assert_eq!(last[1], 1023, "open: the reading shoots up to the ADC's top");
    assert_eq!(last[2], 0, "shorted: no charge, no noise");
    assert!(third.iter().all(|&v| v == third[0]), "stuck");
    assert!((i32::from(third[0]) - i32::from(rest[3])).abs() <= 3);
    let mean = fourth.iter().sum::<f64>() / fourth.len() as f64;
    let sd = (fourth.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / fourth.len() as f64).sqrt();
    assert!(sd > 4.0, "noisy: {sd}");
    // Cleared, they read as before.
    let sim = chip.bus_mut().chip_mut();
    for e in 1..=4 {
        sim.set_electrode_fault(e, ElectrodeFault::None);
    }
    let again = read_at(&mut chip, 300_000);
    for e in 1..=4 {
        assert!((i32::from(again[e]) - i32::from(rest[e])).abs() <= 3, "electrode {e}");
    }
}

#[test]
fn a_held_load_creeps_and_recovers() {
    let mut chip = running(0.0);
    chip.bus_mut().set_creep(Creep {
        fraction: 0.1,
        time_constant_s: 5.0,
    });
    chip.bus_mut().set_force(5, 60.0);
    let early = read_at(&mut chip, 100_000);
    let late = read_at(&mut chip, 30_000_000);
    // Creep compresses the foam further: more capacitance, lower reading.
    assert!(late[5] + 3 < early[5], "{} then {}", early[5], late[5]);
    assert!((chip.bus_mut().creep_n()[5] - 6.0).abs() < 0.05);
    chip.bus_mut().set_force(5, 0.0);
    let released = read_at(&mut chip, 30_100_000);
    let recovered = read_at(&mut chip, 60_000_000);
    assert!(released[5] < recovered[5], "recovers slowly");
}
