//! Locking the sample timer to the MPR121's conversions.
//!
//! The chip converts on its own oscillator, so against the board's timer its
//! conversions sit at an arbitrary phase that drifts: left alone, a sample is
//! anywhere from 0 to one period old when it is read. The chip gives no
//! "data ready" signal for every conversion (its IRQ pin only follows touch
//! status), so the lock works from the data itself:
//!
//! - The timer runs a little fast ([`SLIDE_TARGET_256THS_US`] per period on
//!   top of whatever the two clocks differ by), so each read comes slightly
//!   earlier after the conversion before it.
//! - When a read returns exactly the data of the read before it (a
//!   [`RawReading::signature`] repeat), no conversion happened between the
//!   two: the read has slid to just before a conversion. The timer is then
//!   held back by [`RELOCK_DELAY_US`] once, so the next read comes that long
//!   after the conversion, and the sawtooth starts again.
//! - The number of periods between two repeats measures the slide; the
//!   period is trimmed so that the slide stays at the target, which
//!   follows the chip's clock as it drifts. With no repeat for a long time
//!   (the chip is faster than the timer, reads drift later and conversions
//!   are skipped unseen), the period is shortened in growing steps until
//!   repeats come back.
//!
//! A sample is then between 0 and [`RELOCK_DELAY_US`] old when its read
//! starts, except the one repeat in about every `RELOCK_DELAY_US × 256 /
//! SLIDE_TARGET_256THS_US` periods, which is one conversion old.
//!
//! Only the 1 ms period is locked (the chip's fastest, and the one where
//! age matters); at longer periods [`PhaseLock::reset`] leaves the timer
//! alone.
//!
//! [`RawReading::signature`]: crate::mpr121::RawReading::signature

/// How far after a conversion the read starts once re-locked, µs. Small
/// against the period, large against one period's slide.
pub const RELOCK_DELAY_US: u16 = 160;
/// The slide the trim aims for: 0.5 µs a period, in 1/256 µs. One repeat
/// every 320 periods; in simavr each repeat costs two samples one
/// conversion old (the repeat and the one read before it, whose START
/// fell within a microsecond of the conversion), 0.6 % of them.
pub const SLIDE_TARGET_256THS_US: i32 = 128;
/// The slide while acquiring (from a reset to the first repeat): 8 µs a
/// period, so that from any phase the first repeat comes within 125
/// periods, then the target slide takes over.
const ACQUIRE_TRIM_256THS_US: i16 = -8 * 256;
/// Periods from one repeat to the next at the target slide.
const EXPECTED_PERIODS: u16 = (RELOCK_DELAY_US as u32 * 256 / SLIDE_TARGET_256THS_US as u32) as u16;
/// Periods without a repeat after which the timer is taken to be slower
/// than the chip (four times the expected interval).
const NO_REPEAT_LIMIT: u16 = 4 * EXPECTED_PERIODS;
/// Largest trim either way, 1/256 µs a period: ±32 µs, 3.2 % of 1 ms (the
/// board's timer takes it in 1/256 of its 0.5 µs counts as an i16).
const TRIM_LIMIT: i32 = 32 * 256;

/// What the board's timer must do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PhaseStep {
    /// Delay the next sample time once by this much, µs.
    pub delay_us: u16,
    /// From now on, add this to every 1 ms timer period, in 1/256 µs
    /// (negative: shorter periods).
    pub trim_256ths_us: i16,
}

/// The lock's state.
#[derive(Clone, Debug, Default)]
pub struct PhaseLock {
    last_signature: Option<u16>,
    since_repeat: u16,
    /// The period trim in force (1/256 µs); starts at minus the target
    /// slide, which is right for two clocks that agree.
    trim: i16,
    /// The step applied at the next timeout with no repeat (grows).
    search_step: i16,
    /// Locking is on (1 ms period).
    enabled: bool,
    /// No repeat seen since the reset: sliding fast to find the phase.
    acquiring: bool,
    pending: Option<PhaseStep>,
}

impl PhaseLock {
    /// A lock for a 1 ms period (`enabled`) or none.
    pub fn new(enabled: bool) -> Self {
        let mut lock = PhaseLock::default();
        lock.reset(enabled);
        lock
    }

    /// Starts over (after a gap in the readings, or a period change).
    pub fn reset(&mut self, enabled: bool) {
        self.last_signature = None;
        self.since_repeat = 0;
        self.search_step = 256;
        self.enabled = enabled;
        self.acquiring = enabled;
        self.trim = if enabled { -(SLIDE_TARGET_256THS_US as i16) } else { 0 };
        self.pending = Some(PhaseStep {
            delay_us: 0,
            trim_256ths_us: if enabled { ACQUIRE_TRIM_256THS_US } else { 0 },
        });
    }

    /// The trim in force, 1/256 µs a period.
    pub fn trim(&self) -> i16 {
        self.trim
    }

    /// A reading was lost: the next one has nothing to compare with.
    pub fn gap(&mut self) {
        self.last_signature = None;
    }

    /// One reading, one period after the last. Returns whether it repeated
    /// the previous reading (no conversion in between).
    pub fn on_reading(&mut self, signature: u16) -> bool {
        if !self.enabled {
            return false;
        }
        let repeat = self.last_signature == Some(signature);
        self.last_signature = Some(signature);
        self.since_repeat = self.since_repeat.saturating_add(1);
        if repeat {
            // The slide over the last cycle was RELOCK_DELAY_US in
            // `since_repeat` periods: fewer periods than expected mean a
            // faster slide (the chip is slower than the trim assumes), so
            // lengthen the period, by 2/256 µs for each period short (at
            // most 1/4 µs a cycle, so that a repeat seen early by chance
            // cannot throw the lock), and the other way round. Without a
            // division: the AVR has none.
            // (The first repeat ends the acquisition: the cycle before it
            // measured the fast slide, not the clocks.)
            let error = if self.acquiring {
                0
            } else {
                (i32::from(EXPECTED_PERIODS) - i32::from(self.since_repeat)).clamp(-32, 32)
            };
            self.acquiring = false;
            let trim = (i32::from(self.trim) + 2 * error).clamp(-TRIM_LIMIT, TRIM_LIMIT);
            self.trim = trim as i16;
            self.since_repeat = 0;
            self.search_step = 256;
            // The repeat read sees the conversion about to come; the reading
            // after the delay is a new one and must not be compared with it.
            self.last_signature = None;
            self.pending = Some(PhaseStep {
                delay_us: RELOCK_DELAY_US,
                trim_256ths_us: self.trim,
            });
        } else if self.since_repeat >= NO_REPEAT_LIMIT && !self.acquiring {
            let trim = (i32::from(self.trim) - i32::from(self.search_step)).clamp(-TRIM_LIMIT, TRIM_LIMIT);
            self.trim = trim as i16;
            self.search_step = self.search_step.saturating_mul(2).min(16 * 256);
            self.since_repeat = 0;
            self.pending = Some(PhaseStep {
                delay_us: 0,
                trim_256ths_us: self.trim,
            });
        }
        repeat
    }

    /// What the timer must do, once.
    pub fn take_step(&mut self) -> Option<PhaseStep> {
        self.pending.take()
    }
}
