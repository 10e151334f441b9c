//! Real-time scheduling, for the arm thread (`[arm] realtime`, see
//! [`crate::robot::franka`]) and for the bridge's threads when the 1 kHz
//! ROS 2 streams must carry every sample on a loaded machine (`[ros2]
//! realtime_priority`, docs/integration.md).
//!
//! Linux only: `SCHED_FIFO` threads run before every normal (`SCHED_OTHER`)
//! thread, whatever the load; the kernel's RT throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`, 950,000 µs of every second by
//! default; sched(7)) still leaves the rest of the system some time should
//! one of them spin.

use serde::{Deserialize, Serialize};

/// How hard to insist on real-time scheduling.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RealtimeMode {
    /// Take `SCHED_FIFO` and locked memory when allowed; warn when not.
    #[default]
    Auto,
    /// libfranka's rule: no `PREEMPT_RT` kernel or no FIFO priority, no
    /// connection.
    Enforce,
    /// Leave the scheduler alone (simulators on a loaded machine).
    Off,
}

/// What [`setup_realtime`] got.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RealtimeReport {
    /// The kernel says it is `PREEMPT_RT` (`/sys/kernel/realtime` is 1).
    pub rt_kernel: bool,
    /// The arm thread's `SCHED_FIFO` priority, if it got one.
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded.
    pub memory_locked: bool,
    /// What could not be had, in words (empty: everything).
    pub missing: Vec<String>,
}

impl RealtimeReport {
    /// One line for the start-up log.
    pub fn summary(&self) -> String {
        format!(
            "PREEMPT_RT {}, SCHED_FIFO {}, memory {}",
            if self.rt_kernel { "yes" } else { "no" },
            self.fifo_priority.map_or("no".to_string(), |p| format!("priority {p}")),
            if self.memory_locked { "locked" } else { "not locked" },
        )
    }
}

fn errno_text() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Locks the process's memory and puts the calling thread on `SCHED_FIFO`
/// at `priority`, as far as the system allows (`mode` Off: neither).
pub fn setup_realtime(mode: RealtimeMode, priority: i32) -> RealtimeReport {
    let mut report = RealtimeReport {
        rt_kernel: franka::realtime::has_realtime_kernel(),
        ..RealtimeReport::default()
    };
    if !report.rt_kernel {
        report
            .missing
            .push("the kernel is not PREEMPT_RT (/sys/kernel/realtime is not 1)".into());
    }
    if mode == RealtimeMode::Off {
        report.missing.push("real time is off in the configuration".into());
        return report;
    }
    // SAFETY: plain system calls with no pointers kept.
    let locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    report.memory_locked = locked;
    if !locked {
        report
            .missing
            .push(format!("mlockall: {} (raise the memlock limit)", errno_text()));
    }
    let priority = priority.clamp(1, 99);
    match franka::realtime::set_current_thread_scheduler_priority(priority) {
        Ok(()) => report.fifo_priority = Some(priority),
        Err(e) => report.missing.push(format!("{e} (raise the rtprio limit)")),
    }
    report
}

/// The current thread's `SCHED_FIFO` priority, if it runs on FIFO, as the
/// kernel has it (glibc's `pthread_getschedparam` answers from its own
/// cache, which a policy set by thread id, as [`process_to_fifo`] does,
/// leaves stale).
pub fn current_fifo_priority() -> Option<i32> {
    // SAFETY: plain system calls on the calling thread (id 0); `param` is a
    // plain C struct the call fills in.
    let mut param: libc::sched_param = unsafe { std::mem::zeroed() };
    let policy = unsafe { libc::sched_getscheduler(0) };
    (policy == libc::SCHED_FIFO && unsafe { libc::sched_getparam(0, &mut param) } == 0).then_some(param.sched_priority)
}

/// What [`process_to_fifo`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ProcessRealtime {
    /// Threads put on `SCHED_FIFO` at the priority asked for.
    pub raised: usize,
    /// Threads left as they were: already on `SCHED_FIFO` (or
    /// `SCHED_RR`) at that priority or above, such as the arm thread.
    pub kept: usize,
    /// Threads the kernel refused, with its reason for the first.
    pub refused: usize,
    /// The first refusal, in words.
    pub error: Option<String>,
}

/// Puts every thread of this process on `SCHED_FIFO` at `priority`
/// (clamped to 1–99), except those already on a real-time policy at that
/// priority or above. Threads started afterwards inherit their creator's
/// policy (`PTHREAD_INHERIT_SCHED`, the default of
/// pthread_attr_setinheritsched(3); a new thread's policy is the creator's,
/// sched(7)), so calling this once the
/// process's threads exist covers those started later too: the tokio
/// workers, the link's reader, DDS's own threads and whatever they spawn.
pub fn process_to_fifo(priority: i32) -> ProcessRealtime {
    let priority = priority.clamp(1, 99);
    let mut done = ProcessRealtime::default();
    let tasks = match std::fs::read_dir("/proc/self/task") {
        Ok(t) => t,
        Err(e) => {
            done.refused = 1;
            done.error = Some(format!("/proc/self/task: {e}"));
            return done;
        }
    };
    for entry in tasks.flatten() {
        let Some(tid) = entry.file_name().to_str().and_then(|t| t.parse::<libc::pid_t>().ok()) else {
            continue;
        };
        // SAFETY: plain system calls on a thread id of this process;
        // `param` is a plain C struct.
        let mut param: libc::sched_param = unsafe { std::mem::zeroed() };
        let policy = unsafe { libc::sched_getscheduler(tid) };
        if policy < 0 {
            // The thread ended meanwhile.
            continue;
        }
        if (policy == libc::SCHED_FIFO || policy == libc::SCHED_RR)
            && unsafe { libc::sched_getparam(tid, &mut param) } == 0
            && param.sched_priority >= priority
        {
            done.kept += 1;
            continue;
        }
        param.sched_priority = priority;
        if unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) } == 0 {
            done.raised += 1;
        } else {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::ESRCH) {
                continue;
            }
            done.refused += 1;
            done.error
                .get_or_insert_with(|| format!("SCHED_FIFO {priority}: {e} (raise the rtprio limit, or run as root)"));
        }
    }
    done
}

/// Applies `[ros2] realtime_priority` (0: off) to this process and says
/// on stderr what it got: `who` names the process ("ROS 2 publisher").
pub fn apply_fifo_priority(priority: u8, who: &str) -> Option<ProcessRealtime> {
    if priority == 0 {
        return None;
    }
    let done = process_to_fifo(i32::from(priority));
    match &done.error {
        None => eprintln!(
            "{who}: SCHED_FIFO priority {priority} for {} threads ({} already real time)",
            done.raised, done.kept
        ),
        Some(e) => tracing::warn!(
            "{who}: real time refused for {} of {} threads: {e}; samples may be lost on a loaded machine",
            done.refused,
            done.raised + done.kept + done.refused
        ),
    }
    Some(done)
}
