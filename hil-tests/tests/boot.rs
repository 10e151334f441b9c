//! Boot: the Boot event and hello carry the right versions and the
//! configuration, and the virtual chip holds every register we wrote.
use mocas_firmware::mpr121::{registers as reg, Config};
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::stream;
use mocas_protocol::{DeviceMessage, Event, ResetCause, PROTOCOL_VERSION, SCHEMA_HASH};

#[test]
fn boot_event_then_hello_with_versions_and_configuration() {
    let mut target = SimTarget::boot(1);
    target.run_ms(100);
    let messages = target.take();
    assert!(!target.sim.crashed());
    assert!(
        matches!(
            messages[0].message,
            DeviceMessage::Event(Event::Boot {
                cause: ResetCause::PowerOn
            })
        ),
        "{:?}",
        messages[0]
    );
    let DeviceMessage::Hello(info) = &messages[1].message else {
        panic!("{:?}", messages[1])
    };
    assert_eq!(info.protocol_version, PROTOCOL_VERSION);
    assert_eq!(info.schema_hash, SCHEMA_HASH);
    assert_eq!(info.firmware_version, mocas_firmware::FIRMWARE_VERSION);
    assert_eq!(info.electrode_count, 11);
    assert_eq!(info.sample_period_us, 1000);

    // The hello reports what the chip holds, and the chip holds what the
    // configuration says, register by register.
    let config = Config::default();
    let chip = target.sim.sensor().chip();
    assert_eq!(info.sensor.afe1, chip.register(reg::AFE1));
    assert_eq!(info.sensor.afe2, chip.register(reg::AFE2));
    assert_eq!(info.sensor.ecr, chip.register(reg::ECR));
    assert_eq!(
        &info.sensor.cdc[..],
        &(0..12).map(|e| chip.register(reg::CDC0 + e)).collect::<Vec<_>>()[..]
    );
    config
        .for_each_write(|r, v| {
            assert_eq!(chip.register(r), v, "register {r:#04x}");
            Ok::<(), ()>(())
        })
        .unwrap();
    assert!(
        chip.ignored_writes.is_empty(),
        "writes outside stop mode: {:?}",
        chip.ignored_writes
    );
    assert!(!chip.baseline_tracking(), "baseline tracking must be off");
    assert_eq!(chip.running_electrodes(), 11);
}

#[test]
fn samples_follow_the_hello() {
    let mut target = SimTarget::boot(2);
    target.run_ms(300);
    let messages = target.take();
    let samples = stream::samples(&messages);
    assert!(samples.len() > 250, "{} samples in 300 ms", samples.len());
    let events = stream::events(&messages);
    assert!(
        events.iter().any(|e| matches!(e, Event::BaselineCaptured { .. })),
        "{events:?}"
    );
}
