//! Start-up and recovery against the data-sheet MPR121 model with the
//! timings the data sheet leaves open: first conversion after the stop→run
//! write {0.1, 0.5, 1, 2} ms × auto-configuration {0, 2, 5, 20} ms × {clean
//! start, address NACK outage, SDA held low, device gone and back}, 64
//! cells. In every cell the start-up ends with a hello saying what
//! auto-configuration found, the recovery succeeds, the counts after it
//! equal those before (no phantom deltas from lost charge settings), and the
//! sequence advances once a sample period with every missing sample
//! counted. Plus a failing auto-configuration, reported as such.
//!
//! Each cell is about 0.6 s of simulated time; the cells of one row run in
//! one test, the rows in parallel test threads.
use mocas_firmware::mpr121::registers::OOR_ACFF;
use mocas_firmware::sim::{BusFaultMode, ChipBehaviour, SimSensor, DEFAULT_NOISE_COUNTS};
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::stream::{self, Timed};
use mocas_protocol::{DeviceInfo, DeviceMessage, Event, Sample, StatusFlags};

const FIRST_CONVERSION_US: [f64; 4] = [100.0, 500.0, 1000.0, 2000.0];
const AUTOCONFIG_US: [f64; 4] = [0.0, 2000.0, 5000.0, 20_000.0];
/// The pushed taxel and force, to compare counts before and after recovery.
const TAXEL: usize = 7;
const FORCE_N: f64 = 60.0;
/// How long each outage lasts (longer than one retry interval, 100 ms).
const OUTAGE_MS: u64 = 150;
/// After the fault ends: the next retry (≤ 100 ms), the restart (a few
/// periods) and the wait for data (≤ 2 ms here), with room to spare.
const RECOVERY_MS: u64 = 200;

fn boot(first_conversion_us: f64, autoconfig_us: f64, seed: u64) -> SimTarget {
    let behaviour = ChipBehaviour::default()
        .with_first_conversion_us(first_conversion_us)
        .with_autoconfig_us(autoconfig_us);
    SimTarget::with_sensor(SimSensor::with_behaviour(DEFAULT_NOISE_COUNTS, seed, behaviour))
}

/// Runs until the first baseline lock (at most 400 ms); returns everything
/// received.
fn start(target: &mut SimTarget, cell: &str) -> Vec<Timed> {
    let mut seen = Vec::new();
    for _ in 0..40 {
        target.run_ms(10);
        seen.extend(target.take());
        if stream::events(&seen)
            .iter()
            .any(|e| matches!(e, Event::BaselineCaptured { .. }))
        {
            return seen;
        }
    }
    panic!("{cell}: no baseline within 400 ms: {:?}", stream::events(&seen));
}

fn hello(messages: &[Timed]) -> Option<DeviceInfo> {
    messages.iter().find_map(|t| match &t.message {
        DeviceMessage::Hello(info) => Some(info.clone()),
        _ => None,
    })
}

