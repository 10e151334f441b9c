//! Driver for the NXP MPR121 capacitive touch controller, as used for force
//! sensing: raw filtered data, baseline tracking off.

pub mod config;
pub mod driver;
pub mod registers;

pub use config::{AutoConfig, ChargeTime, Config, ConfigError, FirstFilter, SampleInterval, SecondFilter};
pub use driver::{Error, Mpr121, RawReading, TOUCH_BOARD_ADDRESS};
