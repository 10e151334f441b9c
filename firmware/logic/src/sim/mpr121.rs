//! A register-level virtual MPR121 written from NXP's data sheet (MPR121,
//! Rev. 4 02/2013 and the Resurgent Rev. 1 12/2015 reprint, referred to as
//! "DS" below) and application notes AN3889 (auto-configuration), AN3890
//! (filtering and timing) and AN3891 (baseline system). It is independent of
//! the firmware's driver: every register, reset value, bit field and rule
//! here comes from those documents (named at each use) or, where they say
//! nothing, is a configurable assumption of ours ([`ChipBehaviour`]), said
//! so where it is made.
//!
//! Modelled:
//! - power-on and soft reset (0x63 → 0x80): every register at its reset
//!   value (AFE1 0x10, AFE2 0x24, the rest 0), stop mode, filtered data and
//!   baseline 0 until the first conversion;
//! - the stop-mode rule: in run mode, writes other than ECR, the GPIO
//!   registers, OVCF's write-one-to-clear and soft reset are ignored;
//! - the register pointer's auto-increment, with the wrap rules of DS
//!   Table 1;
//! - conversions on the chip's own oscillator: one every ESI, at a rate
//!   error (ppm) and a phase of its own against the simulation clock, the
//!   first one a configurable delay after the stop→run write;
//! - the three filter levels: first level (FFI samples, its noise reduction
//!   is folded into the noise figure), second level (running average of SFI
//!   samples, the filtered data), third level (the baseline filter of AN3891,
//!   only where ECR's CL field enables tracking), CL's initial baseline load;
//! - touch/release thresholds with debounce (touch status);
//! - auto-configuration (ACE) at each stop→run transition, taking a
//!   configurable time, its search over CDC/CDT from the charge physics, its
//!   failure (per electrode on demand, or naturally when nothing lands in
//!   LSL..USL): OOR bits, ACFF, CDC/CDT left 0; BVA's baseline adjustment;
//!   auto-reconfiguration (ARE) of out-of-range electrodes, ARFF;
//! - over-current (OVCF): the electrodes stop until the flag is cleared;
//! - bus faults (address NACK, data NACK, SDA held low, device gone) and
//!   seeded noise.
//!
//! Not modelled: the proximity channel (ELEPROX, its data reads 0), GPIO
//! pins beyond their registers, PWM, the IRQ pin, and voltage compliance of
//! the charge source above VDD − 0.7 V (data only clips at the ADC's 1023).

use super::drift::{DriftModel, ElectrodeFault};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// Register addresses and fields, from DS Table 1 (register map) and the
/// register descriptions of DS section 5.
pub mod reg {
    /// Touch status ELE0..7 (DS "Touch Status Register (0x00~0x01)").
    pub const TOUCH_STATUS_L: u8 = 0x00;
    /// Touch status ELE8..11 (bits 3:0), ELEPROX (bit 4), OVCF (bit 7).
    pub const TOUCH_STATUS_H: u8 = 0x01;
    /// Over-current flag, bit 7 of 0x01; cleared by writing 1 to it.
    pub const OVCF: u8 = 0x80;
    /// Out-of-range status ELE0..7 (DS 5.12).
    pub const OOR_L: u8 = 0x02;
    /// Out-of-range ELE8..11 (bits 3:0), EPROX (bit 4), ARFF (bit 6), ACFF
    /// (bit 7) (DS 5.12).
    pub const OOR_H: u8 = 0x03;
    /// Auto-reconfiguration fail flag, bit 6 of 0x03 (DS 5.12).
    pub const ARFF: u8 = 0x40;
    /// Auto-configuration fail flag, bit 7 of 0x03 (DS 5.12).
    pub const ACFF: u8 = 0x80;
    /// Filtered data, 10 bits, low byte then high byte (bits 1:0), ELE0 at
    /// 0x04/0x05 … ELEPROX at 0x1C/0x1D (DS "Electrode Filtered Data").
    pub const FILTERED_DATA: u8 = 0x04;
    /// Baseline values: the upper 8 of 10 bits, ELE0 at 0x1E … ELEPROX at
    /// 0x2A (DS "Baseline Value Register"; baseline = value · 4).
    pub const BASELINE: u8 = 0x1E;
    /// Last register of the data block; the pointer wraps from here to 0x00
    /// (DS Table 1, auto-increment column).
    pub const DATA_BLOCK_END: u8 = 0x2A;
    /// Baseline filter, rising: MHD, NHD, NCL, FDL (DS "Baseline Filtering
    /// Control Register (0x2B~0x40)").
    pub const MHDR: u8 = 0x2B;
    /// Noise half delta, rising.
    pub const NHDR: u8 = 0x2C;
    /// Noise count limit, rising.
    pub const NCLR: u8 = 0x2D;
    /// Filter delay count limit, rising.
    pub const FDLR: u8 = 0x2E;
    /// Baseline filter, falling: MHD.
    pub const MHDF: u8 = 0x2F;
    /// Noise half delta, falling.
    pub const NHDF: u8 = 0x30;
    /// Noise count limit, falling.
    pub const NCLF: u8 = 0x31;
    /// Filter delay count limit, falling.
    pub const FDLF: u8 = 0x32;
    /// Baseline filter, touched: NHD (no MHD in the touched case).
    pub const NHDT: u8 = 0x33;
    /// Noise count limit, touched.
    pub const NCLT: u8 = 0x34;
    /// Filter delay count limit, touched.
    pub const FDLT: u8 = 0x35;
    /// Touch threshold ELE0; release threshold at +1, then two a channel
    /// up to 0x5A (DS "Touch and Release Threshold (0x41~0x5A)").
    pub const TOUCH_THRESHOLD_0: u8 = 0x41;
    /// Debounce: DT bits 2:0, DR bits 6:4 (DS "Debounce Register (0x5B)").
    pub const DEBOUNCE: u8 = 0x5B;
    /// AFE configuration 1: FFI bits 7:6, global CDC bits 5:0 (DS "Filter
    /// and Global CDC CDT Configuration (0x5C, 0x5D)").
    pub const AFE1: u8 = 0x5C;
    /// AFE1 after reset: FFI = 6 samples, CDC = 16 µA (DS Table 1).
    pub const AFE1_RESET: u8 = 0x10;
    /// AFE configuration 2: CDT bits 7:5, SFI bits 4:3, ESI bits 2:0.
    pub const AFE2: u8 = 0x5D;
    /// AFE2 after reset: CDT = 0.5 µs, SFI = 4, ESI = 16 ms (DS Table 1).
    pub const AFE2_RESET: u8 = 0x24;
    /// Electrode configuration: CL bits 7:6, ELEPROX_EN bits 5:4, ELE_EN
    /// bits 3:0 (DS "Electrode Configuration Register (ECR, 0x5E)").
    pub const ECR: u8 = 0x5E;
    /// Per-electrode charge current CDC0 … CDC11, CDCPROX at 0x6B, 6 bits;
    /// 0 = the global CDC is used (DS "Electrode Charge Current Register").
    pub const CDC0: u8 = 0x5F;
    /// Per-electrode charge time, two electrodes a byte (even electrode bits
    /// 2:0, odd bits 6:4), 0x6C … 0x72; 0 = the global CDT is used (DS
    /// "Electrode Charge Time Register").
    pub const CDT0: u8 = 0x6C;
    /// First GPIO register (control 0); 0x73..=0x7A may be written in run
    /// mode (DS "GPIO" registers).
    pub const GPIO_FIRST: u8 = 0x73;
    /// GPIO data register.
    pub const GPIO_DATA: u8 = 0x75;
    /// GPIO data set (writing 1s sets bits of GPIO data).
    pub const GPIO_SET: u8 = 0x78;
    /// GPIO data clear.
    pub const GPIO_CLEAR: u8 = 0x79;
    /// GPIO data toggle.
    pub const GPIO_TOGGLE: u8 = 0x7A;
    /// Auto-configuration control 0: FFI bits 7:6, RETRY bits 5:4, BVA bits
    /// 3:2, ARE bit 1, ACE bit 0 (DS 5.11).
    pub const ACCR0: u8 = 0x7B;
    /// ACE: auto-configuration at the transition from stop to run mode.
    pub const ACE: u8 = 0x01;
    /// ARE: auto-reconfiguration of out-of-range electrodes.
    pub const ARE: u8 = 0x02;
    /// Auto-configuration control 1: SCTS bit 7, OORIE bit 2, ARFIE bit 1,
    /// ACFIE bit 0 (DS 5.11).
    pub const ACCR1: u8 = 0x7C;
    /// SCTS: skip the charge time search (DS 5.11).
    pub const SCTS: u8 = 0x80;
    /// Up-side limit (DS 5.11, Eqn. 1: USL = (VDD − 0.7)/VDD · 256).
    pub const USL: u8 = 0x7D;
    /// Low-side limit (Eqn. 3: LSL = 0.65 · USL).
    pub const LSL: u8 = 0x7E;
    /// Target level (Eqn. 2: TL = 0.9 · USL).
    pub const TL: u8 = 0x7F;
    /// Soft reset: writing 0x63 resets the chip (DS 5.13).
    pub const SOFT_RESET: u8 = 0x80;
    /// The value that triggers a soft reset.
    pub const SOFT_RESET_VALUE: u8 = 0x63;
    /// Registers modelled: 0x00 ..= 0x80.
    pub const COUNT: usize = 0x81;
}

