//! The controller's FR3 model against franka-sim's own dynamics: the MJCF
//! plant franka-sim runs (built from the fr3.urdf it ships,
//! host/tests/support/fr3_mjcf.py), loaded in MuJoCo from franka-sim's
//! venv. Holding a pose at rest takes the gravity torques; the real arm
//! and franka-sim add those themselves, so a controller whose model
//! disagrees with the plant's commands the difference as a torque the arm
//! feels. Needs TARGET/venv-franka (`cargo xtask setup`).

#[path = "support/franka_sim.rs"]
mod franka_sim;

use mocas_host::model::arm::{ArmModel, EndEffector, FR3_URDF};
use mocas_host::model::panda::Q_READY;
use mocas_host::model::{ArmVector, ARM_DOF};
use std::process::Command;

#[test]
fn the_fr3_model_holds_a_pose_with_franka_sims_own_torques() {
    let venv = franka_sim::venv();
    let dir = tempfile::tempdir().unwrap();
    let mjcf = franka_sim::build_mjcf(&venv, dir.path());
    // franka-sim's plant has no hand: the model to the flange, no tool.
    let model = ArmModel::from_urdf_str(FR3_URDF, "fr3.urdf", None, "link8", EndEffector::none()).unwrap();
    // The ready pose and states spread over the joint ranges (a fixed
    // low-discrepancy sequence, so the test is repeatable).
    let (lo, hi) = (model.q_min(), model.q_max());
    let mut qs = vec![Q_READY];
    for k in 1..=12 {
        let u = |i: usize| (k as f64 * (0.618_033_988_75 + 0.1 * i as f64)).fract();
        qs.push(std::array::from_fn(|i| lo[i] + (0.05 + 0.9 * u(i)) * (hi[i] - lo[i])));
    }
    let qfile = dir.path().join("q.json");
    std::fs::write(&qfile, serde_json::to_string(&qs).unwrap()).unwrap();
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/fr3_plant_dynamics.py");
    let out = Command::new(venv.join("bin/python"))
        .arg(&script)
        .arg(&mjcf)
        .arg(&qfile)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["gravity_m_s2"][2].as_f64(), Some(-9.81), "the plant's gravity");
    let cases = doc["cases"].as_array().unwrap();
    assert_eq!(cases.len(), qs.len());
    let (mut worst_g, mut worst_m, mut largest_g) = (0.0f64, 0.0f64, 0.0f64);
    for (q, c) in qs.iter().zip(cases) {
        let q = ArmVector::from(*q);
        let g = model.gravity(&q);
        let m = model.mass_matrix(&q);
        for i in 0..ARM_DOF {
            let plant = c["gravity"][i].as_f64().unwrap();
            worst_g = worst_g.max((g[i] - plant).abs());
            largest_g = largest_g.max(plant.abs());
            for j in 0..ARM_DOF {
                worst_m = worst_m.max((m[(i, j)] - c["mass_matrix"][i][j].as_f64().unwrap()).abs());
            }
        }
    }
    eprintln!(
        "MuJoCo {}: gravity torques differ by at most {worst_g:e} N·m (largest {largest_g:.1} N·m), \
         mass matrices by {worst_m:e} kg·m²",
        doc["mujoco"]
    );
    // Measured here: 2.4e-5 N·m of 42.9 N·m, 1.6e-6 kg·m² (the MJCF is
    // MuJoCo's own rewrite of the URDF, its numbers printed to fewer
    // digits than the file's). 1e-4 N·m is far below what the joints feel
    // (the description gives each 0.2 N·m of friction).
    assert!(largest_g > 10.0, "the poses load the arm: {largest_g}");
    assert!(worst_g < 1e-4, "gravity differs from the plant's by {worst_g} N·m");
    assert!(
        worst_m < 1e-5,
        "mass matrix differs from the plant's by {worst_m} kg·m²"
    );
}
