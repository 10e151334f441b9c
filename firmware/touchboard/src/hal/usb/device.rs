//! The ATmega32U4's USB controller as one CDC-ACM function: the bus events,
//! endpoint 0's standard and CDC requests, and the data endpoints'
//! registers.
//!
//! Everything runs in the main loop. The two USB interrupt handlers only
//! wake it: each masks the interrupt sources it saw (they are level
//! triggered and stay raised until served) and [`rearm`] unmasks them. The
//! endpoint handler saves and restores `UENUM`, so it may interrupt any
//! sequence here without changing which endpoint that sequence talks to.
//!
//! A control transfer is served in one go, as LUFA's and the Arduino core's
//! are: the SETUP is read, then each data and status stage is waited for in
//! turn. On a real bus the host runs the stages back to back, a few
//! microseconds to a frame apart; a host that stops answering costs at most
//! [`STAGE_LIMIT_US`] a stage, and a new SETUP or a bus reset ends the wait
//! at once.

use super::bits::*;
use super::descriptors::{self as desc, flash_byte, PACKET};
use crate::hal::regs::{self, write_reg};
use crate::hal::{clock, sleep};
use crate::rt::shared::{SharedBool, SharedU8};

/// Endpoints configured, one bit each; the endpoint interrupt handler masks
/// only these (selecting a missing endpoint is undefined).
static CONFIGURED: SharedU8 = SharedU8::new(0);
/// Set by the interrupt handlers when they mask interrupt sources; the next
/// poll unmasks them.
static MASKED: SharedBool = SharedBool::new(false);

/// The longest wait for one stage of a control transfer. USB 2.0 section
/// 9.2.6.4 gives the device up to 50 ms for a status stage; the host is
/// quicker than that with its own stages.
const STAGE_LIMIT_US: u32 = 50_000;

// Standard requests (USB 2.0 table 9-4).
const GET_STATUS: u8 = 0;
const CLEAR_FEATURE: u8 = 1;
const SET_FEATURE: u8 = 3;
const SET_ADDRESS: u8 = 5;
const GET_DESCRIPTOR: u8 = 6;
const GET_CONFIGURATION: u8 = 8;
const SET_CONFIGURATION: u8 = 9;
const GET_INTERFACE: u8 = 10;
const SET_INTERFACE: u8 = 11;
// CDC PSTN requests (PSTN 1.2 table 13).
const SET_LINE_CODING: u8 = 0x20;
const GET_LINE_CODING: u8 = 0x21;
const SET_CONTROL_LINE_STATE: u8 = 0x22;
const SEND_BREAK: u8 = 0x23;
// bmRequestType (USB 2.0 table 9-2): direction, type, recipient.
const TO_DEVICE: u8 = 0x00;
const TO_INTERFACE: u8 = 0x01;
const TO_ENDPOINT: u8 = 0x02;
const FROM_DEVICE: u8 = 0x80;
const FROM_INTERFACE: u8 = 0x81;
const FROM_ENDPOINT: u8 = 0x82;
const CLASS_TO_INTERFACE: u8 = 0x21;
const CLASS_FROM_INTERFACE: u8 = 0xA1;
/// Feature selector ENDPOINT_HALT (USB 2.0 table 9-6).
const ENDPOINT_HALT: u8 = 0;

/// The line coding a port starts with: 9600 baud, 8N1 (PSTN 1.2 table 17:
/// dwDTERate, bCharFormat, bParityType, bDataBits). Not 1200 baud, which
/// is the bootloader touch.
const DEFAULT_LINE_CODING: [u8; 7] = [0x80, 0x25, 0, 0, 0, 0, 8];

/// The USB function's state. Owned by the main loop.
pub struct Port {
    /// What the host last set with SET_LINE_CODING, read back unchanged.
    line_coding: [u8; 7],
    /// The chip's signature-row serial bytes, sent as hex digits.
    serial: [u8; 10],
    /// SET_CONFIGURATION 1 received since the last bus reset.
    configured: bool,
    /// DTR, from SET_CONTROL_LINE_STATE: a program has the port open.
    dtr: bool,
    /// Suspended or unplugged: the USB clock is frozen.
    suspended: bool,
}

