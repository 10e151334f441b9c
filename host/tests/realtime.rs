//! The bridge's real-time option (`[ros2] realtime_priority`): every
//! thread of the process goes to `SCHED_FIFO`, and threads started later
//! inherit it. A process of its own, so no other test runs real time.

use mocas_host::realtime::{current_fifo_priority, process_to_fifo};

#[test]
fn process_threads_go_to_fifo_and_new_threads_inherit_it() {
    let before = std::thread::spawn(|| std::thread::park_timeout(std::time::Duration::from_secs(5)));
    let done = process_to_fifo(5);
    // Needs the right to real-time scheduling (root, or an rtprio limit);
    // without it the refusal is reported, not hidden.
    if done.refused > 0 {
        assert!(done.error.as_deref().unwrap_or("").contains("SCHED_FIFO 5"), "{done:?}");
        eprintln!("real time refused here: {done:?}");
        return;
    }
    // This thread, libtest's main thread and the parked one at least.
    assert!(done.raised >= 3, "{done:?}");
    assert_eq!(current_fifo_priority(), Some(5));
    let child = std::thread::spawn(current_fifo_priority).join().unwrap();
    assert_eq!(child, Some(5), "a new thread did not inherit SCHED_FIFO");
    // A thread already higher (the arm thread at 80) keeps its priority.
    let high = std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 20 };
        // SAFETY: a plain system call on this thread.
        assert_eq!(unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) }, 0);
        let again = process_to_fifo(5);
        (again, current_fifo_priority())
    });
    let (again, kept) = high.join().unwrap();
    assert_eq!(kept, Some(20), "{again:?}");
    assert_eq!(again.raised, 0, "{again:?}");
    assert!(again.kept >= 3, "{again:?}");
    before.thread().unpark();
    before.join().unwrap();
}
