//! Host commands through USART1: info, re-baseline, sample period, filter,
//! and garbage on the command link.
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::{scenarios, stream};
use mocas_protocol::{Command, CommandError, CommandKind, Event};

#[test]
fn info_rebaseline_period_and_garbage() {
    let mut target = SimTarget::boot(5);
    scenarios::settle(&mut target, 2000);

    let info = scenarios::request_info(&mut target);
    assert_eq!(info.sample_period_us, 1000);

    // Re-baseline under a held push: the push becomes the new zero.
    target.push(2, 40.0);
    target.run_ms(20);
    assert!(scenarios::last_sample(&target.take()).unwrap().deltas[2] > 10);
    target.send(&stream::command(&Command::RecaptureBaseline));
    target.run_ms(200);
    let messages = target.take();
    let events = stream::events(&messages);
    assert!(
        events.contains(&Event::CommandAccepted {
            command: CommandKind::RecaptureBaseline
        }),
        "{events:?}"
    );
    assert!(events.iter().any(|e| matches!(e, Event::BaselineCaptured { .. })));
    assert!(scenarios::last_sample(&messages).unwrap().deltas[2].abs() <= 3);

    // Sample period 2 ms: 500 frames a second, and the chip's ESI follows.
    target.send(&stream::command(&Command::SetSamplePeriod { period_us: 2000 }));
    target.run_ms(20);
    target.take();
    let (rate, _) = scenarios::measure_rate(&mut target, 1.0);
    assert!(
        (rate.frames_per_s - 500.0).abs() < 5.0,
        "{} frames/s",
        rate.frames_per_s
    );
    assert_eq!(rate.dropped, 0);
    assert_eq!(target.sim.sensor().chip().sample_interval_us(), 2000);
    assert_eq!(scenarios::request_info(&mut target).sample_period_us, 2000);

    // Out of range is refused and changes nothing.
    target.send(&stream::command(&Command::SetSamplePeriod { period_us: 999 }));
    target.run_ms(20);
    let events = stream::events(&target.take());
    assert!(
        events.contains(&Event::CommandRejected {
            command: CommandKind::SetSamplePeriod,
            reason: CommandError::OutOfRange
        }),
        "{events:?}"
    );

    // Garbage between commands is ignored and counted.
    target.send(&[0x00, 0x42, 0x13, 0x37, 0x00, 0xFF, 0xFE, 0x00]);
    target.send(&stream::command(&Command::SetFilter { shift: 2 }));
    target.run_ms(1100);
    let events = stream::events(&target.take());
    assert!(
        events.contains(&Event::CommandAccepted {
            command: CommandKind::SetFilter
        }),
        "{events:?}"
    );
    let total = events.iter().find_map(|e| match e {
        Event::CommandLinkErrors { total } => Some(*total),
        _ => None,
    });
    assert_eq!(total, Some(2), "{events:?}");
    assert_eq!(scenarios::request_info(&mut target).filter_shift, 2);
}