/// What an IN data stage sends.
#[derive(Clone, Copy)]
enum Reply {
    /// `len` bytes of flash at `at`.
    Flash { at: u16, len: u16 },
    /// A string descriptor of the ASCII text of `chars` bytes at `at`.
    Text { at: u16, chars: u8 },
    /// The serial-number string descriptor.
    Serial,
    /// Up to 7 bytes from RAM.
    Bytes { data: [u8; 7], len: u8 },
}

impl Reply {
    fn len(&self) -> u16 {
        match *self {
            Reply::Flash { len, .. } => len,
            Reply::Text { chars, .. } => 2 + 2 * u16::from(chars),
            Reply::Serial => 2 + 2 * 20,
            Reply::Bytes { len, .. } => u16::from(len),
        }
    }

    /// Byte `i` (below [`Reply::len`]). Strings are UTF-16LE: for ASCII the
    /// high byte of every unit is 0.
    fn byte(&self, i: u16, serial: &[u8; 10]) -> u8 {
        const HEX: &[u8; 16] = b"0123456789ABCDEF";
        let unit = i.wrapping_sub(2) / 2;
        match *self {
            Reply::Flash { at, .. } => flash_byte(at.wrapping_add(i)),
            Reply::Bytes { data, .. } => data.get(usize::from(i)).copied().unwrap_or(0),
            _ if i == 0 => self.len() as u8,
            _ if i == 1 => desc::STRING,
            _ if i & 1 == 1 => 0,
            Reply::Text { at, .. } => flash_byte(at.wrapping_add(unit)),
            Reply::Serial => {
                let byte = serial.get(usize::from(unit / 2)).copied().unwrap_or(0);
                let nibble = if unit & 1 == 0 { byte >> 4 } else { byte & 0x0F };
                HEX[usize::from(nibble)]
            }
        }
    }
}

/// Waits until endpoint 0 (selected) has one of the `want` flags; returns
/// the flags, or `None` if a new SETUP or a bus reset came first or the
/// stage took longer than [`STAGE_LIMIT_US`].
fn wait_ep0(want: u8) -> Option<u8> {
    let usb = regs::usb();
    let start = clock::micros();
    loop {
        let flags = usb.ueintx().read().bits();
        if flags & want != 0 {
            return Some(flags);
        }
        if flags & RXSTPI != 0
            || usb.udint().read().bits() & EORSTI != 0
            || clock::micros().wrapping_sub(start) > STAGE_LIMIT_US
        {
            return None;
        }
    }
}

/// The status stage of a request without data (or with OUT data): a
/// zero-length IN packet. Returns whether it was handed over.
fn status_in() -> bool {
    let ready = wait_ep0(TXINI).is_some();
    if ready {
        write_reg!(regs::usb().ueintx(), CTRL_CLEAR_TXINI);
    }
    ready
}

/// Clears device-level interrupt flags (read-modify-write: see bits.rs).
fn clear_device_flags(flags: u8) {
    let usb = regs::usb();
    let now = usb.udint().read().bits();
    write_reg!(usb.udint(), now & !flags);
}

fn pll_on() {
    let pll = regs::pll();
    write_reg!(pll.pllfrq(), PLLFRQ_48MHZ);
    write_reg!(pll.pllcsr(), PINDIV | PLLE);
    // Locks within about 100 µs; the watchdog covers a PLL that never does.
    while pll.pllcsr().read().bits() & PLOCK == 0 {}
}

/// Frees the data endpoints, from the top: the controller packs endpoint
/// banks into its dual-port RAM in endpoint order, and freeing one shifts
/// those above it (datasheet, "Endpoint memory allocation").
fn free_data_endpoints() {
    let usb = regs::usb();
    for index in [desc::IN_EP, desc::OUT_EP, desc::NOTIFY_EP] {
        write_reg!(usb.uenum(), index);
        write_reg!(usb.ueconx(), 0);
        write_reg!(usb.uecfg1x(), 0);
    }
    write_reg!(usb.uenum(), 0);
    CONFIGURED.set(1);
}

