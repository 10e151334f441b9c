//! The default transport: a USB serial port (CDC-ACM) on the ATmega32U4's
//! own USB controller, so the Touch Board needs nothing but its USB cable.
//!
//! [`device`] is the whole USB function on the controller's registers: bus
//! events, endpoint 0's standard and CDC requests, and the data endpoints;
//! [`descriptors`] holds what it tells the host, in flash. (A general USB
//! stack, usb-device and usbd-serial over a `UsbBus` for this controller,
//! took 11.8 kB of flash and 500 bytes of static RAM besides the queue for
//! this one fixed function; this takes 3.5 kB and 20 bytes.) Frames go into
//! a 256-byte queue and leave as bulk IN packets of up to 64 bytes whenever
//! the endpoint's bank is free; at 1 kHz a typical 28-byte sample frame
//! fits one packet per USB frame with room to spare, and the queue absorbs
//! the host's scheduling gaps (about 9 ms of samples).
//!
//! The endpoint banks are single (EPBK = 0): double banking would let one
//! packet wait while another is sent, which the queue already does in RAM,
//! and it is the one mode the simulator models.
//!
//! Frames are only queued while a host has the port open (configured, with
//! DTR set): with nobody reading, they would be stale by the time someone
//! opens the port, and the sample counter still shows the gap.

mod bits;
mod descriptors;
mod device;

use crate::rt::ring::Ring;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use device::Port;
use mocas_firmware::Transport;
use mocas_protocol::link;

/// Full-speed bulk packets.
const PACKET: usize = descriptors::PACKET as usize;

/// Frames waiting for the bulk IN endpoint. Used by the main loop alone.
static TX: Ring<256> = Ring::new();

/// Powers up the controller and attaches, with the function's state in
/// static storage, and returns the transport over it. Call once, before
/// interrupts are enabled. Not inlined, for the reason `main.rs` gives for
/// `init_app`.
#[inline(never)]
pub fn init() -> UsbSerial {
    static mut PORT: MaybeUninit<Port> = MaybeUninit::uninit();
    // Safety: `main` calls this once, before interrupts are enabled, so
    // nothing else holds a reference into PORT; it is written before the
    // reference to it is made.
    let port = unsafe { (*addr_of_mut!(PORT)).write(Port::new(chip_serial())) };
    UsbSerial {
        port,
        was_open: false,
        opened: false,
        last_poll_us: 0,
    }
}

/// The chip's own serial number: the ten bytes at 0x0E to 0x17 of the
/// ATmega32U4's signature row (read as the datasheet's "Reading the
/// Signature Row from Software" describes; LUFA's internal serial uses the
/// same bytes), sent as 20 hex digits. Gives each board its own USB serial,
/// so udev and `/dev/serial/by-id` tell boards apart. Called once, before
/// interrupts are enabled (the read must follow the SPMCSR write within
/// three cycles).
fn chip_serial() -> [u8; 10] {
    let mut bytes = [0u8; 10];
    let mut i = 0;
    while i < 10 {
        bytes[i] = signature_byte(0x0E + i as u8);
        i += 1;
    }
    bytes
}

/// One byte of the signature row: SIGRD | SPMEN into SPMCSR (I/O 0x37),
/// then LPM from the byte's address.
fn signature_byte(address: u8) -> u8 {
    let value: u8;
    // Safety: reads only; Z is the byte address, and no interrupt can run
    // between the two instructions (interrupts are still off).
    unsafe {
        core::arch::asm!(
            "out 0x37, {command}",
            "lpm {value}, Z",
            command = in(reg) 0x21u8,
            value = out(reg) value,
            in("Z") u16::from(address),
        );
    }
    value
}

/// The USB serial port as the firmware's transport.
pub struct UsbSerial {
    port: &'static mut Port,
    /// Whether the port was open at the last poll.
    was_open: bool,
    /// The port opened since [`UsbSerial::take_opened`] last looked.
    opened: bool,
    /// When the USB function was last polled (µs).
    last_poll_us: u32,
}

impl UsbSerial {
    /// Serves the USB bus: the next IN packet from the queue, bus events
    /// and control requests, and any OUT packet, whose bytes land in
    /// `received` (which must hold a whole packet, 64 bytes). Returns how
    /// many bytes arrived.
    pub fn receive(&mut self, received: &mut [u8]) -> usize {
        // The queue first: a frame just queued goes into the IN bank before
        // the poll, which it need not wait for.
        if !TX.is_empty() {
            // Straight from the queue, without a copy: the bytes up to the
            // end of its buffer (a frame that wraps around goes out as two
            // packets).
            let waiting = TX.contiguous();
            let sent = self.port.write_in(&waiting[..waiting.len().min(PACKET)]);
            TX.skip(sent);
            if !TX.is_empty() {
                // More than one packet waits: be woken when the bank frees.
                self.port.wake_when_in_free();
            }
        }
        let mut n = 0;
        // Every bus event raises a USB interrupt, which marks that a poll is
        // due; the main loop passes that need none (most of them) skip it.
        // A poll every 4 ms as well: a flag that is set in the moment
        // between a poll reading it and unmasking its interrupt raises no
        // new interrupt on a model that triggers on edges, as the
        // simulator's does (the chip's interrupts are levels).
        let now = crate::hal::clock::micros();
        if Port::needs_poll() || now.wrapping_sub(self.last_poll_us) >= 4000 {
            self.last_poll_us = now;
            self.port.poll();
            let open = self.port.listening();
            if !open {
                TX.clear();
            }
            self.opened |= open && !self.was_open;
            self.was_open = open;
            n = self.port.read_out(received);
            self.port.rearm();
        }
        n
    }

    /// Whether a host opened the port since the last call.
    pub fn take_opened(&mut self) -> bool {
        core::mem::replace(&mut self.opened, false)
    }

    /// Whether the host did the bootloader touch: 1200 baud, then DTR
    /// dropped (closing the port at 1200 baud does both).
    pub fn bootloader_touched(&self) -> bool {
        self.port.baud() == link::BOOTLOADER_TOUCH_BAUD && !self.port.dtr()
    }

    /// Gives the host a few milliseconds to collect what is queued (before
    /// a reset): each pass sends at most one packet.
    pub fn flush(&mut self) {
        let mut scratch = [0u8; PACKET];
        for _ in 0..32 {
            if TX.is_empty() {
                return;
            }
            crate::hal::watchdog::feed();
            self.receive(&mut scratch);
            // About 250 µs a pass at 16 MHz.
            avr_device::asm::delay_cycles(4000);
        }
    }
}

impl Transport for UsbSerial {
    fn send(&mut self, frame: &[u8]) -> bool {
        if !self.port.listening() {
            // Nobody reads: drop it here rather than queue stale frames.
            return true;
        }
        TX.push_all(frame)
    }
}
