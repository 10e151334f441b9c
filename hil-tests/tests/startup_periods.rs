//! No sample period is lost from reset to the first samples of a session:
//! the USB build's enumeration and session open, and the baseline lock, each
//! hold the main loop past a period, and the parked burst must carry it.
//! Over several chip phases (the seed sets the model's phase).
use mocas_hil::board::SimTarget;
use mocas_hil::scenarios;

#[test]
fn no_period_lost_from_reset_to_the_lock_and_after() {
    for seed in [3, 17, 43, 99, 1234] {
        let (dropped, samples) = scenarios::startup_dropped(&mut SimTarget::boot(seed), 300);
        assert!(samples > 300, "seed {seed}: only {samples} samples");
        assert_eq!(
            dropped, 0,
            "seed {seed}: {dropped} periods lost from reset to the lock + 300 ms"
        );
    }
}
