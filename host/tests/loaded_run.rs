//! Under load (busy threads on every core for 30 s) no fresh controller
//! output acts on data older than the staleness limit. The property is
//! asserted, not a rate: on a noisy 2-core machine the bridge may be stale
//! much of the time, but never wrong about it.
mod support;

use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_fresh_output_on_old_data_under_load() {
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let r = support::loaded::loaded_run(Duration::from_secs(30), cores).await;
    println!(
        "{} busy threads, 30 s: {} outputs, {} fresh ({:.1}% stale); largest data age among fresh outputs {:?}; \
         {} fresh beyond the limit, {} beyond the limit + 1 ms; {} samples dropped as stale; {} reconnects",
        r.busy_threads,
        r.outputs,
        r.fresh,
        100.0 * r.stale_fraction(),
        r.worst_fresh_age,
        r.fresh_too_old,
        r.fresh_too_old_beyond_link,
        r.stale_dropped,
        r.reconnects
    );
    assert!(r.outputs > 0, "no output at all");
    // The feed counts the link's unseen minimum latency against every
    // sample (control::UNSEEN_LINK_LATENCY), so not even that is allowed.
    assert_eq!(r.fresh_too_old, 0, "fresh outputs on data older than the limit: {r:?}");
}
