//! usb-device's [`UsbBus`] on the ATmega32U4's own USB controller.
//!
//! The controller keeps one set of endpoint registers, switched by `UENUM`;
//! every method here selects its endpoint first. Everything runs in the main
//! loop. The two USB interrupt handlers only wake it: each masks the
//! interrupt sources it saw (they are level-triggered and stay raised until
//! the main loop serves them) and [`Bus::poll`] unmasks them again. The
//! endpoint handler saves and restores `UENUM`, so it may interrupt any
//! sequence here without changing which endpoint that sequence talks to.
//!
//! Endpoint 0 is a single bidirectional control endpoint on this chip, while
//! usb-device allocates an OUT and an IN half; both map to hardware
//! endpoint 0. Every other hardware endpoint has one direction.

use super::bits::*;
use crate::hal::regs::{self, write_reg};
use crate::hal::sleep;
use crate::rt::shared::{SharedBool, SharedU8};
use core::cell::Cell;
use usb_device::bus::{PollResult, UsbBus, UsbBusAllocator};
use usb_device::endpoint::{EndpointAddress, EndpointType};
use usb_device::{Result, UsbDirection, UsbError};

/// Endpoints configured so far, one bit each; the endpoint interrupt handler
/// masks only these (selecting a missing endpoint is undefined).
static CONFIGURED: SharedU8 = SharedU8::new(0);
/// Set by the interrupt handlers when they mask interrupt sources; the next
/// poll unmasks them. (Unmasking on every poll cost more than the rest of
/// an idle poll.)
static MASKED: SharedBool = SharedBool::new(false);

/// The USB controller as a usb-device bus.
pub struct Bus {
    /// `UECFG0X` (type and direction) per endpoint.
    cfg0: [u8; ENDPOINTS],
    /// `UECFG1X` (size, banks, ALLOC) per endpoint; 0 when not allocated.
    cfg1: [u8; ENDPOINTS],
    /// Endpoints with an IN packet written and not yet reported as sent.
    pending_in: Cell<u8>,
    /// Between `suspend` and `resume`: the clock is frozen.
    suspended: Cell<bool>,
}

// Safety: the firmware is single-threaded; the bus (in a static, see
// `usb::init`) is used by the main loop only, and the interrupt handlers
// touch registers only, never `Bus`.
unsafe impl Sync for Bus {}

impl Bus {
    /// The bus, ready for classes to allocate endpoints.
    pub fn new() -> UsbBusAllocator<Bus> {
        UsbBusAllocator::new(Bus {
            cfg0: [0; ENDPOINTS],
            cfg1: [0; ENDPOINTS],
            pending_in: Cell::new(0),
            suspended: Cell::new(false),
        })
    }

    #[inline(always)]
    fn allocated(&self, index: usize) -> bool {
        index < ENDPOINTS && self.cfg1[index] != 0
    }

    #[inline(always)]
    fn is_control(&self, index: usize) -> bool {
        self.cfg0[index] & EPTYPE_MASK == EPTYPE_CONTROL
    }

    #[inline(always)]
    fn is_in(&self, index: usize) -> bool {
        self.cfg0[index] & EPDIR_IN != 0
    }

    /// Selects an allocated endpoint. Endpoint registers do not respond
    /// while the USB clock is frozen (suspend), so that is an error.
    fn select(&self, index: usize) -> Result<()> {
        if !self.allocated(index) {
            return Err(UsbError::InvalidEndpoint);
        }
        let usb = regs::usb();
        if usb.usbcon().read().bits() & FRZCLK != 0 {
            return Err(UsbError::InvalidState);
        }
        write_reg!(usb.uenum(), index as u8);
        Ok(())
    }

    /// The interrupt enables endpoint `index` should have now: SETUP and OUT
    /// data always (where they exist), IN-bank-free only while a written
    /// packet waits to be reported as sent (otherwise TXINI, set whenever
    /// the bank is free, would interrupt without end).
    #[inline(always)]
    fn endpoint_interrupts(&self, index: usize) -> u8 {
        let mut enables = 0;
        if self.is_control(index) {
            enables |= RXSTPE | RXOUTE;
        } else if !self.is_in(index) {
            enables |= RXOUTE;
        }
        if self.pending_in.get() & (1 << index) != 0 {
            enables |= TXINE;
        }
        enables
    }

    /// Unmasks what the interrupt handlers masked: bus reset and suspend, or
    /// only wake-up while suspended; the endpoints' own sources.
    fn rearm(&self) {
        MASKED.set(false);
        let usb = regs::usb();
        if self.suspended.get() {
            write_reg!(usb.udien(), WAKEUPE);
            return;
        }
        write_reg!(usb.udien(), EORSTE | SUSPE);
        let mut index = 0;
        while index < ENDPOINTS {
            index += 1;
            let index = index - 1;
            if self.allocated(index) {
                write_reg!(usb.uenum(), index as u8);
                write_reg!(usb.ueienx(), self.endpoint_interrupts(index));
            }
        }
    }

