//! A USB host for the firmware in simavr: enumeration, the CDC-ACM class
//! requests, and bulk transfers, through the ioctls of simavr's ATmega32U4
//! USB model (`avr_usb.c`).
//!
//! What the model does and does not do, and how the host copes:
//! - Transfers are ioctls on "pipes" (endpoint numbers): SETUP, READ (an IN
//!   transaction), WRITE (an OUT transaction), and RESET (a bus reset). A
//!   READ or WRITE answers NAK (−2) while the firmware is not ready and
//!   STALL (−3) when it stalled the endpoint. A bulk IN that would NAK reads
//!   as success with zero bytes instead.
//! - Endpoint 0 has one buffer for both directions, and a SETUP does not
//!   make later OUT data wait for the firmware to read it. So after every
//!   SETUP the host waits until the firmware has cleared RXSTPI, and after
//!   every OUT on endpoint 0 until it has cleared RXOUTI, reading those
//!   flags from the model's endpoint state (the layout of simavr 1.2.7's
//!   `struct _epstate`, which this crate pins). Other waits are for NAKs
//!   to end.
//! - VBUS (`AVR_IOCTL_USB_VBUS`) is declared but not implemented: the host
//!   writes USBSTA.VBUS and USBINT.VBUSTI itself to plug and unplug.
//! - No SOF, no frame counter, no data toggles, no suspend or resume, no
//!   detach: none of that can be tested here. Endpoints 0–4 only.
//! - Nothing in the model charges bus time: a packet moves the instant the
//!   host asks. The host polls bulk IN every [`POLL_US`].

use std::fmt;

/// How often the host polls the bulk IN endpoint and offers bulk OUT data,
/// µs of simulated time. A full-speed host controller with a read queued
/// polls several times a millisecond; an eighth of a millisecond is a
/// conservative stand-in.
pub const POLL_US: u64 = 125;

// simavr's ioctl codes (function-like macros, so not in the bindings).
pub(crate) const IOCTL_USB_GETIRQ: u32 = ioctl(b'u', b's', b'b', b' ');
const IOCTL_USB_WRITE: u32 = ioctl(b'u', b's', b'b', b'w');
const IOCTL_USB_READ: u32 = ioctl(b'u', b's', b'b', b'r');
const IOCTL_USB_SETUP: u32 = ioctl(b'u', b's', b'b', b's');
const IOCTL_USB_RESET: u32 = ioctl(b'u', b's', b'b', b'R');
/// `USB_IRQ_ATTACH`: raised when the firmware clears UDCON.DETACH.
pub(crate) const USB_IRQ_ATTACH: i32 = 0;
const NAK: i32 = -2;
const STALL: i32 = -3;

const fn ioctl(a: u8, b: u8, c: u8, d: u8) -> u32 {
    ((a as u32) << 24) | ((b as u32) << 16) | ((c as u32) << 8) | d as u32
}

/// USBSTA and USBINT (data-space addresses): VBUS level and its change flag.
pub(crate) const USBSTA: u16 = 0xD9;
pub(crate) const USBINT: u16 = 0xDA;
/// UDCON: bit 0 is DETACH.
pub(crate) const UDCON: u16 = 0xE0;

// UEINTX bits in the model's endpoint state.
pub(crate) const RXOUTI: u8 = 1 << 2;
pub(crate) const RXSTPI: u8 = 1 << 3;

/// The Touch Board's sketch IDs.
pub use mocas_protocol::link::{USB_PID_FIRMWARE as PID, USB_VID as VID};

/// What can go wrong on the simulated bus.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum UsbError {
    /// The device stalled the request.
    Stall(&'static str),
    /// The device did not finish a stage in time (simulated time).
    Timeout(&'static str),
    /// A descriptor or answer that does not parse or is not what a CDC-ACM
    /// Touch Board sends.
    Bad(String),
    /// simavr refused the ioctl.
    Model(i32),
}

impl fmt::Display for UsbError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UsbError::Stall(what) => write!(f, "device stalled {what}"),
            UsbError::Timeout(what) => write!(f, "timeout waiting for {what}"),
            UsbError::Bad(what) => write!(f, "bad answer: {what}"),
            UsbError::Model(code) => write!(f, "simavr USB ioctl failed ({code})"),
        }
    }
}

