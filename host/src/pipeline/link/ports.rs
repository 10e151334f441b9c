//! Serial ports on this machine, with USB ids where the kernel reports them.

use serde::Serialize;

pub use mocas_protocol::link::{
    USB_PID_BOOTLOADER as TOUCH_BOARD_PID_BOOTLOADER, USB_PID_FIRMWARE as TOUCH_BOARD_PID_SKETCH,
    USB_VID as TOUCH_BOARD_VID,
};

/// One port.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PortInfo {
    /// Device path.
    pub path: String,
    /// USB vendor id, if a USB device.
    pub vid: Option<u16>,
    /// USB product id.
    pub pid: Option<u16>,
    /// USB product string.
    pub product: Option<String>,
    /// USB serial number.
    pub serial: Option<String>,
    /// Vendor id is Bare Conductive's.
    pub touch_board: bool,
    /// In the bootloader rather than running firmware.
    pub bootloader: bool,
}

/// Every serial port the system reports (empty if it cannot enumerate).
pub fn list() -> Vec<PortInfo> {
    let ports = match serialport::available_ports() {
        Ok(p) => p,
        Err(e) => {
            tracing::warn!("cannot list serial ports: {e}");
            return Vec::new();
        }
    };
    ports
        .into_iter()
        .map(|p| match p.port_type {
            serialport::SerialPortType::UsbPort(u) => PortInfo {
                path: p.port_name,
                vid: Some(u.vid),
                pid: Some(u.pid),
                product: u.product,
                serial: u.serial_number,
                touch_board: u.vid == TOUCH_BOARD_VID,
                bootloader: u.vid == TOUCH_BOARD_VID && u.pid == TOUCH_BOARD_PID_BOOTLOADER,
            },
            _ => PortInfo {
                path: p.port_name,
                vid: None,
                pid: None,
                product: None,
                serial: None,
                touch_board: false,
                bootloader: false,
            },
        })
        .collect()
}
