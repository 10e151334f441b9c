//! A register-level virtual MPR121: what the firmware sees on the bus.
//!
//! Modelled: power-on values and soft reset; the stop-mode rule (writes to
//! anything but ECR and the GPIO registers are ignored while electrodes run);
//! auto-increment on reads and writes; conversions every ESI from each
//! electrode's capacitance (`counts = 1024 · I·T / (C · VDD)`, MPR121
//! datasheet section 6); auto-configuration of CDC/CDT on entering run mode;
//! the chip's baseline tracking when ECR's CL field leaves it on; touch and
//! over-current status; seeded noise; and bus faults.
//!
//! Not modelled: the chip's two filter stages beyond their noise reduction,
//! proximity detection, GPIO, and conversion timing inside one ESI.

use crate::mpr121::registers::{self as reg, accr0, afe, ecr};
use crate::mpr121::TOUCH_BOARD_ADDRESS;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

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

/// The chip's supply on the Touch Board.
pub const VDD_VOLTS: f64 = 3.3;

/// The virtual chip.
pub struct VirtualMpr121 {
    regs: [u8; reg::REGISTER_COUNT],
    pointer: u8,
    /// Whether the next written byte sets the register pointer.
    expect_pointer: bool,
    capacitance_pf: [f64; 12],
    noise_counts: f64,
    rng: SmallRng,
    now_us: u64,
    next_conversion_us: u64,
    last_conversion_us: u64,
    /// The chip's internal 10-bit baselines (the registers hold the top 8).
    baseline10: [u16; 12],
    fault: BusFaultMode,
    over_current: bool,
    /// Every register write the chip accepted, in order.
    pub accepted_writes: Vec<(u8, u8)>,
    /// Writes ignored because the chip was in run mode.
    pub ignored_writes: Vec<(u8, u8)>,
    /// Bus transactions started (address phases), for traffic checks.
    pub transactions: u64,
    /// Conversions done since power-on.
    pub conversions: u64,
}

impl VirtualMpr121 {
    /// A powered-up chip with every electrode at `rest_pf` and the given
    /// noise (standard deviation in counts) from `seed`.
    pub fn new(rest_pf: f64, noise_counts: f64, seed: u64) -> Self {
        let mut chip = VirtualMpr121 {
            regs: [0; reg::REGISTER_COUNT],
            pointer: 0,
            expect_pointer: true,
            capacitance_pf: [rest_pf; 12],
            noise_counts,
            rng: SmallRng::seed_from_u64(seed),
            now_us: 0,
            next_conversion_us: 0,
            last_conversion_us: 0,
            baseline10: [0; 12],
            fault: BusFaultMode::None,
            over_current: false,
            accepted_writes: Vec::new(),
            ignored_writes: Vec::new(),
            transactions: 0,
            conversions: 0,
        };
        chip.power_on_reset();
        chip
    }

    fn power_on_reset(&mut self) {
        self.regs = [0; reg::REGISTER_COUNT];
        self.regs[reg::AFE1 as usize] = reg::AFE1_RESET;
        self.regs[reg::AFE2 as usize] = reg::AFE2_RESET;
        self.baseline10 = [0; 12];
        self.pointer = 0;
        self.expect_pointer = true;
    }

    /// Register value (for checks).
    pub fn register(&self, address: u8) -> u8 {
        self.regs.get(address as usize).copied().unwrap_or(0)
    }

    /// Electrodes converting now (ECR ELE field, 0 = stop mode).
    pub fn running_electrodes(&self) -> usize {
        usize::from(self.regs[reg::ECR as usize] & ecr::ELE_MASK).min(12)
    }

    /// Whether the chip's baseline tracking is on (electrodes running and CL
    /// other than 01).
    pub fn baseline_tracking(&self) -> bool {
        self.running_electrodes() > 0 && self.regs[reg::ECR as usize] & ecr::CL_MASK != ecr::CL_TRACKING_OFF
    }

    /// Sets an electrode's total capacitance.
    pub fn set_capacitance_pf(&mut self, electrode: usize, pf: f64) {
        if let Some(c) = self.capacitance_pf.get_mut(electrode) {
            *c = if pf.is_finite() && pf > 0.0 { pf } else { *c };
        }
    }

    /// The electrode sample interval in force, µs.
    pub fn sample_interval_us(&self) -> u64 {
        1000 << (self.regs[reg::AFE2 as usize] & afe::ESI_MASK)
    }

