//! The base wrench of the default MOCA-S layout, checked by hand.
use mocas_tactile::geometry::{Layout, WrenchMap};
use mocas_tactile::tactile::TAXELS;

fn push(taxels: &[(usize, f64)]) -> mocas_tactile::tactile::Wrench {
    let map = WrenchMap::new(&Layout::default());
    let mut f = [0.0; TAXELS];
    for &(t, n) in taxels {
        f[t - 1] = n;
    }
    map.wrench(&f)
}

const EPS: f64 = 1e-12;

#[test]
fn push_on_t6_is_a_pure_backward_force() {
    let w = push(&[(6, 40.0)]);
    assert!((w.fx + 40.0).abs() < EPS, "{w:?}");
    assert!(w.fy.abs() < EPS && w.mz.abs() < EPS, "{w:?}");
}

#[test]
fn t4_and_t8_together_are_a_pure_yaw_torque() {
    // T4 at (0.27, 0.29) pushed toward −y, T8 at (−0.27, −0.29) toward +y:
    // Mz = Σ x·Fy − y·Fx = 0.27·(−30) + (−0.27)·30 = −16.2 N·m.
    let w = push(&[(4, 30.0), (8, 30.0)]);
    assert!(w.fx.abs() < EPS && w.fy.abs() < EPS, "{w:?}");
    assert!((w.mz + 16.2).abs() < 1e-9, "{w:?}");
    // The other diagonal turns the other way.
    let w = push(&[(1, 30.0), (11, 30.0)]);
    assert!(w.fx.abs() < EPS && w.fy.abs() < EPS, "{w:?}");
    assert!((w.mz - 16.2).abs() < 1e-9, "{w:?}");
}

#[test]
fn side_push_translates_and_turns() {
    // T1 at (−0.27, 0.29), 20 N toward −y: Fy = −20, Mz = −0.27·−20 = 5.4.
    let w = push(&[(1, 20.0)]);
    assert!(w.fx.abs() < EPS);
    assert!((w.fy + 20.0).abs() < EPS);
    assert!((w.mz - 5.4).abs() < 1e-9, "{w:?}");
    // T5 at (0.36, 0.19) toward −x: Mz = −y·Fx = −0.19·−10 = 1.9.
    let w = push(&[(5, 10.0)]);
    assert!((w.fx + 10.0).abs() < EPS && w.fy.abs() < EPS);
    assert!((w.mz - 1.9).abs() < 1e-9, "{w:?}");
}

#[test]
fn default_layout_is_the_moca_s_cover() {
    let l = Layout::default();
    assert_eq!(l.taxel.len(), 11);
    let names: Vec<_> = l.taxel.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        ["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8", "T9", "T10", "T11"]
    );
    // T6 on the x axis, T4 front-left, T8 rear-right.
    assert_eq!((l.taxel[5].x_m, l.taxel[5].y_m), (0.36, 0.0));
    assert!(l.taxel[3].x_m > 0.0 && l.taxel[3].y_m > 0.0);
    assert!(l.taxel[7].x_m < 0.0 && l.taxel[7].y_m < 0.0);
}
