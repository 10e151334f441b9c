//! Stop requests. SIGINT, SIGTERM and SIGHUP (what a terminal, systemd,
//! `ros2 launch` and `docker stop` send) are listened for once, by one task
//! started before anything else, so no signal is lost between two polls.
//! The first one asks every subcommand to finish cleanly (a recording is
//! closed, the base is left stopped); if the process is still alive
//! [`GRACE`] later, or a second signal comes, it exits at once.

use std::time::Duration;
use tokio::signal::unix::{signal, SignalKind};
use tokio::sync::watch;

/// How long a clean stop may take before the process exits regardless.
pub const GRACE: Duration = Duration::from_secs(5);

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
                    std::thread::sleep(GRACE);
                    eprintln!("mocas: did not stop within {} s of {name}: exiting", GRACE.as_secs());
                    std::process::exit(128 + number);
                });
            }
        });
        Ok(Stop { requested })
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
