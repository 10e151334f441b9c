//! The firmware application: sensor bring-up, one sample per tick, fault
//! recovery and host commands. Hardware-independent: the board binary calls
//! [`App::tick`] from its timer and feeds received bytes to
//! [`App::on_bytes`]; the simulated board does the same on the host.

use crate::mpr121::registers::OOR_ACFF;
use crate::mpr121::{Config, Error as SensorError, Mpr121, RawReading, SampleInterval, TOUCH_BOARD_ADDRESS};
use crate::pipeline::{filter::MAX_SHIFT, PhaseLock, PhaseStep, Sampler, SamplerConfig};
use embedded_hal::i2c::{ErrorKind, I2c, NoAcknowledgeSource};
use heapless::Deque;
use mocas_protocol::frame::MAX_COMMAND_BODY_LEN;
use mocas_protocol::{
    encode_device_frame, encode_sample_frame, BusFault, Command, CommandError, Deframer, DeviceInfo, DeviceMessage,
    Event, FirmwareVersion, ResetCause, Sample, SensorConfig, MAX_DEVICE_FRAME_LEN, PROTOCOL_VERSION, SCHEMA_HASH,
};

/// This firmware's version, from Cargo.
pub const FIRMWARE_VERSION: FirmwareVersion = FirmwareVersion {
    major: parse_u8(env!("CARGO_PKG_VERSION_MAJOR")),
    minor: parse_u8(env!("CARGO_PKG_VERSION_MINOR")),
    patch: parse_u8(env!("CARGO_PKG_VERSION_PATCH")),
};

const fn parse_u8(s: &str) -> u8 {
    let b = s.as_bytes();
    let mut v: u8 = 0;
    let mut i = 0;
    while i < b.len() {
        v = v * 10 + (b[i] - b'0');
        i += 1;
    }
    v
}

/// Where frames go: USART1 or USB on the board, a byte buffer in tests.
pub trait Transport {
    /// Queues a whole frame, or nothing: returns `false` when there is no room
    /// for all of it. Must not block.
    fn send(&mut self, frame: &[u8]) -> bool;
}

/// What the board must do after a call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Nothing to do: carry on.
    Continue,
    /// Reprogram the sample timer to this period.
    SetSamplePeriod(u32),
    /// Write the bootloader magic and let the watchdog reset the chip.
    EnterBootloader,
}

/// Ticks between attempts to bring a failed sensor back (100 ms at 1 kHz).
const REINIT_EVERY_TICKS: u16 = 100;
/// Minimum time between two command-link error reports.
const LINK_REPORT_INTERVAL_US: u32 = 1_000_000;
/// Samples between reads of the status registers (over-current, touch,
/// out-of-range); the others read only the filtered data.
pub const STATUS_EVERY_TICKS: u8 = 64;
/// Events waiting for room on the transport.
const EVENT_QUEUE: usize = 4;
/// Configuration writes per sample period during a (re)start: about 0.6 ms
/// of bus time at 400 kHz, so each period still sends its frame.
const WRITES_PER_TICK: u8 = 8;
/// Sample periods a (re)start may wait for the first conversion and the
/// end of the chip's charge search (250 ms at 1 kHz). The data sheet gives
/// no duration for either; auto-configuration takes tens of ms.
const START_WAIT_TICKS: u16 = 250;

/// Where the sensor is in its bring-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SensorState {
    /// Failed or not yet started: a (re)start is due after
    /// [`REINIT_EVERY_TICKS`].
    Down,
    /// Soft reset done; this many configuration writes are done.
    Configuring(u8),
    /// Configured and running: waiting for the first conversion and, with
    /// auto-configuration, for the charge search to finish.
    Starting,
    /// Delivering data.
    Up,
}

