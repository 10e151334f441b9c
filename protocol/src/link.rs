//! The link's identity, part of the contract `docs/protocol.md` §1 and §7.5
//! describe: the USB IDs the Touch Board enumerates with, and the line
//! coding that asks it for its bootloader. The firmware, the host and the
//! test harness take them from here.

/// Bare Conductive's USB vendor ID.
pub const USB_VID: u16 = 0x2A6E;
/// The Touch Board's product ID while a sketch (this firmware) runs.
pub const USB_PID_FIRMWARE: u16 = 0x8003;
/// Its product ID in the Caterina bootloader.
pub const USB_PID_BOOTLOADER: u16 = 0x0003;
/// The baud rate that, with DTR dropped, asks the firmware for the
/// bootloader (the Arduino convention the upload tools follow).
pub const BOOTLOADER_TOUCH_BAUD: u32 = 1200;