    /// Injects (or with [`BusFaultMode::None`] clears) a bus fault.
    pub fn set_fault(&mut self, fault: BusFaultMode) {
        if self.fault == BusFaultMode::Gone && fault != BusFaultMode::Gone {
            // Plugged back in: a fresh power-up.
            self.power_on_reset();
        }
        self.fault = fault;
    }

    /// The fault in force.
    pub fn fault(&self) -> BusFaultMode {
        self.fault
    }

    /// Sets the over-current flag (REXT shorted).
    pub fn set_over_current(&mut self, on: bool) {
        self.over_current = on;
    }

    /// When the data in the registers was converted, model time in µs.
    pub fn last_conversion_us(&self) -> u64 {
        self.last_conversion_us
    }

    /// The model's clock.
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    /// Runs the chip up to `now_us`, converting every ESI while electrodes
    /// are enabled.
    pub fn advance_to(&mut self, now_us: u64) {
        if now_us <= self.now_us {
            return;
        }
        self.now_us = now_us;
        if self.running_electrodes() == 0 || self.fault == BusFaultMode::Gone {
            self.next_conversion_us = now_us;
            return;
        }
        let esi = self.sample_interval_us();
        while self.next_conversion_us + esi <= now_us {
            self.next_conversion_us += esi;
            self.last_conversion_us = self.next_conversion_us;
            self.convert();
        }
    }

    /// Charge current (µA) and time (µs) in force for electrode `e`.
    pub fn charge(&self, e: usize) -> (f64, f64) {
        let global_cdc = self.regs[reg::AFE1 as usize] & afe::CDC_MASK;
        let global_cdt = self.regs[reg::AFE2 as usize] >> afe::CDT_SHIFT;
        let cdc = match self.regs[reg::CDC0 as usize + e] & 0x3F {
            0 => global_cdc,
            c => c,
        };
        let cdt_reg = self.regs[reg::CDT0 as usize + e / 2];
        let cdt = match (cdt_reg >> (4 * (e % 2))) & 0x07 {
            0 => global_cdt,
            t => t,
        };
        let t_us = if cdt == 0 {
            0.0
        } else {
            0.5 * f64::from(1u32 << (cdt - 1))
        };
        (f64::from(cdc), t_us)
    }

    /// The noise-free 10-bit reading for a charge and a capacitance.
    pub fn ideal_counts(current_ua: f64, time_us: f64, capacitance_pf: f64) -> f64 {
        // V = I·T/C with µA·µs/pF = V.
        1024.0 * current_ua * time_us / (capacitance_pf * VDD_VOLTS)
    }

    fn convert(&mut self) {
        self.conversions += 1;
        let n = self.running_electrodes();
        let cl = self.regs[reg::ECR as usize] & ecr::CL_MASK;
        let mut touch: u16 = 0;
        for e in 0..n {
            let (i, t) = self.charge(e);
            let noise = if self.noise_counts > 0.0 {
                self.gaussian() * self.noise_counts
            } else {
                0.0
            };
            let counts = (Self::ideal_counts(i, t, self.capacitance_pf[e]) + noise)
                .round()
                .clamp(0.0, 1023.0) as u16;
            let at = reg::FILTERED_DATA as usize + 2 * e;
            self.regs[at] = (counts & 0xFF) as u8;
            self.regs[at + 1] = (counts >> 8) as u8;

            if cl != ecr::CL_TRACKING_OFF {
                // Baseline tracking: the baseline creeps toward the data by a
                // count per conversion (MHD/NHD of 1 as configured), which is
                // what eats a sustained push.
                let b = &mut self.baseline10[e];
                if *b < counts {
                    *b += 1;
                } else if *b > counts {
                    *b -= 1;
                }
            }
            self.regs[reg::BASELINE as usize + e] = (self.baseline10[e] >> 2) as u8;
            let threshold = u16::from(self.regs[reg::TOUCH_THRESHOLD_0 as usize + 2 * e]);
            if self.baseline10[e].saturating_sub(counts) > threshold && threshold > 0 {
                touch |= 1 << e;
            }
        }
        let high = ((touch >> 8) as u8 & 0x1F) | if self.over_current { reg::OVCF } else { 0 };
        self.regs[reg::TOUCH_STATUS_L as usize] = touch as u8;
        self.regs[reg::TOUCH_STATUS_H as usize] = high;
    }

    fn gaussian(&mut self) -> f64 {
        // Box–Muller.
        let u1: f64 = self.rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }

