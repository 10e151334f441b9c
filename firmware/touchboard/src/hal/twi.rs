//! Interrupt-driven TWI master at 400 kHz (ATmega32U4 datasheet, section 20
//! "2-wire Serial Interface"; status codes from tables 20-3 and 20-4).
//!
//! Two ways in:
//! - [`Twi`] implements `embedded_hal::i2c::I2c` for the driver's set-up and
//!   recovery traffic: each operation runs in the interrupt handler while
//!   the caller sleeps in idle mode.
//! - The sample burst runs in the background: the 1 ms timer interrupt calls
//!   [`start_burst`] at each sample time, and the main loop collects it with
//!   [`take_burst`]. The 0.55 ms transfer then overlaps the previous
//!   sample's processing instead of adding to it; the two together would
//!   not fit a 1 ms period.
//!
//! Every wait has a timeout (counted down by the 1 ms tick), and a timeout
//! or bus error triggers the usual recovery: clock SCL until the slave
//! releases SDA, then a STOP.

use crate::hal::regs::{self, write_reg};
use crate::hal::sleep;
use crate::rt::shared::{SharedBool, SharedU8};
use avr_device::interrupt::{self, Mutex};
use core::cell::Cell;
use core::cell::UnsafeCell;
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
}

/// Progress of the current job, shared with the interrupt handler as one
/// byte: whoever it says owns the job.
mod outcome {
    pub const IDLE: u8 = 0;
    pub const RUNNING: u8 = 1;
    pub const DONE: u8 = 2;
    pub const ADDRESS_NACK: u8 = 3;
    pub const DATA_NACK: u8 = 4;
    pub const ARBITRATION: u8 = 5;
    pub const BUS: u8 = 6;
    pub const TIMEOUT: u8 = 7;
}

/// Longest single transfer (the MPR121 burst with status is 26 bytes); a
/// power of two for the assembly's index mask.
pub const BUFFER: usize = 32;
// The assembly fast path wraps the buffer index with `BUFFER - 1`.
const _: () = assert!(BUFFER.is_power_of_two() && BUFFER <= 256);
/// Time allowed for one job: 32 bytes at 400 kHz take 0.8 ms; the 1 ms
/// tick's granularity makes this 2–3 ms.
const TIMEOUT_MS: u8 = 3;

/// A bus error, with the embedded-hal kind the driver maps to a fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TwiError(ErrorKind);

impl i2c::Error for TwiError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// One job: optionally write `write_len` bytes, then optionally (after a
/// repeated START) read `read_len` bytes, then STOP if `stop`. `repr(C)`
/// fixes the field offsets the assembly fast path uses.
#[repr(C)]
struct Job {
    address: u8,
    write_len: u8,
    read_len: u8,
    index: u8,
    reading: bool,
    stop: bool,
    buf: [u8; BUFFER],
}

/// The job, owned by the interrupt handler while OUTCOME is RUNNING and by
/// the main loop otherwise; ownership changes only through that one-byte
/// atomic, so no lock is needed.
#[repr(transparent)]
struct JobCell(UnsafeCell<Job>);
// Safety: see above.
unsafe impl Sync for JobCell {}

static JOB: JobCell = JobCell(UnsafeCell::new(Job {
    address: 0,
    write_len: 0,
    read_len: 0,
    index: 0,
    reading: false,
    stop: true,
    buf: [0; BUFFER],
}));
static OUTCOME: SharedU8 = SharedU8::new(outcome::IDLE);
static MS_LEFT: SharedU8 = SharedU8::new(0);
/// The running or finished job is a background burst (not yet taken).
static BURST: SharedBool = SharedBool::new(false);
/// Set by the main loop while the sensor is up; the timer only starts
/// bursts when it is.
static BURSTS_ENABLED: SharedBool = SharedBool::new(false);
/// A foreground transaction is in progress: no bursts may start.
static FOREGROUND: SharedBool = SharedBool::new(false);
/// Sample time (µs) of the burst in flight.
static BURST_TIME_US: Mutex<Cell<u32>> = Mutex::new(Cell::new(0));
/// Whether the burst in flight starts at the status registers.
static BURST_STATUS: SharedBool = SharedBool::new(false);

/// A finished burst that the main loop had not taken by the next sample
/// time, parked so that the next burst still starts on time (one deep: the
/// main loop is at most this far behind at a baseline lock or a USB
/// session's set-up). Written by the timer interrupt only while `HELD` is
/// clear, read by the main loop only while it is set.
static HELD: SharedBool = SharedBool::new(false);
/// The parked burst: its bytes, length, whether it starts at the status
/// registers, and its sample time.
struct Held {
    buf: [u8; BUFFER],
    len: u8,
    with_status: bool,
    time_us: u32,
}
struct HeldCell(UnsafeCell<Held>);
// Safety: ownership passes through `HELD`, as above.
unsafe impl Sync for HeldCell {}
static PARKED: HeldCell = HeldCell(UnsafeCell::new(Held {
    buf: [0; BUFFER],
    len: 0,
    with_status: false,
    time_us: 0,
}));