/// The Touch Board's MPR121 address (ADDR tied to SDA, DS "ordering
/// information" 0x5A..0x5D; Touch Board schematic: 0x5C).
pub const TOUCH_BOARD_ADDRESS: u8 = 0x5C;

/// The chip's supply on the Touch Board.
pub const VDD_VOLTS: f64 = 3.3;

/// A fault to inject on the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BusFaultMode {
    /// The chip works.
    #[default]
    None,
    /// The chip does not acknowledge its address.
    AddressNack,
    /// The chip acknowledges its address but no byte written after it.
    DataNack,
    /// SDA is held low: nothing on the bus works until it is released.
    SdaStuckLow,
    /// The chip is disconnected; when the fault ends it comes back powered
    /// up afresh (registers at their power-on values).
    Gone,
}

/// How the chip behaves where the data sheet gives no figure: timings, its
/// oscillator, failures. Every field has a builder method so a test can
/// sweep it; [`ChipBehaviour::default`] is what we believe a real chip does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChipBehaviour {
    /// 7-bit bus address.
    pub address: u8,
    /// The chip oscillator's rate error against the simulation clock, parts
    /// per million (positive: the chip runs fast, conversions come more
    /// often than every ESI of simulation time). DS gives no tolerance for
    /// the internal oscillator; default +300 ppm is ours.
    pub clock_error_ppm: f64,
    /// Phase of the chip's free-running ESI grid against simulation time 0,
    /// µs, taken modulo the ESI. `None`: derived from the seed.
    pub phase_us: Option<f64>,
    /// Delay from the stop→run ECR write (or from the end of
    /// auto-configuration) to the first conversion, µs. DS gives none.
    /// `None` (default): one ESI after the chip's next oscillator tick, i.e.
    /// one ESI plus the chip's phase.
    pub first_conversion_us: Option<f64>,
    /// How long auto-configuration takes, µs, for one try over all enabled
    /// electrodes; retries (ACCR0 RETRY) multiply it for a failing search.
    /// DS gives no duration; default 4 ms is ours.
    pub autoconfig_us: f64,
    /// Electrodes (bit e) whose auto-configuration fails whatever their
    /// capacitance (an open or shorted electrode, a broken trace).
    pub autoconfig_fail_mask: u16,
    /// Whether the second-level filter averages the last SFI samples (DS
    /// "Three levels of filtering"); off, the filtered data is each sample.
    pub second_filter: bool,
    /// How far after its place on the ESI grid each conversion comes, at
    /// most, µs: conversion k is late by a fixed fraction of this drawn
    /// from k (the same every time it is asked for). DS gives no figure
    /// for a conversion's timing; default 0 is an ideal grid.
    pub conversion_jitter_us: f64,
    /// Whether a read transaction sees one consistent conversion (a
    /// conversion finishing during a burst read is published after it). DS
    /// is silent; off, a burst can mix bytes of two conversions.
    pub consistent_reads: bool,
}

impl Default for ChipBehaviour {
    fn default() -> Self {
        ChipBehaviour {
            address: TOUCH_BOARD_ADDRESS,
            clock_error_ppm: 300.0,
            phase_us: None,
            first_conversion_us: None,
            autoconfig_us: 4000.0,
            autoconfig_fail_mask: 0,
            second_filter: true,
            conversion_jitter_us: 0.0,
            consistent_reads: true,
        }
    }
}