/// The firmware's state.
pub struct App<I2C> {
    sensor: Mpr121<I2C>,
    /// The configuration asked for (auto-configuration on at start-up).
    config: Config,
    /// The chip's registers as read back when it last came up: what the
    /// hello reports (without a bus transaction, so a hello never costs a
    /// sample period). Zeros until the first start-up.
    chip: SensorConfig,
    /// Whether `chip` holds charge settings found by a complete
    /// auto-configuration: later (re)starts then write them as fixed values
    /// ([`App::fixed_config`]), so that the counts and the baseline stay
    /// valid.
    learned: bool,
    sampler: Sampler,
    phase: PhaseLock,
    commands: Deframer<Command, MAX_COMMAND_BODY_LEN>,
    state: SensorState,
    /// The sample stream has started (the first start-up ended, well or
    /// not): from then on every sample period sends a frame or counts one.
    streaming: bool,
    /// The stream started in the last tick (for [`App::take_stream_started`]).
    stream_started: bool,
    /// The out-of-range status last reported.
    reported_out_of_range: u16,
    consecutive_faults: u16,
    failed_inits: u16,
    ticks_since_init: u16,
    reported_link_errors: u16,
    last_link_report_us: u32,
    events: Deque<Event, EVENT_QUEUE>,
    /// The last burst read, kept in place to avoid copying it every sample.
    reading: RawReading,
    /// Encoding buffer, kept so it is not zeroed for every frame.
    frame: [u8; MAX_DEVICE_FRAME_LEN],
    /// The sample being built, kept in place like `reading`.
    sample: Sample,
    /// Counts down to the next status read.
    status_countdown: u8,
    /// What started the firmware, for [`App::announce`].
    boot_cause: ResetCause,
}

fn classify<E: embedded_hal::i2c::Error>(error: &SensorError<E>) -> BusFault {
    match error {
        SensorError::Bus(e) => match e.kind() {
            ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data) => BusFault::DataNack,
            ErrorKind::NoAcknowledge(_) => BusFault::AddressNack,
            ErrorKind::ArbitrationLoss => BusFault::ArbitrationLost,
            ErrorKind::Bus => BusFault::BusStuck,
            _ => BusFault::Timeout,
        },
        SensorError::StuckLow => BusFault::BusStuck,
        SensorError::NotReset { .. } | SensorError::Verify { .. } | SensorError::Config(_) => BusFault::Verify,
    }
}

impl<I2C: I2c> App<I2C> {
    /// The application for a sensor on `i2c` at the Touch Board's address.
    pub fn new(i2c: I2C, config: Config, filter_shift: u8) -> Self {
        let sampler = Sampler::new(SamplerConfig {
            electrodes: config.electrodes,
            filter_shift,
            ..SamplerConfig::default()
        });
        App {
            sensor: Mpr121::new(i2c, TOUCH_BOARD_ADDRESS),
            config,
            chip: SensorConfig::default(),
            learned: false,
            sampler,
            phase: PhaseLock::new(config.sample_interval.micros() == 1000),
            commands: Deframer::new(),
            state: SensorState::Down,
            streaming: false,
            stream_started: false,
            reported_out_of_range: 0,
            consecutive_faults: 0,
            failed_inits: 0,
            ticks_since_init: 0,
            reported_link_errors: 0,
            last_link_report_us: 0,
            events: Deque::new(),
            reading: RawReading::default(),
            frame: [0; MAX_DEVICE_FRAME_LEN],
            sample: Sample::default(),
            status_countdown: 0,
            boot_cause: ResetCause::Other,
        }
    }

    /// The sample period in force, in microseconds.
    pub fn sample_period_us(&self) -> u32 {
        self.config.sample_interval.micros()
    }

    /// The configured sample period in milliseconds.
    pub fn sample_period_ms(&self) -> u8 {
        self.config.sample_interval.millis()
    }

    /// The sensor driver (for bus recovery by the board).
    pub fn sensor_mut(&mut self) -> &mut Mpr121<I2C> {
        &mut self.sensor
    }

    /// Whether the sensor is configured and delivering data.
    pub fn sensor_ok(&self) -> bool {
        self.state == SensorState::Up
    }

    /// Whether the sample stream has started (see [`App::start`]).
    pub fn streaming(&self) -> bool {
        self.streaming
    }

    /// What the board's sample timer must do to stay locked to the chip's
    /// conversions, once per change (see [`crate::pipeline::phase`]).
    pub fn take_phase_step(&mut self) -> Option<PhaseStep> {
        self.phase.take_step()
    }

