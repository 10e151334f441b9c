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
//!   [`RawReading::repeat`]), no conversion happened between the
//!   two: the read has slid to just before a conversion. The timer is then
//!   held back by [`RELOCK_DELAY_US`] once, so the next read comes that long
//!   after the conversion, and the sawtooth starts again.
//! - The number of periods between two repeats measures the slide (the
//!   re-lock delay travelled in that many periods); the period is trimmed
//!   by half the difference between the measured and the target slide, so
//!   that the slide settles at the target and follows the chip's clock as
//!   it drifts. (Half, not all of it: the read's own start jitters by the
//!   interrupt latency, which makes a repeat come a few periods early or
//!   late; half the step halves that noise and still converges in a few
//!   cycles.)
//! - Once locked, a repeat sooner than half an expected cycle after the
//!   last re-lock is taken for two conversions that gave the same data by
//!   chance and ignored: acted on, it would start the rest of the cycle's
//!   reads one more re-lock delay late.
//! - The lock always closes in from the fast side. Were the reads drifting
//!   later instead (the timer slower than the chip), they would step over
//!   conversions unseen, and the read's jitter at each conversion they pass
//!   would make false repeats that measure nothing. So a reset starts at
//!   the fastest trim, and no repeat for twice the expected cycle shortens
//!   the period in growing steps until real repeats come back.
//!
//! A sample is then between 0 and [`RELOCK_DELAY_US`] old when its read
//! starts (plus the read's start jitter), except the one repeat in about
//! every `RELOCK_DELAY_US × 256 / SLIDE_TARGET_256THS_US` periods, which is
//! one conversion old; the conversion after it is stepped over by the
//! re-lock. Chips whose clock is within the trim's range of the board's
//! (±3.2 %) are followed.
//!
//! Only the 1 ms period is locked (the chip's fastest, and the one where
//! age matters); at longer periods [`PhaseLock::reset`] leaves the timer
//! alone.
//!
//! [`RawReading::repeat`]: crate::mpr121::RawReading::repeat

