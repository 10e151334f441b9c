//! What the firmware writes into the MPR121, and the register values that
//! follow from it.

use super::registers::{self as reg, accr0, afe, ecr};

/// Electrode sample interval: the period at which the chip converts every
/// enabled electrode. 1 ms is the chip's fastest, so 1 kHz is the ceiling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleInterval {
    /// 1 ms.
    Ms1 = 0,
    /// 2 ms.
    Ms2 = 1,
    /// 4 ms.
    Ms4 = 2,
    /// 8 ms.
    Ms8 = 3,
    /// 16 ms (power-on default).
    Ms16 = 4,
    /// 32 ms.
    Ms32 = 5,
    /// 64 ms.
    Ms64 = 6,
    /// 128 ms.
    Ms128 = 7,
}

impl SampleInterval {
    /// The interval in microseconds.
    pub const fn micros(self) -> u32 {
        1000 << (self as u32)
    }

    /// The interval in milliseconds.
    pub const fn millis(self) -> u8 {
        1 << (self as u8)
    }

    /// The register code (AFE2 bits 2:0).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// From a register code; only the low three bits count.
    pub const fn from_code(code: u8) -> Self {
        match code & 0x07 {
            0 => Self::Ms1,
            1 => Self::Ms2,
            2 => Self::Ms4,
            3 => Self::Ms8,
            4 => Self::Ms16,
            5 => Self::Ms32,
            6 => Self::Ms64,
            _ => Self::Ms128,
        }
    }

    /// The longest interval not longer than `period_us`; `None` below 1 ms or
    /// above 128 ms.
    pub const fn at_most(period_us: u32) -> Option<Self> {
        if period_us < 1000 || period_us > 128_000 {
            return None;
        }
        // The largest code with 1000 << code ≤ period_us, found by comparing
        // rather than dividing (no divide instruction on the AVR).
        let mut code = 7;
        while code > 0 && (1000u32 << code) > period_us {
            code -= 1;
        }
        Some(Self::from_code(code))
    }
}

/// Samples averaged by the first filter stage (FFI, AFE1 bits 7:6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FirstFilter {
    /// 6 samples (default).
    Samples6 = 0,
    /// 10 samples.
    Samples10 = 1,
    /// 18 samples.
    Samples18 = 2,
    /// 34 samples.
    Samples34 = 3,
}

/// Samples averaged by the second filter stage (SFI, AFE2 bits 4:3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SecondFilter {
    /// 4 samples (default).
    Samples4 = 0,
    /// 6 samples.
    Samples6 = 1,
    /// 10 samples.
    Samples10 = 2,
    /// 18 samples.
    Samples18 = 3,
}

/// Charge time (CDT), global or per electrode. Code n means 2^(n-1) × 0.5 µs;
/// code 0 (per-electrode registers only) means "use the global value".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChargeTime(u8);

impl ChargeTime {
    /// 0.5 µs, the power-on global value.
    pub const US_0_5: ChargeTime = ChargeTime(1);
    /// From a 3-bit code, 1..=7.
    pub const fn from_code(code: u8) -> Option<Self> {
        if code >= 1 && code <= 7 {
            Some(ChargeTime(code))
        } else {
            None
        }
    }
    /// The code.
    pub const fn code(self) -> u8 {
        self.0
    }
    /// Nanoseconds: 500 × 2^(code-1).
    pub const fn nanos(self) -> u32 {
        500 << (self.0 - 1)
    }
}

/// Auto-configuration: the chip picks each electrode's charge current and
/// time so that its data sits at the target level. The limits follow from the
/// supply voltage (AN3944 section 3): USL = (VDD − 0.7)/VDD × 256,
/// TL = 0.9 × USL, LSL = 0.65 × USL.
///
/// The limits are computed once, when the configuration is made (in a
/// `const` for the default), so the firmware does no division at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AutoConfig {
    /// Upper-side limit (register 0x7D), in the chip's 8-bit scale (upper 8
    /// of the 10 data bits).
    pub usl: u8,
    /// Lower-side limit (0x7E).
    pub lsl: u8,
    /// Target level (0x7F).
    pub tl: u8,
}

