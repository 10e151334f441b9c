//! The scenarios that need no force rig, against a real Touch Board:
//! `MOCAS_HIL_PORT=/dev/ttyACM0 cargo test -p mocas-hil --test real_board -- --ignored`.
//! Without a board they are reported as ignored, never as passed.

use mocas_hil::board::{BoardTarget, Target};
use mocas_hil::{scenarios, stream};
use mocas_protocol::{Command, CommandKind, Event, PROTOCOL_VERSION, SCHEMA_HASH};

fn board() -> BoardTarget {
    let port = mocas_hil::real_board_port().expect("set MOCAS_HIL_PORT to the Touch Board's serial port");
    BoardTarget::open(&port).unwrap_or_else(|e| panic!("{port}: {e}"))
}

#[test]
#[ignore = "needs a Touch Board: set MOCAS_HIL_PORT and pass --ignored"]
fn board_hello() {
    let mut b = board();
    let info = scenarios::request_info(&mut b);
    assert_eq!(info.protocol_version, PROTOCOL_VERSION);
    assert_eq!(info.schema_hash, SCHEMA_HASH);
    assert_eq!(info.electrode_count, 11);
    assert_eq!(info.sensor.ecr & 0xC0, 0x40, "baseline tracking must be off (CL = 01)");
}

#[test]
#[ignore = "needs a Touch Board: set MOCAS_HIL_PORT and pass --ignored"]
fn board_rate() {
    let mut b = board();
    scenarios::request_info(&mut b);
    let (rate, _) = scenarios::measure_rate(&mut b, 10.0);
    println!("{rate:?}");
    assert!(rate.frames_per_s > 990.0, "{rate:?}");
    assert_eq!(rate.dropped, 0, "{rate:?}");
    assert!(rate.timestamp_error.abs() < 0.01, "{rate:?}");
}

#[test]
#[ignore = "needs a Touch Board: set MOCAS_HIL_PORT and pass --ignored"]
fn board_commands_and_rebaseline() {
    let mut b = board();
    b.send(&stream::command(&Command::RecaptureBaseline));
    let seen = scenarios::settle(&mut b, 3000);
    assert!(stream::events(&seen).contains(&Event::CommandAccepted {
        command: CommandKind::RecaptureBaseline
    }));
    b.send(&[0x00, 0x12, 0x34, 0x00]);
    b.send(&stream::command(&Command::SetSamplePeriod { period_us: 2000 }));
    b.run_ms(50);
    let (rate, _) = scenarios::measure_rate(&mut b, 2.0);
    assert!((rate.frames_per_s - 500.0).abs() < 10.0, "{rate:?}");
    b.send(&stream::command(&Command::SetSamplePeriod { period_us: 1000 }));
    b.run_ms(50);
}

#[test]
#[ignore = "needs a Touch Board and a person: set MOCAS_HIL_PORT and pass --ignored"]
fn board_touch_prompted() {
    let mut b = board();
    scenarios::settle(&mut b, 3000);
    b.push(5, 50.0);
    let mut peak = 0;
    for _ in 0..100 {
        b.run_ms(100);
        if let Some(s) = scenarios::last_sample(&b.take()) {
            peak = peak.max(s.deltas[5]);
        }
        if peak > 20 {
            break;
        }
    }
    assert!(peak > 20, "no push seen on T6 within 10 s (peak {peak} counts)");
    b.push(5, 0.0);
    b.run_ms(3000);
    let s = scenarios::last_sample(&b.take()).unwrap();
    assert!(s.deltas[5].abs() < 5, "T6 did not return to zero: {}", s.deltas[5]);
}
