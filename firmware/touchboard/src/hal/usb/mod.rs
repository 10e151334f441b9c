//! The default transport: a USB serial port (CDC-ACM) on the ATmega32U4's
//! own USB controller, so the Touch Board needs nothing but its USB cable.
//!
//! [`bus`] implements usb-device's bus on the controller; `usbd-serial`'s
//! CDC-ACM class provides the serial port. Frames go into a 256-byte queue
//! and leave as bulk IN packets of up to 64 bytes whenever the endpoint's
//! bank is free; at 1 kHz a typical 28-byte sample frame fits one packet per
//! USB frame with room to spare, and the queue absorbs the host's scheduling
//! gaps (about 9 ms of samples).
//!
//! The endpoint banks are single (EPBK = 0): double banking would let one
//! packet wait while another is sent, which the queue already does in RAM,
//! and it is the one mode the simulator models.
//!
//! Frames are only queued while a host has the port open (configured, with
//! DTR set): with nobody reading, they would be stale by the time someone
//! opens the port, and the sample counter still shows the gap.

mod bits;
mod bus;

use crate::rt::ring::Ring;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use mocas_firmware::Transport;
use mocas_protocol::link;
use usb_device::bus::UsbBusAllocator;
use usb_device::device::{StringDescriptors, UsbDevice, UsbDeviceBuilder, UsbDeviceState, UsbVidPid};
use usbd_serial::CdcAcmClass;

pub use bus::Bus;

/// The Touch Board's sketch-mode USB IDs (`mocas_protocol::link`).
const VID_PID: UsbVidPid = UsbVidPid(link::USB_VID, link::USB_PID_FIRMWARE);
/// Full-speed bulk packets: the largest the controller's endpoints 2 to 6
/// and a full-speed bulk endpoint allow.
const PACKET: usize = 64;

/// Frames waiting for the bulk IN endpoint. Used by the main loop alone.
static TX: Ring<256> = Ring::new();

/// The device half of the USB function: descriptors, strings and the
/// standard requests.
pub type Device<'a> = UsbDevice<'a, Bus>;
/// The CDC-ACM half: the serial port's endpoints and line state.
pub type Serial<'a> = CdcAcmClass<'a, Bus>;

/// Builds the bus, the CDC-ACM function and the device (attached on the
/// first poll) in static storage, and returns the transport over them.
/// Call once. Not inlined, for the reason `main.rs` gives for `init_app`.
///
/// Static rather than on `main`'s stack: the AVR reaches a stack slot more
/// than 63 bytes into the frame only through a pointer adjustment with
/// interrupts off, so every access `main` made to these 200-odd bytes (and
/// to its other locals pushed past them) cost several instructions; an
/// absolute address costs one.
#[inline(never)]
pub fn init() -> UsbSerial<'static, 'static> {
    static mut BUS: MaybeUninit<UsbBusAllocator<Bus>> = MaybeUninit::uninit();
    static mut DEVICE: MaybeUninit<Device<'static>> = MaybeUninit::uninit();
    static mut CLASS: MaybeUninit<Serial<'static>> = MaybeUninit::uninit();
    // Safety: `main` calls this once, before interrupts are enabled, so
    // nothing else holds a reference into these statics; each is written
    // before the reference to it is made.
    unsafe {
        let bus: &'static UsbBusAllocator<Bus> = (*addr_of_mut!(BUS)).write(Bus::new());
        let (device, class) = build(bus);
        let device = (*addr_of_mut!(DEVICE)).write(device);
        let class = (*addr_of_mut!(CLASS)).write(class);
        UsbSerial::new(device, class)
    }
}

/// The chip's own serial number as 20 hex digits: the ten bytes at 0x0E to
/// 0x17 of the ATmega32U4's signature row (read as the datasheet's "Reading
/// the Signature Row from Software" describes; LUFA's internal serial uses
/// the same bytes). Gives each board its own USB serial, so udev and
/// `/dev/serial/by-id` tell boards apart. Called once, before interrupts
/// are enabled (the read must follow the SPMCSR write within three cycles).
fn chip_serial() -> &'static str {
    static mut TEXT: [u8; 20] = [0; 20];
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    // Safety: called once from `init`, before anything else can see TEXT.
    let text = unsafe { &mut *addr_of_mut!(TEXT) };
    let mut i = 0;
    while i < 10 {
        let byte = signature_byte(0x0E + i as u8);
        text[2 * i] = HEX[usize::from(byte >> 4)];
        text[2 * i + 1] = HEX[usize::from(byte & 0x0F)];
        i += 1;
    }
    // Safety: every byte is an ASCII hex digit.
    unsafe { core::str::from_utf8_unchecked(text) }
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

