//! Drives the virtual MPR121 through its byte-level bus interface the way a
//! driver would: register-pointer write, then data bytes or a repeated START
//! and reads. Register numbers are the data sheet's (Table 1), written out
//! as literals so these tests do not share constants with the model.
#![allow(dead_code)]

use mocas_firmware::sim::{ChipBehaviour, VirtualMpr121};

pub const ADDRESS: u8 = 0x5C;
pub const ECR: u8 = 0x5E;
pub const AFE1: u8 = 0x5C;
pub const AFE2: u8 = 0x5D;
pub const ACCR0: u8 = 0x7B;
pub const ACCR1: u8 = 0x7C;
pub const USL: u8 = 0x7D;
pub const LSL: u8 = 0x7E;
pub const TL: u8 = 0x7F;
pub const CDC0: u8 = 0x5F;
pub const CDT0: u8 = 0x6C;
pub const OOR_L: u8 = 0x02;
pub const OOR_H: u8 = 0x03;
pub const BASELINE0: u8 = 0x1E;
pub const DATA0: u8 = 0x04;

/// Auto-configuration limits for VDD = 3.3 V (data sheet 5.11, Eqn. 1–3).
pub const USL_3V3: u8 = 201;
pub const TL_3V3: u8 = 181;
pub const LSL_3V3: u8 = 131;

/// A chip on a bus, with the time the test has reached.
pub struct Bus {
    pub chip: VirtualMpr121,
    pub now_us: u64,
}

impl Bus {
    /// A chip of `pf` on every electrode, noise-free.
    pub fn new(pf: f64, behaviour: ChipBehaviour) -> Self {
        Bus {
            chip: VirtualMpr121::with_behaviour(pf, 0.0, 1, behaviour),
            now_us: 0,
        }
    }

    /// The default behaviour with a fixed phase and first-conversion delay,
    /// so timings are exact.
    pub fn exact(pf: f64) -> Self {
        Self::new(
            pf,
            ChipBehaviour::default()
                .with_clock_error_ppm(0.0)
                .with_first_conversion_us(500.0),
        )
    }

    pub fn advance_us(&mut self, us: u64) {
        self.now_us += us;
        self.chip.advance_to(self.now_us);
    }

    /// Writes `bytes` from register `start` (auto-increment); returns
    /// whether every byte was acknowledged.
    pub fn write(&mut self, start: u8, bytes: &[u8]) -> bool {
        let mut ok = self.chip.bus_start(ADDRESS, false) && self.chip.bus_write(start);
        for &b in bytes {
            ok &= self.chip.bus_write(b);
        }
        self.chip.bus_stop();
        ok
    }

    pub fn write1(&mut self, register: u8, value: u8) -> bool {
        self.write(register, &[value])
    }

    /// Reads `n` bytes from register `start`: pointer write, repeated START,
    /// reads, STOP. `None` if the chip does not acknowledge.
    pub fn read(&mut self, start: u8, n: usize) -> Option<Vec<u8>> {
        if !(self.chip.bus_start(ADDRESS, false) && self.chip.bus_write(start)) {
            self.chip.bus_stop();
            return None;
        }
        if !self.chip.bus_start(ADDRESS, true) {
            self.chip.bus_stop();
            return None;
        }
        let out = (0..n).map(|_| self.chip.bus_read()).collect();
        self.chip.bus_stop();
        Some(out)
    }

    pub fn read1(&mut self, register: u8) -> u8 {
        self.read(register, 1).expect("chip answers")[0]
    }

    /// The 10-bit filtered data of electrode `e`.
    pub fn data(&mut self, e: u8) -> u16 {
        let b = self.read(DATA0 + 2 * e, 2).expect("chip answers");
        u16::from(b[0]) | (u16::from(b[1]) << 8)
    }

    /// All twelve electrodes' data in one burst from 0x04.
    pub fn burst(&mut self) -> [u16; 12] {
        let b = self.read(DATA0, 24).expect("chip answers");
        core::array::from_fn(|e| u16::from(b[2 * e]) | (u16::from(b[2 * e + 1]) << 8))
    }

    /// Soft reset (data sheet 5.13: 0x63 to 0x80).
    pub fn soft_reset(&mut self) {
        assert!(self.write1(0x80, 0x63));
    }

    /// Configures for 1 ms ESI (AFE2 = CDT 0.5 µs, SFI 4, ESI 1 ms) and the
    /// auto-configuration limits for 3.3 V, with ACCR0 = `accr0`.
    pub fn configure(&mut self, accr0: u8) {
        assert!(self.write1(AFE2, 0x20));
        assert!(self.write(USL, &[USL_3V3, LSL_3V3, TL_3V3]));
        assert!(self.write1(ACCR0, accr0));
    }
}