/// Enables endpoint `index` (selected after the call) with `UECFG0X` and
/// `UECFG1X` values, one bank (EPBK = 0; see mod.rs).
fn configure_endpoint(index: u8, cfg0: u8, size_code: u8) {
    let usb = regs::usb();
    write_reg!(usb.uenum(), index);
    write_reg!(usb.ueconx(), EPEN);
    write_reg!(usb.uecfg0x(), cfg0);
    write_reg!(usb.uecfg1x(), (size_code << EPSIZE_SHIFT) | ALLOC);
}

/// EPSIZE for 8 and for 64 bytes (8 << n bytes).
const SIZE_8: u8 = 0;
const SIZE_64: u8 = 3;

impl Port {
    /// Powers the controller up and attaches to the bus. Call once, with
    /// interrupts off (the serial number is read from the signature row).
    pub fn new(serial: [u8; 10]) -> Self {
        let usb = regs::usb();
        // Start from a disabled controller, whatever the bootloader left.
        write_reg!(usb.usbcon(), 0);
        write_reg!(usb.uhwcon(), UVREGE);
        // Enable with the clock still frozen, start the PLL, then unfreeze
        // (FRZCLK can change only while USBE = 1).
        write_reg!(usb.usbcon(), USBE | FRZCLK | OTGPADE);
        pll_on();
        write_reg!(usb.usbcon(), USBE | OTGPADE);
        let mut port = Port {
            line_coding: DEFAULT_LINE_CODING,
            serial,
            configured: false,
            dtr: false,
            suspended: false,
        };
        port.bus_reset();
        port.rearm();
        // Attach (full speed: LSM = 0). Like the Arduino core, attach
        // without waiting for VBUS: a board running from USB has it, and
        // VBUS changes are handled in `poll`.
        write_reg!(usb.udcon(), 0);
        port
    }

    /// Whether a host has the port open: configured, awake, DTR set.
    #[inline(always)]
    pub fn listening(&self) -> bool {
        self.configured && self.dtr && !self.suspended
    }

    /// The baud rate the host last set.
    pub fn baud(&self) -> u32 {
        let c = &self.line_coding;
        u32::from_le_bytes([c[0], c[1], c[2], c[3]])
    }

    /// DTR as the host last set it.
    pub fn dtr(&self) -> bool {
        self.dtr
    }

    /// Whether anything happened that a poll must look at: an interrupt
    /// handler masked a source, or VBUS changed (not an interrupt here).
    #[inline(always)]
    pub fn needs_poll() -> bool {
        MASKED.get() || regs::usb().usbint().read().bits() & VBUSTI != 0
    }

    /// After a bus reset: the default state, endpoint 0 only, address 0.
    fn bus_reset(&mut self) {
        let usb = regs::usb();
        clear_device_flags(EORSTI | SUSPI | WAKEUPI);
        self.configured = false;
        self.dtr = false;
        self.suspended = false;
        free_data_endpoints();
        write_reg!(usb.uenum(), 0);
        write_reg!(usb.ueconx(), 0);
        write_reg!(usb.uecfg1x(), 0);
        configure_endpoint(0, EPTYPE_CONTROL, SIZE_64);
        write_reg!(usb.udaddr(), 0);
    }

    fn suspend(&mut self) {
        let usb = regs::usb();
        // Wake-up must be armed before the clock stops (see `rearm`).
        clear_device_flags(SUSPI | WAKEUPI);
        self.suspended = true;
        write_reg!(usb.usbcon(), USBE | OTGPADE | FRZCLK);
        write_reg!(regs::pll().pllcsr(), PINDIV);
    }

    fn resume(&mut self) {
        pll_on();
        write_reg!(regs::usb().usbcon(), USBE | OTGPADE);
        clear_device_flags(SUSPI | WAKEUPI);
        self.suspended = false;
    }