fn build(bus: &UsbBusAllocator<Bus>) -> (Device<'_>, Serial<'_>) {
    let class = CdcAcmClass::new(bus, PACKET as u16);
    let strings = StringDescriptors::default()
        .manufacturer("Bare Conductive")
        .product("Touch Board (mocas)")
        .serial_number(chip_serial());
    let device = UsbDeviceBuilder::new(bus, VID_PID)
        .device_class(usbd_serial::USB_CLASS_CDC)
        .max_packet_size_0(PACKET as u8)
        .and_then(|b| b.strings(&[strings]));
    // Neither call can fail with these constants (64 is a valid control
    // packet size, one language is within the limit).
    match device {
        Ok(builder) => (builder.build(), class),
        Err(_) => unreachable_without_panic(),
    }
}

/// The USB serial port as the firmware's transport.
pub struct UsbSerial<'d, 'a> {
    device: &'d mut Device<'a>,
    class: &'d mut Serial<'a>,
    /// Whether the port was open at the last poll.
    was_open: bool,
    /// The port opened since [`UsbSerial::take_opened`] last looked.
    opened: bool,
    /// When the USB stack was last polled (µs).
    last_poll_us: u32,
}

impl<'d, 'a> UsbSerial<'d, 'a> {
    fn new(device: &'d mut Device<'a>, class: &'d mut Serial<'a>) -> Self {
        UsbSerial {
            device,
            class,
            was_open: false,
            opened: false,
            last_poll_us: 0,
        }
    }

    /// Whether a host has the port open.
    fn listening(&self) -> bool {
        self.device.state() == UsbDeviceState::Configured && self.class.dtr()
    }

    /// Serves the USB bus: control requests, the next IN packet from the
    /// queue, and any OUT packet, whose bytes land in `received` (which
    /// must hold a whole packet, 64 bytes). Returns how many bytes arrived.
    pub fn receive(&mut self, received: &mut [u8]) -> usize {
        // The queue first: a frame just queued goes into the IN bank before
        // the USB stack's poll, which it need not wait for.
        if !TX.is_empty() {
            let endpoint = self.class.write_ep().address().index();
            let bus = self.device.bus();
            if bus.in_ready(endpoint) {
                // Straight from the queue, without a copy: the bytes up to
                // the end of its buffer (a frame that wraps around goes out
                // as two packets).
                let waiting = TX.contiguous();
                let n = waiting.len().min(PACKET);
                if let Ok(sent) = self.class.write_packet(&waiting[..n]) {
                    TX.skip(sent);
                }
            }
            if !TX.is_empty() {
                // More than one packet waits: be woken when the bank frees.
                bus.wake_when_free(endpoint);
            }
        }
        let mut n = 0;
        // Every bus event raises a USB interrupt, which marks that a poll is
        // due; the main loop passes that need none (most of them) skip the
        // USB stack. A poll every 4 ms as well: a flag that is set in the
        // moment between a poll reading it and unmasking its interrupt
        // raises no new interrupt on a model that triggers on edges, as the
        // simulator's does (the chip's interrupts are levels).
        let now = crate::hal::clock::micros();
        if self.device.bus().needs_poll() || now.wrapping_sub(self.last_poll_us) >= 4000 {
            self.last_poll_us = now;
            self.device.poll(&mut [&mut *self.class]);
            let open = self.listening();
            if !open {
                TX.clear();
            }
            self.opened |= open && !self.was_open;
            self.was_open = open;
            n = self.class.read_packet(received).unwrap_or(0);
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
        self.class.line_coding().data_rate() == link::BOOTLOADER_TOUCH_BAUD && !self.class.dtr()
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

impl Transport for UsbSerial<'_, '_> {
    fn send(&mut self, frame: &[u8]) -> bool {
        if !self.listening() {
            // Nobody reads: drop it here rather than queue stale frames.
            return true;
        }
        TX.push_all(frame)
    }
}

/// For results that cannot be errors: loops instead of panicking (a panic
/// handler pulls in formatting code; a loop lets the watchdog reset).
fn unreachable_without_panic() -> ! {
    loop {
        avr_device::asm::nop();
    }
}