impl ChipBehaviour {
    /// The bus address.
    pub fn with_address(mut self, address: u8) -> Self {
        self.address = address;
        self
    }

    /// The oscillator's rate error, ppm.
    pub fn with_clock_error_ppm(mut self, ppm: f64) -> Self {
        self.clock_error_ppm = if ppm.is_finite() {
            ppm.clamp(-100_000.0, 100_000.0)
        } else {
            0.0
        };
        self
    }

    /// Conversions up to this late against the ESI grid, µs (at most half
    /// a period).
    pub fn with_conversion_jitter_us(mut self, jitter_us: f64) -> Self {
        self.conversion_jitter_us = if jitter_us.is_finite() {
            jitter_us.clamp(0.0, 500.0)
        } else {
            0.0
        };
        self
    }

    /// The oscillator's phase against simulation time 0, µs.
    pub fn with_phase_us(mut self, phase_us: f64) -> Self {
        self.phase_us = phase_us.is_finite().then_some(phase_us.abs());
        self
    }

    /// The delay of the first conversion after entering run mode, µs.
    pub fn with_first_conversion_us(mut self, delay_us: f64) -> Self {
        self.first_conversion_us = delay_us.is_finite().then_some(delay_us.max(0.0));
        self
    }

    /// The duration of auto-configuration, µs.
    pub fn with_autoconfig_us(mut self, duration_us: f64) -> Self {
        self.autoconfig_us = if duration_us.is_finite() {
            duration_us.max(0.0)
        } else {
            0.0
        };
        self
    }

    /// Makes auto-configuration fail on `electrode` (0..12).
    pub fn with_autoconfig_failure(mut self, electrode: usize) -> Self {
        if electrode < 12 {
            self.autoconfig_fail_mask |= 1 << electrode;
        }
        self
    }

    /// Turns the second-level running average off or on.
    pub fn with_second_filter(mut self, on: bool) -> Self {
        self.second_filter = on;
        self
    }

    /// Lets burst reads mix conversions (`false`) or not.
    pub fn with_consistent_reads(mut self, on: bool) -> Self {
        self.consistent_reads = on;
        self
    }
}

/// Per-electrode state of the baseline filter (AN3891).
#[derive(Clone, Copy, Debug, Default)]
struct BaselineFilter {
    /// Consecutive samples in the same direction beyond MHD.
    count: u16,
    /// Direction of those samples: +1 rising, −1 falling, 0 none.
    direction: i8,
    /// Samples since the filter last operated (FDL).
    delay: u16,
}

/// Per-electrode touch debounce state.
#[derive(Clone, Copy, Debug, Default)]
struct Debounce {
    touched: bool,
    run: u8,
}

/// Auto-configuration in progress.
#[derive(Clone, Copy, Debug)]
struct AutoConfig {
    done_at_us: f64,
}

/// The conversion schedule while running: conversion k is at
/// `anchor + k · period`.
#[derive(Clone, Copy, Debug)]
struct Schedule {
    anchor_us: f64,
    period_us: f64,
    /// Conversion jitter (`ChipBehaviour::conversion_jitter_us`), below
    /// half a period.
    jitter_us: f64,
    k: u64,
    /// No conversion since the run started (CL's initial baseline load).
    first: bool,
}

impl Schedule {
    fn next_us(&self) -> f64 {
        self.anchor_us + self.k as f64 * self.period_us + self.jitter_us * unit_of(self.k)
    }
}

/// A number in [0, 1) drawn from `k` (splitmix64's finaliser), so that the
/// jitter of conversion k is the same whenever it is computed.
fn unit_of(k: u64) -> f64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Most second-level samples averaged (SFI = 18).
const MAX_SFI: usize = 18;

/// The virtual chip.
pub struct VirtualMpr121 {
    behaviour: ChipBehaviour,
    regs: [u8; reg::COUNT],
    pointer: u8,
    /// Whether the next written byte sets the register pointer.
    expect_pointer: bool,
    /// A read transaction is under way.
    in_read: bool,
    capacitance_pf: [f64; 12],
    noise_counts: f64,
    rng: SmallRng,
    /// The chip oscillator's phase, µs in [0, ESI) for the ESI in force.
    phase_us: f64,
    now_us: u64,
    /// Time the chip has been run to (may lag `now_us` during a read).
    chip_us: f64,
    schedule: Option<Schedule>,
    autoconfig: Option<AutoConfig>,
    last_conversion_us: Option<f64>,
    /// The chip's internal 10-bit baselines (the registers hold the top 8).
    baseline10: [u16; 12],
    /// Second-level filter windows: the last SFI samples per electrode.
    window: [[f64; MAX_SFI]; 12],
    window_len: usize,
    window_at: usize,
    filters: [BaselineFilter; 12],
    debounce: [Debounce; 12],
    fault: BusFaultMode,
    over_current: bool,
    drift: DriftModel,
    electrode_faults: [ElectrodeFault; 12],
    /// Every register write the chip accepted, in order.
    pub accepted_writes: Vec<(u8, u8)>,
    /// Writes ignored (read-only registers, or configuration in run mode).
    pub ignored_writes: Vec<(u8, u8)>,
    /// Bus transactions started (address phases), for traffic checks.
    pub transactions: u64,
    /// Conversions done since power-on.
    pub conversions: u64,
    /// Auto-configurations completed since power-on (failed ones included).
    pub autoconfigs: u64,
}

impl VirtualMpr121 {
    /// A powered-up chip with every electrode at `rest_pf` and the given
    /// noise (standard deviation of the filtered data, counts) from `seed`,
    /// behaving as [`ChipBehaviour::default`].
    pub fn new(rest_pf: f64, noise_counts: f64, seed: u64) -> Self {
        Self::with_behaviour(rest_pf, noise_counts, seed, ChipBehaviour::default())
    }

