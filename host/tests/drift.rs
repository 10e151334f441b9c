//! Issue 16 through the real chain (virtual chip with drift, creep and
//! faults → firmware pipeline → protocol → host decoder with baseline
//! tracking and taxel health → control loop), in fast simulated time.
//! Each case runs over a range of drift parameters, not one point; the full
//! 30-minute day is `mocas sim drift` (release build).

use mocas_firmware::sim::{Creep, ElectrodeFault};
use mocas_host::sim::drift::{run, DriftRanges, FaultWindow, Lean, Scenario};

fn quiet_day(seed: u64, ranges: &DriftRanges, creep: Creep, duration_s: f64) -> Scenario {
    let mut s = Scenario::compressed(seed, ranges, creep, duration_s);
    s.duration_s = duration_s;
    s.leans.clear();
    s.faults.clear();
    s
}

#[test]
fn drift_at_rest_reads_no_phantom_force_and_moves_no_base() {
    // Up to ±20 counts swinging over 400–800 s (up to 9 counts a minute,
    // three times a day's default), and a faster small swing with ramps of
    // 3 counts a minute and two steps a taxel, over two seeds each.
    let cases = [
        DriftRanges {
            amplitude_counts: 10.0,
            period_s: [400.0, 800.0],
            ramp_counts_per_min: 2.0,
            steps_per_taxel: 1,
            step_counts: 1.5,
        },
        DriftRanges {
            amplitude_counts: 5.0,
            period_s: [150.0, 250.0],
            ramp_counts_per_min: 3.0,
            steps_per_taxel: 2,
            step_counts: -1.0,
        },
    ];
    for (c, ranges) in cases.iter().enumerate() {
        for seed in [1, 7] {
            let o = run(&quiet_day(seed, ranges, Creep::default(), 120.0));
            // The same chip, seed and noise with no drift: what the chip's
            // noise alone does through the calibration's deadband.
            let still = DriftRanges {
                amplitude_counts: 0.0,
                ramp_counts_per_min: 0.0,
                steps_per_taxel: 0,
                ..ranges.clone()
            };
            let n = run(&quiet_day(seed, &still, Creep::default(), 120.0));
            eprintln!(
                "case {c} seed {seed}: drift {:.1} counts, phantom {:.3} N (noise alone {:.3} N), base {:.4} m/s and {:.4} m (noise alone {:.4} m/s and {:.4} m)",
                o.max_drift_counts, o.max_phantom_force_n, n.max_phantom_force_n, o.max_rest_base_speed_m_s, o.rest_base_travel_m, n.max_rest_base_speed_m_s, n.rest_base_travel_m
            );
            assert!(
                o.max_drift_counts > 3.0,
                "case {c} seed {seed}: the drift must be real: {o:?}"
            );
            assert!(
                o.max_phantom_force_n < 1.0,
                "case {c} seed {seed}: phantom {} N",
                o.max_phantom_force_n
            );
            // No base motion beyond a small multiple of what the noise alone
            // makes (the tracker leaves the offset off by tenths of a count,
            // so the noise crosses the deadband a little more often).
            assert!(
                o.max_rest_base_speed_m_s < 1e-3 && o.rest_base_travel_m < 3.0 * n.rest_base_travel_m + 0.005,
                "case {c} seed {seed}: the base moved: {o:?}"
            );
            assert_eq!(o.false_fault_reports, 0, "case {c} seed {seed}: {o:?}");
        }
    }
}

#[test]
fn without_tracking_the_same_drift_reads_as_a_push() {
    // The check above can fail: the same drift with tracking off.
    let ranges = DriftRanges {
        amplitude_counts: 20.0,
        period_s: [200.0, 400.0],
        ramp_counts_per_min: 2.0,
        steps_per_taxel: 0,
        step_counts: 0.0,
    };
    let mut s = quiet_day(1, &ranges, Creep::default(), 60.0);
    s.cover.tracking = false;
    let o = run(&s);
    assert!(o.max_phantom_force_n > 2.0, "{o:?}");
    assert!(o.max_rest_base_speed_m_s > 0.01, "{o:?}");
}