    /// Sets up every allocated endpoint as usb-device asked for it.
    ///
    /// The controller packs endpoint banks into its dual-port RAM in endpoint
    /// order, and freeing one shifts those above it (datasheet, "Endpoint
    /// memory allocation"), so all are freed from the top down first and
    /// then allocated from endpoint 0 up.
    fn configure_endpoints(&self) {
        let usb = regs::usb();
        for index in (0..ENDPOINTS).rev() {
            if self.allocated(index) {
                write_reg!(usb.uenum(), index as u8);
                write_reg!(usb.ueconx(), 0);
                write_reg!(usb.uecfg1x(), 0);
            }
        }
        let mut configured = 0;
        for index in 0..ENDPOINTS {
            if self.allocated(index) {
                write_reg!(usb.uenum(), index as u8);
                write_reg!(usb.ueconx(), EPEN);
                write_reg!(usb.uecfg0x(), self.cfg0[index]);
                write_reg!(usb.uecfg1x(), self.cfg1[index]);
                // CFGOK fails only for a size or bank count the endpoint
                // cannot have, which `alloc_ep` refuses; such an endpoint
                // would stay unusable, and the host would see enumeration
                // fail rather than a hang.
                if usb.uesta0x().read().bits() & CFGOK != 0 {
                    configured |= 1 << index;
                }
            }
        }
        CONFIGURED.set(configured);
        self.pending_in.set(0);
    }

    /// Whether anything happened that a poll must look at: an interrupt
    /// handler masked a source, or VBUS changed (not an interrupt here).
    #[inline(always)]
    pub fn needs_poll(&self) -> bool {
        MASKED.get() || regs::usb().usbint().read().bits() & VBUSTI != 0
    }

    /// Whether IN endpoint `index` has a free bank (a write would not
    /// block).
    pub fn in_ready(&self, index: usize) -> bool {
        self.select(index).is_ok() && regs::usb().ueintx().read().bits() & TXINI != 0
    }

    /// Interrupts once IN endpoint `index` has a free bank again (one shot:
    /// the next unmasking drops it).
    pub fn wake_when_free(&self, index: usize) {
        if self.select(index).is_ok() {
            write_reg!(regs::usb().ueienx(), TXINE);
        }
    }

    fn byte_count() -> usize {
        let usb = regs::usb();
        // UEBCHX holds bits 10:8, non-zero only for endpoint 1's large banks.
        usize::from(usb.uebclx().read().bits()) | (usize::from(usb.uebchx().read().bits() & 0x07) << 8)
    }

    fn read_fifo(buf: &mut [u8]) {
        let usb = regs::usb();
        for byte in buf {
            *byte = usb.uedatx().read().bits();
        }
    }

    fn write_fifo(buf: &[u8]) {
        let usb = regs::usb();
        for &byte in buf {
            write_reg!(usb.uedatx(), byte);
        }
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
}

impl UsbBus for Bus {
    fn alloc_ep(
        &mut self,
        direction: UsbDirection,
        address: Option<EndpointAddress>,
        kind: EndpointType,
        max_packet_size: u16,
        _interval: u8,
    ) -> Result<EndpointAddress> {
        let index = match (kind, address) {
            // Both halves of the control endpoint are hardware endpoint 0.
            (EndpointType::Control, _) => 0,
            (_, Some(a)) => a.index(),
            (_, None) => (1..ENDPOINTS).find(|&i| !self.allocated(i)).unwrap_or(ENDPOINTS),
        };
        if index == 0 && self.allocated(0) {
            // The second half of endpoint 0: already set up by the first.
            return Ok(EndpointAddress::from_parts(0, direction));
        }
        let non_control_at_0 = index == 0 && !matches!(kind, EndpointType::Control);
        if index >= ENDPOINTS || self.allocated(index) || non_control_at_0 {
            return Err(UsbError::InvalidEndpoint);
        }
        // One bank of at most 64 bytes: the full-speed limit for control,
        // bulk and interrupt endpoints. Seven of them fit the 832-byte
        // dual-port RAM, so no bookkeeping of it is needed.
        if max_packet_size > MAX_PACKET {
            return Err(UsbError::EndpointMemoryOverflow);
        }
        // EPSIZE n means 8 << n bytes.
        let mut size_code = 0;
        while (8u16 << size_code) < max_packet_size {
            size_code += 1;
        }
        let type_bits = match kind {
            EndpointType::Control => EPTYPE_CONTROL,
            EndpointType::Isochronous { .. } => EPTYPE_ISOCHRONOUS,
            EndpointType::Bulk => EPTYPE_BULK,
            EndpointType::Interrupt => EPTYPE_INTERRUPT,
        };
        // The control endpoint is configured with the OUT direction.
        let in_bit = if direction == UsbDirection::In && index != 0 {
            EPDIR_IN
        } else {
            0
        };
        self.cfg0[index] = type_bits | in_bit;
        // One bank (EPBK = 0): see the module notes in mod.rs.
        self.cfg1[index] = (size_code << EPSIZE_SHIFT) | ALLOC;
        Ok(EndpointAddress::from_parts(index, direction))
    }

