//! Interrupt-driven TWI master at 400 kHz implementing
//! `embedded_hal::i2c::I2c` (ATmega32U4 datasheet, section 20 "2-wire Serial
//! Interface"; status codes from tables 20-3 and 20-4).
//!
//! Each operation of a transaction runs in the TWI interrupt; the caller
//! sleeps in idle mode until it ends, so a 26-byte burst read costs the CPU
//! only the interrupt handlers, not 0.6 ms of spinning. Every wait has a
//! timeout, and a timeout or bus error triggers the usual recovery: clock
//! SCL until the slave releases SDA, then a STOP.

use crate::clock;
use crate::regs::{self, write_reg};
use crate::sleep;
use avr_device::interrupt::{self, Mutex};
use core::cell::{Cell, RefCell};
use embedded_hal::i2c::{self, ErrorKind, ErrorType, NoAcknowledgeSource, Operation};

const TWINT: u8 = 1 << 7;
const TWEA: u8 = 1 << 6;
const TWSTA: u8 = 1 << 5;
const TWSTO: u8 = 1 << 4;
const TWEN: u8 = 1 << 2;
const TWIE: u8 = 1 << 0;

/// Status codes (TWSR & 0xF8).
mod status {
    pub const START: u8 = 0x08;
    pub const REPEATED_START: u8 = 0x10;
    pub const SLA_W_ACK: u8 = 0x18;
    pub const SLA_W_NACK: u8 = 0x20;
    pub const DATA_W_ACK: u8 = 0x28;
    pub const DATA_W_NACK: u8 = 0x30;
    pub const ARBITRATION_LOST: u8 = 0x38;
    pub const SLA_R_ACK: u8 = 0x40;
    pub const SLA_R_NACK: u8 = 0x48;
    pub const DATA_R_ACK: u8 = 0x50;
    pub const DATA_R_NACK: u8 = 0x58;
    pub const BUS_ERROR: u8 = 0x00;
}

/// Longest single operation (the MPR121 burst read is 26 bytes).
const BUFFER: usize = 32;
/// Time allowed for one operation: 32 bytes at 400 kHz take 0.75 ms.
const OPERATION_TIMEOUT_US: u32 = 2_000;

/// A bus error, with the embedded-hal kind the driver maps to a fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TwiError(ErrorKind);

impl i2c::Error for TwiError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Running,
    Done,
    Failed(ErrorKind),
}

/// The operation the interrupt handler is working on.
struct Job {
    sla: u8,
    len: u8,
    index: u8,
    stop: bool,
    buf: [u8; BUFFER],
}

static JOB: Mutex<RefCell<Job>> = Mutex::new(RefCell::new(Job {
    sla: 0,
    len: 0,
    index: 0,
    stop: true,
    buf: [0; BUFFER],
}));
static OUTCOME: Mutex<Cell<Outcome>> = Mutex::new(Cell::new(Outcome::Done));

/// The TWI master. Only one exists.
pub struct Twi {
    _private: (),
}

impl Twi {
    /// Enables the TWI at 400 kHz: SCL = F_CPU / (16 + 2·TWBR·1) with
    /// TWBR = 12 at 16 MHz. The Touch Board has pull-ups on SDA/SCL.
    pub fn new() -> Self {
        let twi = regs::twi();
        write_reg!(twi.twsr(), 0); // prescaler 1
        write_reg!(twi.twbr(), 12);
        write_reg!(twi.twcr(), TWEN);
        Twi { _private: () }
    }

    fn run(&mut self, sla: u8, write: Option<&[u8]>, len: usize, stop: bool) -> Result<(), ErrorKind> {
        interrupt::free(|cs| {
            let mut job = JOB.borrow(cs).borrow_mut();
            job.sla = sla;
            job.len = len as u8;
            job.index = 0;
            job.stop = stop;
            if let Some(bytes) = write {
                job.buf[..len].copy_from_slice(bytes);
            }
            OUTCOME.borrow(cs).set(Outcome::Running);
        });
        // (Repeated) START; the handler takes it from there.
        write_reg!(regs::twi().twcr(), TWINT | TWSTA | TWEN | TWIE);
        let started = clock::micros();
        loop {
            let outcome = sleep::until(|cs| {
                let o = OUTCOME.borrow(cs).get();
                (o != Outcome::Running).then_some(o)
            });
            match outcome {
                Some(Outcome::Done) => return Ok(()),
                Some(Outcome::Failed(kind)) => {
                    if kind == ErrorKind::Bus || kind == ErrorKind::ArbitrationLoss {
                        recover();
                    }
                    return Err(kind);
                }
                _ => {}
            }
            if clock::micros().wrapping_sub(started) > OPERATION_TIMEOUT_US {
                recover();
                return Err(ErrorKind::Other);
            }
        }
    }
}

