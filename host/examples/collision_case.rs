//! Prints one collision case's trace around its peak (a development aid).
//! `cargo run --release -p mocas-host --example collision_case -- TAXEL SPEED LAG DEAD COVER(1/0)
//! STIFFNESS_SCALE MASS_KG DELAY_MS [CONTROLLER_LAG FOLLOW_S REFLEX_N HOLD_S APPROACH_M_S]`;
//! `QUIET=1`: the outcome only. The docs' figures of the reflex and the cap came from it.
use mocas_host::control::whole_body::Gains;
use mocas_host::robot::base_model::BaseResponse;
use mocas_host::sim::collision::{run_case, CollisionCase};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let num = |i: usize, d: f64| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let case = CollisionCase {
        taxel: num(1, 1.0) as usize,
        speed_m_s: num(2, 0.2),
        base: BaseResponse::lagging(num(3, 0.05), num(4, 0.0)),
        cover: num(5, 1.0) > 0.5,
        stiffness_scale: num(6, 1.0),
        person_mass_kg: num(7, 40.0),
        delay_ms: num(8, 0.0) as u32,
        stop_early: true,
        ..CollisionCase::default()
    };
    let mut gains = Gains::default();
    let case = CollisionCase {
        controller_lag_s: a.get(9).and_then(|s| s.parse().ok()),
        ..case
    };
    gains.base_lag.follow_s = num(10, gains.base_lag.follow_s);
    gains.base_lag.reflex_n = num(11, gains.base_lag.reflex_n);
    gains.base_lag.approach_hold_s = num(12, gains.base_lag.approach_hold_s);
    gains.base_lag.approach_m_s = num(13, gains.base_lag.approach_m_s);
    let quiet = std::env::var("QUIET").is_ok();
    let (records, o) = run_case(&gains, &case).unwrap();
    if quiet {
        println!(
            "peak {:.1} N contacts {} yaw {:.2} after {:.4} runaway {}",
            o.peak_force_n, o.contacts, o.max_base_yaw_rad, o.tracking_error_after_m, o.runaway
        );
        return;
    }
    println!(
        "peak {:.1} N contacts {} yaw {:.2}",
        o.peak_force_n, o.contacts, o.max_base_yaw_rad
    );
    let mut prev = 0.0;
    for r in &records {
        if r.person_force > 0.5 || prev > 0.5 {
            println!(
                "t={:.2} F={:6.1} meas=({:6.1},{:6.1},{:5.1}) cmd=({:+.3},{:+.3},{:+.3}) yaw={:+.3}",
                r.t,
                r.person_force,
                r.base_wrench[0],
                r.base_wrench[1],
                r.base_wrench[2],
                r.base_velocity[0],
                r.base_velocity[1],
                r.base_velocity[2],
                r.base[2]
            );
        }
        prev = r.person_force;
    }
}