/// How far after a conversion the read starts once re-locked, µs. Small
/// against the period (it is the largest age of a locked sample), large
/// against one period's slide and against the read's start jitter (the
/// timer interrupt waits for whichever handler runs, tens of µs at most).
pub const RELOCK_DELAY_US: u16 = 100;
/// The slide the trim aims for: 0.25 µs a period, in 1/256 µs. One repeat
/// every 400 periods; in simavr each repeat costs two samples one
/// conversion old (the repeat and the one read before it, whose START
/// fell within a microsecond of the conversion), 0.5 % of them.
pub const SLIDE_TARGET_256THS_US: i32 = 64;
/// The re-lock delay in 1/256 µs, the distance a cycle's slide covers (a
/// u16, so that the slide is measured with a 16-bit division).
const RELOCK_DISTANCE_256THS_US: u16 = RELOCK_DELAY_US * 256;
/// Periods from one repeat to the next at the target slide.
const EXPECTED_PERIODS: u16 = (RELOCK_DELAY_US as u32 * 256 / SLIDE_TARGET_256THS_US as u32) as u16;
/// The longest cycle whose repeat is trusted as a measurement; with no
/// repeat for this long the reads are taken to be drifting later. Three
/// expected cycles: a cycle that a chance repeat re-locked early runs up
/// to two.
const TRUSTED_PERIODS: u16 = 3 * EXPECTED_PERIODS;
/// Locked, a repeat sooner than this after the last re-lock is taken for a
/// chance one. Half an expected cycle: locked means a slide within a
/// quarter above the target, so a real repeat comes at least 0.8 expected
/// cycles after the re-lock, less the read's and the conversion's jitter
/// (30 µs, 120 periods at the target slide).
const EARLIEST_PERIODS: u16 = EXPECTED_PERIODS / 2;
/// Locked cycles in a row held back by the step limit from speeding up
/// after which the lock starts over (three: one long cycle follows every
/// chance repeat that re-locks, never three).
const HELD_BACK_LIMIT: u8 = 3;
/// Largest trim change in one cycle once locked, 1/256 µs a period
/// (1/32 µs: 31 ppm in a 0.4 s cycle, far more than a chip's clock drifts
/// in that time).
const LOCKED_STEP_LIMIT: i32 = 8;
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
    /// The last reading can be compared with (none since a gap or reset).
    have_last: bool,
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
    /// The last cycle measured a slide near the target.
    locked: bool,
    /// The last reading repeated the one before it.
    last_same: bool,
    /// The last reading was a repeat that re-locked.
    just_relocked: bool,
    /// Periods in the last measured cycle (0: none yet).
    last_cycle: u16,
    /// Locked cycles in a row whose correction the step limit held back
    /// from speeding the timer up.
    held_back: u8,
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
    /// (Not inlined: three callers, none on the hot path.)
    #[inline(never)]
    pub fn reset(&mut self, enabled: bool) {
        self.have_last = false;
        self.last_same = false;
        self.just_relocked = false;
        self.since_repeat = 0;
        self.search_step = 256;
        self.enabled = enabled;
        self.acquiring = enabled;
        self.locked = false;
        self.last_cycle = 0;
        self.held_back = 0;
        // As fast as the trim goes: for any chip in range the reads then
        // slide earlier, so every repeat is a real one.
        self.trim = if enabled { -(TRIM_LIMIT as i16) } else { 0 };
        self.pending = Some(PhaseStep {
            delay_us: 0,
            trim_256ths_us: self.trim,
        });
    }

    /// The trim in force, 1/256 µs a period.
    pub fn trim(&self) -> i16 {
        self.trim
    }

    /// A reading was lost: the next one has nothing to compare with.
    pub fn gap(&mut self) {
        self.have_last = false;
        self.last_same = false;
    }

    /// One reading, one period after the last; `same_data`: its data is the
    /// data of the reading before ([`RawReading::repeat`]). Returns whether
    /// the lock took it as a repeat (no conversion in between).
    ///
    /// [`RawReading::repeat`]: crate::mpr121::RawReading::repeat
    pub fn on_reading(&mut self, same_data: bool) -> bool {
        if !self.enabled {
            return false;
        }
        // Two conversions can also give the same data by chance (a quiet
        // cover, the chip's filters). Such a repeat looks like a real one.
        // Locked, one that comes far sooner than the slide can bring it is
        // ignored (below); any other is acted on: it
        // re-locks early, which costs one cycle's age (at most one more
        // re-lock delay), and moves the locked trim by no more than
        // LOCKED_STEP_LIMIT. (Ignoring a real repeat is worse: the reads
        // pass the conversion, and the next repeat comes a whole period of
        // slide later, so only repeats sooner than any real one can come
        // are ignored, and none while closing in.)
        let same = self.have_last && same_data;
        // Two repeats in a row: the data is not changing at all (the chip
        // not converting yet, or a cover quiet to the last count). There is
        // nothing to lock to; hold everything until it moves again, rather
        // than take each repeat for a read that slid past a conversion.
        let frozen = same && self.last_same;
        self.last_same = same;
        self.have_last = true;
        if frozen {
            return false;
        }
        self.since_repeat = self.since_repeat.saturating_add(1);
        // The reading just after a re-lock is a new one whatever it holds:
        // the repeat before it saw the conversion about to come.
        let after_relock = core::mem::take(&mut self.just_relocked);
        let repeat = same && !after_relock;
        // Locked, the reads slide at about the target rate: a repeat this
        // soon after the last re-lock cannot be the slide reaching the
        // next conversion. (Closing in, the slide is not known well enough
        // to tell: a real repeat ignored there would let the reads pass
        // the conversion, and the next one would come a whole period of
        // slide later.)
        let earliest = if self.locked { EARLIEST_PERIODS } else { 0 };
        if repeat && self.since_repeat < earliest {
            // The slide cannot have reached the next conversion this soon:
            // the data repeated by chance. Acting on it would start every
            // read of the rest of the cycle one more re-lock delay late.
            // It is left alone.
            return false;
        }
        let timed_out = self.since_repeat >= TRUSTED_PERIODS;
        if !repeat && !timed_out {
            return false;
        }
        let correction = if repeat && self.acquiring {
            // The first repeat ends the acquisition: the cycle before it
            // started from an unknown phase and measured nothing. The trim
            // stays at its fastest; the cycles that follow measure.
            0
        } else if repeat && !timed_out {
            // The slide over the last cycle was RELOCK_DELAY_US in
            // `since_repeat` periods. Faster than the target (the reads
            // come earlier each period than they should): lengthen the
            // period by half the excess; slower: shorten it.
            self.search_step = 256;
            // Of this cycle and the one before, the longer: a chance repeat
            // shortens one cycle, and a slide measured from it alone would
            // overshoot (until locked, corrections are not limited).
            let cycle = self.since_repeat.max(self.last_cycle);
            self.last_cycle = self.since_repeat;
            // 16 bits: the AVR's u16 division is a short routine, the
            // general u32 one several hundred bytes.
            let slide = i32::from((RELOCK_DISTANCE_256THS_US / cycle.max(1)).min(TRIM_LIMIT as u16));
            let correction = (slide - SLIDE_TARGET_256THS_US) / 2;
            // Locked: small steps only, so that a chance repeat costs one
            // cycle's age, not the lock.
            // Locked and held back from speeding up cycle after cycle: the
            // cycles are long because the reads drift later past the
            // conversions (a chance repeat while closing in overshot the
            // trim to the slow side), not because the slide is slow. The
            // limited steps would take tens of seconds to get back; start
            // over from the fast side instead.
            self.held_back = if self.locked && correction < -LOCKED_STEP_LIMIT {
                self.held_back.saturating_add(1)
            } else {
                0
            };
            if self.held_back >= HELD_BACK_LIMIT {
                self.reset(true);
                return true;
            }
            let correction = if self.locked {
                correction.clamp(-LOCKED_STEP_LIMIT, LOCKED_STEP_LIMIT)
            } else {
                correction
            };
            // Locked from the first cycle within a quarter of the target
            // (from there the limited steps finish in a few cycles) until
            // repeats stop coming (a chance repeat must not unlock it).
            self.locked |= slide <= SLIDE_TARGET_256THS_US + SLIDE_TARGET_256THS_US / 4;
            correction
        } else {
            // No repeat for three expected cycles, or one that came so
            // late that it may be the read's jitter at a conversion the
            // reads are drifting past (later each period: the timer is
            // slower than the chip, and conversions go unread). Shorten the
            // period in growing steps until real repeats come back.
            self.locked = false;
            self.last_cycle = 0;
            let step = self.search_step;
            self.search_step = step.saturating_mul(2).min(16 * 256);
            -i32::from(step)
        };
        // After a step without a re-lock, the cycle that ends at the next
        // repeat spans the change and measures nothing: it counts as an
        // acquisition. After a re-lock the next cycle starts at a known
        // phase and measures.
        self.acquiring = !repeat;
        self.trim = (i32::from(self.trim) + correction).clamp(-TRIM_LIMIT, TRIM_LIMIT) as i16;
        self.since_repeat = 0;
        self.just_relocked = repeat;
        self.pending = Some(PhaseStep {
            delay_us: if repeat { RELOCK_DELAY_US } else { 0 },
            trim_256ths_us: self.trim,
        });
        repeat
    }

    /// What the timer must do, once.
    pub fn take_step(&mut self) -> Option<PhaseStep> {
        self.pending.take()
    }
}