    /// Entering run mode: CL decides the initial baseline, ACE runs the
    /// charge search.
    fn on_start(&mut self) {
        if self.regs[reg::ACCR0 as usize] & accr0::ACE != 0 {
            self.auto_configure();
        }
        self.last_conversion_us = self.now_us;
        self.convert();
        let cl = self.regs[reg::ECR as usize] & ecr::CL_MASK;
        for e in 0..self.running_electrodes() {
            let at = reg::FILTERED_DATA as usize + 2 * e;
            let data = u16::from(self.regs[at]) | (u16::from(self.regs[at + 1]) << 8);
            self.baseline10[e] = match cl {
                ecr::CL_TRACKING => data,
                ecr::CL_TRACKING_LOAD5 => data & 0x3E0,
                ecr::CL_TRACKING_LOAD10 => data,
                _ => self.baseline10[e],
            };
            self.regs[reg::BASELINE as usize + e] = (self.baseline10[e] >> 2) as u8;
        }
        self.next_conversion_us = self.now_us;
    }

    /// AN3944's search, simplified: for each running electrode pick the
    /// charge time and current that put the data closest to TL within
    /// LSL..USL (the shorter charge time wins a tie).
    fn auto_configure(&mut self) {
        let usl = u32::from(self.regs[reg::USL as usize]) * 4;
        let lsl = u32::from(self.regs[reg::LSL as usize]) * 4;
        let target = f64::from(u32::from(self.regs[reg::TL as usize]) * 4);
        let mut failed = false;
        for e in 0..self.running_electrodes() {
            let c = self.capacitance_pf[e];
            let mut best: Option<(u8, u8, f64)> = None;
            for cdt in 1..=7u8 {
                let t = 0.5 * f64::from(1u32 << (cdt - 1));
                for cdc in 1..=63u8 {
                    let counts = Self::ideal_counts(f64::from(cdc), t, c);
                    if counts < f64::from(lsl) || counts > f64::from(usl) {
                        continue;
                    }
                    let err = (counts - target).abs();
                    if best.is_none_or(|(_, _, b)| err < b) {
                        best = Some((cdc, cdt, err));
                    }
                }
            }
            match best {
                Some((cdc, cdt, _)) => {
                    self.regs[reg::CDC0 as usize + e] = cdc;
                    let at = reg::CDT0 as usize + e / 2;
                    let shift = 4 * (e % 2);
                    self.regs[at] = (self.regs[at] & !(0x07 << shift)) | (cdt << shift);
                }
                None => failed = true,
            }
        }
        // OOR status high byte: ACFF is bit 7.
        self.regs[reg::OOR_STATUS_L as usize + 1] = if failed { 0x80 } else { 0 };
    }

    fn write_register(&mut self, address: u8, value: u8) {
        if address == reg::SOFT_RESET {
            if value == reg::SOFT_RESET_VALUE {
                self.power_on_reset();
                self.accepted_writes.push((address, value));
            }
            return;
        }
        if usize::from(address) >= reg::REGISTER_COUNT {
            return;
        }
        let is_ecr = address == reg::ECR;
        let is_gpio = (0x73..=0x7A).contains(&address);
        let read_only = address < reg::MHDR;
        if read_only {
            self.ignored_writes.push((address, value));
            return;
        }
        if self.running_electrodes() > 0 && !is_ecr && !is_gpio {
            // Datasheet: registers other than ECR and GPIO are writable in
            // stop mode only.
            self.ignored_writes.push((address, value));
            return;
        }
        let was_running = self.running_electrodes() > 0;
        self.regs[address as usize] = value;
        self.accepted_writes.push((address, value));
        if is_ecr && !was_running && self.running_electrodes() > 0 {
            self.on_start();
        }
    }

    // ---- Byte-level bus interface, as a TWI slave sees it. ----

    /// START (or repeated START) with an address byte; returns ACK.
    pub fn bus_start(&mut self, address: u8, read: bool) -> bool {
        if self.fault != BusFaultMode::None && self.fault != BusFaultMode::DataNack {
            return false;
        }
        if address != TOUCH_BOARD_ADDRESS {
            return false;
        }
        self.transactions += 1;
        if !read {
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
        self.pointer = self.pointer.wrapping_add(1);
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
        self.pointer = self.pointer.wrapping_add(1);
        if usize::from(self.pointer) >= reg::REGISTER_COUNT {
            self.pointer = 0;
        }
        v
    }

    /// STOP.
    pub fn bus_stop(&mut self) {
        self.expect_pointer = true;
    }
}
