//! The firmware's native USB serial port, driven by the harness's USB host:
//! enumeration, descriptors and strings, the CDC class requests, 1 kHz of
//! frames on bulk IN, commands on bulk OUT, closing and reopening the port,
//! unplugging, and the 1200-baud bootloader touch.
//!
//! Every test name starts with `usb_`, so that the pass over the USART1
//! build can skip them (`--skip usb_`).
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::{scenarios, stream, usb};
use mocas_protocol::{Command, CommandKind, DeviceMessage, Event, ResetCause};

fn open_port(seed: u64) -> SimTarget {
    let mut target = SimTarget::boot(seed);
    target.run_ms(100);
    assert!(target.sim.usb.error.is_none(), "{:?}", target.sim.usb.error);
    assert!(target.sim.usb.enumeration.is_some(), "not enumerated");
    target
}

#[test]
fn usb_enumerates_as_the_touch_board_serial_port() {
    let target = open_port(11);
    let e = target.sim.usb.enumeration.as_ref().unwrap();
    assert_eq!((e.vid, e.pid), (usb::VID, usb::PID));
    // Communications device class, 64-byte control endpoint.
    assert_eq!(e.device_class, 0x02);
    assert_eq!(e.max_packet_0, 64);
    assert_eq!(e.manufacturer, "Bare Conductive");
    assert_eq!(e.product, "Touch Board (mocas)");
    // The chip's signature-row serial as 20 hex digits (simavr has no
    // signature row, so its LPM reads flash; the format is what is checked).
    assert_eq!(e.serial.len(), 20, "{:?}", e.serial);
    assert!(e.serial.bytes().all(|b| b.is_ascii_hexdigit()), "{:?}", e.serial);
    println!("serial {}", e.serial);
    // Notification, bulk IN and bulk OUT endpoints, all within the model's
    // five (and distinct).
    for endpoint in [e.notify_in, e.bulk_in, e.bulk_out] {
        assert!((1..=4).contains(&(endpoint & 0x7F)), "endpoint {endpoint:#04x}");
    }
    assert_eq!(e.notify_in & 0x80, 0x80);
    assert_eq!(e.bulk_in & 0x80, 0x80);
    assert_eq!(e.bulk_out & 0x80, 0);
    assert_ne!(e.bulk_in & 0x7F, e.bulk_out & 0x7F);
    // The line coding the host set reads back unchanged.
    assert_eq!(e.line_coding, usb::line_coding(115_200).to_vec());
}

#[test]
fn usb_port_opens_with_boot_and_hello_then_a_kilohertz_of_frames() {
    let mut target = open_port(12);
    let messages = target.take();
    assert!(
        matches!(
            messages.first().map(|t| &t.message),
            Some(DeviceMessage::Event(Event::Boot {
                cause: ResetCause::PowerOn
            }))
        ),
        "{:?}",
        messages.first()
    );
    assert!(matches!(
        messages.get(1).map(|t| &t.message),
        Some(DeviceMessage::Hello(_))
    ));
    target.run_ms(300);
    let (rate, _) = scenarios::measure_rate(&mut target, 2.0);
    assert!(rate.frames_per_s >= 990.0, "{} frames/s", rate.frames_per_s);
    assert_eq!(rate.dropped, 0, "gaps in the sequence");
    assert_eq!(rate.device_dropped, 0);
    assert!(target.sim.usb.error.is_none(), "{:?}", target.sim.usb.error);
}

#[test]
fn usb_commands_arrive_on_bulk_out() {
    let mut target = open_port(13);
    scenarios::settle(&mut target, 2000);
    let out_before = target.sim.usb.packets_out;
    let info = scenarios::request_info(&mut target);
    assert_eq!(info.sample_period_us, 1000);
    assert!(
        target.sim.usb.packets_out > out_before,
        "the command did not go out on bulk OUT"
    );
    target.send(&stream::command(&Command::SetFilter { shift: 3 }));
    target.run_ms(20);
    let events = stream::events(&target.take());
    assert!(
        events.contains(&Event::CommandAccepted {
            command: CommandKind::SetFilter
        }),
        "{events:?}"
    );
    assert_eq!(scenarios::request_info(&mut target).filter_shift, 3);
}

#[test]
fn usb_closed_port_gets_nothing_and_reopening_starts_a_session() {
    let mut target = open_port(14);
    scenarios::settle(&mut target, 2000);
    let comm = target.sim.usb.enumeration.as_ref().unwrap().comm_interface;
    usb::set_control_lines(&mut target.sim, comm, false, false).unwrap();
    // What was queued drains, then nothing more comes.
    target.run_ms(20);
    target.take();
    let packets = target.sim.usb.packets_in;
    target.run_ms(100);
    assert_eq!(target.sim.usb.packets_in, packets, "frames sent to a closed port");
    assert!(target.take().is_empty());

    usb::set_control_lines(&mut target.sim, comm, true, true).unwrap();
    target.run_ms(50);
    let messages = target.take();
    assert!(
        matches!(
            messages.first().map(|t| &t.message),
            Some(DeviceMessage::Event(Event::Boot { .. }))
        ),
        "{:?}",
        messages.first()
    );
    assert!(matches!(
        messages.get(1).map(|t| &t.message),
        Some(DeviceMessage::Hello(_))
    ));
    assert!(stream::samples(&messages).len() >= 40);
}

#[test]
fn usb_unplug_detaches_and_plugging_in_enumerates_again() {
    let mut target = open_port(15);
    assert!(!target.sim.usb_detached());
    let attaches = target.sim.bench().usb_attaches;
    target.sim.set_vbus(false);
    target.run_ms(10);
    assert!(target.sim.usb_detached(), "VBUS gone but still attached");
    target.sim.set_vbus(true);
    target.run_ms(100);
    assert_eq!(target.sim.bench().usb_attaches, attaches + 1, "no new attach");
    assert!(target.sim.usb.error.is_none(), "{:?}", target.sim.usb.error);
    assert!(target.sim.usb.enumeration.is_some());
    target.take();
    target.run_ms(100);
    assert!(stream::samples(&target.take()).len() >= 95);
}

#[test]
fn usb_1200_baud_touch_writes_the_magic_and_resets_by_watchdog() {
    let mut target = open_port(16);
    scenarios::settle(&mut target, 2000);
    let comm = target.sim.usb.enumeration.as_ref().unwrap().comm_interface;
    // What `stty 1200` and closing the port do: line coding 1200 baud
    // (while DTR is still up), then DTR down.
    usb::set_line_coding(&mut target.sim, comm, 1200).unwrap();
    target.run_ms(5);
    assert_eq!(target.sim.resets(), 0, "1200 baud alone must not reset");
    usb::set_control_lines(&mut target.sim, comm, false, false).unwrap();
    let mut magic_seen = false;
    for _ in 0..100 {
        target.sim.run_us(200);
        if target.sim.read_ram_u16(0x0800) == 0x7777 {
            magic_seen = true;
        }
        if target.sim.resets() > 0 {
            break;
        }
    }
    assert!(magic_seen, "0x7777 never appeared at 0x0800");
    assert_eq!(target.sim.resets(), 1, "no watchdog reset");
    // Without Caterina in simavr the application starts again, attaches,
    // and the host's new session hears why it reset.
    target.run_ms(200);
    let boot = target.take().iter().find_map(|t| match &t.message {
        DeviceMessage::Event(Event::Boot { cause }) => Some(*cause),
        _ => None,
    });
    assert_eq!(boot, Some(ResetCause::Watchdog));
}