    /// Serves bus events and endpoint 0. Call [`Port::rearm`] after it
    /// (and after reading the OUT endpoint).
    pub fn poll(&mut self) {
        let usb = regs::usb();
        if usb.usbint().read().bits() & VBUSTI != 0 {
            write_reg!(usb.usbint(), CLEAR_VBUSTI);
            if usb.usbsta().read().bits() & VBUS == 0 {
                // Unplugged (the board may run on its battery): detach, so
                // that plugging in again enumerates afresh.
                write_reg!(usb.udcon(), DETACH);
                self.configured = false;
                self.suspend();
                return;
            }
            if self.suspended {
                self.resume();
            }
            write_reg!(usb.udcon(), 0);
        }
        let device = usb.udint().read().bits();
        if device & EORSTI != 0 {
            if self.suspended {
                self.resume();
            }
            self.bus_reset();
        } else if self.suspended {
            if device & WAKEUPI != 0 {
                self.resume();
            }
            return;
        } else if device & SUSPI != 0 {
            self.suspend();
            return;
        }
        write_reg!(usb.uenum(), 0);
        if usb.ueintx().read().bits() & RXSTPI != 0 {
            self.on_setup();
        }
    }

    /// Unmasks what the interrupt handlers masked: bus reset and suspend
    /// (or only wake-up while suspended), SETUP on endpoint 0 and data on
    /// bulk OUT. (Bulk IN's bank-free interrupt is one shot:
    /// [`Port::wake_when_in_free`].)
    pub fn rearm(&self) {
        MASKED.set(false);
        let usb = regs::usb();
        if self.suspended {
            write_reg!(usb.udien(), WAKEUPE);
            return;
        }
        write_reg!(usb.udien(), EORSTE | SUSPE);
        write_reg!(usb.uenum(), 0);
        write_reg!(usb.ueienx(), RXSTPE);
        if self.configured {
            write_reg!(usb.uenum(), desc::OUT_EP);
            write_reg!(usb.ueienx(), RXOUTE);
        }
    }

    /// Reads a bulk OUT packet into `buf` (at least 64 bytes); returns its
    /// length, 0 when none waits.
    pub fn read_out(&self, buf: &mut [u8]) -> usize {
        if !self.configured || self.suspended {
            return 0;
        }
        let usb = regs::usb();
        write_reg!(usb.uenum(), desc::OUT_EP);
        if usb.ueintx().read().bits() & RXOUTI == 0 {
            return 0;
        }
        let n = usize::from(usb.uebclx().read().bits()).min(buf.len());
        write_reg!(usb.ueintx(), CLEAR_RXOUTI);
        for byte in &mut buf[..n] {
            *byte = usb.uedatx().read().bits();
        }
        write_reg!(usb.ueintx(), OUT_CLEAR_FIFOCON);
        n
    }

    /// Sends `data` (at most 64 bytes) as one bulk IN packet if the bank is
    /// free; returns how many bytes went.
    pub fn write_in(&self, data: &[u8]) -> usize {
        if !self.listening() {
            return 0;
        }
        let usb = regs::usb();
        write_reg!(usb.uenum(), desc::IN_EP);
        if usb.ueintx().read().bits() & TXINI == 0 {
            return 0;
        }
        let n = data.len().min(usize::from(PACKET));
        // IN: acknowledge TXINI, fill, then FIFOCON hands the bank over.
        write_reg!(usb.ueintx(), IN_CLEAR_TXINI);
        for &byte in &data[..n] {
            write_reg!(usb.uedatx(), byte);
        }
        write_reg!(usb.ueintx(), IN_CLEAR_FIFOCON);
        n
    }

    /// Interrupts once the bulk IN bank is free again (one shot: the
    /// interrupt handler masks it and [`Port::rearm`] leaves it off).
    pub fn wake_when_in_free(&self) {
        if self.listening() {
            let usb = regs::usb();
            write_reg!(usb.uenum(), desc::IN_EP);
            write_reg!(usb.ueienx(), TXINE);
        }
    }