    /// As [`VirtualMpr121::new`], with the given behaviour.
    pub fn with_behaviour(rest_pf: f64, noise_counts: f64, seed: u64, behaviour: ChipBehaviour) -> Self {
        let mut rng = SmallRng::seed_from_u64(seed);
        let phase_us = behaviour.phase_us.unwrap_or_else(|| rng.random::<f64>() * 1_000_000.0);
        let mut chip = VirtualMpr121 {
            behaviour,
            regs: [0; reg::COUNT],
            pointer: 0,
            expect_pointer: true,
            in_read: false,
            capacitance_pf: [if rest_pf.is_finite() && rest_pf > 0.0 {
                rest_pf
            } else {
                100.0
            }; 12],
            noise_counts: if noise_counts.is_finite() {
                noise_counts.abs()
            } else {
                0.0
            },
            rng,
            phase_us,
            now_us: 0,
            chip_us: 0.0,
            schedule: None,
            autoconfig: None,
            last_conversion_us: None,
            baseline10: [0; 12],
            window: [[0.0; MAX_SFI]; 12],
            window_len: 0,
            window_at: 0,
            filters: [BaselineFilter::default(); 12],
            debounce: [Debounce::default(); 12],
            fault: BusFaultMode::None,
            over_current: false,
            drift: DriftModel::default(),
            electrode_faults: [ElectrodeFault::None; 12],
            accepted_writes: Vec::new(),
            ignored_writes: Vec::new(),
            transactions: 0,
            conversions: 0,
            autoconfigs: 0,
        };
        chip.reset();
        chip
    }

    /// The behaviour in force.
    pub fn behaviour(&self) -> &ChipBehaviour {
        &self.behaviour
    }

    /// Power-on reset, and soft reset (DS 5.13: a soft reset resets the chip
    /// as a power-on reset does; the I²C interface is not affected).
    fn reset(&mut self) {
        self.regs = [0; reg::COUNT];
        self.regs[reg::AFE1 as usize] = reg::AFE1_RESET;
        self.regs[reg::AFE2 as usize] = reg::AFE2_RESET;
        self.baseline10 = [0; 12];
        self.window_len = 0;
        self.window_at = 0;
        self.filters = [BaselineFilter::default(); 12];
        self.debounce = [Debounce::default(); 12];
        self.schedule = None;
        self.autoconfig = None;
        self.last_conversion_us = None;
        if self.over_current {
            // REXT still shorted: the detector trips again at once.
            self.regs[reg::TOUCH_STATUS_H as usize] |= reg::OVCF;
        }
    }

    fn power_on(&mut self) {
        self.reset();
        self.pointer = 0;
        self.expect_pointer = true;
        self.in_read = false;
    }

    /// Register value (for checks).
    pub fn register(&self, address: u8) -> u8 {
        self.regs.get(address as usize).copied().unwrap_or(0)
    }

    fn ecr(&self) -> u8 {
        self.regs[reg::ECR as usize]
    }

    /// Electrodes converting now (ECR ELE_EN: n enables ELE0..ELE(n−1),
    /// 12 and above all twelve; 0 = none).
    pub fn running_electrodes(&self) -> usize {
        usize::from(self.ecr() & 0x0F).min(12)
    }

    /// Whether the chip is in run mode: any of ELE_EN or ELEPROX_EN set (DS
    /// ECR: stop mode is both 0).
    pub fn is_running(&self) -> bool {
        self.ecr() & 0x3F != 0
    }

    /// ECR's CL field (bits 7:6).
    fn calibration_lock(&self) -> u8 {
        self.ecr() >> 6
    }

    /// Whether the chip's baseline tracking is on: electrodes running and CL
    /// other than 01 (DS ECR: CL = 01 disables baseline tracking).
    pub fn baseline_tracking(&self) -> bool {
        self.running_electrodes() > 0 && self.calibration_lock() != 0b01
    }

    /// Whether auto-configuration is under way.
    pub fn is_auto_configuring(&self) -> bool {
        self.autoconfig.is_some()
    }

    /// Sets an electrode's total capacitance (ignored unless positive and
    /// finite).
    pub fn set_capacitance_pf(&mut self, electrode: usize, pf: f64) {
        if let Some(c) = self.capacitance_pf.get_mut(electrode) {
            *c = if pf.is_finite() && pf > 0.0 { pf } else { *c };
        }
    }

    /// An electrode's capacitance, pF.
    pub fn capacitance_pf(&self, electrode: usize) -> f64 {
        self.capacitance_pf[electrode.min(11)]
    }

    /// The electrode sample interval configured in AFE2, µs of chip time
    /// (DS AFE2 ESI bits 2:0: 2^ESI ms, 1 ms … 128 ms).
    pub fn sample_interval_us(&self) -> u64 {
        1000 << (self.regs[reg::AFE2 as usize] & 0x07)
    }

    /// Second filter iterations (DS AFE2 SFI bits 4:3: 4, 6, 10, 18).
    pub fn second_filter_iterations(&self) -> usize {
        [4, 6, 10, 18][usize::from((self.regs[reg::AFE2 as usize] >> 3) & 0x03)]
    }

    /// The ESI in simulation time, µs: the chip's oscillator runs
    /// `clock_error_ppm` fast.
    fn period_us(&self) -> f64 {
        self.sample_interval_us() as f64 / (1.0 + self.behaviour.clock_error_ppm * 1e-6)
    }

    /// Injects (or with [`BusFaultMode::None`] clears) a bus fault.
    pub fn set_fault(&mut self, fault: BusFaultMode) {
        if self.fault == BusFaultMode::Gone && fault != BusFaultMode::Gone {
            // Plugged back in: a fresh power-up, its clock starting now.
            self.chip_us = self.now_us as f64;
            self.power_on();
        }
        self.fault = fault;
    }

    /// The fault in force.
    pub fn fault(&self) -> BusFaultMode {
        self.fault
    }

    /// Shorts (or releases) REXT. DS "Touch Status Register": OVCF is set
    /// when over-current is detected on REXT; the electrodes stop (the chip
    /// drops to stop mode, ECR cleared — our reading) and cannot be started
    /// again until OVCF is cleared by writing 1 to it, which holds only once
    /// the short is gone.
    pub fn set_over_current(&mut self, on: bool) {
        self.over_current = on;
        if on {
            self.trip_over_current();
        }
    }

    fn trip_over_current(&mut self) {
        self.regs[reg::TOUCH_STATUS_H as usize] |= reg::OVCF;
        if self.is_running() {
            self.regs[reg::ECR as usize] = 0;
            self.enter_stop();
        }
    }