/// The MPR121's address, set once by the board.
static ADDRESS: SharedU8 = SharedU8::new(0);

fn begin(address: u8, write: &[u8], read_len: usize, stop: bool) {
    // Safety: OUTCOME is not RUNNING, so the caller owns the job.
    let job = unsafe { &mut *JOB.0.get() };
    job.address = address;
    job.write_len = write.len() as u8;
    job.read_len = read_len as u8;
    job.index = 0;
    job.reading = write.is_empty();
    job.stop = stop;
    job.buf[..write.len()].copy_from_slice(write);
    MS_LEFT.set(TIMEOUT_MS);
    OUTCOME.set(outcome::RUNNING);
    write_reg!(regs::twi().twcr(), TWINT | TWSTA | TWEN | TWIE);
}

fn error_of(outcome: u8) -> ErrorKind {
    match outcome {
        outcome::ADDRESS_NACK => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address),
        outcome::DATA_NACK => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data),
        outcome::ARBITRATION => ErrorKind::ArbitrationLoss,
        outcome::BUS => ErrorKind::Bus,
        _ => ErrorKind::Other,
    }
}

/// After a failed job: a bus error, a lost bus or a timeout (the slave may be
/// holding SDA) needs the bus freed before the next attempt.
fn settle_failure(kind: ErrorKind) {
    if matches!(kind, ErrorKind::Bus | ErrorKind::ArbitrationLoss | ErrorKind::Other) {
        recover();
    }
}

/// Called from the 1 ms timer interrupt: times out a stuck job.
#[inline(always)]
pub fn on_millisecond() {
    if OUTCOME.get() == outcome::RUNNING {
        let left = MS_LEFT.get();
        if left == 0 {
            write_reg!(regs::twi().twcr(), TWEN); // no more TWI interrupts
            OUTCOME.set(outcome::TIMEOUT);
            sleep::notify();
        } else {
            MS_LEFT.set(left - 1);
        }
    }
}

/// Lets the timer start background bursts (while the sensor is up).
pub fn enable_bursts(on: bool) {
    BURSTS_ENABLED.set(on);
}

/// Whether background bursts are on.
pub fn bursts_enabled() -> bool {
    BURSTS_ENABLED.get()
}

/// From the timer interrupt at a sample time: starts the burst read
/// (`pointer`, `len` bytes) if the bus is free. Returns `false` if it could
/// not (previous burst not yet taken, a foreground transaction, or bursts
/// disabled), which the caller counts as a missed sample.
pub fn start_burst(pointer: u8, len: usize, with_status: bool, now_us: u32) -> bool {
    if !BURSTS_ENABLED.get() || FOREGROUND.get() {
        return false;
    }
    if OUTCOME.get() == outcome::DONE && BURST.get() && !HELD.get() {
        // The last burst is finished but not taken: park it.
        // Safety: in the timer interrupt, with the job ended and HELD clear,
        // nothing else touches the job or the parked buffer.
        let (job, parked) = unsafe { (&*JOB.0.get(), &mut *PARKED.0.get()) };
        parked.buf = job.buf;
        parked.len = job.read_len;
        parked.with_status = BURST_STATUS.get();
        parked.time_us = interrupt::free(|cs| BURST_TIME_US.borrow(cs).get());
        HELD.set(true);
        OUTCOME.set(outcome::IDLE);
    }
    if OUTCOME.get() != outcome::IDLE {
        return false;
    }
    BURST.set(true);
    interrupt::free(|cs| BURST_TIME_US.borrow(cs).set(now_us));
    BURST_STATUS.set(with_status);
    begin(ADDRESS.get(), &[pointer], len.min(BUFFER), true);
    true
}

/// Whether a finished burst is waiting for [`take_burst`] (checked by the
/// sleep loop).
pub fn burst_ready() -> bool {
    HELD.get() || (BURST.get() && OUTCOME.get() > outcome::RUNNING)
}

/// Whether a parked burst waits (it is older than anything else pending).
pub fn holding() -> bool {
    HELD.get()
}

/// What a finished burst gave: the number of bytes and whether they start
/// at the status registers, or the bus error.
pub type BurstResult = Result<(usize, bool), TwiError>;

