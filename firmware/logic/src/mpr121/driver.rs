//! The MPR121 driver, generic over any `embedded_hal::i2c::I2c`.

use super::config::{Config, ConfigError};
use super::registers::{self as reg, ecr};
use embedded_hal::i2c::I2c;
use mocas_protocol::SensorConfig;

/// The Touch Board wires the MPR121's ADDR pin so that it answers at 0x5C.
pub const TOUCH_BOARD_ADDRESS: u8 = 0x5C;

/// Driver errors. `Bus` keeps the I2C implementation's own error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error<E> {
    /// The bus transaction failed.
    Bus(E),
    /// After a soft reset AFE1/AFE2 did not read their power-on values: the
    /// device at the address is not an MPR121, or it did not reset.
    NotReset {
        /// AFE1 as read (expected 0x10).
        afe1: u8,
        /// AFE2 as read (expected 0x24).
        afe2: u8,
    },
    /// A register did not read back what was written.
    Verify {
        /// The register.
        register: u8,
        /// What was written.
        expected: u8,
        /// What came back.
        found: u8,
    },
    /// The configuration is invalid.
    Config(ConfigError),
    /// Every data byte of a burst read was 0x00: what a master reads when
    /// SDA is held low (a stuck slave or a short), since a low SDA also looks
    /// like an ACK. Real data is never all zero with auto-configured charge.
    StuckLow,
}

impl<E> From<E> for Error<E> {
    fn from(e: E) -> Self {
        Error::Bus(e)
    }
}

/// One burst read: status, out-of-range and filtered data of every enabled
/// electrode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RawReading {
    /// Touch status bits ELE0..ELE11 (bit 12 = proximity).
    pub touch: u16,
    /// The over-current flag (REXT pin shorted or overloaded).
    pub over_current: bool,
    /// Out-of-range bits per electrode; bit 15 = auto-config failed,
    /// bit 14 = auto-reconfig failed.
    pub out_of_range: u16,
    /// 10-bit filtered data per electrode; slots past the enabled count are 0.
    pub filtered: [u16; 12],
    /// Every value of `filtered` is the one this reading held before the
    /// last parse: the same data as the read before, compared value by
    /// value (no digest, so no two different readings can look alike).
    /// The phase lock's test for "no conversion since the last read".
    pub repeat: bool,
}

/// Where a burst read starts and how many bytes it takes: from 0x00 (status
/// included) or from the filtered data at 0x04.
pub const fn burst_span(electrodes: u8, status: bool) -> (u8, usize) {
    let n = if electrodes == 0 {
        1
    } else if electrodes > 12 {
        12
    } else {
        electrodes as usize
    };
    if status {
        (reg::TOUCH_STATUS_L, 4 + 2 * n)
    } else {
        (reg::FILTERED_DATA, 2 * n)
    }
}

/// Decodes the bytes of a burst read (as laid out by [`burst_span`]) into
/// `out`. Used by [`Mpr121::read_into`] and by board code that runs the
/// burst in the background. Without `status`, the status fields of `out`
/// are left as they were.
pub fn parse_burst<E>(bytes: &[u8], electrodes: u8, status: bool, out: &mut RawReading) -> Result<(), Error<E>> {
    let (_, len) = burst_span(electrodes, status);
    let n = (electrodes as usize).clamp(1, 12);
    if bytes.len() < len {
        return Err(Error::Verify {
            register: reg::FILTERED_DATA,
            expected: len as u8,
            found: bytes.len() as u8,
        });
    }
    let data = if status { &bytes[4..len] } else { &bytes[..len] };
    // One pass: decode, OR everything together for the stuck-bus check,
    // and compare each value with the one it replaces.
    let mut any = 0u8;
    let mut changed = false;
    for (slot, pair) in out.filtered.iter_mut().zip(data.chunks_exact(2)) {
        any |= pair[0] | pair[1];
        let value = u16::from_le_bytes([pair[0], pair[1] & 0x03]);
        changed |= *slot != value;
        *slot = value;
    }
    for slot in out.filtered.iter_mut().skip(n) {
        changed |= *slot != 0;
        *slot = 0;
    }
    out.repeat = !changed;
    if any == 0 {
        return Err(Error::StuckLow);
    }
    if status {
        out.touch = u16::from_le_bytes([bytes[0], bytes[1] & !reg::OVCF]);
        out.over_current = bytes[1] & reg::OVCF != 0;
        out.out_of_range = u16::from_le_bytes([bytes[2], bytes[3]]);
    }
    Ok(())
}

