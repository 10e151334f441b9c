//! The whole firmware application on the simulated sensor.
mod support;

use mocas_firmware::mpr121::Config;
use mocas_firmware::sim::BusFaultMode;
use mocas_firmware::Action;
use mocas_protocol::*;
use support::{encode_command, Board};

#[test]
fn boot_sends_boot_event_then_hello_with_the_chip_configuration() {
    let mut board = Board::new(Config::default());
    let messages = board.take();
    assert!(matches!(
        messages[0],
        DeviceMessage::Event(Event::Boot {
            cause: ResetCause::PowerOn
        })
    ));
    let DeviceMessage::Hello(info) = &messages[1] else {
        panic!("{messages:?}")
    };
    assert_eq!(info.protocol_version, PROTOCOL_VERSION);
    assert_eq!(info.schema_hash, SCHEMA_HASH);
    assert_eq!(info.electrode_count, 11);
    assert_eq!(info.sample_period_us, 1000);
    assert_eq!(info.sensor.ecr, 0b0100_1011);
    assert_eq!(info.sensor.afe2 & 0x07, 0, "ESI 1 ms");
    assert!(
        info.sensor.cdc[..11].iter().all(|&c| c > 0),
        "auto-config chose the charge currents"
    );
}

#[test]
fn one_sample_per_period_with_consecutive_sequence_numbers() {
    let mut board = Board::new(Config::default());
    board.take();
    board.run_ms(500);
    let samples = Board::samples(&board.take());
    assert_eq!(samples.len(), 500);
    for pair in samples.windows(2) {
        assert_eq!(pair[1].sequence, pair[0].sequence + 1);
        assert_eq!(pair[1].timestamp_us - pair[0].timestamp_us, 1000);
    }
}

#[test]
fn press_on_t6_gives_the_foam_models_delta_and_release_returns_to_zero() {
    let mut board = Board::new(Config::default());
    board.settle();
    board.sensor().set_force(5, 50.0);
    board.run_ms(20);
    let predicted = board.sensor().predicted_delta(5, 50.0);
    let pressed = Board::samples(&board.take()).pop().unwrap();
    assert!(
        (f64::from(pressed.deltas[5]) - predicted).abs() <= 3.0,
        "{} vs {predicted}",
        pressed.deltas[5]
    );
    for e in (0..11).filter(|&e| e != 5) {
        assert!(pressed.deltas[e].abs() <= 3, "electrode {e}: {}", pressed.deltas[e]);
    }
    board.sensor().set_force(5, 0.0);
    board.run_ms(20);
    let released = Board::samples(&board.take()).pop().unwrap();
    assert!(released.deltas.iter().all(|d| d.abs() <= 3), "{:?}", released.deltas);
}

#[test]
fn sustained_push_does_not_decay() {
    let mut board = Board::new(Config::default());
    board.settle();
    board.sensor().set_force(5, 100.0);
    board.run_ms(50);
    let first = Board::samples(&board.take()).pop().unwrap().deltas[5];
    board.run_ms(30_000);
    let last = Board::samples(&board.take()).pop().unwrap().deltas[5];
    assert!(first > 70);
    assert!((first - last).abs() <= 3, "{first} → {last}");
}

#[test]
fn a_start_under_load_is_flagged_not_locked() {
    let mut sensor = mocas_firmware::sim::SimSensor::new(0.5, 3);
    sensor.set_force(2, 30.0);
    let mut board = Board::with_sensor(sensor, Config::default());
    board.take();
    // Someone leans on the cover and moves: the spread is too large.
    for step in 0..20 {
        board.sensor().set_force(2, 30.0 + f64::from(step % 4) * 10.0);
        board.run_ms(5);
    }
    let messages = board.take();
    let events = Board::events(&messages);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::BaselineNotAtRest { electrode: 2, .. })),
        "{events:?}"
    );
    assert!(!events.iter().any(|e| matches!(e, Event::BaselineCaptured { .. })));
    let last = Board::samples(&messages).pop().unwrap();
    assert!(last
        .status
        .contains(StatusFlags::NOT_AT_REST | StatusFlags::BASELINE_CAPTURING));
}

