//! The weighted dynamically consistent solution's identities on random
//! states, and the controllers' basic behaviour.
use mocas_host::control::whole_body::{
    ee_wrench_from_joint_torques, ee_wrench_on_base, weighted_solution, SINGULAR_THRESHOLD,
};
use mocas_host::model::arm::ArmModel;
use mocas_host::model::whole_body::{BodyState, BodyVector, Mount, WholeBody};
use mocas_host::model::{ArmVector, DOF};
use nalgebra::{Vector3, Vector6};
use proptest::prelude::*;

fn state() -> impl Strategy<Value = BodyState> {
    (
        prop::array::uniform7(0.05..0.95f64),
        prop::array::uniform3(-2.0..2.0f64),
        prop::array::uniform7(-1.0..1.0f64),
    )
        .prop_map(|(u, b, v)| BodyState {
            base: Vector3::new(b[0], b[1], b[2]),
            base_velocity: Vector3::zeros(),
            arm: {
                let panda = ArmModel::shipped_panda();
                let (lo, hi) = (panda.q_min(), panda.q_max());
                ArmVector::from_fn(|i, _| lo[i] + u[i] * (hi[i] - lo[i]))
            },
            arm_velocity: ArmVector::from_column_slice(&v),
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn task_force_is_realised_and_null_space_is_invisible(
        s in state(),
        f in prop::array::uniform6(-50.0..50.0f64),
        t0 in prop::array::uniform10(-20.0..20.0f64),
        eta_b in 0.2..5.0f64,
        eta_a in 0.2..5.0f64,
    ) {
        let model = WholeBody::new(Mount::default(), Vector3::new(20.0, 20.0, 5.0));
        let terms = model.terms(&s);
        // Exact where the damped inverse does not damp (docs/controllers.md).
        let lambda_inv = terms.jacobian * terms.mass_inv * terms.jacobian.transpose();
        prop_assume!(lambda_inv.symmetric_eigen().eigenvalues.min() > 2.0 * SINGULAR_THRESHOLD);
        let force = Vector6::from_column_slice(&f);
        let tau0 = BodyVector::from_column_slice(&t0);
        let sol = weighted_solution(&terms.mass_inv, &terms.jacobian, eta_b, eta_a, &force, &tau0).unwrap();
        // J̄ᵀ τ_c = F.
        let realised = sol.jbar_t * sol.tau_c;
        prop_assert!((realised - force).abs().max() < 1e-6 * (1.0 + force.abs().max()), "{realised} vs {force}");
        // J̄ᵀ N τ₀ = 0 for any τ₀.
        let leak = sol.jbar_t * sol.nullspace * tau0;
        prop_assert!(leak.abs().max() < 1e-6 * (1.0 + tau0.abs().max()), "{leak}");
        prop_assert_eq!(sol.tau_c.len(), DOF);
    }

    #[test]
    fn ee_wrench_estimate_inverts_the_jacobian_transpose(s in state(), f in prop::array::uniform6(-30.0..30.0f64)) {
        let model = WholeBody::new(Mount::default(), Vector3::new(20.0, 20.0, 5.0));
        let terms = model.terms(&s);
        // Away from singular arm poses, where no estimate can be exact.
        let sigma = terms.arm_jacobian.svd(false, false).singular_values;
        prop_assume!(sigma.min() > 0.05);
        let w = Vector6::from_column_slice(&f);
        let tau_ext = terms.arm_jacobian.transpose() * w;
        let est = ee_wrench_from_joint_torques(&terms.arm_jacobian, &tau_ext);
        prop_assert!((est - w).abs().max() < 1e-3 * (1.0 + w.abs().max()), "{est} vs {w}");
    }
}

#[test]
fn ee_wrench_maps_to_the_base_by_the_mount() {
    // A 10 N pull along x at a TCP 0.5 m ahead of the arm base, arm base
    // 0.2 m ahead of the base centre: pure Fx, no moment.
    let w = ee_wrench_on_base(
        &Vector6::new(10.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        &Vector3::new(0.5, 0.0, 0.4),
        0.0,
        (0.2, 0.0),
    );
    assert!((w - Vector3::new(10.0, 0.0, 0.0)).abs().max() < 1e-12, "{w}");
    // Sideways 10 N at the same point: Fy and Mz = 0.7 m × 10 N.
    let w = ee_wrench_on_base(
        &Vector6::new(0.0, 10.0, 0.0, 0.0, 0.0, 0.0),
        &Vector3::new(0.5, 0.0, 0.4),
        0.0,
        (0.2, 0.0),
    );
    assert!((w - Vector3::new(0.0, 10.0, 7.0)).abs().max() < 1e-12, "{w}");
}

#[test]
fn a_light_contact_takes_out_only_the_push_into_it() {
    use mocas_host::control::whole_body::without_push_into;
    let mass = [13.0, 13.0, 5.0];
    let band = [10.0, 40.0];
    // Touched on the left side at the centre: the cover pushes −y.
    let cover = Vector3::new(0.0, -5.0, 0.0);
    // A pull into the contact (+y) with a part along it (+x) and a turn.
    let tau = Vector3::new(3.0, 8.0, 0.5);
    let out = without_push_into(&tau, &cover, &mass, band);
    assert!(out.y.abs() < 1e-12, "{out:?}");
    assert!((out.x - 3.0).abs() < 1e-12 && (out.z - 0.5).abs() < 1e-12, "{out:?}");
    // Away from the contact: untouched.
    let away = Vector3::new(3.0, -8.0, 0.5);
    assert_eq!(without_push_into(&away, &cover, &mass, band), away);
    // Between the band's ends, in proportion: at 25 N half of it.
    let firm = Vector3::new(0.0, -25.0, 0.0);
    let half = without_push_into(&tau, &firm, &mass, band);
    assert!((half.y - 4.0).abs() < 1e-12, "{half:?}");
    // A firm push (≥ 40 N), no contact, or the band off: untouched.
    assert_eq!(
        without_push_into(&tau, &Vector3::new(0.0, -45.0, 0.0), &mass, band),
        tau
    );
    assert_eq!(without_push_into(&tau, &Vector3::zeros(), &mass, band), tau);
    assert_eq!(without_push_into(&tau, &cover, &mass, [0.0, 0.0]), tau);
    // An off-centre touch: the touched point stops accelerating into it.
    let off_centre = Vector3::new(0.0, -5.0, 1.35); // 0.27 m behind the centre
    let out = without_push_into(&tau, &off_centre, &mass, band);
    let j = off_centre / 5.0;
    let a = j.x * out.x / mass[0] + j.y * out.y / mass[1] + j.z * out.z / mass[2];
    assert!(a.abs() < 1e-12, "{out:?}: {a}");
    // Pushes on opposite sides nearly cancelling (the demo's T4 + T8, 45
    // and 40 N): a moment no single contact on the outline can make, so
    // judged as a firm push and left alone.
    let couple = Vector3::new(0.0, -7.2, -23.7);
    let spin = Vector3::new(0.0, 0.0, 2.0);
    assert_eq!(without_push_into(&spin, &couple, &mass, band), spin);
    // The yield fades in over the first newtons of |F|: half at 1.25 N.
    let faint = Vector3::new(0.0, -1.25, 0.0);
    let out = without_push_into(&tau, &faint, &mass, band);
    assert!((out.y - 4.0).abs() < 1e-12, "{out:?}");
    // Bad input: untouched, never NaN.
    let nan = Vector3::new(f64::NAN, -5.0, 0.0);
    assert_eq!(without_push_into(&tau, &nan, &mass, band), tau);
    assert_eq!(without_push_into(&tau, &cover, &[0.0, 13.0, 5.0], band), tau);
}

#[test]
fn the_yield_leaves_the_covers_own_push_alone() {
    use mocas_host::control::whole_body::{CartesianImpedance, Gains, Target};
    // At rest on its target and posture, the only base torque is the
    // cover's (through the null space): the yield, which strips only the
    // other tasks' push into the contact, must change nothing.
    let model = WholeBody::new(Mount::default(), Vector3::new(13.0, 13.0, 5.0));
    let state = BodyState::ready();
    let terms = model.terms(&state);
    let cover = Vector3::new(0.0, -6.0, 1.6);
    let command = |gains: Gains| {
        let mut c = CartesianImpedance::new(gains, Target::at(&terms.tcp), state.arm);
        c.step(&state, &terms, &cover, 0.001).base_velocity
    };
    let with = command(Gains::default());
    let without = command(Gains {
        contact_yield_n: [0.0, 0.0],
        ..Gains::default()
    });
    assert!(with.norm() > 0.0, "the cover moves the base");
    assert!((with - without).norm() < 1e-12, "{with:?} vs {without:?}");
    // A target beyond the contact (+y, where the cover pushes −y) pulls the
    // base into it without the yield; with it, the base does not start
    // towards the contact.
    let mut far = Target::at(&terms.tcp);
    far.position.y += 0.05;
    let pulled = |gains: Gains| {
        let mut c = CartesianImpedance::new(gains, far, state.arm);
        c.step(&state, &terms, &cover, 0.001).base_velocity
    };
    let free = pulled(Gains {
        contact_yield_n: [0.0, 0.0],
        ..Gains::default()
    });
    let yielded = pulled(Gains::default());
    assert!(yielded.y < free.y, "{yielded:?} vs {free:?}");
}
