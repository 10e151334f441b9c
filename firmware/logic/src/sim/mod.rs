//! Simulation of the Touch Board's sensing side: the virtual MPR121 with a
//! foam taxel on each electrode, usable as an `embedded_hal::i2c::I2c`.
//!
//! Used by the firmware's host tests, the host's simulated board and the
//! firmware-in-the-loop harness (which drives the byte-level interface from
//! simavr's TWI).

pub mod drift;
pub mod foam;
pub mod mpr121;

pub use drift::{DriftModel, ElectrodeDrift, ElectrodeFault};
pub use foam::{Creep, FoamTaxel};
pub use mpr121::{BusFaultMode, ChipBehaviour, VirtualMpr121};

use embedded_hal::i2c::{self, ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};

/// A transport that keeps every frame it is given, for a firmware run
/// in-process (tests, the host's simulations); `refuse` makes it turn
/// frames away, as a full link does.
#[derive(Debug, Default)]
pub struct Wire {
    /// The frames' bytes, in order.
    pub bytes: std::vec::Vec<u8>,
    /// Turn every frame away.
    pub refuse: bool,
}

impl crate::Transport for Wire {
    fn send(&mut self, frame: &[u8]) -> bool {
        if self.refuse {
            return false;
        }
        self.bytes.extend_from_slice(frame);
        true
    }
}

/// Noise of the simulated chip's filtered data, standard deviation in counts.
pub const DEFAULT_NOISE_COUNTS: f64 = 0.5;

/// A bus error of the simulated sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SimBusError(pub ErrorKind);

impl i2c::Error for SimBusError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// The MPR121 with the MOCA-S cover's taxels attached.
pub struct SimSensor {
    chip: VirtualMpr121,
    taxels: [FoamTaxel; 12],
    forces_n: [f64; 12],
    creep: Creep,
    creep_n: [f64; 12],
    creep_at_us: u64,
}

impl SimSensor {
    /// Twelve default foam taxels, no force, the given noise and seed, a
    /// chip behaving as [`ChipBehaviour::default`].
    pub fn new(noise_counts: f64, seed: u64) -> Self {
        Self::with_behaviour(noise_counts, seed, ChipBehaviour::default())
    }

    /// As [`SimSensor::new`], with the chip's timings and failures given.
    pub fn with_behaviour(noise_counts: f64, seed: u64, behaviour: ChipBehaviour) -> Self {
        let taxel = FoamTaxel::default();
        SimSensor {
            chip: VirtualMpr121::with_behaviour(taxel.capacitance_pf(0.0), noise_counts, seed, behaviour),
            taxels: [taxel; 12],
            forces_n: [0.0; 12],
            creep: Creep::default(),
            creep_n: [0.0; 12],
            creep_at_us: 0,
        }
    }

    /// The chip.
    pub fn chip(&self) -> &VirtualMpr121 {
        &self.chip
    }

    /// The chip, to inject faults or inspect registers.
    pub fn chip_mut(&mut self) -> &mut VirtualMpr121 {
        &mut self.chip
    }

    /// The taxel model on `electrode`.
    pub fn taxel(&self, electrode: usize) -> &FoamTaxel {
        &self.taxels[electrode.min(11)]
    }

    /// Pushes on the taxel at `electrode` (0-based) with `force_n`.
    pub fn set_force(&mut self, electrode: usize, force_n: f64) {
        if electrode < 12 {
            self.forces_n[electrode] = force_n;
            self.update_capacitance(electrode);
        }
    }

    fn update_capacitance(&mut self, electrode: usize) {
        let f = self.forces_n[electrode];
        let f = if f.is_finite() { f.max(0.0) } else { 0.0 };
        let c = self.taxels[electrode].capacitance_pf(f + self.creep_n[electrode]);
        self.chip.set_capacitance_pf(electrode, c);
    }

    /// Sets the foam's creep (see [`Creep`]; default none).
    pub fn set_creep(&mut self, creep: Creep) {
        self.creep = creep;
    }

    /// The creep's force-equivalent compression per electrode now, N.
    pub fn creep_n(&self) -> &[f64; 12] {
        &self.creep_n
    }

    /// The forces applied now.
    pub fn forces(&self) -> &[f64; 12] {
        &self.forces_n
    }

    /// Advances the foam's creep and the chip's clock.
    pub fn advance_to(&mut self, now_us: u64) {
        if now_us > self.creep_at_us {
            if self.creep.fraction != 0.0 || self.creep_n.iter().any(|&s| s != 0.0) {
                let dt = (now_us - self.creep_at_us) as f64 * 1e-6;
                for e in 0..12 {
                    self.creep_n[e] = self.creep.step(self.creep_n[e], self.forces_n[e], dt);
                    self.update_capacitance(e);
                }
            }
            self.creep_at_us = now_us;
        }
        self.chip.advance_to(now_us);
    }

    /// The delta in counts the chip's auto-configured charge gives for
    /// `force_n` on `electrode`, without noise: what the foam model predicts
    /// for the firmware's output.
    pub fn predicted_delta(&self, electrode: usize, force_n: f64) -> f64 {
        let taxel = &self.taxels[electrode.min(11)];
        let (i, t) = self.chip.charge(electrode.min(11));
        let counts = |c: f64| VirtualMpr121::ideal_counts(i, t, c).clamp(0.0, 1023.0);
        counts(taxel.capacitance_pf(0.0)) - counts(taxel.capacitance_pf(force_n))
    }
}

impl ErrorType for SimSensor {
    type Error = SimBusError;
}

impl I2c for SimSensor {
    fn transaction(&mut self, address: u8, operations: &mut [Operation<'_>]) -> Result<(), Self::Error> {
        if self.chip.fault() == BusFaultMode::SdaStuckLow {
            return Err(SimBusError(ErrorKind::Bus));
        }
        let mut result = Ok(());
        for op in operations.iter_mut() {
            let read = matches!(op, Operation::Read(_));
            if !self.chip.bus_start(address, read) {
                result = Err(SimBusError(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address)));
                break;
            }
            match op {
                Operation::Write(bytes) => {
                    if !bytes.iter().all(|&b| self.chip.bus_write(b)) {
                        result = Err(SimBusError(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data)));
                        break;
                    }
                }
                Operation::Read(buf) => buf.iter_mut().for_each(|b| *b = self.chip.bus_read()),
            }
        }
        self.chip.bus_stop();
        result
    }
}
