//! The robot model and one whole-body controller step, for comparison with
//! Pinocchio (published: about 0.65 µs CRBA, 0.64 µs RNEA, 1.0 µs Jacobian
//! for a 6–7 DoF arm on an Apple M2; tests/fixtures/gen_panda_fixtures.py
//! prints its timings on this machine).

use criterion::{criterion_group, criterion_main, Criterion};
use mocas_host::control::whole_body::{CartesianImpedance, FollowMe, Gains, Target};
use mocas_host::model::dynamics::ArmDynamics;
use mocas_host::model::kinematics::Kinematics;
use mocas_host::model::panda::Q_READY;
use mocas_host::model::whole_body::{BodyState, Mount, WholeBody};
use mocas_host::model::ArmVector;
use nalgebra::Vector3;
use std::hint::black_box;

fn state() -> BodyState {
    BodyState {
        base: Vector3::new(0.1, -0.2, 0.3),
        base_velocity: Vector3::new(0.05, 0.0, 0.1),
        arm: ArmVector::from_column_slice(&Q_READY),
        arm_velocity: ArmVector::from_column_slice(&[0.1, -0.2, 0.1, 0.3, -0.1, 0.2, 0.1]),
    }
}

fn model(c: &mut Criterion) {
    let d = ArmDynamics::default();
    let s = state();
    let qdd = ArmVector::from_element(0.2);
    c.bench_function("panda_crba", |b| b.iter(|| d.mass_matrix(black_box(&s.arm))));
    c.bench_function("panda_rnea", |b| {
        b.iter(|| d.rnea(black_box(&s.arm), &s.arm_velocity, &qdd))
    });
    c.bench_function("panda_jacobian", |b| {
        b.iter(|| Kinematics::new(black_box(&s.arm)).jacobian())
    });
    let wb = WholeBody::new(Mount::default(), Vector3::new(20.0, 20.0, 5.0));
    c.bench_function("whole_body_terms_10dof", |b| b.iter(|| wb.terms(black_box(&s))));

    let gains = Gains::default();
    let taxel = Vector3::new(-20.0, 5.0, 1.0);
    let mut imp = CartesianImpedance::new(gains.clone(), Target::at(&wb.tcp(&s)), s.arm);
    c.bench_function("impedance_step_with_model_10dof", |b| {
        b.iter(|| {
            let terms = wb.terms(black_box(&s));
            imp.step(&s, &terms, &taxel, 0.001)
        })
    });
    let mut fm = FollowMe::new(gains, Target::at(&Kinematics::new(&s.arm).tcp), s.arm);
    let tau_ext = ArmVector::from_element(0.5);
    c.bench_function("follow_me_step_with_model_10dof", |b| {
        b.iter(|| {
            let terms = wb.terms(black_box(&s));
            fm.step(&s, &terms, &taxel, &tau_ext, (0.2, 0.0, 0.0), 0.001)
        })
    });
}

criterion_group!(benches, model);
criterion_main!(benches);