    /// A SETUP waits on endpoint 0 (selected): read and answer it, or
    /// stall what this function does not support.
    fn on_setup(&mut self) {
        let usb = regs::usb();
        let mut setup = [0u8; 8];
        for byte in &mut setup {
            *byte = usb.uedatx().read().bits();
        }
        // Clearing RXSTPI acknowledges the SETUP. (A STALL asked for the
        // last request ends with this one's SETUP; clear it anyway.)
        write_reg!(usb.ueintx(), CLEAR_RXSTPI);
        write_reg!(usb.ueconx(), EPEN | STALLRQC);
        let [request_type, request, value, value_high, index, _, length_low, length_high] = setup;
        let length = u16::from_le_bytes([length_low, length_high]);
        let small = |data: [u8; 7], len: u8| Reply::Bytes { data, len };
        let reply = match (request_type, request) {
            (FROM_DEVICE, GET_DESCRIPTOR) => match (value_high, value) {
                (desc::DEVICE, 0) => Reply::Flash {
                    at: desc::DEVICE_DESCRIPTOR.address(),
                    len: 18,
                },
                (desc::CONFIGURATION, 0) => Reply::Flash {
                    at: desc::CONFIGURATION_DESCRIPTOR.address(),
                    len: desc::CONFIGURATION_DESCRIPTOR.len(),
                },
                (desc::STRING, 0) => Reply::Flash {
                    at: desc::LANGUAGES.address(),
                    len: 4,
                },
                (desc::STRING, 1) => Reply::Text {
                    at: desc::MANUFACTURER.address(),
                    chars: desc::MANUFACTURER.len() as u8,
                },
                (desc::STRING, 2) => Reply::Text {
                    at: desc::PRODUCT.address(),
                    chars: desc::PRODUCT.len() as u8,
                },
                (desc::STRING, 3) => Reply::Serial,
                // Anything else, the device qualifier among them (a
                // full-speed-only device stalls it, USB 2.0 section 9.6.2).
                _ => return self.stall(),
            },
            (FROM_DEVICE, GET_STATUS) | (FROM_INTERFACE, GET_STATUS) => small([0; 7], 2),
            (FROM_ENDPOINT, GET_STATUS) => match self.halted(index) {
                Some(halted) => small([u8::from(halted), 0, 0, 0, 0, 0, 0], 2),
                None => return self.stall(),
            },
            (FROM_DEVICE, GET_CONFIGURATION) => small([u8::from(self.configured), 0, 0, 0, 0, 0, 0], 1),
            (FROM_INTERFACE, GET_INTERFACE) if self.configured && index < 2 => small([0; 7], 1),
            (CLASS_FROM_INTERFACE, GET_LINE_CODING) if index == 0 => small(self.line_coding, 7),
            _ => {
                if !self.on_request_without_reply(request_type, request, value, index) {
                    self.stall();
                }
                return;
            }
        };
        self.send_in(reply, length);
    }

    /// Requests with no IN data: true if served.
    fn on_request_without_reply(&mut self, request_type: u8, request: u8, value: u8, index: u8) -> bool {
        let usb = regs::usb();
        match (request_type, request) {
            (TO_DEVICE, SET_ADDRESS) => {
                // UADD first; ADDEN only once the status stage has gone
                // (datasheet, "Address Setup").
                write_reg!(usb.udaddr(), value & 0x7F);
                if status_in() && wait_ep0(TXINI).is_some() {
                    write_reg!(usb.udaddr(), (value & 0x7F) | ADDEN);
                }
                true
            }
            (TO_DEVICE, SET_CONFIGURATION) if value <= 1 => {
                free_data_endpoints();
                self.configured = value == 1;
                self.dtr = false;
                if self.configured {
                    configure_endpoint(desc::NOTIFY_EP, EPTYPE_INTERRUPT | EPDIR_IN, SIZE_8);
                    configure_endpoint(desc::OUT_EP, EPTYPE_BULK, SIZE_64);
                    configure_endpoint(desc::IN_EP, EPTYPE_BULK | EPDIR_IN, SIZE_64);
                    write_reg!(usb.uenum(), 0);
                    CONFIGURED.set(0b1111);
                }
                status_in()
            }
            (TO_ENDPOINT, CLEAR_FEATURE) | (TO_ENDPOINT, SET_FEATURE) if value == ENDPOINT_HALT => {
                let number = index & 0x0F;
                if !self.configured || number == 0 || number > desc::IN_EP {
                    return false;
                }
                write_reg!(usb.uenum(), number);
                if request == SET_FEATURE {
                    write_reg!(usb.ueconx(), EPEN | STALLRQ);
                } else {
                    // Clearing a halt also restarts the data toggle (USB 2.0
                    // section 9.4.5).
                    write_reg!(usb.ueconx(), EPEN | STALLRQC | RSTDT);
                }
                write_reg!(usb.uenum(), 0);
                status_in()
            }
            (TO_INTERFACE, SET_INTERFACE) => self.configured && index < 2 && value == 0 && status_in(),
            (CLASS_TO_INTERFACE, SET_LINE_CODING) if index == 0 => {
                // The 7-byte OUT data stage, then a zero-length status IN.
                if wait_ep0(RXOUTI).is_some() {
                    let n = usize::from(usb.uebclx().read().bits()).min(7);
                    for byte in &mut self.line_coding[..n] {
                        *byte = usb.uedatx().read().bits();
                    }
                    write_reg!(usb.ueintx(), CLEAR_RXOUTI);
                    status_in();
                }
                true
            }
            (CLASS_TO_INTERFACE, SET_CONTROL_LINE_STATE) if index == 0 => {
                // wValue bit 0 is DTR (PSTN 1.2 table 18).
                self.dtr = value & 1 != 0;
                status_in()
            }
            (CLASS_TO_INTERFACE, SEND_BREAK) if index == 0 => status_in(),
            _ => false,
        }
    }