    /// The phase lock (read-only), for tests and diagnostics.
    pub fn phase(&self) -> &PhaseLock {
        &self.phase
    }

    /// The pipeline (read-only), for tests and diagnostics.
    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// After reset: report the reset cause and start the sensor. The
    /// bring-up runs in the following [`App::tick`]s (a sample period each
    /// step, so nothing blocks): soft reset, the configuration writes, then
    /// the wait for the first conversion and the end of auto-configuration.
    /// The hello follows when the sensor delivers data, or when the
    /// start-up fails; the sample stream (sequence 0) starts with it.
    // Not inlined into the board's main loop (nor the others below): on the
    // AVR the caller's frame would hold every inlined callee's locals at
    // once, and the stack is short.
    #[inline(never)]
    pub fn start(&mut self, cause: ResetCause, tx: &mut impl Transport) {
        self.boot_cause = cause;
        self.queue(Event::Boot { cause });
        self.flush_events(tx);
        self.state = SensorState::Down;
        self.ticks_since_init = REINIT_EVERY_TICKS;
    }

    /// For a host that has just opened the port (USB): the Boot event, with
    /// the cause of the last reset, and a hello, so that every session
    /// starts the way the stream after a reset does. The hello comes from
    /// the registers cached at the last start-up, so opening a session
    /// costs no bus transaction and no sample period. Before the stream has
    /// started the hello is left to the end of the start-up.
    #[inline(never)]
    pub fn announce(&mut self, tx: &mut impl Transport) {
        self.queue(Event::Boot { cause: self.boot_cause });
        self.flush_events(tx);
        if self.streaming {
            self.send_hello(tx);
            if self.reported_out_of_range != 0 {
                // What the session missed: the start-up found electrodes
                // out of range, or a failed auto-configuration.
                self.queue(Event::OutOfRange {
                    status: self.reported_out_of_range,
                });
                self.flush_events(tx);
            }
        }
    }

    /// The configuration a (re)start writes: the one asked for until
    /// auto-configuration has completed once, then the same with the charge
    /// current and time it found as fixed values.
    fn start_config(&self) -> Config {
        if !self.learned {
            return self.config;
        }
        let mut fixed = self.config;
        fixed.auto_config = None;
        for e in 0..12 {
            fixed.electrode_current_ua[e] = self.chip.cdc[e] & 0x3F;
            fixed.electrode_charge_time[e] = (self.chip.cdt[e / 2] >> (4 * (e % 2))) & 0x07;
        }
        fixed
    }

    /// A failed step of the bring-up: report it, go down, retry later. The
    /// first start-up that fails starts the stream (flagged) and says hello
    /// with what is known.
    fn start_failed(&mut self, fault: BusFault, tx: &mut impl Transport) {
        self.state = SensorState::Down;
        self.ticks_since_init = 0;
        self.failed_inits = self.failed_inits.saturating_add(1);
        self.consecutive_faults = self.consecutive_faults.saturating_add(1);
        self.queue(Event::BusFault {
            fault,
            consecutive: self.consecutive_faults,
        });
        self.flush_events(tx);
        self.begin_stream(tx);
    }

    /// Starts the sample stream with the hello. Sequence 0 is the next
    /// sample period: the one in which the start-up ended sends only the
    /// hello, and periods that pass while it is sent are not yet part of
    /// the stream.
    fn begin_stream(&mut self, tx: &mut impl Transport) {
        if !self.streaming {
            self.streaming = true;
            self.stream_started = true;
            self.send_hello(tx);
        }
    }

    /// Whether the last [`App::tick`] started the sample stream (and says
    /// so once): the board then drops, rather than counts, the sample times
    /// that passed during that tick.
    pub fn take_stream_started(&mut self) -> bool {
        core::mem::take(&mut self.stream_started)
    }