/// Frees a bus whose slave holds SDA low (it was cut off mid-byte): up to
/// nine SCL pulses by hand, then a STOP, then the TWI is enabled again.
pub fn recover() {
    let twi = regs::twi();
    let port = regs::portd();
    write_reg!(twi.twcr(), 0);
    const SCL: u8 = 1 << 0;
    const SDA: u8 = 1 << 1;
    // Open drain by hand: a pin is released as input (pull-up) and driven
    // low as output-low.
    let ddr = port.ddrd().read().bits();
    let out = port.portd().read().bits();
    write_reg!(port.portd(), out & !(SCL | SDA));
    for _ in 0..9 {
        if port.pind().read().bits() & SDA != 0 {
            break;
        }
        write_reg!(port.ddrd(), ddr | SCL);
        avr_device::asm::delay_cycles(40); // 2.5 µs low
        write_reg!(port.ddrd(), ddr & !SCL);
        avr_device::asm::delay_cycles(40);
    }
    // STOP: SDA low → high while SCL is high.
    write_reg!(port.ddrd(), ddr | SDA);
    avr_device::asm::delay_cycles(40);
    write_reg!(port.ddrd(), ddr & !(SDA | SCL));
    write_reg!(port.portd(), out);
    write_reg!(twi.twcr(), TWEN);
}

impl ErrorType for Twi {
    type Error = TwiError;
}

impl i2c::I2c for Twi {
    fn transaction(&mut self, address: u8, operations: &mut [Operation<'_>]) -> Result<(), Self::Error> {
        let last = operations.len().saturating_sub(1);
        for (i, op) in operations.iter_mut().enumerate() {
            let stop = i == last;
            let result = match op {
                Operation::Write(bytes) if bytes.len() <= BUFFER => {
                    self.run(address << 1, Some(bytes), bytes.len(), stop)
                }
                Operation::Read(buf) if !buf.is_empty() && buf.len() <= BUFFER => {
                    let r = self.run((address << 1) | 1, None, buf.len(), stop);
                    if r.is_ok() {
                        interrupt::free(|cs| buf.copy_from_slice(&JOB.borrow(cs).borrow().buf[..buf.len()]));
                    }
                    r
                }
                Operation::Read([]) => Ok(()),
                _ => Err(ErrorKind::Overrun),
            };
            if let Err(kind) = result {
                return Err(TwiError(kind));
            }
        }
        Ok(())
    }
}

#[avr_device::interrupt(atmega32u4)]
fn TWI() {
    let twi = regs::twi();
    interrupt::free(|cs| {
        let mut job = JOB.borrow(cs).borrow_mut();
        let outcome = OUTCOME.borrow(cs);
        let finish = |job: &Job, result: Outcome| {
            if job.stop || result != Outcome::Done {
                write_reg!(twi.twcr(), TWINT | TWSTO | TWEN);
            } else {
                // Keep SCL held (TWINT stays set) for the repeated START of
                // the next operation; no more interrupts until then.
                write_reg!(twi.twcr(), TWEN);
            }
            outcome.set(result);
        };
        match twi.twsr().read().bits() & 0xF8 {
            status::START | status::REPEATED_START => {
                write_reg!(twi.twdr(), job.sla);
                write_reg!(twi.twcr(), TWINT | TWEN | TWIE);
            }
            status::SLA_W_ACK | status::DATA_W_ACK => {
                if job.index < job.len {
                    let byte = job.buf[usize::from(job.index)];
                    job.index += 1;
                    write_reg!(twi.twdr(), byte);
                    write_reg!(twi.twcr(), TWINT | TWEN | TWIE);
                } else {
                    finish(&job, Outcome::Done);
                }
            }
            status::SLA_R_ACK => {
                // ACK every byte but the last.
                let ack = if job.len > 1 { TWEA } else { 0 };
                write_reg!(twi.twcr(), TWINT | TWEN | TWIE | ack);
            }
            status::DATA_R_ACK => {
                let i = usize::from(job.index);
                job.buf[i] = twi.twdr().read().bits();
                job.index += 1;
                let ack = if job.index + 1 < job.len { TWEA } else { 0 };
                write_reg!(twi.twcr(), TWINT | TWEN | TWIE | ack);
            }
            status::DATA_R_NACK => {
                let i = usize::from(job.index).min(BUFFER - 1);
                job.buf[i] = twi.twdr().read().bits();
                job.index += 1;
                finish(&job, Outcome::Done);
            }
            status::SLA_W_NACK | status::SLA_R_NACK => finish(
                &job,
                Outcome::Failed(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address)),
            ),
            status::DATA_W_NACK => finish(
                &job,
                Outcome::Failed(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data)),
            ),
            status::ARBITRATION_LOST => {
                write_reg!(twi.twcr(), TWINT | TWEN);
                outcome.set(Outcome::Failed(ErrorKind::ArbitrationLoss));
            }
            status::BUS_ERROR => {
                write_reg!(twi.twcr(), TWINT | TWSTO | TWEN);
                outcome.set(Outcome::Failed(ErrorKind::Bus));
            }
            _ => {
                write_reg!(twi.twcr(), TWINT | TWSTO | TWEN);
                outcome.set(Outcome::Failed(ErrorKind::Other));
            }
        }
    });
}