#[test]
fn a_push_held_for_60_s_during_drift_still_reads_within_10_percent() {
    // A slow swing of ±10 counts with a 3 counts/min ramp, and a ±5 count
    // swing of 15–30 min; no creep, and 4 % creep in 10 s.
    let ranges = [
        DriftRanges {
            amplitude_counts: 10.0,
            period_s: [1200.0, 1800.0],
            ramp_counts_per_min: 3.0,
            steps_per_taxel: 0,
            step_counts: 0.0,
        },
        DriftRanges {
            amplitude_counts: 5.0,
            period_s: [900.0, 1800.0],
            ramp_counts_per_min: 0.0,
            steps_per_taxel: 0,
            step_counts: 0.0,
        },
    ];
    let creeps = [
        Creep::default(),
        Creep {
            fraction: 0.04,
            time_constant_s: 10.0,
        },
    ];
    for (r, ranges) in ranges.iter().enumerate() {
        for (c, creep) in creeps.iter().enumerate() {
            let mut s = quiet_day(3 + r as u64, ranges, *creep, 80.0);
            s.leans = vec![Lean {
                taxel: 5,
                start_s: 15.0,
                hold_s: 60.0,
                force_n: 20.0,
            }];
            let o = run(&s);
            let lean = &o.leans[0];
            assert!(lean.applied_n > 18.0, "{lean:?}");
            assert!(o.held_push_error_pct < 10.0, "drift {r} creep {c}: {lean:?} ({o:?})");
            // The other taxels kept tracking meanwhile.
            assert!(o.max_phantom_force_n < 1.0, "drift {r} creep {c}: {o:?}");
        }
    }
}

fn fault_case(fault: ElectrodeFault, seed: u64) -> mocas_host::sim::drift::Outcome {
    let ranges = DriftRanges {
        amplitude_counts: 10.0,
        period_s: [200.0, 300.0],
        ramp_counts_per_min: 2.0,
        steps_per_taxel: 0,
        step_counts: 0.0,
    };
    let mut s = quiet_day(seed, &ranges, Creep::default(), 16.0);
    s.faults = vec![FaultWindow {
        taxel: 1,
        fault,
        start_s: 8.0,
        end_s: 12.0,
    }];
    // T10 on the right pushes the base left, towards T2, while it is blind.
    s.leans = vec![Lean {
        taxel: 9,
        start_s: 8.5,
        hold_s: 3.0,
        force_n: 30.0,
    }];
    run(&s)
}

#[test]
fn an_unplugged_taxel_is_reported_within_100_ms_and_the_base_slows_towards_it() {
    for seed in [2, 5] {
        let o = fault_case(ElectrodeFault::Open { pf: 8.0 }, seed);
        let f = &o.faults[0];
        assert_eq!(f.reported.as_deref(), Some("saturated"), "{f:?}");
        let ms = f.detect_ms.expect("reported");
        assert!(ms < 100.0, "{ms} ms");
        // A 30 N push drives the base at up to 0.3 m/s; towards the blind
        // side it may go at the blind speed only.
        assert!(f.max_speed_towards_m_s <= o.blind_speed_m_s + 1e-9, "{f:?}");
        assert!(
            f.max_speed_towards_m_s > 0.5 * o.blind_speed_m_s,
            "the base still moves, slowly: {f:?}"
        );
        assert!(f.clear_ms.is_some(), "plugged back in, it is healthy again: {f:?}");
        assert_eq!(o.false_fault_reports, 0, "{o:?}");
    }
}

#[test]
fn shorted_stuck_and_noisy_taxels_are_each_detected() {
    for (fault, first) in [
        (ElectrodeFault::ShortToGround, "saturated"),
        (ElectrodeFault::Stuck, "stuck"),
        (ElectrodeFault::Noisy { counts: 4.0 }, "noisy"),
    ] {
        let o = fault_case(fault, 4);
        let f = &o.faults[0];
        assert_eq!(f.reported.as_deref(), Some(first), "{fault:?}: {f:?}");
        assert!(f.detect_ms.expect("reported") < 100.0, "{fault:?}: {f:?}");
        assert!(f.max_speed_towards_m_s <= o.blind_speed_m_s + 1e-9, "{f:?}");
        assert_eq!(o.false_fault_reports, 0, "{fault:?}: {o:?}");
    }
}

#[test]
fn a_hand_on_the_cover_at_start_is_reported_not_absorbed() {
    let o = run(&Scenario::hand_at_start(9, 2, 20.0, 30.0));
    // The host asked for new captures, then reported the taxel.
    assert_eq!(o.recaptures_requested, 3, "{o:?}");
    let at = o.touched_at_start_reported_s.expect("reported");
    assert!(at < 20.0, "reported at {at} s");
    // After the hand left, the taxel reads right again: no phantom, and
    // the release did not leave it blind.
    assert!(o.max_phantom_force_n < 1.0, "{o:?}");
}
