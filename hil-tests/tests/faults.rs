//! Injected I2C faults show in the stream, the firmware recovers when they
//! end and never hangs; the watchdog reset path works.
use mocas_firmware::sim::BusFaultMode;
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::{scenarios, stream};
use mocas_protocol::{BusFault, Command, DeviceMessage, Event, ResetCause};

fn fault_cycle(fault: BusFaultMode, expected: &[BusFault], seed: u64) {
    let mut target = SimTarget::boot(seed);
    scenarios::settle(&mut target, 2000);
    target.push(7, 60.0);
    target.run_ms(30);
    target.take();

    target.sim.sensor().chip_mut().set_fault(fault);
    target.run_ms(500);
    let during = target.take();
    let samples = stream::samples(&during);
    assert!(
        samples.len() >= 450,
        "{fault:?}: the stream stopped ({} frames in 500 ms)",
        samples.len()
    );
    assert!(
        samples.iter().skip(5).all(|(_, s)| scenarios::flagged(s)),
        "{fault:?}: samples not flagged"
    );
    let faults: Vec<BusFault> = stream::events(&during)
        .into_iter()
        .filter_map(|e| match e {
            Event::BusFault { fault, .. } => Some(fault),
            _ => None,
        })
        .collect();
    assert!(
        faults.iter().any(|f| expected.contains(f)),
        "{fault:?}: reported {faults:?}, expected one of {expected:?}"
    );

    target.sim.sensor().chip_mut().set_fault(BusFaultMode::None);
    target.run_ms(500);
    let after = target.take();
    assert!(!target.sim.crashed());
    let events = stream::events(&after);
    assert!(
        events.iter().any(|e| matches!(e, Event::SensorRecovered { .. })),
        "{fault:?}: {events:?}"
    );
    let last = scenarios::last_sample(&after).unwrap();
    assert!(!scenarios::flagged(&last), "{fault:?}: still flagged after recovery");
    let predicted = target.sim.sensor().predicted_delta(7, 60.0);
    assert!(
        (f64::from(last.deltas[7]) - predicted).abs() <= 3.0,
        "{fault:?}: after recovery T8 reads {} vs {predicted:.1}",
        last.deltas[7]
    );
    // No watchdog reset happened on the way: the firmware never hung.
    assert!(!stream::events(&during)
        .iter()
        .chain(events.iter())
        .any(|e| matches!(e, Event::Boot { .. })));
}

#[test]
fn address_nack() {
    fault_cycle(BusFaultMode::AddressNack, &[BusFault::AddressNack], 21);
}

#[test]
fn data_nack() {
    fault_cycle(BusFaultMode::DataNack, &[BusFault::DataNack], 22);
}

#[test]
fn sda_held_low() {
    // simavr's TWI has no electrical bus: a held SDA is modelled as the
    // master sees it, every byte ACKed and read as 0x00.
    fault_cycle(BusFaultMode::SdaStuckLow, &[BusFault::BusStuck, BusFault::Verify], 23);
}

#[test]
fn device_gone_and_back() {
    fault_cycle(BusFaultMode::Gone, &[BusFault::AddressNack], 24);
}

#[test]
fn bootloader_command_writes_the_magic_and_resets_by_watchdog() {
    let mut target = SimTarget::boot(25);
    scenarios::settle(&mut target, 2000);
    target.send(&stream::command(&Command::EnterBootloader));
    let mut magic_seen = false;
    let mut rebooted = None;
    for _ in 0..100 {
        target.run_ms(1);
        // Caterina's magic word at 0x0800 before the watchdog fires.
        if target.sim.read_ram_u16(0x0800) == 0x7777 {
            magic_seen = true;
        }
        let messages = target.take();
        if let Some(cause) = messages.iter().find_map(|t| match &t.message {
            DeviceMessage::Event(Event::Boot { cause }) => Some(*cause),
            _ => None,
        }) {
            rebooted = Some(cause);
            break;
        }
    }
    assert!(magic_seen, "0x7777 never appeared at 0x0800");
    // Without a bootloader in simavr the application restarts and reports
    // why: the watchdog.
    assert_eq!(rebooted, Some(ResetCause::Watchdog));
    target.run_ms(300);
    assert!(stream::samples(&target.take()).len() > 200, "no stream after the reset");
}
