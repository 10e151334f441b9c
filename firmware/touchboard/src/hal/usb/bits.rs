//! Bit fields of the ATmega32U4 USB controller and its PLL (ATmega16U4/32U4
//! datasheet: the PLL in chapter 6 "System Clock and Clock Options", the
//! general registers in chapter 21 "USB controller", the device and
//! endpoint registers in chapter 22 "USB Device Operating modes").
//!
//! Interrupt flags are cleared by writing 0. In `UEINTX` writing 1 leaves a
//! flag alone, so each `*CLEAR_*` value below is "all ones except the flag":
//! writing it clears that flag alone. The one exception is `UEINTX` bit 2,
//! which is RXOUTI on OUT and control endpoints but KILLBK ("abort the
//! bank") on IN endpoints, where a 1 must never be written; the IN values
//! keep it 0. `UDINT` flags are cleared by read-modify-write instead (as
//! LUFA and the Arduino core do), which is also what simavr's model needs:
//! it stores a written 1 there as set.

// PLLCSR.
/// PLL input prescaler: divide the 16 MHz crystal by 2 (the PLL wants 8 MHz).
pub const PINDIV: u8 = 1 << 4;
/// PLL enable.
pub const PLLE: u8 = 1 << 1;
/// PLL locked.
pub const PLOCK: u8 = 1 << 0;
// PLLFRQ: PDIV3:0 = 0100 gives 48 MHz from the 8 MHz PLL input,
// and PLLUSB = 0 feeds it to USB undivided.
pub const PLLFRQ_48MHZ: u8 = 0b0100;

// UHWCON.
/// USB pad regulator enable.
pub const UVREGE: u8 = 1 << 0;

// USBCON.
/// USB controller enable.
pub const USBE: u8 = 1 << 7;
/// Freeze the USB clock (only while USBE = 1; endpoint access fails while set).
pub const FRZCLK: u8 = 1 << 5;
/// VBUS pad enable.
pub const OTGPADE: u8 = 1 << 4;

// USBSTA and USBINT.
/// VBUS is present.
pub const VBUS: u8 = 1 << 0;
/// VBUS changed.
pub const VBUSTI: u8 = 1 << 0;
/// USBINT with VBUSTI cleared (bits 7:1 are reserved, write 0).
pub const CLEAR_VBUSTI: u8 = 0;

// UDCON.
/// Detach from the bus (pull-up off).
pub const DETACH: u8 = 1 << 0;

// UDINT / UDIEN: device-level interrupts.
/// Suspend detected (3 ms of idle bus).
pub const SUSPI: u8 = 1 << 0;
/// End of bus reset.
pub const EORSTI: u8 = 1 << 3;
/// Bus activity while suspended (works with the clock frozen).
pub const WAKEUPI: u8 = 1 << 4;
/// Suspend interrupt enable (UDIEN).
pub const SUSPE: u8 = SUSPI;
/// End-of-reset interrupt enable (UDIEN).
pub const EORSTE: u8 = EORSTI;
/// Wake-up interrupt enable (UDIEN).
pub const WAKEUPE: u8 = WAKEUPI;

// UDADDR.
/// Address enable; written after UADD, never together with it.
pub const ADDEN: u8 = 1 << 7;

// UEINTX: the selected endpoint's flags.
/// IN bank free (IN endpoints), or ready for the next IN data (control).
pub const TXINI: u8 = 1 << 0;
/// OUT data received.
pub const RXOUTI: u8 = 1 << 2;
/// SETUP received (control endpoints).
pub const RXSTPI: u8 = 1 << 3;
/// Bank handed to the hardware (non-control endpoints).
pub const FIFOCON: u8 = 1 << 7;
/// Control endpoint: clear TXINI, which sends the bank's IN data.
pub const CTRL_CLEAR_TXINI: u8 = !TXINI;
/// Control or OUT endpoint: clear RXOUTI.
pub const CLEAR_RXOUTI: u8 = !RXOUTI;
/// Control endpoint: clear RXSTPI, which acknowledges the SETUP.
pub const CLEAR_RXSTPI: u8 = !RXSTPI;
/// OUT endpoint: clear FIFOCON, which frees the bank for the next packet.
pub const OUT_CLEAR_FIFOCON: u8 = !FIFOCON;
/// IN endpoint: clear TXINI (KILLBK kept 0).
pub const IN_CLEAR_TXINI: u8 = !(TXINI | RXOUTI);
/// IN endpoint: clear FIFOCON, which hands the bank to the hardware to send.
pub const IN_CLEAR_FIFOCON: u8 = !(FIFOCON | RXOUTI);

// UECONX.
/// Endpoint enable.
pub const EPEN: u8 = 1 << 0;
/// Reset the data toggle.
pub const RSTDT: u8 = 1 << 3;
/// Clear a STALL request.
pub const STALLRQC: u8 = 1 << 4;
/// Answer the next packet with STALL.
pub const STALLRQ: u8 = 1 << 5;

// UECFG0X: type in bits 7:6, direction in bit 0.
/// Control endpoint.
pub const EPTYPE_CONTROL: u8 = 0b00 << 6;
/// Bulk endpoint.
pub const EPTYPE_BULK: u8 = 0b10 << 6;
/// Interrupt endpoint.
pub const EPTYPE_INTERRUPT: u8 = 0b11 << 6;
/// IN direction (device to host).
pub const EPDIR_IN: u8 = 1 << 0;

// UECFG1X: size in bits 6:4 (8 << n bytes), banks in 3:2.
/// Allocate the endpoint's memory.
pub const ALLOC: u8 = 1 << 1;
/// The size field's position.
pub const EPSIZE_SHIFT: u8 = 4;

// UEIENX: the selected endpoint's interrupt enables.
/// TXINI interrupt.
pub const TXINE: u8 = 1 << 0;
/// RXOUTI interrupt.
pub const RXOUTE: u8 = 1 << 2;
/// RXSTPI interrupt.
pub const RXSTPE: u8 = 1 << 3;
