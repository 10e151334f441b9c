//! Register access shorthands over avr-device's generated API, and the
//! peripherals as seen from interrupt handlers.

use avr_device::atmega32u4 as pac;

/// Writes a raw value into an 8-bit register.
macro_rules! write_reg {
    ($reg:expr, $value:expr) => {
        // Safety: every value written is a complete register value built from
        // the datasheet's bit definitions next to the call.
        $reg.write(|w| unsafe { w.bits($value) })
    };
}
pub(crate) use write_reg;

/// The TWI block, for the driver and its interrupt handler.
pub fn twi() -> &'static pac::twi::RegisterBlock {
    // Safety: a shared reference to MMIO registers; all writes are volatile
    // and the driver's state machine decides who writes when.
    unsafe { &*pac::TWI::ptr() }
}

/// Timer/counter 1.
pub fn tc1() -> &'static pac::tc1::RegisterBlock {
    // Safety: as for `twi`.
    unsafe { &*pac::TC1::ptr() }
}

/// USART1.
#[cfg(feature = "usart")]
pub fn usart1() -> &'static pac::usart1::RegisterBlock {
    // Safety: as for `twi`.
    unsafe { &*pac::USART1::ptr() }
}

/// Port D (TWI pins PD0 = SCL, PD1 = SDA; MPR121 IRQ on PD4).
pub fn portd() -> &'static pac::portd::RegisterBlock {
    // Safety: as for `twi`.
    unsafe { &*pac::PORTD::ptr() }
}

/// CPU control (sleep, reset flags).
pub fn cpu() -> &'static pac::cpu::RegisterBlock {
    // Safety: as for `twi`.
    unsafe { &*pac::CPU::ptr() }
}

/// Watchdog.
pub fn wdt() -> &'static pac::wdt::RegisterBlock {
    // Safety: as for `twi`.
    unsafe { &*pac::WDT::ptr() }
}

/// The USB device controller (general, device and endpoint registers).
#[cfg(feature = "usb")]
pub fn usb() -> &'static pac::usb_device::RegisterBlock {
    // Safety: as for `twi`; the endpoint registers are shared with the USB
    // interrupt handlers, which save and restore the endpoint selection.
    unsafe { &*pac::USB_DEVICE::ptr() }
}

/// The PLL that clocks the USB controller.
#[cfg(feature = "usb")]
pub fn pll() -> &'static pac::pll::RegisterBlock {
    // Safety: as for `twi`.
    unsafe { &*pac::PLL::ptr() }
}
