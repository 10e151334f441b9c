//! The robot model (at the ready pose and cycling over the 64 random joint
//! states of benches/pinocchio/configs.txt) and one whole-body controller
//! step. The side-by-side comparison with Pinocchio's C++ is
//! benches/pinocchio/compare.py (docs/performance.md).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use mocas_host::control::whole_body::{CartesianImpedance, FollowMe, Gains, Target};
use mocas_host::model::arm::ArmModel;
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

/// The random states of configs.txt: (q, v, a) from each line after the
/// ready pose.
fn random_states() -> Vec<[ArmVector; 3]> {
    include_str!("pinocchio/configs.txt")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .skip(1)
        .map(|l| {
            let x: Vec<f64> = l
                .split_whitespace()
                .map(|t| t.parse().expect("configs.txt: a number"))
                .collect();
            assert_eq!(x.len(), 21, "configs.txt: 21 numbers a line");
            [0, 7, 14].map(|k| ArmVector::from_column_slice(&x[k..k + 7]))
        })
        .collect()
}

fn model(c: &mut Criterion) {
    let d = ArmModel::panda();
    let s = state();
    let qdd = ArmVector::from_element(0.2);
    c.bench_function("panda_crba", |b| b.iter(|| d.mass_matrix(black_box(&s.arm))));
    c.bench_function("panda_rnea", |b| {
        b.iter(|| d.rnea(black_box(&s.arm), &s.arm_velocity, &qdd))
    });
    c.bench_function("panda_jacobian", |b| {
        b.iter(|| Kinematics::new(&d, black_box(&s.arm)).jacobian())
    });
    let random = random_states();
    let mut k = 0;
    let mut next = move || {
        k = (k + 1) % random.len();
        random[k]
    };
    c.bench_function("panda_crba_random", |b| {
        b.iter_batched(&mut next, |[q, _, _]| d.mass_matrix(&q), BatchSize::SmallInput)
    });
    c.bench_function("panda_rnea_random", |b| {
        b.iter_batched(&mut next, |[q, v, a]| d.rnea(&q, &v, &a), BatchSize::SmallInput)
    });
    c.bench_function("panda_jacobian_random", |b| {
        b.iter_batched(
            &mut next,
            |[q, _, _]| Kinematics::new(&d, &q).jacobian(),
            BatchSize::SmallInput,
        )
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
    let mut fm = FollowMe::new(gains, Target::at(&Kinematics::new(&d, &s.arm).tcp), s.arm);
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
