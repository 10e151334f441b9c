//! The serial port's USB descriptors, kept in flash.
//!
//! On the AVR an ordinary `static` is copied into RAM at start-up, so the
//! descriptors live in `.progmem.data` (which the linker places in flash)
//! and are read a byte at a time with LPM ([`Progmem::at`]). The layouts are
//! USB 2.0 chapter 9.6 (device, configuration, interface, endpoint and
//! string descriptors) and the CDC 1.20 specification with its PSTN
//! subclass (functional descriptors, section 5.3 of "USB Class Definitions
//! for Communications Devices" 1.2 and 5.3.1 to 5.3.2 of PSTN 1.2). The
//! same shape as LUFA's VirtualSerial demo and the Arduino Uno's USB
//! firmware: a device of class CDC with two interfaces, which Linux's
//! `cdc_acm`, macOS's AppleUSBCDC and Windows 10's `usbser.sys` all bind to
//! without a driver package. (The tests check it against the harness's
//! Linux-like host in simavr: `hil-tests/tests/usb.rs`.)

use mocas_protocol::link;

/// Endpoint numbers. The simulator models endpoints 0 to 4 only.
pub const NOTIFY_EP: u8 = 1;
/// The data interface's bulk OUT endpoint (commands from the host).
pub const OUT_EP: u8 = 2;
/// The data interface's bulk IN endpoint (frames to the host).
pub const IN_EP: u8 = 3;
/// The notification endpoint's packet size (nothing is ever sent on it).
pub const NOTIFY_PACKET: u8 = 8;
/// Full-speed bulk and control packets: 64 bytes, the largest full-speed
/// bulk packet (USB 2.0 section 5.8.3).
pub const PACKET: u8 = 64;

/// Bytes in flash, read with LPM.
#[repr(transparent)]
pub struct Progmem<const N: usize>([u8; N]);

impl<const N: usize> Progmem<N> {
    /// The length.
    #[inline(always)]
    pub fn len(&'static self) -> u16 {
        N as u16
    }

    /// The flash address of the first byte.
    #[inline(always)]
    pub fn address(&'static self) -> u16 {
        self.0.as_ptr() as u16
    }
}

/// One byte of flash at `address`.
#[inline(always)]
pub fn flash_byte(address: u16) -> u8 {
    let value: u8;
    // Safety: LPM reads program memory only; every address passed here is
    // within a `Progmem` static (flash below 64 KiB, so Z reaches it).
    unsafe {
        core::arch::asm!(
            "lpm {value}, Z",
            value = out(reg) value,
            in("Z") address,
            options(nostack, preserves_flags, readonly),
        );
    }
    value
}

const VID: [u8; 2] = link::USB_VID.to_le_bytes();
const PID: [u8; 2] = link::USB_PID_FIRMWARE.to_le_bytes();

/// Descriptor types (USB 2.0 table 9-5).
pub const DEVICE: u8 = 1;
/// Configuration descriptor type.
pub const CONFIGURATION: u8 = 2;
/// String descriptor type.
pub const STRING: u8 = 3;
const INTERFACE: u8 = 4;
const ENDPOINT: u8 = 5;
/// CS_INTERFACE (CDC 1.2 table 12).
const CS_INTERFACE: u8 = 0x24;
/// Communications device / interface class, ACM subclass (CDC 1.2 tables 2
/// and 4), data interface class (table 6).
const CDC_CLASS: u8 = 0x02;
const ACM_SUBCLASS: u8 = 0x02;
const DATA_CLASS: u8 = 0x0A;

/// The device descriptor (USB 2.0 table 9-8): USB 2.0, class CDC, 64-byte
/// control endpoint, the Touch Board's sketch IDs, strings 1 to 3, one
/// configuration.
#[link_section = ".progmem.data"]
pub static DEVICE_DESCRIPTOR: Progmem<18> = Progmem([
    18, DEVICE, 0x00, 0x02, CDC_CLASS, 0, 0, PACKET, VID[0], VID[1], PID[0], PID[1], 0x00, 0x01, 1, 2, 3, 1,
]);

/// Total length of the configuration descriptor set.
const CONFIG_LEN: u8 = 9 + 9 + 5 + 5 + 4 + 5 + 7 + 9 + 7 + 7;

/// The configuration: a communication interface (0) with its functional
/// descriptors and notification endpoint, then the data interface (1) with
/// bulk OUT and IN.
#[rustfmt::skip]
#[link_section = ".progmem.data"]
pub static CONFIGURATION_DESCRIPTOR: Progmem<{ CONFIG_LEN as usize }> = Progmem([
    // Configuration (USB 2.0 table 9-10): two interfaces, value 1, bus
    // powered (bit 7 is reserved and set), 100 mA (units of 2 mA).
    9, CONFIGURATION, CONFIG_LEN, 0, 2, 1, 0, 0x80, 50,
    // Interface 0 (table 9-12): one endpoint, CDC, ACM, no protocol.
    9, INTERFACE, 0, 0, 1, CDC_CLASS, ACM_SUBCLASS, 0x00, 0,
    // Header functional descriptor (CDC 1.2 table 15): bcdCDC 1.10.
    5, CS_INTERFACE, 0x00, 0x10, 0x01,
    // Call management (PSTN 1.2 table 3): no call management, data
    // interface 1.
    5, CS_INTERFACE, 0x01, 0x00, 1,
    // Abstract control management (PSTN 1.2 table 4): bit 1, the line
    // coding and control line requests.
    4, CS_INTERFACE, 0x02, 0x02,
    // Union (CDC 1.2 table 16): interface 0 controls interface 1.
    5, CS_INTERFACE, 0x06, 0, 1,
    // Notification endpoint: interrupt IN, 8 bytes, every 255 ms.
    7, ENDPOINT, 0x80 | NOTIFY_EP, 0x03, NOTIFY_PACKET, 0, 255,
    // Interface 1: the data interface, two endpoints.
    9, INTERFACE, 1, 0, 2, DATA_CLASS, 0, 0, 0,
    // Bulk OUT and bulk IN, 64 bytes.
    7, ENDPOINT, OUT_EP, 0x02, PACKET, 0, 0,
    7, ENDPOINT, 0x80 | IN_EP, 0x02, PACKET, 0, 0,
]);

/// String descriptor 0: the languages, US English only (0x0409, from the
/// USB-IF's language identifier table).
#[link_section = ".progmem.data"]
pub static LANGUAGES: Progmem<4> = Progmem([4, STRING, 0x09, 0x04]);

/// String 1, in ASCII (sent as UTF-16).
#[link_section = ".progmem.data"]
pub static MANUFACTURER: Progmem<15> = Progmem(*b"Bare Conductive");

/// String 2, in ASCII.
#[link_section = ".progmem.data"]
pub static PRODUCT: Progmem<19> = Progmem(*b"Touch Board (mocas)");