    /// When the data in the registers was converted, model time in µs
    /// (0 before the first conversion).
    pub fn last_conversion_us(&self) -> u64 {
        self.last_conversion_us.map_or(0, |t| t as u64)
    }

    /// When the data in the registers was converted, µs, exactly; `None`
    /// before the first conversion since reset.
    pub fn last_conversion_at_us(&self) -> Option<f64> {
        self.last_conversion_us
    }

    /// When the next conversion will be published, µs, if one is scheduled
    /// (`None` in stop mode or during auto-configuration).
    pub fn next_conversion_at_us(&self) -> Option<f64> {
        self.schedule.map(|s| s.next_us())
    }

    /// When auto-configuration in progress ends, µs.
    pub fn autoconfig_done_at_us(&self) -> Option<f64> {
        self.autoconfig.map(|a| a.done_at_us)
    }

    /// The model's clock.
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    /// Runs the chip up to `now_us`: auto-configuration and conversions due
    /// by then happen. During a read transaction (with consistent reads) the
    /// registers hold still until the transaction ends.
    pub fn advance_to(&mut self, now_us: u64) {
        if now_us <= self.now_us {
            return;
        }
        self.now_us = now_us;
        if self.in_read && self.behaviour.consistent_reads {
            return;
        }
        self.run_chip();
    }

    fn run_chip(&mut self) {
        let now = self.now_us as f64;
        if self.fault == BusFaultMode::Gone {
            // Unpowered: nothing happens, the registers are lost on return.
            self.chip_us = now;
            return;
        }
        if self.over_current {
            self.trip_over_current();
        }
        // Bound the work for huge jumps: at most this many conversions are
        // computed, the rest are skipped (the state after a long quiet run
        // is the same, tracking aside).
        let mut budget: u32 = 200_000;
        loop {
            if let Some(ac) = self.autoconfig {
                if ac.done_at_us <= now {
                    self.finish_autoconfig(ac.done_at_us);
                    continue;
                }
                break;
            }
            let Some(s) = self.schedule else { break };
            let t = s.next_us();
            if t > now {
                break;
            }
            if budget == 0 {
                let skip = ((now - t) / s.period_us).floor() as u64;
                if let Some(s) = self.schedule.as_mut() {
                    s.k += skip;
                }
                budget = 1;
                continue;
            }
            budget -= 1;
            if let Some(s) = self.schedule.as_mut() {
                s.k += 1;
            }
            self.convert(t);
        }
        self.chip_us = now;
    }

    /// The next tick of the chip's free-running oscillator at or after `t`.
    fn next_tick_us(&self, t: f64) -> f64 {
        let period = self.period_us();
        let phase = self.phase_us.rem_euclid(period);
        let m = ((t - phase) / period).ceil();
        phase + m * period
    }

    /// The first conversion of a run that starts (or resumes after
    /// auto-configuration) at `t`.
    fn schedule_from(&mut self, t: f64) {
        let period = self.period_us();
        let anchor = match self.behaviour.first_conversion_us {
            Some(d) => t + d,
            None => self.next_tick_us(t) + period,
        };
        self.schedule = Some(Schedule {
            anchor_us: anchor,
            period_us: period,
            jitter_us: self.behaviour.conversion_jitter_us.min(period / 2.0),
            k: 0,
            first: true,
        });
    }

    /// Stop → run (DS ECR; DS 5.11: with ACE set, auto-configuration runs at
    /// the beginning of the transition from stop to run mode, each time).
    fn enter_run(&mut self) {
        let now = self.chip_us.max(self.now_us as f64);
        self.window_len = 0;
        self.window_at = 0;
        self.filters = [BaselineFilter::default(); 12];
        if self.regs[reg::ACCR0 as usize] & reg::ACE != 0 {
            let outcome = self.search_all();
            let tries = if outcome.iter().take(self.running_electrodes()).any(|r| r.is_none()) {
                // RETRY bits 5:4: 0, 2, 4 or 8 retries before OOR is set
                // (DS 5.11).
                1 + [0u32, 2, 4, 8][usize::from((self.regs[reg::ACCR0 as usize] >> 4) & 0x03)]
            } else {
                1
            };
            self.schedule = None;
            self.autoconfig = Some(AutoConfig {
                done_at_us: now + self.behaviour.autoconfig_us * f64::from(tries),
            });
            self.run_chip_if_due();
        } else {
            self.schedule_from(now);
        }
    }

    fn run_chip_if_due(&mut self) {
        if !(self.in_read && self.behaviour.consistent_reads) {
            self.run_chip();
        }
    }

    /// Run → stop: conversions and any auto-configuration end; the data
    /// registers keep what they hold.
    fn enter_stop(&mut self) {
        self.schedule = None;
        self.autoconfig = None;
    }

    /// Charge current (µA) and time (µs) in force for electrode `e`: CDCx /
    /// CDTx, or the global CDC (AFE1 bits 5:0) / CDT (AFE2 bits 7:5) where
    /// they are 0. CDT n encodes 2^(n−2) µs, 0.5 µs … 32 µs; CDC n is n µA.
    pub fn charge(&self, e: usize) -> (f64, f64) {
        let e = e.min(11);
        let (cdc, cdt) = self.charge_codes(e);
        (f64::from(cdc), cdt_us(cdt))
    }

    fn charge_codes(&self, e: usize) -> (u8, u8) {
        let global_cdc = self.regs[reg::AFE1 as usize] & 0x3F;
        let global_cdt = self.regs[reg::AFE2 as usize] >> 5;
        let cdc = match self.regs[reg::CDC0 as usize + e] & 0x3F {
            0 => global_cdc,
            c => c,
        };
        let cdt = match self.cdtx(e) {
            0 => global_cdt,
            t => t,
        };
        (cdc, cdt)
    }

    fn cdtx(&self, e: usize) -> u8 {
        (self.regs[reg::CDT0 as usize + e / 2] >> (4 * (e % 2))) & 0x07
    }

    fn set_cdtx(&mut self, e: usize, cdt: u8) {
        let at = reg::CDT0 as usize + e / 2;
        let shift = 4 * (e % 2);
        self.regs[at] = (self.regs[at] & !(0x07 << shift)) | ((cdt & 0x07) << shift);
    }