impl AutoConfig {
    /// The limits for a supply of `vdd_mv` millivolts (the Touch Board runs
    /// the MPR121 at 3.3 V); `None` at or below the 0.7 V the formula
    /// subtracts.
    pub const fn for_supply_mv(vdd_mv: u16) -> Option<Self> {
        let vdd = vdd_mv as u32;
        if vdd <= 700 {
            return None;
        }
        let usl = crate::math::div_u32((vdd - 700) * 256, vdd);
        let usl = if usl > 255 { 255 } else { usl };
        Some(AutoConfig {
            usl: usl as u8,
            lsl: (usl * 65 / 100) as u8,
            tl: (usl * 9 / 10) as u8,
        })
    }

    /// (USL, LSL, TL) register values.
    pub const fn limits(self) -> (u8, u8, u8) {
        (self.usl, self.lsl, self.tl)
    }
}

/// Auto-configuration limits for the Touch Board's 3.3 V supply.
const TOUCH_BOARD_AUTO_CONFIG: AutoConfig = match AutoConfig::for_supply_mv(3300) {
    Some(auto) => auto,
    None => panic!("3.3 V is above the formula's 0.7 V offset"),
};

/// The chip configuration for force sensing on the MOCA-S cover.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Config {
    /// Electrodes in use, counted from ELE0 (1..=12). The cover has 11.
    pub electrodes: u8,
    /// Conversion period; 1 ms for 1 kHz.
    pub sample_interval: SampleInterval,
    /// First filter stage.
    pub first_filter: FirstFilter,
    /// Second filter stage.
    pub second_filter: SecondFilter,
    /// Global charge current in µA (1..=63); per-electrode values of 0 use it.
    pub charge_current_ua: u8,
    /// Global charge time.
    pub charge_time: ChargeTime,
    /// Per-electrode charge current, µA, 0 = global. Ignored when
    /// auto-configuration is on (the chip writes them).
    pub electrode_current_ua: [u8; 12],
    /// Per-electrode charge time codes, 0 = global. Ignored with
    /// auto-configuration.
    pub electrode_charge_time: [u8; 12],
    /// Auto-configuration, or `None` for the fixed values above.
    pub auto_config: Option<AutoConfig>,
    /// Leave the chip's baseline tracking on. Always `false` for force
    /// sensing; `true` exists so tests can show what it would do.
    pub baseline_tracking: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            electrodes: 11,
            sample_interval: SampleInterval::Ms1,
            first_filter: FirstFilter::Samples6,
            second_filter: SecondFilter::Samples4,
            charge_current_ua: 16,
            charge_time: ChargeTime::US_0_5,
            electrode_current_ua: [0; 12],
            electrode_charge_time: [0; 12],
            auto_config: Some(TOUCH_BOARD_AUTO_CONFIG),
            baseline_tracking: false,
        }
    }
}

/// Why a configuration cannot be written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// Electrode count outside 1..=12.
    Electrodes,
    /// Charge current outside 1..=63 µA (or a per-electrode value above 63).
    ChargeCurrent,
    /// A per-electrode charge-time code above 7.
    ChargeTime,
    /// Auto-configuration limits out of order (LSL ≤ TL ≤ USL, USL > 0).
    AutoLimits,
}

