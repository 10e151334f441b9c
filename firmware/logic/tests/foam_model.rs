//! The foam taxel through the virtual MPR121: delta counts at the paper's
//! figures.
use mocas_firmware::mpr121::Config;
mod support;
use support::Board;

#[test]
fn hundred_newtons_is_of_the_order_of_the_papers_84_counts() {
    let mut board = Board::new(Config::default());
    board.settle();
    let d100 = board.sensor().predicted_delta(5, 100.0);
    let d50 = board.sensor().predicted_delta(5, 50.0);
    println!("predicted delta: 50 N {d50:.1}, 100 N {d100:.1} counts");
    // Paper Table I: 84 counts at 100 N.
    assert!((70.0..=100.0).contains(&d100), "{d100}");
    // Near-linear: half the force gives roughly half the counts.
    assert!((0.4..=0.6).contains(&(d50 / d100)), "{d50} / {d100}");
}