/// An MPR121 on an I2C bus.
pub struct Mpr121<I2C> {
    i2c: I2C,
    address: u8,
}

impl<I2C: I2c> Mpr121<I2C> {
    /// A driver for the chip at `address` (see [`TOUCH_BOARD_ADDRESS`]).
    /// Nothing is sent until a method is called.
    pub fn new(i2c: I2C, address: u8) -> Self {
        Mpr121 { i2c, address }
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.i2c
    }

    /// The bus, for recovery by the board code.
    pub fn bus_mut(&mut self) -> &mut I2C {
        &mut self.i2c
    }

    /// Writes one register.
    pub fn write_register(&mut self, register: u8, value: u8) -> Result<(), Error<I2C::Error>> {
        self.i2c.write(self.address, &[register, value])?;
        Ok(())
    }

    /// Reads consecutive registers from `start` (one transaction, the chip
    /// auto-increments).
    pub fn read_registers(&mut self, start: u8, out: &mut [u8]) -> Result<(), Error<I2C::Error>> {
        self.i2c.write_read(self.address, &[start], out)?;
        Ok(())
    }

    /// Reads one register.
    pub fn read_register(&mut self, register: u8) -> Result<u8, Error<I2C::Error>> {
        let mut v = [0u8];
        self.read_registers(register, &mut v)?;
        Ok(v[0])
    }

    /// Soft reset, then checks that AFE1/AFE2 hold their power-on values.
    pub fn soft_reset(&mut self) -> Result<(), Error<I2C::Error>> {
        self.write_register(reg::SOFT_RESET, reg::SOFT_RESET_VALUE)?;
        let mut afe = [0u8; 2];
        self.read_registers(reg::AFE1, &mut afe)?;
        if afe != [reg::AFE1_RESET, reg::AFE2_RESET] {
            return Err(Error::NotReset {
                afe1: afe[0],
                afe2: afe[1],
            });
        }
        Ok(())
    }

    /// Stop mode: all electrodes off. Configuration registers accept writes
    /// only in this mode.
    pub fn stop(&mut self) -> Result<(), Error<I2C::Error>> {
        self.write_register(reg::ECR, 0)
    }

    /// Writes `config` in stop mode, ECR last (which starts the electrodes
    /// and, with auto-configuration, the chip's charge search), then checks
    /// the key registers.
    pub fn configure(&mut self, config: &Config) -> Result<(), Error<I2C::Error>> {
        config.validate().map_err(Error::Config)?;
        self.stop()?;
        self.configure_part(config, 0, u8::MAX).map(|_| ())
    }

    /// Part of [`Mpr121::configure`] for callers that spread the ~60 writes
    /// over several sample periods: writes number `from` up to (not
    /// including) `from + count` of [`Config::for_each_write`], stop mode
    /// assumed. Returns `true` once the last write (ECR) is done and the key
    /// registers read back as written.
    pub fn configure_part(&mut self, config: &Config, from: u8, count: u8) -> Result<bool, Error<I2C::Error>> {
        config.validate().map_err(Error::Config)?;
        let mut index = from;
        while index < from.saturating_add(count) {
            let Some((register, value)) = config.write_at(index) else {
                return self.verify(config).map(|()| true);
            };
            self.write_register(register, value)?;
            index += 1;
        }
        Ok(false)
    }