impl std::error::Error for UsbError {}

/// A SETUP packet.
#[derive(Clone, Copy, Debug)]
pub struct Setup {
    /// bmRequestType.
    pub request_type: u8,
    /// bRequest.
    pub request: u8,
    /// wValue.
    pub value: u16,
    /// wIndex.
    pub index: u16,
    /// wLength.
    pub length: u16,
}

impl Setup {
    /// The eight bytes on the wire.
    pub fn bytes(&self) -> [u8; 8] {
        let [v0, v1] = self.value.to_le_bytes();
        let [i0, i1] = self.index.to_le_bytes();
        let [l0, l1] = self.length.to_le_bytes();
        [self.request_type, self.request, v0, v1, i0, i1, l0, l1]
    }

    /// GET_DESCRIPTOR of `kind` (1 device, 2 configuration, 3 string).
    pub fn get_descriptor(kind: u8, index: u8, language: u16, length: u16) -> Self {
        Setup {
            request_type: 0x80,
            request: 6,
            value: (u16::from(kind) << 8) | u16::from(index),
            index: language,
            length,
        }
    }
}

/// What enumeration learned about the device.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Enumeration {
    /// idVendor.
    pub vid: u16,
    /// idProduct.
    pub pid: u16,
    /// bDeviceClass.
    pub device_class: u8,
    /// bMaxPacketSize0.
    pub max_packet_0: u8,
    /// The manufacturer string.
    pub manufacturer: String,
    /// The product string.
    pub product: String,
    /// The serial-number string.
    pub serial: String,
    /// The CDC communication interface's number.
    pub comm_interface: u8,
    /// The notification (interrupt IN) endpoint.
    pub notify_in: u8,
    /// The data interface's bulk IN endpoint.
    pub bulk_in: u8,
    /// The data interface's bulk OUT endpoint.
    pub bulk_out: u8,
    /// The address the host gave.
    pub address: u8,
    /// Line coding read back after SET_LINE_CODING (7 bytes).
    pub line_coding: Vec<u8>,
}

/// The host side of one attached device: what enumeration found and the
/// bulk traffic counters.
#[derive(Clone, Debug, Default)]
pub struct UsbHost {
    /// Attach interrupts seen (one per firmware start).
    pub attaches: u32,
    /// Attaches already enumerated (or failed).
    pub(crate) handled_attaches: u32,
    /// Set up and open (configured, DTR raised).
    pub enumeration: Option<Enumeration>,
    /// The last enumeration failure.
    pub error: Option<UsbError>,
    /// Bytes waiting to go out on bulk OUT.
    pub(crate) pending_out: std::collections::VecDeque<u8>,
    /// Bulk IN packets received.
    pub packets_in: u64,
    /// Bulk OUT packets the device took.
    pub packets_out: u64,
    /// Enumerate on attach (on by default; a test that drives enumeration
    /// itself turns it off).
    pub auto_enumerate: bool,
}

/// The transfers of a USB host, in terms of a device model that runs in
/// steps. [`crate::simavr::Simulation`] implements it.
pub trait UsbBus {
    /// Runs the device for about `us` microseconds.
    fn usb_step(&mut self, us: u64);
    /// One ioctl on `pipe` with `buf` (in and out).
    fn usb_ioctl(&mut self, code: u32, pipe: u8, buf: &mut [u8; 64], size: usize) -> i32;
    /// Bytes written back by the last READ ioctl.
    fn usb_last_size(&self) -> usize;
    /// UEINTX of endpoint 0 as the model holds it.
    fn ep0_flags(&self) -> u8;
}

/// Waits (running the device) until `done` or `limit_us` passes.
fn wait_for<B: UsbBus + ?Sized>(
    bus: &mut B,
    what: &'static str,
    limit_us: u64,
    mut done: impl FnMut(&mut B) -> Result<bool, UsbError>,
) -> Result<(), UsbError> {
    let step = 10;
    let mut waited = 0;
    loop {
        if done(bus)? {
            return Ok(());
        }
        if waited >= limit_us {
            return Err(UsbError::Timeout(what));
        }
        bus.usb_step(step);
        waited += step;
    }
}