    /// Whether endpoint `address` is halted; `None` for one that does not
    /// exist (in this state).
    fn halted(&self, address: u8) -> Option<bool> {
        let number = address & 0x0F;
        if number > desc::IN_EP || (number != 0 && !self.configured) {
            return None;
        }
        let usb = regs::usb();
        write_reg!(usb.uenum(), number);
        let halted = usb.ueconx().read().bits() & STALLRQ != 0;
        write_reg!(usb.uenum(), 0);
        Some(halted)
    }

    /// Answers the request on endpoint 0 with STALL (cleared by the
    /// hardware at the next SETUP).
    fn stall(&self) {
        write_reg!(regs::usb().ueconx(), EPEN | STALLRQ);
    }

    /// An IN data stage of `reply`, cut to the host's `length`, then the
    /// host's zero-length status OUT. A short packet ends the data; a
    /// reply that fills whole packets and is shorter than asked for ends
    /// with an empty one (USB 2.0 section 8.5.3.2).
    fn send_in(&self, reply: Reply, length: u16) {
        let usb = regs::usb();
        if length == 0 {
            status_in();
            return;
        }
        let total = reply.len().min(length);
        let mut sent = 0u16;
        loop {
            let Some(flags) = wait_ep0(TXINI | RXOUTI) else {
                return;
            };
            if flags & RXOUTI != 0 {
                // The host ended the data stage early.
                break;
            }
            let n = (total - sent).min(u16::from(PACKET));
            for i in sent..sent + n {
                write_reg!(usb.uedatx(), reply.byte(i, &self.serial));
            }
            // Clearing TXINI sends the bank.
            write_reg!(usb.ueintx(), CTRL_CLEAR_TXINI);
            sent += n;
            if n < u16::from(PACKET) || sent == length {
                break;
            }
        }
        if wait_ep0(RXOUTI).is_some() {
            write_reg!(usb.ueintx(), CLEAR_RXOUTI);
        }
    }
}

// Device-level events (bus reset, suspend, wake-up): mask them all and let
// the main loop's poll deal with them and unmask.
#[avr_device::interrupt(atmega32u4)]
fn USB_GEN() {
    write_reg!(regs::usb().udien(), 0);
    MASKED.set(true);
    sleep::notify();
}

// Endpoint events: mask every configured endpoint's sources, leaving the
// endpoint selection as the interrupted code had it.
#[avr_device::interrupt(atmega32u4)]
fn USB_COM() {
    let usb = regs::usb();
    let selected = usb.uenum().read().bits();
    let configured = CONFIGURED.get();
    let mut index = 0;
    while index < 4 {
        if configured & (1 << index) != 0 {
            write_reg!(usb.uenum(), index);
            write_reg!(usb.ueienx(), 0);
        }
        index += 1;
    }
    write_reg!(usb.uenum(), selected);
    MASKED.set(true);
    sleep::notify();
}