impl Config {
    /// Checks the values against what the chip accepts.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=12).contains(&self.electrodes) {
            return Err(ConfigError::Electrodes);
        }
        if !(1..=63).contains(&self.charge_current_ua) || self.electrode_current_ua.iter().any(|&c| c > 63) {
            return Err(ConfigError::ChargeCurrent);
        }
        if self.electrode_charge_time.iter().any(|&t| t > 7) {
            return Err(ConfigError::ChargeTime);
        }
        if let Some(auto) = self.auto_config {
            // The chip needs LSL ≤ TL ≤ USL (AN3944 section 3).
            if auto.usl == 0 || auto.lsl > auto.tl || auto.tl > auto.usl {
                return Err(ConfigError::AutoLimits);
            }
        }
        Ok(())
    }

    /// AFE1 as written.
    pub const fn afe1(&self) -> u8 {
        ((self.first_filter as u8) << afe::FFI_SHIFT) | (self.charge_current_ua & afe::CDC_MASK)
    }

    /// AFE2 as written.
    pub const fn afe2(&self) -> u8 {
        (self.charge_time.code() << afe::CDT_SHIFT)
            | ((self.second_filter as u8) << afe::SFI_SHIFT)
            | self.sample_interval.code()
    }

    /// ECR value that starts the electrodes (written last).
    pub const fn ecr_run(&self) -> u8 {
        let cl = if self.baseline_tracking {
            ecr::CL_TRACKING_LOAD10
        } else {
            ecr::CL_TRACKING_OFF
        };
        cl | (self.electrodes & ecr::ELE_MASK)
    }

    /// ACCR0 value (0 when auto-configuration is off).
    pub const fn accr0(&self) -> u8 {
        match self.auto_config {
            None => 0,
            // BVA must mirror CL; retry twice on failure.
            Some(_) => {
                let cl = self.ecr_run() >> ecr::CL_SHIFT;
                ((self.first_filter as u8) << accr0::FFI_SHIFT)
                    | (0b01 << accr0::RETRY_SHIFT)
                    | (cl << accr0::BVA_SHIFT)
                    | accr0::ARE
                    | accr0::ACE
            }
        }
    }

    /// Calls `put(register, value)` for every write of the configuration,
    /// in order, stop mode assumed; the ECR write that leaves stop mode comes
    /// last. Stops at the first error. A callback instead of a list keeps the
    /// AVR's stack small.
    pub fn for_each_write<E>(&self, mut put: impl FnMut(u8, u8) -> Result<(), E>) -> Result<(), E> {
        let mut index = 0;
        while let Some((register, value)) = self.write_at(index) {
            put(register, value)?;
            index += 1;
        }
        Ok(())
    }

    /// Write number `index` of [`Config::for_each_write`], or `None` past
    /// the last (the ECR write). Computed rather than listed, so that the
    /// firmware can spread the writes over several sample periods without a
    /// table in RAM.
    pub fn write_at(&self, index: u8) -> Option<(u8, u8)> {
        // Baseline filters (0x2B..=0x40): with tracking off they do nothing,
        // so they stay at the values Bare Conductive's library and AN3944 use.
        const FILTERS: [u8; 22] = [
            0x01, 0x01, 0x00, 0x00, // rising: MHD, NHD, NCL, FDL
            0x01, 0x01, 0xFF, 0x02, // falling
            0x00, 0x00, 0x00, // touched: NHD, NCL, FDL
            0x00, 0x00, 0x00, 0x00, // proximity rising
            0x00, 0x00, 0x00, 0x00, // proximity falling
            0x00, 0x00, 0x00, // proximity touched
        ];
        const THRESHOLDS: u8 = FILTERS.len() as u8;
        const DEBOUNCE: u8 = THRESHOLDS + 24;
        const CHARGE: u8 = DEBOUNCE + 3;
        let i = index;
        if i < THRESHOLDS {
            return Some((reg::MHDR + i, FILTERS[usize::from(i)]));
        }
        if i < DEBOUNCE {
            // Touch/release thresholds only matter for the IRQ pin and the
            // touch bits; the firmware reads raw data, so keep them at a
            // sane default: touch 40, release 20, per electrode.
            let k = i - THRESHOLDS;
            return Some((reg::TOUCH_THRESHOLD_0 + k, if k & 1 == 0 { 40 } else { 20 }));
        }
        match i - DEBOUNCE {
            0 => return Some((reg::DEBOUNCE, 0)),
            1 => return Some((reg::AFE1, self.afe1())),
            2 => return Some((reg::AFE2, self.afe2())),
            _ => {}
        }
        // Then either the fixed charge settings (12 CDC, 6 CDT) or the
        // auto-configuration limits (USL, LSL, TL); then ACCR0 and ECR.
        let mut k = i - CHARGE;
        match self.auto_config {
            None => {
                if k < 12 {
                    return Some((reg::CDC0 + k, self.electrode_current_ua[usize::from(k)]));
                }
                if k < 18 {
                    let pair = usize::from(k - 12);
                    let lo = self.electrode_charge_time[2 * pair] & 0x07;
                    let hi = self.electrode_charge_time[2 * pair + 1] & 0x07;
                    return Some((reg::CDT0 + (k - 12), (hi << 4) | lo));
                }
                k -= 18;
            }
            Some(auto) => {
                let (usl, lsl, tl) = auto.limits();
                match k {
                    0 => return Some((reg::USL, usl)),
                    1 => return Some((reg::LSL, lsl)),
                    2 => return Some((reg::TL, tl)),
                    _ => k -= 3,
                }
            }
        }
        match k {
            0 => Some((reg::ACCR0, self.accr0())),
            1 => Some((reg::ECR, self.ecr_run())),
            _ => None,
        }
    }
}