/// How long a control stage may take. The firmware serves the bus from its
/// main loop, which is busy at most a millisecond at a time.
const STAGE_LIMIT_US: u64 = 50_000;

/// Sends a SETUP and waits until the firmware has taken it.
fn setup<B: UsbBus + ?Sized>(bus: &mut B, packet: &Setup) -> Result<(), UsbError> {
    let mut buf = [0u8; 64];
    buf[..8].copy_from_slice(&packet.bytes());
    let code = bus.usb_ioctl(IOCTL_USB_SETUP, 0, &mut buf, 8);
    if code < 0 {
        return Err(UsbError::Model(code));
    }
    wait_for(bus, "the SETUP to be read", STAGE_LIMIT_US, |b| {
        Ok(b.ep0_flags() & RXSTPI == 0)
    })
}

/// One READ or WRITE ioctl: the size the model reports, or `None` for a NAK.
fn transact<B: UsbBus + ?Sized>(
    bus: &mut B,
    code: u32,
    pipe: u8,
    buf: &mut [u8; 64],
    size: usize,
    what: &'static str,
) -> Result<Option<usize>, UsbError> {
    match bus.usb_ioctl(code, pipe, buf, size) {
        NAK => Ok(None),
        STALL => Err(UsbError::Stall(what)),
        code if code < 0 => Err(UsbError::Model(code)),
        _ => Ok(Some(bus.usb_last_size().min(64))),
    }
}

/// Repeats a transaction on endpoint 0 until the firmware stops NAKing it;
/// returns the size.
fn transact_ep0<B: UsbBus + ?Sized>(
    bus: &mut B,
    code: u32,
    buf: &mut [u8; 64],
    size: usize,
    what: &'static str,
) -> Result<usize, UsbError> {
    let mut got = 0;
    wait_for(bus, what, STAGE_LIMIT_US, |b| {
        match transact(b, code, 0, buf, size, what)? {
            Some(n) => {
                got = n;
                Ok(true)
            }
            None => Ok(false),
        }
    })?;
    Ok(got)
}

/// A control transfer with an IN data stage; returns the data.
pub fn control_in<B: UsbBus + ?Sized>(bus: &mut B, packet: &Setup) -> Result<Vec<u8>, UsbError> {
    setup(bus, packet)?;
    let mut data = Vec::new();
    loop {
        let mut buf = [0u8; 64];
        let n = transact_ep0(bus, IOCTL_USB_READ, &mut buf, 64, "IN data on endpoint 0")?;
        data.extend_from_slice(&buf[..n]);
        if n < 64 || data.len() >= usize::from(packet.length) {
            break;
        }
    }
    // Status stage: a zero-length OUT, then wait for the firmware to take it.
    transact_ep0(bus, IOCTL_USB_WRITE, &mut [0u8; 64], 0, "the status OUT")?;
    wait_for(bus, "the status OUT to be read", STAGE_LIMIT_US, |b| {
        Ok(b.ep0_flags() & RXOUTI == 0)
    })?;
    Ok(data)
}

/// A control transfer with an optional OUT data stage.
pub fn control_out<B: UsbBus + ?Sized>(bus: &mut B, packet: &Setup, data: &[u8]) -> Result<(), UsbError> {
    setup(bus, packet)?;
    for chunk in data.chunks(64) {
        let mut buf = [0u8; 64];
        buf[..chunk.len()].copy_from_slice(chunk);
        transact_ep0(bus, IOCTL_USB_WRITE, &mut buf, chunk.len(), "OUT data on endpoint 0")?;
        wait_for(bus, "OUT data to be read", STAGE_LIMIT_US, |b| {
            Ok(b.ep0_flags() & RXOUTI == 0)
        })?;
    }
    // Status stage: a zero-length IN.
    let size = transact_ep0(bus, IOCTL_USB_READ, &mut [0u8; 64], 64, "the status IN")?;
    if size != 0 {
        return Err(UsbError::Bad(format!("status stage carried {size} bytes")));
    }
    Ok(())
}

