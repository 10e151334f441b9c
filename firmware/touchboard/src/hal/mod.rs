//! The ATmega32U4's peripherals: one module per block, each owning its
//! registers' configuration and its interrupt handlers.

pub mod clock;
pub mod regs;
pub mod sleep;
pub mod twi;
#[cfg(feature = "usart")]
pub mod usart;
#[cfg(feature = "usb")]
pub mod usb;
pub mod watchdog;