/// A finished burst, copied into `out`, with its sample time. The bus is
/// free for the next burst as soon as this returns, so processing the sample
/// overlaps the next transfer.
pub fn take_burst(out: &mut [u8; BUFFER]) -> Option<(BurstResult, u32)> {
    if HELD.get() {
        // Oldest first. Safety: while HELD is set the timer leaves the
        // parked burst alone.
        let parked = unsafe { &*PARKED.0.get() };
        *out = parked.buf;
        let taken = (Ok((usize::from(parked.len), parked.with_status)), parked.time_us);
        HELD.set(false);
        return Some(taken);
    }
    // With interrupts off: the timer would otherwise park and restart the
    // job under the copy.
    interrupt::free(|_| take_finished(out))
}

fn take_finished(out: &mut [u8; BUFFER]) -> Option<(BurstResult, u32)> {
    if !burst_ready() {
        return None;
    }
    let state = OUTCOME.get();
    let time = interrupt::free(|cs| BURST_TIME_US.borrow(cs).get());
    let result = if state == outcome::DONE {
        // Safety: the job has ended, so the main loop owns it.
        let job = unsafe { &*JOB.0.get() };
        let len = usize::from(job.read_len).min(BUFFER);
        out[..len].copy_from_slice(&job.buf[..len]);
        Ok((len, BURST_STATUS.get()))
    } else {
        let kind = error_of(state);
        settle_failure(kind);
        Err(TwiError(kind))
    };
    BURST.set(false);
    OUTCOME.set(outcome::IDLE);
    Some((result, time))
}

/// The TWI master for foreground transactions. Only one exists.
pub struct Twi {
    _private: (),
}

impl Twi {
    /// Enables the TWI at 400 kHz: SCL = F_CPU / (16 + 2·TWBR·1) with
    /// TWBR = 12 at 16 MHz. The Touch Board has pull-ups on SDA/SCL.
    pub fn new(sensor_address: u8) -> Self {
        let twi = regs::twi();
        write_reg!(twi.twsr(), 0); // prescaler 1
        write_reg!(twi.twbr(), 12);
        write_reg!(twi.twcr(), TWEN);
        ADDRESS.set(sensor_address);
        Twi { _private: () }
    }

    fn run(&mut self, address: u8, write: &[u8], read_len: usize, stop: bool) -> Result<(), ErrorKind> {
        begin(address, write, read_len, stop);
        // Woken by every TWI interrupt (one a byte) and the 1 ms tick.
        let state = sleep::while_equal(&OUTCOME, outcome::RUNNING);
        OUTCOME.set(outcome::IDLE);
        if state == outcome::DONE {
            return Ok(());
        }
        let kind = error_of(state);
        settle_failure(kind);
        Err(kind)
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
        FOREGROUND.set(true);
        // A background burst may be in flight: let it finish. Its result is
        // dropped, and the board counts the sample as missed.
        while BURST.get() {
            sleep::while_equal(&OUTCOME, outcome::RUNNING);
            BURST.set(false);
            let state = OUTCOME.get();
            OUTCOME.set(outcome::IDLE);
            if state != outcome::DONE {
                settle_failure(error_of(state));
            }
            DISCARDED.set(true);
        }
        let last = operations.len().saturating_sub(1);
        let mut result = Ok(());
        for (i, op) in operations.iter_mut().enumerate() {
            let stop = i == last;
            let r = match op {
                Operation::Write(bytes) if bytes.len() <= BUFFER => self.run(address, bytes, 0, stop),
                Operation::Read([]) => Ok(()),
                Operation::Read(buf) if buf.len() <= BUFFER => {
                    let r = self.run(address, &[], buf.len(), stop);
                    if r.is_ok() {
                        // Safety: the job has ended, so the caller owns it.
                        let job = unsafe { &*JOB.0.get() };
                        buf.copy_from_slice(&job.buf[..buf.len()]);
                    }
                    r
                }
                _ => Err(ErrorKind::Overrun),
            };
            if let Err(kind) = r {
                result = Err(TwiError(kind));
                break;
            }
        }
        FOREGROUND.set(false);
        result
    }
}

/// A background burst was thrown away by a foreground transaction.
static DISCARDED: SharedBool = SharedBool::new(false);

/// Whether a background burst was discarded since the last call.
pub fn take_discarded() -> bool {
    let discarded = DISCARDED.get();
    DISCARDED.set(false);
    discarded
}

