//! The phase lock against two free-running clocks: the chip converts on its
//! own grid (rate error in ppm, arbitrary phase), the board's timer starts
//! each read at its own tick plus an interrupt latency that jitters, and
//! the lock sees only whether a read repeated the one before it. Run over
//! the range of rate errors the trim can follow, from several phases, the
//! locked sample age must stay within the re-lock delay (plus the jitter)
//! for all but the reads that find no new conversion, and once locked no
//! conversion may go unread except the one a re-lock steps over (the repeat
//! read came just before it, the delayed read after the next one; the
//! repeat carries the conversion before it instead).
use mocas_firmware::pipeline::phase::{PhaseLock, RELOCK_DELAY_US, SLIDE_TARGET_256THS_US};

/// A small deterministic generator for the latency (no dependency needed
/// for a test clock).
struct Lcg(u64);

impl Lcg {
    fn next_unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

struct Figures {
    /// Ages of the reads after the settling time, µs.
    ages: Vec<f64>,
    /// Conversions never read (the signature advanced by more than one),
    /// other than the one stepped over right after a repeat.
    skipped: usize,
    /// Reads that found no new conversion.
    repeats: usize,
}

/// The clocks and the data: rate errors, the chip's phase, the read's start
/// jitter, and how often two successive conversions give the same data by
/// chance (a quiet cover), which looks like a repeat.
#[derive(Clone, Copy)]
struct Clocks {
    chip_ppm: f64,
    board_ppm: f64,
    phase_us: f64,
    jitter_us: f64,
    /// Each conversion comes up to this much after its place on the chip's
    /// grid (a conversion's own timing wanders), µs.
    conversion_jitter_us: f64,
    chance_repeat: f64,
}

/// Where in [0, 1) conversion `k`'s jitter puts it (a hash of `k`, so that
/// every read of the run agrees on when conversion `k` happened).
fn conversion_offset(k: i64) -> f64 {
    let mut z = (k as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Runs the lock for `seconds`, skipping `settle_s` before collecting.
fn run(clocks: Clocks, seconds: f64, settle_s: f64, seed: u64) -> Figures {
    let Clocks {
        chip_ppm,
        board_ppm,
        phase_us,
        jitter_us,
        conversion_jitter_us,
        chance_repeat,
    } = clocks;
    let chip_period = 1000.0 / (1.0 + chip_ppm * 1e-6);
    let converted_at = |k: i64| phase_us + k as f64 * chip_period + conversion_jitter_us * conversion_offset(k);
    let board_us = 1.0 + board_ppm * 1e-6;
    let mut lock = PhaseLock::new(true);
    let mut rng = Lcg(seed);
    let mut trim_256ths = 0.0;
    let mut tick = 1000.0 * board_us;
    let mut last_index: Option<i64> = None;
    let mut last_signature: Option<i64> = None;
    let mut last_repeated = false;
    let mut figures = Figures {
        ages: Vec::new(),
        skipped: 0,
        repeats: 0,
    };
    let periods = (seconds * 1000.0) as usize;
    for k in 0..periods {
        let read_at = tick + jitter_us * rng.next_unit();
        // The last conversion at or before the read (jitter is below a
        // period, so it is this grid slot's or the one before).
        let mut index = ((read_at - phase_us) / chip_period).floor() as i64;
        if converted_at(index) > read_at {
            index -= 1;
        }
        let age = read_at - converted_at(index);
        let collecting = k as f64 >= settle_s * 1000.0;
        let previous_index = last_index;
        if collecting {
            figures.ages.push(age);
            if let Some(last) = last_index {
                if index == last {
                    figures.repeats += 1;
                }
                let allowed = if last_repeated { 1 } else { 0 };
                figures.skipped += (index - last - 1 - allowed).max(0) as usize;
            }
        }
        last_repeated = last_index == Some(index);
        last_index = Some(index);
        // What the lock compares is the reading's data; here the
        // conversion's index stands for it, except when the new conversion
        // happens to give the data of the one before.
        let chance = previous_index.is_some_and(|l| index == l + 1) && rng.next_unit() < chance_repeat;
        let signature = if chance { index - 1 } else { index };
        lock.on_reading(last_signature == Some(signature));
        last_signature = Some(signature);
        let mut next = tick + (1000.0 + trim_256ths / 256.0) * board_us;
        if let Some(step) = lock.take_step() {
            trim_256ths = f64::from(step.trim_256ths_us);
            next = tick + (1000.0 + trim_256ths / 256.0 + f64::from(step.delay_us)) * board_us;
        }
        tick = next;
    }
    figures
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Chip clock rate errors against the board's: the trim's range (±3.2 %)
/// less a margin, and the narrower range over which chance repeats are
/// tested.
const WIDE: [f64; 11] = [
    -20_000.0, -5000.0, -3000.0, -1000.0, -300.0, 0.0, 300.0, 1000.0, 3000.0, 5000.0, 20_000.0,
];
const NARROW: [f64; 7] = [-3000.0, -1000.0, -300.0, 0.0, 300.0, 1000.0, 3000.0];

/// Runs the rate errors and phases; returns the worst p99 age.
fn sweep(rates_ppm: &[f64], jitter: f64, chance_repeat: f64, age_bound: f64, beyond_per_mille: usize) -> f64 {
    sweep_with(rates_ppm, jitter, 0.0, chance_repeat, age_bound, beyond_per_mille)
}

/// [`sweep`] with conversions that jitter by up to `conversion_jitter` µs.
fn sweep_with(
    rates_ppm: &[f64],
    jitter: f64,
    conversion_jitter: f64,
    chance_repeat: f64,
    age_bound: f64,
    beyond_per_mille: usize,
) -> f64 {
    let mut worst_p99: f64 = 0.0;
    for &chip_ppm in rates_ppm {
        for (i, &phase) in [0.0, 137.0, 499.0, 871.0].iter().enumerate() {
            let clocks = Clocks {
                chip_ppm,
                board_ppm: 30.0,
                phase_us: phase,
                jitter_us: jitter,
                conversion_jitter_us: conversion_jitter,
                chance_repeat,
            };
            let mut f = run(clocks, 40.0, 10.0, 7 + i as u64);
            f.ages.sort_by(f64::total_cmp);
            let p99 = quantile(&f.ages, 0.99);
            let stale_share = f.repeats as f64 / f.ages.len() as f64;
            let case = format!(
                "chip {chip_ppm:+} ppm, phase {phase} µs, conversion jitter {conversion_jitter} µs, \
                 chance repeats {chance_repeat}"
            );
            assert!(p99 <= age_bound, "{case}: age p99 {p99:.1} µs");
            // Beyond the bound at all (not only past the 99th percentile):
            // a lock thrown off shows here.
            let beyond = f.ages.iter().filter(|&&a| a > age_bound && a < 900.0).count();
            assert!(
                beyond * 1000 <= f.ages.len() * beyond_per_mille,
                "{case}: {beyond} reads older than {age_bound} µs"
            );
            assert!(
                stale_share < 0.005,
                "{case}: {:.2} % of reads found no new conversion",
                stale_share * 100.0
            );
            assert_eq!(f.skipped, 0, "{case}: conversions skipped unread");
            worst_p99 = worst_p99.max(p99);
        }
    }
    worst_p99
}

#[test]
fn locked_age_stays_within_the_relock_delay_over_the_clock_range() {
    // Start jitter up to 20 µs (the timer interrupt waiting for another
    // handler). Chance repeats: none, and one conversion in 5,000 giving
    // the data of the one before (simavr's quiet cover gave about one in
    // 7,000).
    let jitter = 20.0;
    let bound = f64::from(RELOCK_DELAY_US) + jitter + 2.0;
    let worst = sweep(&WIDE, jitter, 0.0, bound, 1);
    println!("no chance repeats: worst locked age p99 over the range {worst:.1} µs");
    // With chance repeats some cycles re-lock early and their reads start
    // up to one more re-lock delay late.
    let worst = sweep(&NARROW, jitter, 2e-4, bound + f64::from(RELOCK_DELAY_US), 1);
    println!("chance repeats 2e-4: worst locked age p99 over the range {worst:.1} µs");
}

#[test]
fn chance_repeats_at_one_in_a_thousand_with_jittering_conversions_keep_the_lock() {
    // A quiet cover can repeat far more often than simavr's model did: one
    // conversion in 1,000 with the data of the one before, over the rate
    // errors a chance repeat matters for, with each conversion up to 10 µs
    // off the chip's grid on top of the read's 20 µs start jitter. A cycle
    // a chance repeat cut short re-locks early (its reads up to one more
    // re-lock delay late); the lock itself must hold.
    let jitter = 20.0;
    let conversion_jitter = 10.0;
    let bound = 2.0 * f64::from(RELOCK_DELAY_US) + jitter + conversion_jitter + 2.0;
    let worst = sweep_with(&NARROW, jitter, conversion_jitter, 1e-3, bound, 2);
    println!("chance repeats 1e-3, conversion jitter {conversion_jitter} µs: worst locked age p99 {worst:.1} µs");
    // Without chance repeats, conversions up to 20 µs off the grid over the
    // whole range: the lock must not take the jitter's early or late
    // repeats for chance ones.
    let conversion_jitter = 20.0;
    let bound = f64::from(RELOCK_DELAY_US) + jitter + conversion_jitter + 2.0;
    let worst = sweep_with(&WIDE, jitter, conversion_jitter, 0.0, bound, 1);
    println!("conversion jitter {conversion_jitter} µs: worst locked age p99 over the range {worst:.1} µs");
}

#[test]
fn without_the_lock_the_age_spreads_over_the_whole_period() {
    // The figure the lock is judged against: two clocks 300 ppm apart,
    // read on the bare timer, give ages spread from 0 to 1 ms.
    let chip_period = 1000.0 / (1.0 + 300e-6);
    let mut ages: Vec<f64> = (1..20_000)
        .map(|k| {
            let t = k as f64 * 1000.0;
            t - (t / chip_period).floor() * chip_period
        })
        .collect();
    ages.sort_by(f64::total_cmp);
    assert!(quantile(&ages, 0.99) > 900.0);
    assert!(quantile(&ages, 0.5) > 400.0);
}

#[test]
fn the_trim_follows_a_drifting_chip_clock() {
    // The chip's rate wanders by 200 ppm over the run (temperature); the
    // lock must follow without losing conversions.
    let mut lock = PhaseLock::new(true);
    let mut trim = 0.0;
    let mut tick = 1000.0;
    let chip_time_at_tick = |t: f64| {
        // Integral of a rate that rises linearly from 0 to +200 ppm over 60 s.
        let s = t / 60e6;
        t + 200e-6 * 60e6 * s * s / 2.0
    };
    let mut last: Option<i64> = None;
    let mut last_repeated = false;
    let mut skipped = 0;
    let mut ages = Vec::new();
    for k in 0..60_000 {
        let chip_t = chip_time_at_tick(tick) + 333.0;
        let index = (chip_t / 1000.0).floor() as i64;
        if k > 10_000 {
            ages.push(chip_t - index as f64 * 1000.0);
            if let Some(l) = last {
                skipped += (index - l - 1 - i64::from(last_repeated)).max(0);
            }
        }
        lock.on_reading(last == Some(index));
        last_repeated = last == Some(index);
        last = Some(index);
        let mut next = tick + 1000.0 + trim / 256.0;
        if let Some(step) = lock.take_step() {
            trim = f64::from(step.trim_256ths_us);
            next = tick + 1000.0 + trim / 256.0 + f64::from(step.delay_us);
        }
        tick = next;
    }
    ages.sort_by(f64::total_cmp);
    assert_eq!(skipped, 0);
    let p99 = quantile(&ages, 0.99);
    assert!(p99 <= f64::from(RELOCK_DELAY_US) + 2.0, "age p99 {p99:.1} µs");
    // The trim ends near the clocks' final difference plus the target slide.
    let expected = -(200.0e-6 * 1e6 * 256.0 / 1000.0) - f64::from(SLIDE_TARGET_256THS_US);
    assert!(
        (f64::from(lock.trim()) - expected).abs() < 24.0,
        "trim {} against {expected:.0}",
        lock.trim()
    );
}

#[test]
fn frozen_data_leaves_the_timer_alone() {
    // A chip that stops converting (or a cover quiet to the last count)
    // repeats every reading. That is no phase to lock to: no re-lock delay
    // and no trim change may come of it, or the sample rate would fall.
    let mut lock = PhaseLock::new(true);
    let mut index = 0u16;
    let mut last: Option<u16> = None;
    let mut read = |lock: &mut PhaseLock, index: u16| {
        lock.on_reading(last == Some(index));
        last = Some(index);
    };
    // First 20 s of readings whose conversion advances every period but one
    // in 400 (the lock's cycle at its target slide).
    for k in 0..20_000u32 {
        if k % 400 != 0 {
            index = index.wrapping_add(1);
        }
        read(&mut lock, index);
        let _ = lock.take_step();
    }
    // The first frozen reading is a repeat like any other and may re-lock;
    // from the second on the data is seen not to change.
    read(&mut lock, index);
    let _ = lock.take_step();
    let trim = lock.trim();
    for _ in 0..5000 {
        read(&mut lock, index);
        assert_eq!(lock.take_step(), None, "a frozen reading moved the timer");
    }
    assert_eq!(lock.trim(), trim);
    // When the data moves again, the lock carries on from where it was.
    index = index.wrapping_add(1);
    read(&mut lock, index);
    assert_eq!(lock.take_step(), None);
}
