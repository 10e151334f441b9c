//! The sampling pipeline on its own: baseline, delta, filter, flags.
use mocas_firmware::mpr121::RawReading;
use mocas_firmware::pipeline::{BaselineCapture, CaptureStep, LowPass, Sampler, SamplerConfig};
use mocas_protocol::{Event, StatusFlags};

fn reading(level: u16) -> RawReading {
    let mut r = RawReading::default();
    for v in r.filtered.iter_mut().take(11) {
        *v = level;
    }
    r
}

fn locked_sampler() -> Sampler {
    let mut s = Sampler::new(SamplerConfig::default());
    for i in 0..64u16 {
        let (sample, event) = s.process(Some(&reading(700 + (i % 2))), u32::from(i));
        // The 64th reading locks the baseline and gets a real delta.
        assert_eq!(sample.status.contains(StatusFlags::BASELINE_CAPTURING), i < 63);
        assert_eq!(sample.deltas, [0; 12]);
        if i == 63 {
            assert!(matches!(event, Some(Event::BaselineCaptured { .. })), "{event:?}");
        }
    }
    s
}

#[test]
fn baseline_is_the_rounded_average() {
    let mut capture = BaselineCapture::new(4, 8);
    let mut filtered = [0u16; 12];
    let mut last = CaptureStep::InProgress;
    for v in [700, 701, 701, 701] {
        filtered[0] = v;
        last = capture.add(&filtered, 1);
    }
    // Mean 700.75 → 701.
    assert!(
        matches!(last, CaptureStep::Locked { baseline, spread: 1 } if baseline[0] == 701),
        "{last:?}"
    );
}

#[test]
fn press_gives_a_delta_and_release_returns_to_zero() {
    let mut s = locked_sampler();
    assert_eq!(s.baseline()[0], 701); // mean of 700/701 alternating, rounded
    let mut pressed = reading(701);
    pressed.filtered[5] = 617;
    let (sample, _) = s.process(Some(&pressed), 100);
    assert_eq!(sample.deltas[5], 84);
    assert_eq!(sample.deltas[0], 0);
    assert!(!sample.status.contains(StatusFlags::BASELINE_CAPTURING));
    let (sample, _) = s.process(Some(&reading(701)), 101);
    assert_eq!(sample.deltas, [0; 12]);
}

#[test]
fn moving_cover_is_flagged_and_the_capture_retried() {
    let mut s = Sampler::new(SamplerConfig::default());
    let mut flagged = false;
    for i in 0..20u16 {
        let (sample, event) = s.process(Some(&reading(700 + i * 3)), u32::from(i));
        if let Some(Event::BaselineNotAtRest { spread, .. }) = event {
            assert!(spread > 8);
            flagged = true;
        }
        assert!(sample.status.contains(StatusFlags::BASELINE_CAPTURING));
        assert_eq!(sample.deltas, [0; 12], "no delta before a baseline is locked");
    }
    assert!(flagged);
    // Once the cover rests, the capture locks and the flag clears.
    let mut locked = false;
    for i in 0..64u32 {
        let (sample, event) = s.process(Some(&reading(760)), 100 + i);
        if matches!(event, Some(Event::BaselineCaptured { .. })) {
            locked = true;
            assert!(!sample.status.contains(StatusFlags::NOT_AT_REST));
        } else {
            assert!(sample.status.contains(StatusFlags::NOT_AT_REST));
        }
    }
    assert!(locked);
}

#[test]
fn sequence_timestamps_and_drops() {
    let mut s = locked_sampler();
    s.count_dropped();
    let (a, _) = s.process(Some(&reading(701)), 1_000);
    let (b, _) = s.process(Some(&reading(701)), 2_000);
    assert_eq!(b.sequence, a.sequence + 1);
    assert_eq!(a.sequence, 64);
    assert_eq!((a.timestamp_us, b.timestamp_us), (1_000, 2_000));
    assert_eq!(b.dropped_frames, 1);
}

#[test]
fn bus_error_repeats_the_last_deltas_and_flags_it() {
    let mut s = locked_sampler();
    let mut pressed = reading(701);
    pressed.filtered[2] = 650;
    let (good, _) = s.process(Some(&pressed), 1);
    let (bad, _) = s.process(None, 2);
    assert!(bad.status.contains(StatusFlags::I2C_ERROR));
    assert_eq!(bad.deltas, good.deltas);
}

#[test]
fn saturation_and_over_current_are_flagged() {
    let mut s = locked_sampler();
    let mut r = reading(701);
    r.filtered[3] = 0;
    r.over_current = true;
    let (sample, _) = s.process(Some(&r), 1);
    assert!(sample.status.contains(StatusFlags::SATURATED));
    assert!(sample.status.contains(StatusFlags::OVER_CURRENT));
    let (sample, _) = s.process(Some(&reading(701)), 2);
    assert!(!sample
        .status
        .contains(StatusFlags::SATURATED | StatusFlags::OVER_CURRENT));
}

#[test]
fn low_pass_converges_without_overshoot() {
    let mut f = LowPass::new(3);
    let mut d = [0i16; 12];
    f.apply(&mut d);
    let mut last = 0;
    for _ in 0..200 {
        let mut d = [0i16; 12];
        d[0] = 100;
        f.apply(&mut d);
        assert!(d[0] >= last && d[0] <= 100);
        last = d[0];
    }
    assert_eq!(last, 100);
    // Off means pass-through.
    let mut off = LowPass::new(0);
    let mut d = [0i16; 12];
    d[4] = -37;
    off.apply(&mut d);
    assert_eq!(d[4], -37);
    // Larger shifts are clamped, not wrapped.
    assert_eq!(LowPass::new(200).shift(), 6);
}

#[test]
fn filter_flag_follows_the_filter() {
    let mut s = locked_sampler();
    s.filter_mut().set_shift(2);
    let (sample, _) = s.process(Some(&reading(701)), 1);
    assert!(sample.status.contains(StatusFlags::FILTERED));
}