/// A bus reset.
pub fn bus_reset<B: UsbBus + ?Sized>(bus: &mut B) -> Result<(), UsbError> {
    let mut buf = [0u8; 64];
    let code = bus.usb_ioctl(IOCTL_USB_RESET, 0, &mut buf, 0);
    if code < 0 {
        return Err(UsbError::Model(code));
    }
    // Reset recovery (USB 2.0 section 9.2.6.2 allows the device 10 ms).
    bus.usb_step(10_000);
    Ok(())
}

fn string<B: UsbBus + ?Sized>(bus: &mut B, index: u8, language: u16) -> Result<String, UsbError> {
    if index == 0 {
        return Ok(String::new());
    }
    let d = control_in(bus, &Setup::get_descriptor(3, index, language, 255))?;
    if d.len() < 2 || d[1] != 3 || usize::from(d[0]) != d.len() || d.len() % 2 != 0 {
        return Err(UsbError::Bad(format!("string descriptor {index}: {d:02x?}")));
    }
    let units: Vec<u16> = d[2..].chunks(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
    String::from_utf16(&units).map_err(|_| UsbError::Bad(format!("string {index} is not UTF-16")))
}

/// CDC line coding: 115200 baud, one stop bit, no parity, 8 data bits.
pub fn line_coding(baud: u32) -> [u8; 7] {
    let b = baud.to_le_bytes();
    [b[0], b[1], b[2], b[3], 0, 0, 8]
}

/// SET_LINE_CODING to the communication interface.
pub fn set_line_coding<B: UsbBus + ?Sized>(bus: &mut B, interface: u8, baud: u32) -> Result<(), UsbError> {
    let packet = Setup {
        request_type: 0x21,
        request: 0x20,
        value: 0,
        index: u16::from(interface),
        length: 7,
    };
    control_out(bus, &packet, &line_coding(baud))
}

/// SET_CONTROL_LINE_STATE: DTR (bit 0) and RTS (bit 1).
pub fn set_control_lines<B: UsbBus + ?Sized>(bus: &mut B, interface: u8, dtr: bool, rts: bool) -> Result<(), UsbError> {
    let packet = Setup {
        request_type: 0x21,
        request: 0x22,
        value: u16::from(dtr) | (u16::from(rts) << 1),
        index: u16::from(interface),
        length: 0,
    };
    control_out(bus, &packet, &[])
}

/// What a Linux host does when a CDC-ACM device appears and a program opens
/// its port: reset, device descriptor, address, configuration descriptor,
/// strings, SET_CONFIGURATION, then line coding and DTR/RTS.
pub fn enumerate<B: UsbBus + ?Sized>(bus: &mut B, address: u8) -> Result<Enumeration, UsbError> {
    bus_reset(bus)?;
    let first = control_in(bus, &Setup::get_descriptor(1, 0, 0, 64))?;
    if first.len() < 8 || first[0] != 18 || first[1] != 1 {
        return Err(UsbError::Bad(format!("device descriptor {first:02x?}")));
    }
    control_out(
        bus,
        &Setup {
            request_type: 0x00,
            request: 5,
            value: u16::from(address),
            index: 0,
            length: 0,
        },
        &[],
    )?;
    // SET_ADDRESS recovery interval (USB 2.0 section 9.2.6.3).
    bus.usb_step(2_000);
    let device = control_in(bus, &Setup::get_descriptor(1, 0, 0, 18))?;
    if device.len() != 18 || device[0] != 18 || device[1] != 1 {
        return Err(UsbError::Bad(format!("device descriptor {device:02x?}")));
    }
    let mut e = Enumeration {
        vid: u16::from_le_bytes([device[8], device[9]]),
        pid: u16::from_le_bytes([device[10], device[11]]),
        device_class: device[4],
        max_packet_0: device[7],
        address,
        ..Enumeration::default()
    };
    let head = control_in(bus, &Setup::get_descriptor(2, 0, 0, 9))?;
    if head.len() != 9 || head[1] != 2 {
        return Err(UsbError::Bad(format!("configuration descriptor {head:02x?}")));
    }
    let total = u16::from_le_bytes([head[2], head[3]]);
    let config = control_in(bus, &Setup::get_descriptor(2, 0, 0, total))?;
    if config.len() != usize::from(total) {
        return Err(UsbError::Bad(format!(
            "configuration descriptor: {} of {total} bytes",
            config.len()
        )));
    }
    parse_configuration(&config, &mut e)?;
    let languages = control_in(bus, &Setup::get_descriptor(3, 0, 0, 255))?;
    if languages.len() < 4 || languages[1] != 3 {
        return Err(UsbError::Bad(format!("language list {languages:02x?}")));
    }
    let language = u16::from_le_bytes([languages[2], languages[3]]);
    e.manufacturer = string(bus, device[14], language)?;
    e.product = string(bus, device[15], language)?;
    e.serial = string(bus, device[16], language)?;
    control_out(
        bus,
        &Setup {
            request_type: 0x00,
            request: 9,
            value: u16::from(config[5]),
            index: 0,
            length: 0,
        },
        &[],
    )?;
    set_line_coding(bus, e.comm_interface, 115_200)?;
    e.line_coding = control_in(
        bus,
        &Setup {
            request_type: 0xA1,
            request: 0x21,
            value: 0,
            index: u16::from(e.comm_interface),
            length: 7,
        },
    )?;
    set_control_lines(bus, e.comm_interface, true, true)?;
    Ok(e)
}

/// Finds the CDC interfaces and their endpoints.
fn parse_configuration(config: &[u8], e: &mut Enumeration) -> Result<(), UsbError> {
    let mut at = 0;
    let mut class = 0u8;
    let mut found_comm = false;
    while at + 2 <= config.len() {
        let len = usize::from(config[at]);
        if len < 2 || at + len > config.len() {
            return Err(UsbError::Bad(format!("descriptor length {len} at {at}")));
        }
        let d = &config[at..at + len];
        match d[1] {
            4 if len >= 9 => {
                class = d[5];
                if class == 0x02 && !found_comm {
                    e.comm_interface = d[2];
                    found_comm = true;
                }
            }
            5 if len >= 7 => {
                let address = d[2];
                let kind = d[3] & 0x03;
                match (class, kind, address & 0x80 != 0) {
                    (0x02, 3, true) => e.notify_in = address,
                    (0x0A, 2, true) => e.bulk_in = address,
                    (0x0A, 2, false) => e.bulk_out = address,
                    _ => {}
                }
            }
            _ => {}
        }
        at += len;
    }
    if !found_comm || e.bulk_in == 0 || e.bulk_out == 0 {
        return Err(UsbError::Bad(format!("no CDC-ACM interfaces in {config:02x?}")));
    }
    Ok(())
}

/// One bulk IN poll: the packet's bytes, or `None` for a NAK (which the
/// model reports as zero bytes on a bulk endpoint).
pub(crate) fn poll_in<B: UsbBus + ?Sized>(bus: &mut B, endpoint: u8) -> Result<Option<Vec<u8>>, UsbError> {
    let mut buf = [0u8; 64];
    let n = transact(bus, IOCTL_USB_READ, endpoint & 0x7F, &mut buf, 64, "bulk IN")?;
    Ok(n.filter(|&n| n > 0).map(|n| buf[..n].to_vec()))
}

/// One bulk OUT packet of up to 64 bytes: `Ok(true)` if taken, `Ok(false)`
/// on a NAK.
pub(crate) fn send_out<B: UsbBus + ?Sized>(bus: &mut B, endpoint: u8, data: &[u8]) -> Result<bool, UsbError> {
    let mut buf = [0u8; 64];
    let n = data.len().min(64);
    buf[..n].copy_from_slice(&data[..n]);
    Ok(transact(bus, IOCTL_USB_WRITE, endpoint & 0x7F, &mut buf, n, "bulk OUT")?.is_some())
}