    /// Checks that AFE1, AFE2 and ECR read back as `config` writes them.
    fn verify(&mut self, config: &Config) -> Result<(), Error<I2C::Error>> {
        let mut afe_ecr = [0u8; 3];
        self.read_registers(reg::AFE1, &mut afe_ecr)?;
        let expected = [config.afe1(), config.afe2(), config.ecr_run()];
        for ((register, want), got) in (reg::AFE1..).zip(expected).zip(afe_ecr) {
            if want != got {
                return Err(Error::Verify {
                    register,
                    expected: want,
                    found: got,
                });
            }
        }
        Ok(())
    }

    /// Soft reset and configuration: what start-up and recovery do.
    pub fn init(&mut self, config: &Config) -> Result<(), Error<I2C::Error>> {
        self.soft_reset()?;
        self.configure(config)
    }

    /// One burst read from register 0x00 through the filtered data of the
    /// last enabled electrode: 4 + 2 × `electrodes` bytes in one transaction.
    pub fn read(&mut self, electrodes: u8) -> Result<RawReading, Error<I2C::Error>> {
        let mut reading = RawReading::default();
        self.read_into(electrodes, true, &mut reading)?;
        Ok(reading)
    }

    /// Burst read into a caller's buffer (the firmware's hot path). With
    /// `status` the read starts at 0x00 and also refreshes the touch,
    /// over-current and out-of-range fields; without it, it starts at the
    /// filtered data (0x04) and leaves those fields as they were, which
    /// saves four bytes of bus time on most samples. On error `out` is
    /// unspecified.
    pub fn read_into(&mut self, electrodes: u8, status: bool, out: &mut RawReading) -> Result<(), Error<I2C::Error>> {
        let mut buf = [0u8; 4 + 24];
        let (start, len) = burst_span(electrodes, status);
        self.read_registers(start, &mut buf[..len])?;
        parse_burst(&buf[..len], electrodes, status, out)
    }

    /// The chip's own baselines (upper 8 of 10 bits) — diagnostic only, since
    /// tracking is off and the firmware keeps its own 10-bit baseline.
    pub fn read_baselines(&mut self, out: &mut [u8; 12]) -> Result<(), Error<I2C::Error>> {
        self.read_registers(reg::BASELINE, out)
    }

    /// Whether baseline tracking is off in the ECR now in force.
    pub fn tracking_off(&mut self) -> Result<bool, Error<I2C::Error>> {
        Ok(self.read_register(reg::ECR)? & ecr::CL_MASK == ecr::CL_TRACKING_OFF)
    }

    /// Reads back the configuration in force, for the hello message.
    pub fn read_config(&mut self) -> Result<SensorConfig, Error<I2C::Error>> {
        // 0x5C..=0x71: AFE1, AFE2, ECR, CDC0..11, (0x6B GPIO), CDT0..5
        let mut afe = [0u8; 0x72 - 0x5C];
        self.read_registers(reg::AFE1, &mut afe)?;
        let mut auto = [0u8; 5];
        self.read_registers(reg::ACCR0, &mut auto)?;
        let mut oor = [0u8; 2];
        self.read_registers(reg::OOR_STATUS_L, &mut oor)?;
        let mut cdc = [0u8; 12];
        cdc.copy_from_slice(&afe[3..15]);
        let mut cdt = [0u8; 6];
        let at = usize::from(reg::CDT0 - reg::AFE1);
        cdt.copy_from_slice(&afe[at..at + 6]);
        Ok(SensorConfig {
            afe1: afe[0],
            afe2: afe[1],
            ecr: afe[2],
            auto_config: auto[0],
            usl: auto[2],
            lsl: auto[3],
            target_level: auto[4],
            cdc,
            cdt,
            out_of_range: u16::from_le_bytes(oor),
        })
    }
}
