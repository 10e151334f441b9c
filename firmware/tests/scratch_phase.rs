mod support;
use mocas_firmware::mpr121::Config;
use support::Board;
#[test]
fn probe() {
    let mut b = Board::new(Config::default());
    b.settle();
    let mut t = b.now_us as f64;
    let mut trim = 0.0;
    let mut delay = 0.0;
    let mut steps = 0;
    let mut ages = vec![];
    for _ in 0..3000 {
        t += 1000.0 + trim + delay;
        delay = 0.0;
        let now = t as u64;
        b.sensor().advance_to(now);
        let conv = b.sensor().chip().last_conversion_at_us().unwrap();
        ages.push(now as f64 - conv);
        b.app.tick(now as u32, &mut b.wire);
        if let Some(s) = b.app.take_phase_step() {
            steps += 1;
            trim = s.trim_256ths_us as f64 / 256.0;
            delay = s.delay_us as f64;
            if steps < 12 {
                println!("{:?}", s);
            }
        }
    }
    ages.sort_by(|a, b| a.total_cmp(b));
    println!("steps {steps} p50 {} p99 {} max {}", ages[1500], ages[2970], ages[2999]);
}