// TWI interrupt (vector 36). A burst read is mostly "data received, ACK
// sent" (status 0x50): that case is handled here in assembly in about 40
// cycles, a third of the compiled handler's cost, and everything else jumps
// to `twi_slow`. The `Job` field offsets are the compiler's (`offset_of!`
// operands, valid through `repr(C)` and the transparent `JobCell`); TWSR =
// 0xB9, TWDR = 0xBB, TWCR = 0xBC (ATmega32U4 data sheet, register summary).
core::arch::global_asm!(
    ".global __vector_36",
    "__vector_36:",
    "push r24",
    "in r24, 0x3f",
    "push r24",
    "push r25",
    "push r30",
    "push r31",
    "lds r24, 0xB9",
    "andi r24, 0xF8",
    "cpi r24, 0x50",
    "brne 1f",
    "lds r25, {job}+{index}",
    "mov r30, r25",
    "andi r30, {mask}",
    "ldi r31, 0",
    "subi r30, lo8(-({job}+{buf}))",
    "sbci r31, hi8(-({job}+{buf}))",
    "lds r24, 0xBB",
    "st Z, r24",
    "inc r25",
    "sts {job}+{index}, r25",
    "inc r25",
    "lds r24, {job}+{read_len}",
    "cp r25, r24",
    "ldi r24, {go}",
    "brsh 2f",
    "ori r24, {ack}",
    "2:",
    "sts 0xBC, r24",
    "pop r31",
    "pop r30",
    "pop r25",
    "pop r24",
    "out 0x3f, r24",
    "pop r24",
    "reti",
    "1:",
    "pop r31",
    "pop r30",
    "pop r25",
    "pop r24",
    "out 0x3f, r24",
    "pop r24",
    "jmp {slow}",
    job = sym JOB,
    index = const core::mem::offset_of!(Job, index),
    buf = const core::mem::offset_of!(Job, buf),
    read_len = const core::mem::offset_of!(Job, read_len),
    mask = const BUFFER - 1,
    go = const TWINT | TWEN | TWIE,
    ack = const TWEA,
    slow = sym twi_slow,
);

/// Every TWI state but the common data-received one (see the assembly
/// above, which jumps here with all registers as the interrupt found them).
#[no_mangle]
extern "avr-interrupt" fn twi_slow() {
    let twi = regs::twi();
    // Safety: the handler only runs while a job is RUNNING, when it owns the
    // job (a timed-out job has TWIE cleared first).
    let job = unsafe { &mut *JOB.0.get() };
    let result = match twi.twsr().read().bits() & 0xF8 {
        status::START | status::REPEATED_START => {
            let rw = if job.reading { 1 } else { 0 };
            write_reg!(twi.twdr(), (job.address << 1) | rw);
            write_reg!(twi.twcr(), TWINT | TWEN | TWIE);
            return;
        }
        status::SLA_W_ACK | status::DATA_W_ACK => {
            if job.index < job.write_len {
                let byte = job.buf[usize::from(job.index) % BUFFER];
                job.index += 1;
                write_reg!(twi.twdr(), byte);
                write_reg!(twi.twcr(), TWINT | TWEN | TWIE);
                return;
            }
            if job.read_len > 0 {
                // Repeated START for the read phase.
                job.reading = true;
                job.index = 0;
                write_reg!(twi.twcr(), TWINT | TWSTA | TWEN | TWIE);
                return;
            }
            outcome::DONE
        }
        status::SLA_R_ACK => {
            // ACK every byte but the last.
            let ack = if job.read_len > 1 { TWEA } else { 0 };
            write_reg!(twi.twcr(), TWINT | TWEN | TWIE | ack);
            return;
        }
        status::DATA_R_ACK => {
            job.buf[usize::from(job.index) % BUFFER] = twi.twdr().read().bits();
            job.index += 1;
            let ack = if job.index + 1 < job.read_len { TWEA } else { 0 };
            write_reg!(twi.twcr(), TWINT | TWEN | TWIE | ack);
            return;
        }
        status::DATA_R_NACK => {
            job.buf[usize::from(job.index) % BUFFER] = twi.twdr().read().bits();
            job.index += 1;
            outcome::DONE
        }
        status::SLA_W_NACK | status::SLA_R_NACK => outcome::ADDRESS_NACK,
        status::DATA_W_NACK => outcome::DATA_NACK,
        status::ARBITRATION_LOST => {
            // The bus is someone else's: release it without a STOP.
            write_reg!(twi.twcr(), TWINT | TWEN);
            OUTCOME.set(outcome::ARBITRATION);
            sleep::notify();
            return;
        }
        _ => outcome::BUS,
    };
    if job.stop || result != outcome::DONE {
        write_reg!(twi.twcr(), TWINT | TWSTO | TWEN);
    } else {
        // Keep SCL held (TWINT stays set) for the repeated START of the next
        // operation; no more interrupts until then.
        write_reg!(twi.twcr(), TWEN);
    }
    OUTCOME.set(result);
    sleep::notify();
}
