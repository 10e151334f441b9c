//! `mocas record` on the simulated board draws the one robot its controller
//! drives: the joint states it records are the simulated arm's under the
//! whole-body impedance, which moves the arm as the base yields to the
//! demo's pushes.
use mocas_host::output::record;
use std::process::Command;

const MOCAS: &str = env!("CARGO_BIN_EXE_mocas");

#[test]
fn the_recorded_joints_move_with_the_arm_the_controller_drives_while_the_base_yields() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("robot.mcap");
    // The demo pushes T1 (the left side) from 0.5 to 2 s, T6 (the front)
    // from 2.5 to 4 s.
    let out = Command::new(MOCAS)
        .args(["record", "--duration", "4.5"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut joints: Vec<([f64; 7], [f64; 3])> = Vec::new();
    record::for_each_message(&file, |topic, _, data| {
        if topic == "/mocas/joints" {
            let m: serde_json::Value = serde_json::from_slice(data).unwrap();
            let v = |key: &str, i: usize| m[key][i].as_f64().unwrap();
            joints.push((
                std::array::from_fn(|i| v("position", i)),
                std::array::from_fn(|i| v("base_pose", i)),
            ));
        }
        Ok(())
    })
    .unwrap();
    assert!(joints.len() > 100, "{} joint states", joints.len());
    let (q0, base0) = joints[0];
    let base_moved = joints
        .iter()
        .map(|(_, b)| (b[0] - base0[0]).hypot(b[1] - base0[1]))
        .fold(0.0, f64::max);
    let arm_moved = joints
        .iter()
        .flat_map(|(q, _)| q.iter().zip(q0).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    eprintln!("base moved up to {base_moved:.3} m, a joint up to {arm_moved:.4} rad");
    // The base yielded to the pushes.
    assert!(base_moved > 0.05, "the base moved {base_moved} m");
    // And the arm the controller drives moved with it (the robot drawn is
    // that one, not a second one standing in the ready pose).
    assert!(arm_moved > 0.002, "no joint moved more than {arm_moved} rad");
    // Each joint state is one instant of that robot: while the base moves
    // the joints change too.
    let moving_together = joints
        .windows(2)
        .filter(|w| {
            let base = (w[1].1[0] - w[0].1[0]).hypot(w[1].1[1] - w[0].1[1]);
            let arm = w[1].0.iter().zip(w[0].0).any(|(a, b)| a != &b);
            base > 1e-4 && arm
        })
        .count();
    assert!(moving_together > 10, "{moving_together} joint states with both moving");
}
