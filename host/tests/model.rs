//! The Panda model against Pinocchio's values (fixtures from
//! tests/fixtures/gen_panda_fixtures.py) and against itself.
use mocas_host::model::dynamics::ArmDynamics;
use mocas_host::model::kinematics::Kinematics;
use mocas_host::model::panda::{inertials, Q_MAX, Q_MIN};
use mocas_host::model::{ArmVector, ARM_DOF};
use proptest::prelude::*;
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    q: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    mass_matrix: Vec<Vec<f64>>,
    gravity: Vec<f64>,
    rnea: Vec<f64>,
    jacobian: Vec<Vec<f64>>,
    tcp_position: Vec<f64>,
    tcp_rotation: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Fixtures {
    cases: Vec<Case>,
}

fn fixtures() -> Fixtures {
    serde_json::from_str(include_str!("fixtures/panda_pinocchio.json")).unwrap()
}

fn v7(x: &[f64]) -> ArmVector {
    ArmVector::from_column_slice(x)
}

#[test]
fn matches_pinocchio() {
    let dynamics = ArmDynamics::default();
    let f = fixtures();
    assert!(f.cases.len() >= 8);
    for (n, c) in f.cases.iter().enumerate() {
        let (q, v, a) = (v7(&c.q), v7(&c.v), v7(&c.a));
        let k = Kinematics::new(&q);
        for i in 0..3 {
            assert!(
                (k.tcp.origin[i] - c.tcp_position[i]).abs() < 1e-9,
                "case {n}: tcp {:?}",
                k.tcp.origin
            );
            for j in 0..3 {
                assert!(
                    (k.tcp.rotation[(i, j)] - c.tcp_rotation[i][j]).abs() < 1e-9,
                    "case {n}: rotation"
                );
            }
        }
        let j = k.jacobian();
        for r in 0..6 {
            for col in 0..ARM_DOF {
                assert!(
                    (j[(r, col)] - c.jacobian[r][col]).abs() < 1e-9,
                    "case {n}: J[{r},{col}]"
                );
            }
        }
        let m = dynamics.mass_matrix(&q);
        for r in 0..ARM_DOF {
            for col in 0..ARM_DOF {
                assert!(
                    (m[(r, col)] - c.mass_matrix[r][col]).abs() < 1e-8,
                    "case {n}: M[{r},{col}] {} vs {}",
                    m[(r, col)],
                    c.mass_matrix[r][col]
                );
            }
        }
        let g = dynamics.gravity(&q);
        let tau = dynamics.rnea(&q, &v, &a);
        for i in 0..ARM_DOF {
            assert!(
                (g[i] - c.gravity[i]).abs() < 1e-8,
                "case {n}: g[{i}] {} vs {}",
                g[i],
                c.gravity[i]
            );
            assert!(
                (tau[i] - c.rnea[i]).abs() < 1e-8,
                "case {n}: rnea[{i}] {} vs {}",
                tau[i],
                c.rnea[i]
            );
        }
    }
}

#[test]
fn link_inertias_are_physically_valid() {
    let mut total = 0.0;
    for (i, l) in inertials().iter().enumerate() {
        assert!(l.mass > 0.0, "link {}", i + 1);
        total += l.mass;
        let eig = l.inertia.symmetric_eigen().eigenvalues;
        assert!(
            eig.iter().all(|&e| e > 0.0),
            "link {}: inertia not positive definite {eig:?}",
            i + 1
        );
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        // Triangle inequalities of principal moments.
        assert!(a + b >= c && b + c >= a && a + c >= b, "link {}: {eig:?}", i + 1);
    }
    // 17.45 kg with link 0 (0.63 kg), which does not move.
    assert!((total + 0.629769 - 17.45).abs() < 0.01, "{total}");
}

fn arm_config() -> impl Strategy<Value = ArmVector> {
    prop::array::uniform7(0.0..1.0f64).prop_map(|u| ArmVector::from_fn(|i, _| Q_MIN[i] + u[i] * (Q_MAX[i] - Q_MIN[i])))
}