    /// One step of the bring-up, in a sample period without a reading.
    fn restart_step(&mut self, tx: &mut impl Transport) {
        let step = match self.state {
            SensorState::Down => {
                if self.ticks_since_init < REINIT_EVERY_TICKS {
                    return;
                }
                self.phase.gap();
                self.sensor.soft_reset().map(|()| Some(0))
            }
            SensorState::Configuring(done) => {
                let config = self.start_config();
                self.sensor
                    .configure_part(&config, done, WRITES_PER_TICK)
                    .map(|finished| (!finished).then(|| done.saturating_add(WRITES_PER_TICK)))
            }
            _ => return,
        };
        match step {
            Ok(Some(done)) => self.state = SensorState::Configuring(done),
            Ok(None) => {
                self.state = SensorState::Starting;
                self.ticks_since_init = 0;
            }
            Err(e) => self.start_failed(classify(&e), tx),
        }
    }

    /// While starting: reads status and data. `None` until the chip has
    /// converted and (with auto-configuration) finished its charge search;
    /// then the sensor is up and the reading is this period's sample.
    fn poll_start(&mut self, tx: &mut impl Transport) -> Option<Result<(), SensorError<I2C::Error>>> {
        let waited_out = self.ticks_since_init >= START_WAIT_TICKS;
        match self.sensor.read_into(self.config.electrodes, true, &mut self.reading) {
            // All zero: no conversion yet (after a reset the data registers
            // read 0 until the first one).
            Err(SensorError::StuckLow) => {
                if waited_out {
                    self.start_failed(BusFault::Timeout, tx);
                }
                return None;
            }
            Err(e) => {
                self.start_failed(classify(&e), tx);
                return None;
            }
            Ok(()) => {}
        }
        let searching = self.config.auto_config.is_some() && !self.learned;
        // With the charge settings learned, the registers are the ones the
        // cache holds, and the status just read has the out-of-range bits:
        // no read-back, so the period in which a recovery ends stays short.
        let chip = if searching {
            match self.sensor.read_config() {
                Ok(chip) => chip,
                Err(e) => {
                    self.start_failed(classify(&e), tx);
                    return None;
                }
            }
        } else {
            SensorConfig {
                out_of_range: self.reading.out_of_range,
                ..self.chip
            }
        };
        let n = usize::from(self.config.electrodes.clamp(1, 12));
        let configured = !searching || chip.cdc[..n].iter().all(|&c| c & 0x3F != 0);
        let failed = chip.out_of_range & OOR_ACFF != 0;
        if searching && !configured && !failed && !waited_out {
            // Converting with the power-on charge settings while the search
            // runs.
            return None;
        }
        self.chip = chip;
        if searching && !configured {
            // Not finished in time: report it as a failed search.
            self.chip.out_of_range |= OOR_ACFF;
        }
        self.reading.out_of_range = self.chip.out_of_range;
        if searching {
            // New charge settings (or the chip's defaults after a failure):
            // the old baseline no longer matches the counts.
            self.sampler.recapture_baseline();
            self.learned = self.chip.out_of_range == 0;
        }
        if self.failed_inits > 0 || self.consecutive_faults > 0 {
            self.queue(Event::SensorRecovered {
                failed_attempts: self.failed_inits,
            });
        }
        self.state = SensorState::Up;
        self.failed_inits = 0;
        self.consecutive_faults = 0;
        self.flush_events(tx);
        self.begin_stream(tx);
        Some(Ok(()))
    }

    /// Sends a hello with the configuration read back from the chip at its
    /// last start-up. (Not inlined: three callers, and flash is short on
    /// the AVR.)
    #[inline(never)]
    pub fn send_hello(&mut self, tx: &mut impl Transport) {
        let sensor = self.chip;
        let info = DeviceInfo {
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
            firmware_version: FIRMWARE_VERSION,
            electrode_count: self.config.electrodes,
            sample_period_us: self.sample_period_us(),
            filter_shift: self.sampler.filter_shift(),
            sensor,
        };
        send(&mut self.frame, tx, &DeviceMessage::Hello(info));
    }

    fn note_fault<E: embedded_hal::i2c::Error>(&mut self, error: &SensorError<E>) {
        self.state = SensorState::Down;
        self.consecutive_faults = self.consecutive_faults.saturating_add(1);
        self.queue(Event::BusFault {
            fault: classify(error),
            consecutive: self.consecutive_faults,
        });
    }