/// A board past its start-up and first baseline.
fn settled_board() -> Board {
    let mut board = Board::new(Config::default());
    board.settle();
    board
}

#[test]
fn request_info_answers_hello_then_accepted() {
    let mut board = settled_board();
    assert_eq!(board.command(&encode_command(&Command::RequestInfo)), Action::Continue);
    let m = board.take();
    assert!(matches!(m[0], DeviceMessage::Hello(_)), "{m:?}");
    assert_eq!(
        m[1],
        DeviceMessage::Event(Event::CommandAccepted {
            command: CommandKind::RequestInfo
        })
    );
}

#[test]
fn recapture_baseline_makes_a_held_push_the_new_zero() {
    let mut board = settled_board();
    board.sensor().set_force(5, 40.0);
    board.run_ms(10);
    board.command(&encode_command(&Command::RecaptureBaseline));
    board.run_ms(100);
    let m = board.take();
    let events = Board::events(&m);
    assert!(events.contains(&Event::CommandAccepted {
        command: CommandKind::RecaptureBaseline
    }));
    assert!(events.iter().any(|e| matches!(e, Event::BaselineCaptured { .. })));
    assert!(Board::samples(&m).last().unwrap().deltas[5].abs() <= 3);
}

#[test]
fn set_sample_period_rounds_down_and_reconfigures_the_chip() {
    let mut board = settled_board();
    assert_eq!(
        board.command(&encode_command(&Command::SetSamplePeriod { period_us: 4500 })),
        Action::SetSamplePeriod(4000)
    );
    assert_eq!(board.app.sample_period_us(), 4000);
    assert_eq!(board.sensor().chip().sample_interval_us(), 4000);
    assert!(Board::events(&board.take()).contains(&Event::CommandAccepted {
        command: CommandKind::SetSamplePeriod
    }));
    board.run_ms(100);
    assert_eq!(Board::samples(&board.take()).len(), 25);
}

#[test]
fn a_failed_period_change_keeps_the_period_the_timer_runs_at() {
    let mut board = settled_board();
    board.take();
    // The reconfiguration cannot reach the chip: the command is refused,
    // the timer is not reprogrammed, and every figure keeps the old period.
    board.sensor().chip_mut().set_fault(BusFaultMode::AddressNack);
    assert_eq!(
        board.command(&encode_command(&Command::SetSamplePeriod { period_us: 4000 })),
        Action::Continue
    );
    assert!(Board::events(&board.take()).contains(&Event::CommandRejected {
        command: CommandKind::SetSamplePeriod,
        reason: CommandError::Busy
    }));
    assert_eq!(board.app.sample_period_us(), 1000);
    assert_eq!(board.app.sample_period_ms(), 1);
    // Once the chip is back, the recovery configures it at the old period
    // and the hello says so.
    board.sensor().chip_mut().set_fault(BusFaultMode::None);
    board.run_ms(500);
    assert_eq!(board.sensor().chip().sample_interval_us(), 1000);
    board.take();
    board.command(&encode_command(&Command::RequestInfo));
    let hello = board.take().into_iter().find_map(|m| match m {
        DeviceMessage::Hello(info) => Some(info),
        _ => None,
    });
    assert_eq!(hello.map(|h| h.sample_period_us), Some(1000));
}

#[test]
fn set_sample_period_below_the_range_is_rejected() {
    let mut board = settled_board();
    board.command(&encode_command(&Command::SetSamplePeriod { period_us: 500 }));
    assert_eq!(
        Board::events(&board.take()),
        vec![Event::CommandRejected {
            command: CommandKind::SetSamplePeriod,
            reason: CommandError::OutOfRange
        }]
    );
    assert_eq!(board.app.sample_period_us(), 1000);
}