    fn enable(&mut self) {
        let usb = regs::usb();
        // Start from a disabled controller, whatever the bootloader left.
        write_reg!(usb.usbcon(), 0);
        write_reg!(usb.uhwcon(), UVREGE);
        // Enable with the clock still frozen, start the PLL, then unfreeze
        // (FRZCLK can change only while USBE = 1).
        write_reg!(usb.usbcon(), USBE | FRZCLK | OTGPADE);
        Bus::pll_on();
        write_reg!(usb.usbcon(), USBE | OTGPADE);
        self.configure_endpoints();
        self.rearm();
        // Attach (full speed: LSM = 0). Like the Arduino core, attach
        // without waiting for VBUS: a board running from USB has it, and
        // VBUS changes are handled in `poll`.
        write_reg!(usb.udcon(), 0);
    }

    fn reset(&self) {
        Bus::clear_device_flags(SUSPI | WAKEUPI);
        self.suspended.set(false);
        self.configure_endpoints();
        self.rearm();
    }

    fn set_device_address(&self, address: u8) {
        let usb = regs::usb();
        // UADD first, then ADDEN in a separate write.
        write_reg!(usb.udaddr(), address & 0x7F);
        write_reg!(usb.udaddr(), (address & 0x7F) | ADDEN);
    }

    fn write(&self, address: EndpointAddress, buf: &[u8]) -> Result<usize> {
        let index = address.index();
        self.select(index)?;
        let usb = regs::usb();
        if usb.ueintx().read().bits() & TXINI == 0 {
            return Err(UsbError::WouldBlock);
        }
        let bank = 8u8 << ((self.cfg1[index] >> EPSIZE_SHIFT) & 0x07);
        if buf.len() > usize::from(bank) {
            return Err(UsbError::BufferOverflow);
        }
        if self.is_control(index) {
            // Control: fill the bank, then clearing TXINI sends it.
            Bus::write_fifo(buf);
            write_reg!(usb.ueintx(), CTRL_CLEAR_TXINI);
        } else {
            // IN: acknowledge TXINI, fill, then FIFOCON hands the bank over.
            write_reg!(usb.ueintx(), IN_CLEAR_TXINI);
            Bus::write_fifo(buf);
            write_reg!(usb.ueintx(), IN_CLEAR_FIFOCON);
        }
        // Endpoint 0's completions drive the control transfers, so they are
        // tracked and interrupt. The data endpoints' are not needed: the
        // transport checks for a free bank itself (`in_ready`) and asks for
        // a wake-up only when data is waiting (`wake_when_free`).
        if index == 0 {
            self.pending_in.set(self.pending_in.get() | 1);
            write_reg!(usb.ueienx(), self.endpoint_interrupts(0));
        }
        Ok(buf.len())
    }

    fn read(&self, address: EndpointAddress, buf: &mut [u8]) -> Result<usize> {
        let index = address.index();
        self.select(index)?;
        let usb = regs::usb();
        let flags = usb.ueintx().read().bits();
        if self.is_control(index) {
            let clear = if flags & RXSTPI != 0 {
                CLEAR_RXSTPI
            } else if flags & RXOUTI != 0 {
                CLEAR_RXOUTI
            } else {
                return Err(UsbError::WouldBlock);
            };
            let n = Bus::byte_count();
            if n > buf.len() {
                return Err(UsbError::BufferOverflow);
            }
            Bus::read_fifo(&mut buf[..n]);
            // Clearing RXSTPI acknowledges the SETUP; clearing RXOUTI frees
            // the bank for the next OUT packet.
            write_reg!(usb.ueintx(), clear);
            Ok(n)
        } else {
            if flags & RXOUTI == 0 {
                return Err(UsbError::WouldBlock);
            }
            let n = Bus::byte_count();
            if n > buf.len() {
                // Left in the bank: a caller with a larger buffer may take it.
                return Err(UsbError::BufferOverflow);
            }
            write_reg!(usb.ueintx(), CLEAR_RXOUTI);
            Bus::read_fifo(&mut buf[..n]);
            write_reg!(usb.ueintx(), OUT_CLEAR_FIFOCON);
            Ok(n)
        }
    }