    fn queue(&mut self, event: Event) {
        if self.events.is_full() {
            // Keep the newest: the oldest is the least useful now.
            self.events.pop_front();
        }
        let _ = self.events.push_back(event);
    }

    fn flush_events(&mut self, tx: &mut impl Transport) {
        while let Some(event) = self.events.pop_front() {
            if !send(&mut self.frame, tx, &DeviceMessage::Event(event.clone())) {
                let _ = self.events.push_front(event);
                break;
            }
        }
    }

    /// One sample period: read, process, send. `now_us` is the device clock
    /// at the read.
    #[inline(never)]
    pub fn tick(&mut self, now_us: u32, tx: &mut impl Transport) {
        let streaming = self.streaming;
        self.ticks_since_init = self.ticks_since_init.saturating_add(1);
        let result = match self.state {
            SensorState::Up => {
                let with_status = self.next_read_has_status();
                Some(
                    self.sensor
                        .read_into(self.config.electrodes, with_status, &mut self.reading),
                )
            }
            SensorState::Starting => self.poll_start(tx),
            _ => {
                self.restart_step(tx);
                None
            }
        };
        if streaming {
            self.finish_tick(result, now_us, tx);
        }
    }

    /// Whether the next sample's burst read must include the status
    /// registers (every [`STATUS_EVERY_TICKS`]th); advances the count. Board
    /// code that runs the burst itself asks this before starting it.
    pub fn next_read_has_status(&mut self) -> bool {
        let with_status = self.status_countdown == 0;
        self.status_countdown = if with_status {
            STATUS_EVERY_TICKS - 1
        } else {
            self.status_countdown - 1
        };
        with_status
    }

    /// Where the next background burst read starts and how long it is.
    pub fn burst_span(&self, with_status: bool) -> (u8, usize) {
        crate::mpr121::driver::burst_span(self.config.electrodes, with_status)
    }

    /// One sample period for board code that ran the burst read in the
    /// background (so the bus transfer overlaps the previous sample's
    /// processing): `burst` is the bytes read per [`App::burst_span`] or the
    /// bus error, `now_us` the time the read started. Only valid while
    /// [`App::sensor_ok`]; otherwise call [`App::tick`].
    #[inline(never)]
    pub fn tick_with_burst(&mut self, burst: Result<(&[u8], bool), I2C::Error>, now_us: u32, tx: &mut impl Transport) {
        self.ticks_since_init = self.ticks_since_init.saturating_add(1);
        let result = match burst {
            Ok((bytes, with_status)) => Some(crate::mpr121::driver::parse_burst(
                bytes,
                self.config.electrodes,
                with_status,
                &mut self.reading,
            )),
            Err(e) => Some(Err(SensorError::Bus(e))),
        };
        self.finish_tick(result, now_us, tx);
    }

    /// Counts a sample period whose reading was lost (the board had to
    /// discard a background read, or could not run a period's tick in
    /// time), so the drop shows in the stream. Before the stream has
    /// started there is nothing to count.
    pub fn count_missed_sample(&mut self) {
        self.phase.gap();
        if self.streaming {
            self.sampler.skip();
        }
    }

    fn finish_tick(
        &mut self,
        result: Option<Result<(), SensorError<I2C::Error>>>,
        now_us: u32,
        tx: &mut impl Transport,
    ) {
        let read_ok = match result {
            None => false,
            Some(Ok(())) => {
                self.consecutive_faults = 0;
                let oor = self.reading.out_of_range;
                if oor != self.reported_out_of_range {
                    self.reported_out_of_range = oor;
                    self.queue(Event::OutOfRange { status: oor });
                }
                self.phase.on_reading(self.reading.repeat);
                true
            }
            Some(Err(e)) => {
                self.note_fault(&e);
                self.phase.gap();
                self.ticks_since_init = 0;
                false
            }
        };
        let reading = if read_ok { Some(&self.reading) } else { None };
        if let Some(event) = self.sampler.process_into(reading, now_us, &mut self.sample) {
            if matches!(event, Event::BaselineCaptured { .. }) {
                // The start-up's irregular periods (the bring-up's own
                // ticks, the stream's start) measured nothing the lock can
                // trust: it acquires anew once the stream runs steadily.
                self.phase.reset(self.config.sample_interval.micros() == 1000);
            }
            self.queue(event);
        }
        self.flush_events(tx);
        // The hot path: the sample's own encoder, not the generic one.
        let n = encode_sample_frame(&self.sample, &mut self.frame);
        if !tx.send(&self.frame[..n]) {
            self.sampler.count_dropped();
        }
        self.report_link_errors(now_us, tx);
    }