/// Every gap in the sequence is a counted drop, and the sequence advances
/// once a sample period of device time: frame to frame for samples with a
/// reading (1 ms apart, give or take the phase lock's steering: its re-lock
/// delay of 160 µs and a trim of at most 8 µs a period), and
/// over the whole run for all of them (frames sent while the sensor is down
/// or starting carry the time their period was handled, up to a period
/// late). Returns the drops counted over the run.
fn check_accounting(samples: &[(f64, Sample)], cell: &str) -> u32 {
    let fresh = |s: &Sample| !s.status.contains(StatusFlags::I2C_ERROR);
    for (i, pair) in samples.windows(2).enumerate() {
        let (a, b) = (&pair[0].1, &pair[1].1);
        let periods = b.sequence.wrapping_sub(a.sequence);
        let dropped = b.dropped_frames.wrapping_sub(a.dropped_frames);
        assert!(periods >= 1, "{cell}: sequence {} then {}", a.sequence, b.sequence);
        assert_eq!(
            periods - 1,
            dropped,
            "{cell}: sequence {} → {} with {dropped} drops counted",
            a.sequence,
            b.sequence
        );
        // Frame to frame only between readings of the background burst,
        // stamped at their sample times: not the first reading after a
        // recovery (the frame after a flagged one), which is taken and
        // stamped in the period's handling, up to a period late.
        let after_flagged = i == 0 || !fresh(&samples[i - 1].1);
        if fresh(a) && fresh(b) && !after_flagged {
            let elapsed = f64::from(b.timestamp_us.wrapping_sub(a.timestamp_us));
            let expected = f64::from(periods) * 1000.0;
            assert!(
                (elapsed - expected).abs() <= 200.0 + 10.0 * f64::from(periods),
                "{cell}: sequence {} → {} over {elapsed} µs of device time (before: {:?})",
                a.sequence,
                b.sequence,
                samples
                    .get(i.wrapping_sub(1))
                    .map(|s| (s.1.sequence, s.1.timestamp_us, s.1.status))
            );
        }
    }
    let first = &samples.first().expect("samples").1;
    let last = &samples.last().expect("samples").1;
    let periods = f64::from(last.sequence.wrapping_sub(first.sequence));
    let elapsed_ms = f64::from(last.timestamp_us.wrapping_sub(first.timestamp_us)) / 1000.0;
    assert!(
        (periods - elapsed_ms).abs() <= 2.0 + 0.01 * elapsed_ms,
        "{cell}: the sequence advanced {periods} in {elapsed_ms} ms"
    );
    last.dropped_frames.wrapping_sub(first.dropped_frames)
}

fn cell(fault: BusFaultMode, first_conversion_us: f64, autoconfig_us: f64, seed: u64) {
    let cell = format!("{fault:?}, first conversion {first_conversion_us} µs, auto-configuration {autoconfig_us} µs");
    let mut target = boot(first_conversion_us, autoconfig_us, seed);
    let mut all = start(&mut target, &cell);

    // Start-up: the hello says auto-configuration completed, with a charge
    // current for every electrode, and the first sample lost nothing.
    let info = hello(&all).unwrap_or_else(|| panic!("{cell}: no hello"));
    assert_eq!(info.sensor.out_of_range, 0, "{cell}: {:?}", info.sensor);
    assert!(
        info.sensor.cdc[..11].iter().all(|&c| c > 0),
        "{cell}: charge currents {:?}",
        info.sensor.cdc
    );
    let first = stream::samples(&all).first().map(|(_, s)| s.clone()).expect("samples");
    assert_eq!(first.dropped_frames, 0, "{cell}: the first sample says {first:?}");

    target.push(TAXEL, FORCE_N);
    target.run_ms(30);
    let pushed = target.take();
    let before = stream::samples(&pushed).last().expect("samples").1.clone();
    assert!(
        before.deltas[TAXEL] > 30,
        "{cell}: the push reads {}",
        before.deltas[TAXEL]
    );
    all.extend(pushed);

    if fault != BusFaultMode::None {
        target.sim.sensor().chip_mut().set_fault(fault);
        target.run_ms(OUTAGE_MS);
        let during = target.take();
        assert!(
            stream::events(&during)
                .iter()
                .any(|e| matches!(e, Event::BusFault { .. })),
            "{cell}: no fault reported"
        );
        all.extend(during);
        target.sim.sensor().chip_mut().set_fault(BusFaultMode::None);
        target.run_ms(RECOVERY_MS);
        let after = target.take();
        let events = stream::events(&after);
        assert!(
            events.iter().any(|e| matches!(e, Event::SensorRecovered { .. })),
            "{cell}: not recovered: {events:?}"
        );
        let last = stream::samples(&after).last().expect("samples").1.clone();
        assert!(
            !last.status.contains(StatusFlags::I2C_ERROR),
            "{cell}: still flagged: {last:?}"
        );
        // The same charge settings, so the same counts: the baseline still
        // holds and the push reads what it read before the outage.
        assert!(
            (i32::from(last.deltas[TAXEL]) - i32::from(before.deltas[TAXEL])).abs() <= 3,
            "{cell}: T{} read {} before the outage, {} after",
            TAXEL + 1,
            before.deltas[TAXEL],
            last.deltas[TAXEL]
        );
        for e in (0..11).filter(|&e| e != TAXEL) {
            assert!(
                last.deltas[e].abs() <= 4,
                "{cell}: phantom delta on T{}: {}",
                e + 1,
                last.deltas[e]
            );
        }
        all.extend(after);
    } else {
        target.run_ms(100);
        all.extend(target.take());
    }
    assert!(!target.sim.crashed(), "{cell}: the CPU stopped");
    assert_eq!(
        stream::events(&all)
            .iter()
            .filter(|e| matches!(e, Event::Boot { .. }))
            .count(),
        1,
        "{cell}: a reset (watchdog?) on the way"
    );
    let dropped = check_accounting(&stream::samples(&all), &cell);
    println!("{cell}: ok, {dropped} sample periods counted as dropped");
}