    /// The noise-free 10-bit reading for a charge and a capacitance: the
    /// electrode charged at constant current I for time T reaches V = I·T/C,
    /// read by a 10-bit ADC against VDD (DS Eqn. 4: C = I·T/V with
    /// V = counts · VDD/1024). µA·µs/pF = V.
    pub fn ideal_counts(current_ua: f64, time_us: f64, capacitance_pf: f64) -> f64 {
        1024.0 * current_ua * time_us / (capacitance_pf * VDD_VOLTS)
    }

    /// Sets the drift of the electrodes' readings (see [`DriftModel`]).
    pub fn set_drift(&mut self, drift: DriftModel) {
        self.drift = drift;
    }

    /// The drift in force.
    pub fn drift(&self) -> &DriftModel {
        &self.drift
    }

    /// Injects (or with [`ElectrodeFault::None`] clears) a fault of one
    /// electrode (0..12).
    pub fn set_electrode_fault(&mut self, electrode: usize, fault: ElectrodeFault) {
        if let Some(f) = self.electrode_faults.get_mut(electrode) {
            *f = fault;
        }
    }

    /// The fault of `electrode`.
    pub fn electrode_fault(&self, electrode: usize) -> ElectrodeFault {
        self.electrode_faults.get(electrode).copied().unwrap_or_default()
    }

    /// The first-level result for electrode `e` at `t` µs: the ADC reading,
    /// 0..1023, with the electrode's drift and fault.
    fn sample(&self, e: usize, t: f64) -> f64 {
        let (i, time) = self.charge(e);
        let c = match self.electrode_faults[e] {
            ElectrodeFault::Open { pf } if pf.is_finite() && pf > 0.0 => pf,
            ElectrodeFault::Open { .. } => 1e-3,
            ElectrodeFault::ShortToGround => return 0.0,
            _ => self.capacitance_pf[e],
        };
        (Self::ideal_counts(i, time, c) + self.drift.offset_counts(e, t * 1e-6)).clamp(0.0, 1023.0)
    }

    /// One conversion cycle at time `t`: every enabled electrode sampled,
    /// second-level filter, baseline filter, touch status, range check.
    fn convert(&mut self, t: f64) {
        self.conversions += 1;
        self.last_conversion_us = Some(t);
        let n = self.running_electrodes();
        let sfi = if self.behaviour.second_filter {
            self.second_filter_iterations()
        } else {
            1
        };
        let first = self.schedule.is_some_and(|s| s.first);
        if let Some(s) = self.schedule.as_mut() {
            s.first = false;
        }
        let slot = self.window_at % MAX_SFI;
        self.window_len = (self.window_len + 1).min(sfi);
        self.window_at = (self.window_at + 1) % MAX_SFI;
        let mut data = [0u16; 12];
        for (e, d) in data.iter_mut().enumerate().take(n) {
            let at = reg::FILTERED_DATA as usize + 2 * e;
            if self.electrode_faults[e] == ElectrodeFault::Stuck {
                *d = u16::from(self.regs[at]) | (u16::from(self.regs[at + 1] & 0x03) << 8);
                continue;
            }
            self.window[e][slot] = self.sample(e, t);
            let mut sum = 0.0;
            for j in 0..self.window_len {
                sum += self.window[e][(slot + MAX_SFI - j) % MAX_SFI];
            }
            let sigma = match self.electrode_faults[e] {
                ElectrodeFault::Noisy { counts } if counts.is_finite() => {
                    (self.noise_counts * self.noise_counts + counts * counts).sqrt()
                }
                // No charge reaches the ADC: 0 V reads 0, without noise.
                ElectrodeFault::ShortToGround => 0.0,
                _ => self.noise_counts,
            };
            let noise = if sigma > 0.0 { self.gaussian() * sigma } else { 0.0 };
            *d = (sum / self.window_len as f64 + noise).round().clamp(0.0, 1023.0) as u16;
            self.regs[at] = (*d & 0xFF) as u8;
            self.regs[at + 1] = (*d >> 8) as u8;
        }
        let cl = self.calibration_lock();
        for (e, &d) in data.iter().enumerate().take(n) {
            if first {
                // DS ECR CL: 00 tracking from the value in the baseline
                // register; 10 initial baseline = the 5 high bits of the
                // first 10-bit data; 11 = all 10 bits; 01 no tracking.
                match cl {
                    0b10 => self.baseline10[e] = d & 0x3E0,
                    0b11 => self.baseline10[e] = d,
                    _ => {}
                }
            } else if cl != 0b01 {
                self.track_baseline(e, d);
            }
            self.regs[reg::BASELINE as usize + e] = (self.baseline10[e] >> 2) as u8;
        }
        self.update_touch(&data[..n]);
        if self.regs[reg::ACCR0 as usize] & reg::ARE != 0 {
            self.reconfigure_out_of_range(&data[..n]);
        }
    }

    /// AN3891's baseline filter, as we read it: the filter operates every
    /// FDL+1 samples; a variation within 2·MHD passes straight into the
    /// baseline; a larger one moves it by 2·NHD once it has lasted more than
    /// NCL samples in the same direction; touched electrodes use the
    /// touched set (NHDT, NCLT, FDLT), which has no MHD.
    fn track_baseline(&mut self, e: usize, data: u16) {
        let base = self.baseline10[e];
        if data == base {
            self.filters[e] = BaselineFilter::default();
            return;
        }
        let touched = self.debounce[e].touched;
        let rising = data > base;
        let (mhd, nhd, ncl, fdl) = if touched {
            (0, reg::NHDT, reg::NCLT, reg::FDLT)
        } else if rising {
            (reg::MHDR, reg::NHDR, reg::NCLR, reg::FDLR)
        } else {
            (reg::MHDF, reg::NHDF, reg::NCLF, reg::FDLF)
        };
        let r = |a: u8| u16::from(self.regs[a as usize]);
        let (mhd, nhd, ncl, fdl) = (if touched { 0 } else { r(mhd) & 0x3F }, r(nhd) & 0x3F, r(ncl), r(fdl));
        let f = &mut self.filters[e];
        f.delay += 1;
        if f.delay <= fdl {
            return;
        }
        f.delay = 0;
        let delta = data.abs_diff(base);
        if !touched && delta <= 2 * mhd {
            self.baseline10[e] = data;
            *f = BaselineFilter::default();
            return;
        }
        let direction = if rising { 1 } else { -1 };
        if f.direction != direction {
            f.direction = direction;
            f.count = 0;
        }
        f.count += 1;
        if f.count > ncl {
            f.count = 0;
            let step = (2 * nhd).min(delta);
            self.baseline10[e] = if rising { base + step } else { base - step };
        }
    }

