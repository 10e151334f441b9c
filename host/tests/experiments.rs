//! The paper's demo experiments in simulation, against what its figures
//! show: each case's direction and its magnitude within a factor of
//! [`FACTOR`] of the paper's (Figs. 5–6, read as docs/experiments.md says).
//! The collision is host/tests/collision.rs's.
use mocas_host::control::whole_body::{Gains, LawKind};
use mocas_host::sim::experiments::{demo_gains, follow_me_demo, impedance_demo, run_pushes, CaseFigures, Push};

/// Ours within this factor of the paper's, either way: the figures are read
/// off plots to a few millimetres and centiradians, and one demo's gains
/// serve all its cases.
const FACTOR: f64 = 1.5;

fn within(ours: f64, paper: f64) -> bool {
    ours.signum() == paper.signum() && ours.abs() <= paper.abs() * FACTOR && ours.abs() >= paper.abs() / FACTOR
}

fn paper(c: &CaseFigures) -> ([f64; 2], f64) {
    let p = c.paper.as_ref().expect("the paper's figures");
    (p.base_shift_m, p.base_yaw_rad)
}

#[test]
fn impedance_demo_cases_match_fig_5() {
    let run = impedance_demo(&demo_gains(&Gains::default(), LawKind::Impedance));
    let [ee, side, front, yaw_minus, yaw_plus] = &run.cases[..] else {
        panic!("five cases")
    };
    // i) A push at the end effector: the arm complies and the base moves
    // with the push (Fig. 5, 2-4 s: +28 N, base +4.7 cm in x).
    let ([px, _], _) = paper(ee);
    assert!(ee.ee_shift_m[0] > 0.03, "{ee:?}");
    assert!(within(ee.base_shift_m[0], px), "{ee:?}");
    assert!(
        ee.base_shift_m[1].abs() < 0.01 && ee.base_yaw_rad.abs() < 0.01,
        "{ee:?}"
    );
    // ii) T1: the base translates away (−y) and turns (+), the end
    // effector stays.
    let ([px, py], pyaw) = paper(side);
    assert!(within(side.base_shift_m[1], py), "{side:?}");
    assert!(within(side.base_yaw_rad, pyaw), "{side:?}");
    assert!(within(side.base_shift_m[0], px), "{side:?}");
    assert!(side.ee_max_deviation_m < 0.02, "{side:?}");
    // iii) T6: a pure −x translation, the end effector stays.
    let ([px, _], _) = paper(front);
    assert!(within(front.base_shift_m[0], px), "{front:?}");
    assert!(
        front.base_shift_m[1].abs() < 0.02 && front.base_yaw_rad.abs() < 0.02,
        "{front:?}"
    );
    // The end effector dips on the release: below 40 N the light-contact
    // yield (`contact_yield_n`, docs/controllers.md) lets the base keep
    // giving way while the push eases, so the arm reaches after it, then
    // the posture task brings the base back once the hand is off. 4.3 cm
    // with it, 1.9 cm without (checked below); Fig. 5 shows no visible dip.
    assert!(front.ee_max_deviation_m < 0.05, "{front:?}");
    let without_yield = Gains {
        contact_yield_n: [0.0, 0.0],
        ..demo_gains(&Gains::default(), LawKind::Impedance)
    };
    let plain = impedance_demo(&without_yield);
    assert!(plain.cases[2].ee_max_deviation_m < 0.02, "{:?}", plain.cases[2]);
    // iv) T4 + T8: a clockwise yaw (Mz < 0); v) T1 + T11: anticlockwise,
    // the base drifting to −y as in Fig. 5 at 35-40 s.
    for c in [yaw_minus, yaw_plus] {
        let (_, pyaw) = paper(c);
        assert!(within(c.base_yaw_rad, pyaw), "{c:?}");
        assert!(
            c.peak_wrench[2].signum() == pyaw.signum() && c.peak_wrench[2].abs() > 15.0,
            "{c:?}"
        );
        assert!(c.ee_max_deviation_m < 0.03, "{c:?}");
    }
    let ([_, py], _) = paper(yaw_plus);
    assert!(within(yaw_plus.base_shift_m[1], py), "{yaw_plus:?}");
    // Each push as the paper's: peak forces of 40-45 N on the taxels,
    // 2.7-4 s long.
    assert!((side.peak_wrench[1] + 44.0).abs() < 5.0, "{side:?}");
    assert!((front.peak_wrench[0] + 41.0).abs() < 5.0, "{front:?}");
}

/// How far T10's push of case iv moves the follow-me base without the hand
/// on the end effector.
fn t10_alone() -> f64 {
    let run = run_pushes(
        &demo_gains(&Gains::default(), LawKind::FollowMe),
        LawKind::FollowMe,
        &[Push {
            name: "T10 alone",
            duration_s: 0.8,
            ee: [0.0; 3],
            taxels: &[(10, 17.0)],
            hand_n_per_m: None,
            paper: None,
        }],
    );
    run.cases[0].base_shift_m[1]
}

#[test]
fn follow_me_demo_cases_match_fig_6() {
    let run = follow_me_demo(&demo_gains(&Gains::default(), LawKind::FollowMe));
    let [pull, side, same, opposite] = &run.cases[..] else {
        panic!("four cases")
    };
    // i) Pulling the end effector leads the base along (Fig. 6, 0-2.5 s).
    let ([px, _], _) = paper(pull);
    assert!(within(pull.base_shift_m[0], px), "{pull:?}");
    // ii) T1 (48 N for 1.4 s): the base moves right (−y) and turns.
    let ([_, py], pyaw) = paper(side);
    assert!(within(side.base_shift_m[1], py), "{side:?}");
    assert!(within(side.base_yaw_rad, pyaw), "{side:?}");
    // iii) Arm and base pushed the same way (+y): the base moves that way.
    let ([_, py], _) = paper(same);
    assert!(within(same.base_shift_m[1], py), "{same:?}");
    // iv) T10 pushes the base while a hand holds the end effector: the
    // force at the end effector is the hand's reaction (not a scripted
    // copy of the push), opposite to T10's, and the base moves less than
    // T10's push alone moves it. Fig. 6 at 33 s shows no visible motion
    // (under 1 cm); ours is 3.5 cm, 59 % of the push alone: the hand can
    // only push back as hard as the arm's 200 N/m Cartesian stiffness lets
    // the base drag the end effector (about 5 N), as in Fig. 6 (0-5 N at
    // the end effector then). Not yet the paper's stillness.
    let alone = t10_alone();
    assert!(alone > 0.05, "T10 alone moves the base {alone} m");
    assert!(opposite.peak_ee_force_n[1] < -1.0, "{opposite:?}");
    assert!(
        opposite.base_shift_m[1].abs() < 0.05 && opposite.base_shift_m[1].abs() < 0.7 * alone,
        "{opposite:?}, T10 alone {alone} m"
    );
    assert!(opposite.base_yaw_rad.abs() < 0.1, "{opposite:?}");
}

// The collision (Section IV-C) is checked in tests/collision.rs.