#[test]
fn set_filter_accepts_up_to_six() {
    let mut board = settled_board();
    board.command(&encode_command(&Command::SetFilter { shift: 7 }));
    board.command(&encode_command(&Command::SetFilter { shift: 3 }));
    assert_eq!(
        Board::events(&board.take()),
        vec![
            Event::CommandRejected {
                command: CommandKind::SetFilter,
                reason: CommandError::OutOfRange
            },
            Event::CommandAccepted {
                command: CommandKind::SetFilter
            }
        ]
    );
}

#[test]
fn garbage_before_a_command_is_counted_and_the_command_still_runs() {
    let mut board = settled_board();
    let mut bytes = vec![0x00, 0x13, 0x37, 0xFF, 0x00, 0x42];
    bytes.extend(encode_command(&Command::RequestInfo));
    board.command(&bytes);
    board.run_ms(1000);
    let m = board.take();
    assert!(m.iter().any(|m| matches!(m, DeviceMessage::Hello(_))));
    let reported = Board::events(&m).into_iter().find_map(|e| match e {
        Event::CommandLinkErrors { total } => Some(total),
        _ => None,
    });
    assert_eq!(reported, Some(2));
}

#[test]
fn enter_bootloader_is_accepted_and_asks_for_the_reset() {
    let mut board = settled_board();
    assert_eq!(
        board.command(&encode_command(&Command::EnterBootloader)),
        Action::EnterBootloader
    );
    assert!(Board::events(&board.take()).contains(&Event::CommandAccepted {
        command: CommandKind::EnterBootloader
    }));
}

fn fault_cycle(fault: BusFaultMode) {
    let mut board = Board::new(Config::default());
    board.settle();
    board.sensor().set_force(5, 60.0);
    board.run_ms(20);
    board.take();
    board.sensor().chip_mut().set_fault(fault);
    board.run_ms(300);
    let m = board.take();
    let samples = Board::samples(&m);
    assert_eq!(samples.len(), 300, "the stream goes on during the fault");
    assert!(
        samples
            .iter()
            .skip(1)
            .all(|s| s.status.contains(StatusFlags::I2C_ERROR)),
        "{fault:?}"
    );
    let events = Board::events(&m);
    assert!(
        events.iter().any(|e| matches!(e, Event::BusFault { .. })),
        "{fault:?}: {events:?}"
    );

    board.sensor().chip_mut().set_fault(BusFaultMode::None);
    board.run_ms(300);
    let m = board.take();
    let events = Board::events(&m);
    assert!(
        events.iter().any(|e| matches!(e, Event::SensorRecovered { .. })),
        "{fault:?}: {events:?}"
    );
    let last = Board::samples(&m).pop().unwrap();
    assert!(!last.status.contains(StatusFlags::I2C_ERROR));
    // The charge settings learnt at start-up are reused, so the old baseline
    // still fits and the push reads the same.
    let predicted = board.sensor().predicted_delta(5, 60.0);
    assert!(
        (f64::from(last.deltas[5]) - predicted).abs() <= 3.0,
        "{fault:?}: {} vs {predicted}",
        last.deltas[5]
    );
}

#[test]
fn address_nack_is_reported_and_recovered() {
    fault_cycle(BusFaultMode::AddressNack);
}

#[test]
fn data_nack_is_reported_and_recovered() {
    fault_cycle(BusFaultMode::DataNack);
}

#[test]
fn stuck_sda_is_reported_and_recovered() {
    fault_cycle(BusFaultMode::SdaStuckLow);
}

#[test]
fn device_gone_and_back_is_reinitialised() {
    fault_cycle(BusFaultMode::Gone);
}

#[test]
fn busy_transport_counts_dropped_frames() {
    let mut board = Board::new(Config::default());
    board.settle();
    board.wire.refuse = true;
    board.run_ms(7);
    board.wire.refuse = false;
    board.run_ms(2);
    let samples = Board::samples(&board.take());
    assert_eq!(samples.len(), 2);
    assert_eq!(samples[0].dropped_frames, 7);
    // The gap in sequence numbers is exactly the dropped count.
    let first_seq_after = samples[0].sequence;
    assert_eq!(samples[1].sequence, first_seq_after + 1);
}