    fn set_stalled(&self, address: EndpointAddress, stalled: bool) {
        if self.select(address.index()).is_err() {
            return;
        }
        let usb = regs::usb();
        if stalled {
            write_reg!(usb.ueconx(), EPEN | STALLRQ);
        } else {
            // Clearing a halt also restarts the data toggle (USB 2.0, 9.4.5).
            write_reg!(usb.ueconx(), EPEN | STALLRQC | RSTDT);
        }
    }

    fn is_stalled(&self, address: EndpointAddress) -> bool {
        self.select(address.index()).is_ok() && regs::usb().ueconx().read().bits() & STALLRQ != 0
    }

    fn suspend(&self) {
        let usb = regs::usb();
        // Wake-up must be armed before the clock stops.
        Bus::clear_device_flags(SUSPI | WAKEUPI);
        self.suspended.set(true);
        self.rearm();
        write_reg!(usb.usbcon(), USBE | OTGPADE | FRZCLK);
        let pll = regs::pll();
        write_reg!(pll.pllcsr(), PINDIV);
    }

    fn resume(&self) {
        let usb = regs::usb();
        Bus::pll_on();
        write_reg!(usb.usbcon(), USBE | OTGPADE);
        Bus::clear_device_flags(SUSPI | WAKEUPI);
        self.suspended.set(false);
        self.rearm();
    }

    fn poll(&self) -> PollResult {
        let usb = regs::usb();
        if usb.usbint().read().bits() & VBUSTI != 0 {
            write_reg!(usb.usbint(), CLEAR_VBUSTI);
            if usb.usbsta().read().bits() & VBUS == 0 {
                // Unplugged (the board may run on its battery): detach, so
                // that plugging in again enumerates afresh.
                write_reg!(usb.udcon(), DETACH);
                return PollResult::Suspend;
            }
            write_reg!(usb.udcon(), 0);
        }
        let device = usb.udint().read().bits();
        if device & EORSTI != 0 {
            Bus::clear_device_flags(EORSTI);
            // `reset` rearms the interrupts.
            return PollResult::Reset;
        }
        if self.suspended.get() {
            if device & WAKEUPI != 0 {
                return PollResult::Resume;
            }
            self.rearm();
            return PollResult::Suspend;
        }
        if device & SUSPI != 0 {
            return PollResult::Suspend;
        }
        let (mut ep_out, mut ep_setup, mut ep_in_complete) = (0u16, 0u16, 0u16);
        let mut pending = self.pending_in.get();
        let mut index = 0;
        // (A `while` rather than a range loop: at this optimisation level a
        // range loop calls its iterator's `next` every time round.)
        while index < ENDPOINTS {
            index += 1;
            let index = index - 1;
            if !self.allocated(index) {
                continue;
            }
            write_reg!(usb.uenum(), index as u8);
            let flags = usb.ueintx().read().bits();
            let bit = 1u8 << index;
            if self.is_control(index) && flags & RXSTPI != 0 {
                ep_setup |= u16::from(bit);
            }
            // Bit 2 is KILLBK, not RXOUTI, on IN endpoints.
            if !self.is_in(index) && flags & RXOUTI != 0 {
                ep_out |= u16::from(bit);
            }
            if pending & bit != 0 && flags & TXINI != 0 {
                ep_in_complete |= u16::from(bit);
                pending &= !bit;
            }
        }
        // An IN on endpoint 0 that finished before a new SETUP arrived is
        // reported first, alone: usb-device drops an endpoint-0 completion
        // that comes with a SETUP, and the completion of SET_ADDRESS's
        // status stage is when the new address takes effect. The SETUP
        // (RXSTPI stays set) is reported by the next poll.
        let deferred = ep_in_complete & 1 != 0 && (ep_setup | ep_out) & 1 != 0;
        if deferred {
            ep_setup &= !1;
            ep_out &= !1;
        }
        self.pending_in.set(pending);
        if MASKED.get() || ep_in_complete != 0 {
            // (A completed IN also drops its TXINE.)
            self.rearm();
        }
        if deferred {
            // Its interrupt has been taken already: make sure the next pass
            // polls again.
            MASKED.set(true);
        }
        if ep_out | ep_setup | ep_in_complete == 0 {
            return PollResult::None;
        }
        PollResult::Data {
            ep_out,
            ep_in_complete,
            ep_setup,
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
    while index < ENDPOINTS as u8 {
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