    /// Touch status: touched when baseline − data exceeds the touch
    /// threshold, released when it falls below the release threshold, each
    /// after DT / DR + 1 consecutive detections (DS "Touch and Release
    /// Threshold", "Debounce Register").
    fn update_touch(&mut self, data: &[u16]) {
        let dt = self.regs[reg::DEBOUNCE as usize] & 0x07;
        let dr = (self.regs[reg::DEBOUNCE as usize] >> 4) & 0x07;
        let mut status: u16 = 0;
        for (e, &d) in data.iter().enumerate() {
            let touch_th = i32::from(self.regs[reg::TOUCH_THRESHOLD_0 as usize + 2 * e]);
            let release_th = i32::from(self.regs[reg::TOUCH_THRESHOLD_0 as usize + 2 * e + 1]);
            let delta = i32::from(self.baseline10[e]) - i32::from(d);
            let db = &mut self.debounce[e];
            let wants_change = if db.touched {
                delta < release_th
            } else {
                delta > touch_th
            };
            if wants_change {
                db.run += 1;
                if db.run > if db.touched { dr } else { dt } {
                    db.touched = !db.touched;
                    db.run = 0;
                }
            } else {
                db.run = 0;
            }
            if db.touched {
                status |= 1 << e;
            }
        }
        self.regs[reg::TOUCH_STATUS_L as usize] = status as u8;
        let ovcf = self.regs[reg::TOUCH_STATUS_H as usize] & reg::OVCF;
        self.regs[reg::TOUCH_STATUS_H as usize] = ((status >> 8) as u8 & 0x0F) | ovcf;
    }

    /// The 10-bit range auto-configuration must land in: USL, LSL and TL
    /// are compared with the upper 8 bits of the 10-bit data (DS 5.11).
    fn limits(&self) -> (f64, f64, f64) {
        let r = |a: u8| f64::from(self.regs[a as usize]) * 4.0;
        (r(reg::LSL), r(reg::USL), r(reg::TL))
    }

    /// AN3889's search for electrode `e`: the CDC (1..63 µA) and CDT
    /// (0.5..32 µs, or the CDT in force with SCTS) whose reading lands
    /// within LSL..USL closest to TL; the shorter charge time wins a tie.
    /// `None` when nothing lands in range or the electrode is set to fail.
    fn search(&self, e: usize) -> Option<(u8, u8, f64)> {
        if self.behaviour.autoconfig_fail_mask & (1 << e) != 0 {
            return None;
        }
        let (lsl, usl, target) = self.limits();
        let c = self.capacitance_pf[e];
        let cdts: Vec<u8> = if self.regs[reg::ACCR1 as usize] & reg::SCTS != 0 {
            vec![self.charge_codes(e).1]
        } else {
            (1..=7).collect()
        };
        let mut best: Option<(u8, u8, f64)> = None;
        for &cdt in &cdts {
            for cdc in 1..=63u8 {
                let counts = Self::ideal_counts(f64::from(cdc), cdt_us(cdt), c).clamp(0.0, 1023.0);
                if counts < lsl || counts > usl || usl <= 0.0 {
                    continue;
                }
                let err = (counts - target).abs();
                if best.is_none_or(|(_, _, b)| err < (b - target).abs()) {
                    best = Some((cdc, cdt, counts));
                }
            }
        }
        best
    }

    fn search_all(&self) -> [Option<(u8, u8, f64)>; 12] {
        core::array::from_fn(|e| self.search(e))
    }

    /// End of auto-configuration: CDCx/CDTx of each enabled electrode set to
    /// what the search found; a failed electrode gets OOR, CDCx and CDTx 0,
    /// and the chip ACFF (DS 5.12); BVA adjusts the baselines (DS 5.11:
    /// 00 unchanged, 01 cleared, 10 the auto-configured reading with the
    /// lower 3 bits of the baseline register cleared, 11 that reading).
    fn finish_autoconfig(&mut self, t: f64) {
        self.autoconfig = None;
        self.autoconfigs += 1;
        let n = self.running_electrodes();
        let scts = self.regs[reg::ACCR1 as usize] & reg::SCTS != 0;
        let bva = (self.regs[reg::ACCR0 as usize] >> 2) & 0x03;
        let mut oor: u16 = 0;
        for e in 0..n {
            match self.search(e) {
                Some((cdc, cdt, counts)) => {
                    self.regs[reg::CDC0 as usize + e] = cdc;
                    if !scts {
                        self.set_cdtx(e, cdt);
                    }
                    let reading = counts.round() as u16;
                    match bva {
                        0b01 => self.baseline10[e] = 0,
                        0b10 => self.baseline10[e] = reading & 0x3E0,
                        0b11 => self.baseline10[e] = reading,
                        _ => {}
                    }
                }
                None => {
                    oor |= 1 << e;
                    self.regs[reg::CDC0 as usize + e] = 0;
                    if !scts {
                        self.set_cdtx(e, 0);
                    }
                    if bva == 0b01 {
                        self.baseline10[e] = 0;
                    }
                }
            }
            self.regs[reg::BASELINE as usize + e] = (self.baseline10[e] >> 2) as u8;
        }
        self.regs[reg::OOR_L as usize] = oor as u8;
        let flags = if oor != 0 { reg::ACFF } else { 0 };
        self.regs[reg::OOR_H as usize] = ((oor >> 8) as u8 & 0x0F) | flags;
        self.schedule_from(t);
    }

