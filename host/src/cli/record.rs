//! `mocas record`: the bridge with the default controller, no view, into
//! an MCAP file.

use super::common::{make_controller, open_target, setup};
use super::stop::Stop;
use super::{ControllerKind, Session};
use anyhow::{Context, Result};
use mocas_host::bridge::Bridge;
use mocas_host::output::record::Recorder;
use std::path::Path;
use std::time::Duration;

/// Records until `--duration` ends or a stop is requested; a stop by signal
/// still finishes the file.
pub async fn record(session: Session, file: &Path, mut stop: Stop) -> Result<()> {
    let (config, port, duration) = setup(session)?;
    let recorder = Recorder::create(file)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("cannot record to {}", file.display()))?;
    let (spec, _board) = open_target(port)?;
    let law = make_controller(ControllerKind::Impedance, &config);
    let bridge = Bridge::start_recording(&config, spec, law, Some(recorder));
    eprintln!("recording to {} (Ctrl-C stops)", file.display());
    let deadline = async {
        match duration {
            Some(d) => tokio::time::sleep(Duration::from_secs_f64(d)).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = deadline => {}
        _ = stop.requested() => {}
        _ = bridge.failed() => {}
    }
    let health = bridge.tactile.borrow().health.clone();
    let link_error = bridge.link_error();
    let failure = bridge.failure();
    bridge.shutdown().await;
    if let Some(failure) = failure {
        return Err(anyhow::Error::new(failure).context(format!("recording to {} stopped", file.display())));
    }
    eprintln!("{}: {} frames", file.display(), health.frames);
    if health.connects == 0 && !stop.is_requested() {
        return Err(super::common::no_answer(
            link_error,
            "never connected to the Touch Board",
        ));
    }
    Ok(())
}