    fn report_link_errors(&mut self, now_us: u32, tx: &mut impl Transport) {
        let total = self.commands.stats().errors() as u16;
        if total != self.reported_link_errors
            && now_us.wrapping_sub(self.last_link_report_us) >= LINK_REPORT_INTERVAL_US
        {
            self.reported_link_errors = total;
            self.last_link_report_us = now_us;
            self.queue(Event::CommandLinkErrors { total });
            self.flush_events(tx);
        }
    }

    /// Bytes received from the host. Returns what the board must do; when
    /// several commands arrive at once the last action wins, except that
    /// entering the bootloader always wins.
    #[inline(never)]
    pub fn on_bytes(&mut self, bytes: &[u8], tx: &mut impl Transport) -> Action {
        let mut action = Action::Continue;
        for &byte in bytes {
            let Some(Ok(command)) = self.commands.push(byte) else {
                continue;
            };
            let this = self.execute(&command, tx);
            if action != Action::EnterBootloader && this != Action::Continue {
                action = this;
            }
        }
        action
    }

    fn execute(&mut self, command: &Command, tx: &mut impl Transport) -> Action {
        let kind = command.kind();
        let mut action = Action::Continue;
        let outcome = match *command {
            Command::RequestInfo => {
                self.send_hello(tx);
                Ok(())
            }
            Command::RecaptureBaseline => {
                self.sampler.recapture_baseline();
                Ok(())
            }
            Command::SetFilter { shift } if shift <= MAX_SHIFT => {
                self.sampler.filter_mut().set_shift(shift);
                Ok(())
            }
            Command::SetFilter { .. } => Err(CommandError::OutOfRange),
            Command::SetSamplePeriod { period_us } => match SampleInterval::at_most(period_us) {
                None => Err(CommandError::OutOfRange),
                Some(_) if !self.sensor_ok() => Err(CommandError::Busy),
                Some(interval) => {
                    // The new period is only taken once the chip runs at
                    // it: on failure the timer keeps the old one, and so
                    // must the hello and the recovery's configuration.
                    let mut config = self.start_config();
                    config.sample_interval = interval;
                    match self.sensor.configure(&config) {
                        Ok(()) => {
                            self.config.sample_interval = interval;
                            // The chip restarted its conversions (and, if it
                            // had not completed one, its charge search):
                            // wait for data again.
                            self.state = SensorState::Starting;
                            self.ticks_since_init = 0;
                            self.phase.reset(interval.micros() == 1000);
                            action = Action::SetSamplePeriod(interval.micros());
                            Ok(())
                        }
                        Err(e) => {
                            self.note_fault(&e);
                            Err(CommandError::Busy)
                        }
                    }
                }
            },
            Command::EnterBootloader => {
                action = Action::EnterBootloader;
                Ok(())
            }
        };
        self.queue(match outcome {
            Ok(()) => Event::CommandAccepted { command: kind },
            Err(reason) => Event::CommandRejected { command: kind, reason },
        });
        self.flush_events(tx);
        action
    }
}

/// Encodes `message` into `frame` and queues it; `false` if the transport
/// had no room.
fn send(frame: &mut [u8; MAX_DEVICE_FRAME_LEN], tx: &mut impl Transport, message: &DeviceMessage) -> bool {
    // The serde-free encoder: the same bytes in a fraction of the flash.
    let n = encode_device_frame(message, frame);
    tx.send(&frame[..n])
}