    /// ARE (DS 5.11, 5.12): an electrode with OOR set, or whose data left
    /// LSL..USL, is searched again each sampling interval; success sets its
    /// CDCx/CDTx and clears OOR, failure sets OOR and ARFF.
    fn reconfigure_out_of_range(&mut self, data: &[u16]) {
        let (lsl, usl, _) = self.limits();
        let scts = self.regs[reg::ACCR1 as usize] & reg::SCTS != 0;
        let mut oor =
            u16::from(self.regs[reg::OOR_L as usize]) | (u16::from(self.regs[reg::OOR_H as usize] & 0x0F) << 8);
        let mut failed = false;
        let mut any = false;
        for (e, &d) in data.iter().enumerate() {
            let out = f64::from(d) < lsl || f64::from(d) > usl;
            if oor & (1 << e) == 0 && !out {
                continue;
            }
            any = true;
            match self.search(e) {
                Some((cdc, cdt, _)) => {
                    self.regs[reg::CDC0 as usize + e] = cdc;
                    if !scts {
                        self.set_cdtx(e, cdt);
                    }
                    oor &= !(1 << e);
                }
                None => {
                    oor |= 1 << e;
                    failed = true;
                }
            }
        }
        if !any {
            return;
        }
        self.regs[reg::OOR_L as usize] = oor as u8;
        let mut high = (self.regs[reg::OOR_H as usize] & !0x0F) | ((oor >> 8) as u8 & 0x0F);
        if failed {
            high |= reg::ARFF;
        } else if oor == 0 {
            high &= !reg::ARFF;
        }
        self.regs[reg::OOR_H as usize] = high;
    }

    fn gaussian(&mut self) -> f64 {
        // Box–Muller.
        let u1: f64 = self.rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }

    fn write_register(&mut self, address: u8, value: u8) {
        let running = self.is_running();
        match address {
            reg::SOFT_RESET => {
                // DS 5.13: 0x63 resets; other values do nothing.
                if value == reg::SOFT_RESET_VALUE {
                    self.accepted_writes.push((address, value));
                    self.reset();
                } else {
                    self.ignored_writes.push((address, value));
                }
            }
            reg::TOUCH_STATUS_H => {
                // Status is read-only but for OVCF, which a 1 clears (DS
                // "Touch Status Register"), in any mode.
                if value & reg::OVCF != 0 {
                    self.accepted_writes.push((address, value));
                    if !self.over_current {
                        self.regs[address as usize] &= !reg::OVCF;
                    }
                } else {
                    self.ignored_writes.push((address, value));
                }
            }
            reg::ECR => self.write_ecr(value),
            reg::GPIO_FIRST..=reg::GPIO_TOGGLE => {
                // GPIO registers may be written in run mode too.
                self.accepted_writes.push((address, value));
                let data = reg::GPIO_DATA as usize;
                match address {
                    reg::GPIO_SET => self.regs[data] |= value,
                    reg::GPIO_CLEAR => self.regs[data] &= !value,
                    reg::GPIO_TOGGLE => self.regs[data] ^= value,
                    _ => self.regs[address as usize] = value,
                }
            }
            0x00 | 0x02..=0x1D => self.ignored_writes.push((address, value)),
            reg::BASELINE..=reg::DATA_BLOCK_END | reg::MHDR..=reg::TL => {
                if running {
                    // DS: configuration registers are written in stop mode
                    // only; in run mode the write has no effect.
                    self.ignored_writes.push((address, value));
                    return;
                }
                self.accepted_writes.push((address, value));
                self.regs[address as usize] = value;
                if (reg::BASELINE..=reg::BASELINE + 11).contains(&address) {
                    // Writing a baseline register sets the 10-bit baseline
                    // (what CL = 00 starts tracking from).
                    self.baseline10[usize::from(address - reg::BASELINE)] = u16::from(value) << 2;
                }
            }
            _ => self.ignored_writes.push((address, value)),
        }
    }

    fn write_ecr(&mut self, value: u8) {
        let was_running = self.is_running();
        let starts = value & 0x3F != 0;
        if starts && self.regs[reg::TOUCH_STATUS_H as usize] & reg::OVCF != 0 {
            // Over-current: no run mode until OVCF is cleared.
            self.ignored_writes.push((reg::ECR, value));
            return;
        }
        self.accepted_writes.push((reg::ECR, value));
        self.regs[reg::ECR as usize] = value;
        match (was_running, starts) {
            (false, true) => self.enter_run(),
            (true, false) => self.enter_stop(),
            _ => {}
        }
    }

    /// The pointer after `p` (DS Table 1, auto-increment column: the data
    /// block 0x00..0x2A wraps to 0x00, the configuration block 0x2B..0x7F
    /// to 0x2B; at 0x80 and above the pointer stays).
    fn next_pointer(p: u8) -> u8 {
        match p {
            reg::DATA_BLOCK_END => 0x00,
            reg::TL => reg::MHDR,
            0x80..=0xFF => p,
            _ => p + 1,
        }
    }

    // ---- Byte-level bus interface, as a TWI slave sees it. ----

    /// START (or repeated START) with an address byte; returns ACK.
    pub fn bus_start(&mut self, address: u8, read: bool) -> bool {
        self.end_read();
        if self.fault != BusFaultMode::None && self.fault != BusFaultMode::DataNack {
            return false;
        }
        if address != self.behaviour.address {
            return false;
        }
        self.transactions += 1;
        if read {
            self.in_read = true;
        } else {
            self.expect_pointer = true;
        }
        true
    }

    /// A byte written by the master; returns ACK.
    pub fn bus_write(&mut self, byte: u8) -> bool {
        if self.fault != BusFaultMode::None {
            return false;
        }
        if self.expect_pointer {
            self.pointer = byte;
            self.expect_pointer = false;
            return true;
        }
        self.write_register(self.pointer, byte);
        self.pointer = Self::next_pointer(self.pointer);
        true
    }

    /// A byte read by the master (auto-increment).
    pub fn bus_read(&mut self) -> u8 {
        if matches!(self.fault, BusFaultMode::SdaStuckLow) {
            return 0;
        }
        if self.fault == BusFaultMode::Gone || self.fault == BusFaultMode::AddressNack {
            return 0xFF;
        }
        let v = self.register(self.pointer);
        self.pointer = Self::next_pointer(self.pointer);
        v
    }

    /// STOP.
    pub fn bus_stop(&mut self) {
        self.expect_pointer = true;
        self.end_read();
    }

    fn end_read(&mut self) {
        if self.in_read {
            self.in_read = false;
            if self.behaviour.consistent_reads && self.fault != BusFaultMode::Gone {
                self.run_chip();
            }
        }
    }
}

/// CDT code → charge time, µs: 2^(n−2) µs for n = 1..7 (DS AFE2 / CDTx:
/// 0.5 µs … 32 µs); 0 charges for no time.
fn cdt_us(cdt: u8) -> f64 {
    if cdt == 0 {
        0.0
    } else {
        0.5 * f64::from(1u32 << (cdt.min(7) - 1))
    }
}
