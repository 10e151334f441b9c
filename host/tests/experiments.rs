//! The paper's experiments in simulation: directions and signs, not traces.
use mocas_host::control::whole_body::Gains;
use mocas_host::sim::experiments::{follow_me_demo, impedance_demo};

#[test]
fn impedance_demo_cases_behave_as_in_the_paper() {
    let run = impedance_demo(&Gains::default());
    let [ee, side, front, yaw] = &run.cases[..] else {
        panic!("four cases")
    };
    // i) A push at the end effector: it complies, the base barely moves.
    assert!(ee.ee_shift_m[0] < -0.03, "{ee:?}");
    assert!(
        ee.base_shift_m[0].abs() < 0.02 && ee.base_shift_m[1].abs() < 0.02,
        "{ee:?}"
    );
    // ii) A push at the left side (T1): the base translates away (−y) and
    // turns, the end effector stays.
    assert!(side.base_shift_m[1] < -0.2, "{side:?}");
    assert!(side.base_yaw_rad > 0.2, "{side:?}");
    assert!(side.ee_max_deviation_m < 0.03, "{side:?}");
    // iii) T6: a pure −x translation.
    assert!(front.base_shift_m[0] < -0.2, "{front:?}");
    assert!(
        front.base_shift_m[1].abs() < 0.01 && front.base_yaw_rad.abs() < 0.01,
        "{front:?}"
    );
    assert!(front.ee_max_deviation_m < 0.06, "{front:?}");
    // iv) T4 + T8: a yaw (clockwise, Mz < 0) with little translation.
    assert!(yaw.base_yaw_rad < -0.3, "{yaw:?}");
    assert!(yaw.peak_wrench[2] < -10.0 && yaw.peak_wrench[0].abs() < 2.0, "{yaw:?}");
    assert!(
        yaw.base_shift_m[0].abs().max(yaw.base_shift_m[1].abs()) < 0.2,
        "{yaw:?}"
    );
    assert!(yaw.ee_max_deviation_m < 0.05, "{yaw:?}");
}

#[test]
fn follow_me_demo_cases_behave_as_in_the_paper() {
    let run = follow_me_demo(&Gains::default());
    let [pull, side, same, opposite] = &run.cases[..] else {
        panic!("four cases")
    };
    // i) Pulling the end effector leads the base along.
    assert!(pull.base_shift_m[0] > 0.1, "{pull:?}");
    // ii) A push at the left taxels moves the base right (−y).
    assert!(side.base_shift_m[1] < -0.2, "{side:?}");
    // iii) Arm and base pushed the same way: the base moves further than
    // the arm push alone would take it, in that direction.
    assert!(same.base_shift_m[1] > 0.3, "{same:?}");
    // iv) Equal and opposite at arm and base: the base stays, up to the
    // difference between the arm's push as the follow-me controller
    // estimates it and the cover's reading. With Table I's fitted line the
    // cover reads T6's 20 N as 20 N (the line through zero and 100 N read
    // it as 22 N, and that 10 % excess cancelled the arm's estimate by
    // chance); the base then drifts with the arm by 5.5 cm in 5 s, 11 % of
    // what the arm's push alone does (case i's 15 N scaled to 20 N).
    let alone = pull.base_shift_m[0] * 20.0 / 15.0;
    assert!(
        opposite.base_shift_m[0] > 0.0 && opposite.base_shift_m[0] < 0.15 * alone,
        "{opposite:?}, the arm alone {alone} m"
    );
    assert!(opposite.base_shift_m[1].abs() < 0.05, "{opposite:?}");
    assert!(opposite.base_yaw_rad.abs() < 0.05, "{opposite:?}");
}

// The collision (Section IV-C) is checked in tests/collision.rs.
