//! Stop requests. SIGINT, SIGTERM and SIGHUP (what a terminal, systemd,
//! `ros2 launch` and `docker stop` send) are listened for once, by one task
//! started before anything else, so no signal is lost between two polls.
//! The first one asks every subcommand to finish cleanly (a recording is
//! closed, the base is left stopped); if the process is still alive
//! [`GRACE`] later (or longer, where a subcommand's clean stop needs it:
//! [`Stop::allow`]), or a second signal comes, it exits at once.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::signal::unix::{signal, SignalKind};
use tokio::sync::watch;

/// How long a clean stop may take before the process exits regardless,
/// unless a subcommand needs longer.
pub const GRACE: Duration = Duration::from_secs(5);

/// The grace in force, ms: [`GRACE`] or what [`Stop::allow`] raised it to.
static GRACE_MS: AtomicU64 = AtomicU64::new(GRACE.as_millis() as u64);

/// A handle on the stop request; clone it freely.
#[derive(Clone)]
pub struct Stop {
    requested: watch::Receiver<Option<&'static str>>,
}

impl Stop {
    /// Starts listening. Call once, inside the runtime, before any work.
    pub fn install() -> std::io::Result<Stop> {
        let mut int = signal(SignalKind::interrupt())?;
        let mut term = signal(SignalKind::terminate())?;
        let mut hup = signal(SignalKind::hangup())?;
        let (tx, requested) = watch::channel(None);
        tokio::spawn(async move {
            let mut count = 0;
            loop {
                let (name, number) = tokio::select! {
                    _ = int.recv() => ("SIGINT", 2),
                    _ = term.recv() => ("SIGTERM", 15),
                    _ = hup.recv() => ("SIGHUP", 1),
                };
                count += 1;
                if count > 1 {
                    eprintln!("mocas: {name} again: exiting now");
                    std::process::exit(128 + number);
                }
                tracing::info!("{name}: stopping");
                let _ = tx.send(Some(name));
                std::thread::spawn(move || {
                    let since = Instant::now();
                    // Re-read: a grace raised after the signal still counts.
                    loop {
                        let grace = Duration::from_millis(GRACE_MS.load(Ordering::Acquire));
                        match grace.checked_sub(since.elapsed()) {
                            Some(left) if !left.is_zero() => std::thread::sleep(left),
                            _ => break,
                        }
                    }
                    let grace = GRACE_MS.load(Ordering::Acquire) as f64 / 1000.0;
                    eprintln!("mocas: did not stop within {grace} s of {name}: exiting");
                    std::process::exit(128 + number);
                });
            }
        });
        Ok(Stop { requested })
    }

    /// Lets a clean stop take at least `grace` before the process exits
    /// regardless (the base's stop ramp, for `mocas drive`).
    pub fn allow(&self, grace: Duration) {
        let ms = u64::try_from(grace.as_millis()).unwrap_or(u64::MAX);
        GRACE_MS.fetch_max(ms, Ordering::AcqRel);
    }

    /// Whether a stop has been asked for.
    pub fn is_requested(&self) -> bool {
        self.requested.borrow().is_some()
    }

    /// Waits until a stop is asked for (at once if it already was); returns
    /// the signal's name.
    pub async fn requested(&mut self) -> &'static str {
        loop {
            if let Some(name) = *self.requested.borrow_and_update() {
                return name;
            }
            if self.requested.changed().await.is_err() {
                std::future::pending::<()>().await;
            }
        }
    }
}
