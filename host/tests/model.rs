//! The arm models read from the shipped descriptions, against Pinocchio
//! loading the same files (fixtures from tests/fixtures/gen_arm_fixtures.py),
//! against themselves, and on broken descriptions.
use mocas_host::model::arm::{ArmModel, EndEffector, FR3_URDF, PANDA_URDF};
use mocas_host::model::kinematics::Kinematics;
use mocas_host::model::urdf::UrdfError;
use mocas_host::model::{ArmVector, ARM_DOF};
use proptest::prelude::*;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct FramePose {
    position: Vec<f64>,
    rotation: Vec<Vec<f64>>,
}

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
    joints: Vec<FramePose>,
}

#[derive(Deserialize)]
struct Reference {
    fnv1a64: String,
    tip: String,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Fixtures {
    models: BTreeMap<String, Reference>,
}

fn fixtures() -> Fixtures {
    serde_json::from_str(include_str!("fixtures/arm_pinocchio.json")).unwrap()
}

fn fnv1a64(data: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn v7(x: &[f64]) -> ArmVector {
    ArmVector::from_column_slice(x)
}

/// The largest error of each algorithm over all cases.
#[derive(Debug, Default)]
struct Worst {
    crba: f64,
    rnea: f64,
    gravity: f64,
    jacobian: f64,
    kinematics: f64,
}

fn compare(model: &ArmModel, reference: &Reference) -> Worst {
    let mut w = Worst::default();
    let up = |slot: &mut f64, got: f64, want: f64| *slot = slot.max((got - want).abs());
    for c in &reference.cases {
        let (q, v, a) = (v7(&c.q), v7(&c.v), v7(&c.a));
        let k = Kinematics::new(model, &q);
        for i in 0..3 {
            up(&mut w.kinematics, k.tcp.origin[i], c.tcp_position[i]);
            for j in 0..3 {
                up(&mut w.kinematics, k.tcp.rotation[(i, j)], c.tcp_rotation[i][j]);
            }
        }
        for (link, want) in k.links.iter().zip(&c.joints) {
            for i in 0..3 {
                up(&mut w.kinematics, link.origin[i], want.position[i]);
                for j in 0..3 {
                    up(&mut w.kinematics, link.rotation[(i, j)], want.rotation[i][j]);
                }
            }
        }
        let jac = k.jacobian();
        let m = model.mass_matrix(&q);
        for r in 0..ARM_DOF {
            for col in 0..ARM_DOF {
                up(&mut w.crba, m[(r, col)], c.mass_matrix[r][col]);
            }
        }
        for r in 0..6 {
            for col in 0..ARM_DOF {
                up(&mut w.jacobian, jac[(r, col)], c.jacobian[r][col]);
            }
        }
        let g = model.gravity(&q);
        let tau = model.rnea(&q, &v, &a);
        for i in 0..ARM_DOF {
            up(&mut w.gravity, g[i], c.gravity[i]);
            up(&mut w.rnea, tau[i], c.rnea[i]);
        }
    }
    w
}

fn assert_agrees(name: &str, model: &ArmModel, reference: &Reference) {
    assert!(reference.cases.len() >= 26, "{name}: {} cases", reference.cases.len());
    let w = compare(model, reference);
    println!("{name}: largest difference from Pinocchio {w:?}");
    for (what, e) in [
        ("CRBA", w.crba),
        ("RNEA", w.rnea),
        ("gravity", w.gravity),
        ("frame Jacobian", w.jacobian),
        ("forward kinematics", w.kinematics),
    ] {
        assert!(e < 1e-9, "{name}: {what} differs from Pinocchio by {e:e}");
    }
}

#[test]
fn the_fixtures_were_made_from_the_shipped_files() {
    let f = fixtures();
    assert_eq!(f.models["panda"].fnv1a64, fnv1a64(PANDA_URDF.as_bytes()));
    assert_eq!(f.models["fr3"].fnv1a64, fnv1a64(FR3_URDF.as_bytes()));
    assert_eq!(f.models["fr3_flange"].fnv1a64, fnv1a64(FR3_URDF.as_bytes()));
}

#[test]
fn the_panda_with_its_hand_from_the_file_matches_pinocchio() {
    let f = fixtures();
    let r = &f.models["panda"];
    let model = ArmModel::from_urdf_str(PANDA_URDF, "panda.urdf", None, &r.tip, EndEffector::none()).unwrap();
    assert_agrees("panda (hand from the file)", &model, r);
}

#[test]
fn the_default_panda_matches_pinocchio() {
    // To the flange, with the configured Franka Hand: the same bodies as
    // the file's hand, so the same values.
    assert_agrees("panda (default)", &ArmModel::panda(), &fixtures().models["panda"]);
}

#[test]
fn the_default_fr3_matches_pinocchio() {
    assert_agrees(
        "fr3 (default, with the hand)",
        &ArmModel::fr3(),
        &fixtures().models["fr3"],
    );
}

#[test]
fn the_bare_fr3_matches_pinocchio() {
    let f = fixtures();
    let r = &f.models["fr3_flange"];
    let model = ArmModel::from_urdf_str(FR3_URDF, "fr3.urdf", None, &r.tip, EndEffector::none()).unwrap();
    assert_agrees("fr3 (to the flange, no tool)", &model, r);
}

#[test]
fn the_two_arms_differ_where_their_descriptions_do() {
    let panda = ArmModel::panda();
    let fr3 = ArmModel::fr3();
    // franka_description's FR3 link 1 is 2.93 kg, franka_ros's Panda 4.97.
    assert!((fr3.inertials()[0].mass - 2.927_465_345_4).abs() < 1e-9);
    assert!((panda.inertials()[0].mass - 4.970_684).abs() < 1e-9);
    assert_eq!(fr3.joint_names()[0], "joint1");
    assert_eq!(panda.joint_names()[6], "panda_joint7");
    assert_eq!(fr3.q_max()[0], 2.7501);
    assert_eq!(panda.q_max()[0], 2.8973);
    assert_eq!(fr3.tau_max(), [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    let q = v7(&mocas_host::model::panda::Q_READY);
    assert!((fr3.gravity(&q) - panda.gravity(&q)).abs().max() > 0.1);
}

#[test]
fn link_inertias_are_physically_valid() {
    for (name, model, total) in [
        ("panda", ArmModel::panda(), 17.45 - 0.629769),
        ("fr3", ArmModel::fr3(), 0.0),
    ] {
        let mut sum = 0.0;
        for (i, l) in model.inertials().iter().enumerate() {
            assert!(l.mass > 0.0, "{name} link {}", i + 1);
            sum += l.mass;
            let eig = l.inertia.symmetric_eigen().eigenvalues;
            assert!(eig.iter().all(|&e| e > 0.0), "{name} link {}: {eig:?}", i + 1);
            let (a, b, c) = (eig[0], eig[1], eig[2]);
            assert!(a + b >= c && b + c >= a && a + c >= b, "{name} link {}: {eig:?}", i + 1);
        }
        // The Panda: 17.45 kg with link 0 (0.63 kg), which does not move.
        if total > 0.0 {
            assert!((sum - total).abs() < 0.01, "{name}: {sum}");
        }
    }
}

#[test]
fn the_end_effector_reaches_the_model() {
    let bare = ArmModel::from_urdf_str(FR3_URDF, "fr3.urdf", None, "link8", EndEffector::none()).unwrap();
    let tool = EndEffector {
        mass_kg: 2.0,
        com_m: [0.0, 0.0, 0.05],
        inertia_kgm2: [0.01, 0.01, 0.005, 0.0, 0.0, 0.0],
        tcp_xyz_m: [0.0, 0.0, 0.2],
        tcp_rpy_rad: [0.0, 0.0, 0.0],
    };
    let loaded = ArmModel::from_urdf_str(FR3_URDF, "fr3.urdf", None, "link8", tool).unwrap();
    let q = v7(&mocas_host::model::panda::Q_READY);
    // Joint 1 turns about the vertical: gravity does nothing to it.
    let extra = loaded.gravity(&q) - bare.gravity(&q);
    assert!(extra[0].abs() < 1e-12);
    assert!(extra.abs().max() > 0.5, "{extra}");
    // The TCP is 0.2 m along the flange's z.
    let kb = Kinematics::new(&bare, &q);
    let kl = Kinematics::new(&loaded, &q);
    let along = kb.tcp.rotation.column(2) * 0.2;
    assert!((kl.tcp.origin - kb.tcp.origin - along).norm() < 1e-12);
}

fn error(text: &str, tip: &str) -> UrdfError {
    ArmModel::from_urdf_str(text, "broken.urdf", None, tip, EndEffector::none()).unwrap_err()
}

fn assert_error(e: &UrdfError, element: &str, message: &str) {
    let shown = e.to_string();
    assert!(shown.starts_with("broken.urdf: "), "{shown}");
    assert!(e.element.contains(element), "element: {shown}");
    assert!(e.message.contains(message), "message: {shown}");
}

#[test]
fn broken_descriptions_are_errors_naming_the_file_and_element() {
    let fr3 = FR3_URDF;
    // Not XML.
    assert_error(
        &error("<robot name=\"x\"><link name=\"a\"></robot>", "a"),
        "document",
        "not well-formed",
    );
    assert_error(&error("", "a"), "document", "not well-formed");
    // No such tip.
    assert_error(
        &error(fr3, "fr3_hand_tcp"),
        "<robot name=\"fr3\">",
        "no <link> named \"fr3_hand_tcp\"",
    );
    // A continuous, a prismatic joint on the chain.
    let continuous = fr3.replacen(
        "name=\"joint3\" type=\"revolute\"",
        "name=\"joint3\" type=\"continuous\"",
        1,
    );
    assert_error(
        &error(&continuous, "link8"),
        "<joint name=\"joint3\">",
        "a continuous joint on the chain",
    );
    let prismatic = fr3.replacen(
        "name=\"joint5\" type=\"revolute\"",
        "name=\"joint5\" type=\"prismatic\"",
        1,
    );
    let e = error(&prismatic, "link8");
    assert_error(&e, "<joint name=\"joint5\">", "a prismatic joint");
    assert!(e.element.starts_with("line 252,"), "{e}");
    // Zero and negative masses, with inertia.
    let zero = fr3.replacen("<mass value=\"2.2449013699\"/>", "<mass value=\"0\"/>", 1);
    assert_error(&error(&zero, "link8"), "<inertial>", "mass is 0 but the inertia is not");
    let negative = fr3.replacen("<mass value=\"2.2449013699\"/>", "<mass value=\"-2.2\"/>", 1);
    assert_error(&error(&negative, "link8"), "<inertial>", "negative");
    // A moving link that carries nothing.
    let massless = fr3.replacen(
        "<mass value=\"0.6271432862\"/>\n      <inertia ixx=\"0.00021092389150104718\" ixy=\"-2.433299114461931e-05\" ixz=\"4.564480393778983e-05\" iyy=\"0.00017718568002411474\" iyz=\"8.744070223226438e-05\" izz=\"5.993190599659971e-05\"/>",
        "<mass value=\"0\"/>\n      <inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/>",
        1,
    );
    assert_ne!(massless, fr3);
    assert_error(
        &error(&massless, "link8"),
        "<link name=\"link7\">",
        "nothing it carries has mass",
    );
    // Numbers that are not.
    let nan = fr3.replacen("xyz=\"0 0 0.333\"", "xyz=\"0 nan 0.333\"", 1);
    assert_error(&error(&nan, "link8"), "<origin>", "not finite");
    let word = fr3.replacen("xyz=\"0 0 0.333\"", "xyz=\"0 zero 0.333\"", 1);
    assert_error(&error(&word, "link8"), "<origin>", "not a number");
    let short = fr3.replacen("xyz=\"0 0 0.333\"", "xyz=\"0 0\"", 1);
    assert_error(&error(&short, "link8"), "<origin>", "3 numbers");
    // Limits.
    let no_limit = fr3.replacen(
        "<limit effort=\"87.0\" lower=\"-2.750100\" upper=\"2.75010\" velocity=\"2.62\"/>",
        "",
        1,
    );
    assert_error(&error(&no_limit, "link8"), "<joint name=\"joint1\">", "needs a <limit>");
    let inverted = fr3.replacen(
        "lower=\"-2.750100\" upper=\"2.75010\"",
        "lower=\"2.75\" upper=\"-2.75\"",
        1,
    );
    assert_error(&error(&inverted, "link8"), "<limit>", "not below upper");
    // A tip above the arm: too few joints.
    assert_error(&error(fr3, "link3"), "<robot", "has 3 revolute joints");
    // Unknown links, duplicates.
    let dangling = fr3.replacen("<child link=\"link8\"/>", "<child link=\"link9\"/>", 1);
    assert_error(&error(&dangling, "link8"), "<child>", "no <link> named \"link9\"");
    let twice = fr3.replacen("<link name=\"link8\"/>", "<link name=\"link7\"/>", 1);
    assert_error(&error(&twice, "link7"), "<link name=\"link7\">", "a second link");
    // A file that does not exist, and bytes that are not text.
    let e = ArmModel::from_urdf_file(
        std::path::Path::new("/nonexistent/arm.urdf"),
        None,
        "link8",
        EndEffector::none(),
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("/nonexistent/arm.urdf: the file: cannot read it"),
        "{e}"
    );
    let dir = tempfile::tempdir().unwrap();
    let binary = dir.path().join("binary.urdf");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x3c]).unwrap();
    let e = ArmModel::from_urdf_file(&binary, None, "link8", EndEffector::none()).unwrap_err();
    assert!(e.message.contains("not UTF-8"), "{e}");
    // A broken end effector.
    let bad_tool = EndEffector {
        mass_kg: -1.0,
        ..EndEffector::none()
    };
    let e = ArmModel::from_urdf_str(fr3, "fr3.urdf", None, "link8", bad_tool).unwrap_err();
    assert!(
        e.element.contains("end_effector") && e.message.contains("negative"),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn arbitrary_bytes_give_an_error_or_a_model_never_a_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = ArmModel::from_urdf_str(&text, "fuzz.urdf", None, "link8", EndEffector::none());
    }

    #[test]
    fn mangled_descriptions_give_an_error_or_a_model_never_a_panic(cut in 0usize..FR3_URDF.len(), len in 0usize..64) {
        // The FR3's file with a stretch cut out.
        let mut text = FR3_URDF.as_bytes().to_vec();
        let end = (cut + len).min(text.len());
        text.drain(cut..end);
        let text = String::from_utf8_lossy(&text);
        let _ = ArmModel::from_urdf_str(&text, "fuzz.urdf", None, "link8", EndEffector::none());
    }
}

fn arm_config(model: &'static ArmModel) -> impl Strategy<Value = ArmVector> {
    let (lo, hi) = (model.q_min(), model.q_max());
    prop::array::uniform7(0.0..1.0f64).prop_map(move |u| ArmVector::from_fn(|i, _| lo[i] + u[i] * (hi[i] - lo[i])))
}

fn arm_vector(scale: f64) -> impl Strategy<Value = ArmVector> {
    prop::array::uniform7(-scale..scale).prop_map(|v| ArmVector::from_column_slice(&v))
}

fn both() -> impl Strategy<Value = &'static ArmModel> {
    prop_oneof![Just(ArmModel::shipped_panda()), Just(ArmModel::shipped_fr3())]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite((d, q) in both().prop_flat_map(|d| (Just(d), arm_config(d)))) {
        let m = d.mass_matrix(&q);
        prop_assert!((m - m.transpose()).abs().max() < 1e-12);
        prop_assert!(m.symmetric_eigen().eigenvalues.iter().all(|&e| e > 0.0));
    }

    #[test]
    fn rnea_equals_crba_plus_bias((d, q) in both().prop_flat_map(|d| (Just(d), arm_config(d))), v in arm_vector(2.0), a in arm_vector(5.0)) {
        let tau = d.rnea(&q, &v, &a);
        let rebuilt = d.mass_matrix(&q) * a + d.coriolis(&q, &v) + d.gravity(&q);
        prop_assert!((tau - rebuilt).abs().max() < 1e-9, "{tau} vs {rebuilt}");
    }

    #[test]
    fn jacobian_is_the_derivative_of_the_tcp((d, q) in both().prop_flat_map(|d| (Just(d), arm_config(d))), v in arm_vector(1.0)) {
        let h = 1e-7;
        let p0 = Kinematics::new(d, &q).tcp.origin;
        let p1 = Kinematics::new(d, &(q + v * h)).tcp.origin;
        let numeric = (p1 - p0) / h;
        let analytic = Kinematics::new(d, &q).jacobian().fixed_rows::<3>(0) * v;
        prop_assert!((numeric - analytic).abs().max() < 1e-5);
    }
}

#[test]
fn a_passive_arm_conserves_energy() {
    // No torque, no friction: kinetic + potential energy stays put under
    // a fine RK4 integration for 1 s.
    for d in [ArmModel::panda(), ArmModel::fr3()] {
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
            "{}: energy drifted by {worst} J of {e0} J",
            d.source()
        );
    }
}

#[test]
fn whole_body_terms_equal_the_separate_passes() {
    // terms() computes the joint frames once for all passes; the results
    // must be those of the passes run on their own.
    use mocas_host::model::whole_body::{BodyState, Mount, WholeBody};
    let f = fixtures();
    for (arm, name) in [(ArmModel::panda(), "panda"), (ArmModel::fr3(), "fr3")] {
        let wb = WholeBody::with_arm(arm, Mount::default(), nalgebra::Vector3::new(20.0, 20.0, 5.0));
        for c in &f.models[name].cases {
            let mut s = BodyState::ready();
            s.arm = v7(&c.q);
            s.arm_velocity = v7(&c.v);
            let t = wb.terms(&s);
            let d = &wb.arm;
            let m = d.mass_matrix(&s.arm);
            assert_eq!(t.mass.fixed_view::<ARM_DOF, ARM_DOF>(3, 3).into_owned(), m);
            assert_eq!(t.gravity, d.gravity(&s.arm));
            assert_eq!(t.coriolis, d.coriolis(&s.arm, &s.arm_velocity));
            assert_eq!(t.arm_jacobian, Kinematics::new(d, &s.arm).jacobian());
        }
    }
}