fn row(fault: BusFaultMode, first_conversion_us: f64, seed: u64) {
    for (i, autoconfig_us) in AUTOCONFIG_US.into_iter().enumerate() {
        cell(fault, first_conversion_us, autoconfig_us, seed + i as u64);
    }
}

macro_rules! rows {
    ($($name:ident: $fault:expr, $fc:expr;)*) => {
        $(
            #[test]
            fn $name() {
                row($fault, FIRST_CONVERSION_US[$fc], 100 + 10 * $fc as u64);
            }
        )*
    };
}

rows! {
    matrix_clean_start_first_conversion_100us: BusFaultMode::None, 0;
    matrix_clean_start_first_conversion_500us: BusFaultMode::None, 1;
    matrix_clean_start_first_conversion_1ms: BusFaultMode::None, 2;
    matrix_clean_start_first_conversion_2ms: BusFaultMode::None, 3;
    matrix_address_nack_first_conversion_100us: BusFaultMode::AddressNack, 0;
    matrix_address_nack_first_conversion_500us: BusFaultMode::AddressNack, 1;
    matrix_address_nack_first_conversion_1ms: BusFaultMode::AddressNack, 2;
    matrix_address_nack_first_conversion_2ms: BusFaultMode::AddressNack, 3;
    matrix_sda_held_low_first_conversion_100us: BusFaultMode::SdaStuckLow, 0;
    matrix_sda_held_low_first_conversion_500us: BusFaultMode::SdaStuckLow, 1;
    matrix_sda_held_low_first_conversion_1ms: BusFaultMode::SdaStuckLow, 2;
    matrix_sda_held_low_first_conversion_2ms: BusFaultMode::SdaStuckLow, 3;
    matrix_device_gone_first_conversion_100us: BusFaultMode::Gone, 0;
    matrix_device_gone_first_conversion_500us: BusFaultMode::Gone, 1;
    matrix_device_gone_first_conversion_1ms: BusFaultMode::Gone, 2;
    matrix_device_gone_first_conversion_2ms: BusFaultMode::Gone, 3;
}

#[test]
fn failed_auto_configuration_is_reported_and_the_stream_goes_on() {
    let cell = "auto-configuration failing on ELE3";
    let behaviour = ChipBehaviour::default().with_autoconfig_failure(3);
    let mut target = SimTarget::with_sensor(SimSensor::with_behaviour(DEFAULT_NOISE_COUNTS, 7, behaviour));
    target.run_ms(300);
    let messages = target.take();
    let info = hello(&messages).unwrap_or_else(|| panic!("{cell}: no hello"));
    assert_ne!(
        info.sensor.out_of_range & (1 << 3 | OOR_ACFF),
        0,
        "{cell}: the hello says {:?}",
        info.sensor
    );
    let events = stream::events(&messages);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::OutOfRange { status } if *status == info.sensor.out_of_range)),
        "{cell}: {events:?}"
    );
    let samples = stream::samples(&messages);
    assert!(samples.len() > 250, "{cell}: {} samples in 300 ms", samples.len());
    let last = &samples.last().unwrap().1;
    assert!(
        last.status.contains(StatusFlags::OUT_OF_RANGE),
        "{cell}: not flagged: {last:?}"
    );
    check_accounting(&samples, cell);
}
