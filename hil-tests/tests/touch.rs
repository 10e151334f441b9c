//! Touch and sustained push through the real firmware.
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::scenarios;

const T6: usize = 5;

#[test]
fn fifty_newtons_on_t6_then_release() {
    let mut target = SimTarget::boot(3);
    scenarios::settle(&mut target, 2000);
    target.push(T6, 50.0);
    target.run_ms(50);
    let pressed = scenarios::last_sample(&target.take()).expect("samples");
    let predicted = target.sim.sensor().predicted_delta(T6, 50.0);
    assert!(
        (f64::from(pressed.deltas[T6]) - predicted).abs() <= 3.0,
        "T6 delta {} vs foam model {predicted:.1}",
        pressed.deltas[T6]
    );
    for e in (0..11).filter(|&e| e != T6) {
        assert!(pressed.deltas[e].abs() <= 3, "T{} moved: {}", e + 1, pressed.deltas[e]);
    }
    target.push(T6, 0.0);
    target.run_ms(50);
    let released = scenarios::last_sample(&target.take()).unwrap();
    assert!(released.deltas.iter().all(|d| d.abs() <= 3), "{:?}", released.deltas);
}

#[test]
fn hundred_newtons_held_for_thirty_seconds_does_not_decay() {
    let mut target = SimTarget::boot(4);
    scenarios::settle(&mut target, 2000);
    target.push(T6, 100.0);
    target.run_ms(100);
    let start = scenarios::last_sample(&target.take()).unwrap().deltas[T6];
    let mut lowest = start;
    for _ in 0..30 {
        target.run_ms(1000);
        let s = scenarios::last_sample(&target.take()).unwrap();
        lowest = lowest.min(s.deltas[T6]);
    }
    assert!(start > 70, "100 N gave {start} counts");
    assert!(start - lowest <= 3, "delta decayed from {start} to {lowest}");
    // The chip's own baseline did not follow the push either.
    assert!(!target.sim.sensor().chip().baseline_tracking());
}