fn arm_vector(scale: f64) -> impl Strategy<Value = ArmVector> {
    prop::array::uniform7(-scale..scale).prop_map(|v| ArmVector::from_column_slice(&v))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(q in arm_config()) {
        let m = ArmDynamics::default().mass_matrix(&q);
        prop_assert!((m - m.transpose()).abs().max() < 1e-12);
        prop_assert!(m.symmetric_eigen().eigenvalues.iter().all(|&e| e > 0.0));
    }

    #[test]
    fn rnea_equals_crba_plus_bias(q in arm_config(), v in arm_vector(2.0), a in arm_vector(5.0)) {
        let d = ArmDynamics::default();
        let tau = d.rnea(&q, &v, &a);
        let rebuilt = d.mass_matrix(&q) * a + d.coriolis(&q, &v) + d.gravity(&q);
        prop_assert!((tau - rebuilt).abs().max() < 1e-9, "{tau} vs {rebuilt}");
    }

    #[test]
    fn jacobian_is_the_derivative_of_the_tcp(q in arm_config(), v in arm_vector(1.0)) {
        let h = 1e-7;
        let p0 = Kinematics::new(&q).tcp.origin;
        let p1 = Kinematics::new(&(q + v * h)).tcp.origin;
        let numeric = (p1 - p0) / h;
        let analytic = Kinematics::new(&q).jacobian().fixed_rows::<3>(0) * v;
        prop_assert!((numeric - analytic).abs().max() < 1e-5);
    }
}

#[test]
fn a_passive_arm_conserves_energy() {
    // No torque, no friction: kinetic + potential energy stays put under
    // a fine RK4 integration for 1 s.
    let d = ArmDynamics::default();
    let mut q = ArmVector::from_column_slice(&mocas_host::model::panda::Q_READY);
    let mut v = ArmVector::from_column_slice(&[0.3, -0.2, 0.4, 0.1, -0.5, 0.2, 0.6]);
    let energy = |q: &ArmVector, v: &ArmVector| d.kinetic_energy(q, v) + d.potential_energy(q);
    let e0 = energy(&q, &v);
    let dt = 2.5e-4;
    let zero = ArmVector::zeros();
    let mut worst: f64 = 0.0;
    for _ in 0..4000 {
        let f = |q: &ArmVector, v: &ArmVector| (*v, d.forward(q, v, &zero));
        let (k1q, k1v) = f(&q, &v);
        let (k2q, k2v) = f(&(q + k1q * (dt / 2.0)), &(v + k1v * (dt / 2.0)));
        let (k3q, k3v) = f(&(q + k2q * (dt / 2.0)), &(v + k2v * (dt / 2.0)));
        let (k4q, k4v) = f(&(q + k3q * dt), &(v + k3v * dt));
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
        v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        worst = worst.max((energy(&q, &v) - e0).abs());
    }
    assert!(
        worst < 1e-4 * e0.abs().max(1.0),
        "energy drifted by {worst} J of {e0} J"
    );
}

#[test]
fn whole_body_terms_equal_the_separate_passes() {
    // terms() computes the joint frames once for all passes; the results
    // must be those of the passes run on their own.
    use mocas_host::model::whole_body::{BodyState, Mount, WholeBody};
    let wb = WholeBody::new(Mount::default(), nalgebra::Vector3::new(20.0, 20.0, 5.0));
    for c in &fixtures().cases {
        let mut s = BodyState::ready();
        s.arm = v7(&c.q);
        s.arm_velocity = v7(&c.v);
        let t = wb.terms(&s);
        let d = &wb.arm;
        let m = d.mass_matrix(&s.arm);
        assert_eq!(t.mass.fixed_view::<ARM_DOF, ARM_DOF>(3, 3).into_owned(), m);
        assert_eq!(t.gravity, d.gravity(&s.arm));
        assert_eq!(t.coriolis, d.coriolis(&s.arm, &s.arm_velocity));
        assert_eq!(t.arm_jacobian, Kinematics::new(&s.arm).jacobian());
    }
}
