//! Report: the bridge on a fake board (tests/support) with busy threads on
//! every core; prints the largest data age among fresh controller outputs
//! and the fraction of outputs that were stale.
//!
//! `cargo run --release -p mocas-host --example loaded_run [seconds] [busy threads]`
#[path = "../tests/support/mod.rs"]
mod support;

use std::time::Duration;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = match args.next().map(|a| a.parse()) {
        None => 30.0,
        Some(Ok(s)) if s > 0.0 && s <= 3600.0 => s,
        Some(_) => {
            eprintln!("usage: loaded_run [seconds (0..=3600)] [busy threads]");
            std::process::exit(2);
        }
    };
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let busy: usize = match args.next().map(|a| a.parse()) {
        None => cores,
        Some(Ok(n)) if n <= 256 => n,
        Some(_) => {
            eprintln!("busy threads: 0..=256");
            std::process::exit(2);
        }
    };
    let r = support::loaded::loaded_run(Duration::from_secs_f64(seconds), busy).await;
    println!("busy threads                         {}", r.busy_threads);
    println!("duration                             {seconds} s");
    println!("controller outputs observed          {}", r.outputs);
    println!("fresh (stale = false)                {}", r.fresh);
    println!("fraction stale                       {:.4}", r.stale_fraction());
    println!(
        "largest data age among fresh outputs {:.3} ms (limit {:?})",
        r.worst_fresh_age.as_secs_f64() * 1000.0,
        r.staleness
    );
    println!("fresh outputs beyond the limit       {}", r.fresh_too_old);
    println!("  beyond the limit + 1 ms            {}", r.fresh_too_old_beyond_link);
    println!("samples dropped as stale at decode   {}", r.stale_dropped);
    println!("reconnects                           {}", r.reconnects);
}
