//! `mocas rebaseline`: capture a new baseline with the cover at rest.

use super::common::{no_answer, open_target, wait_for};
use anyhow::{anyhow, Result};
use mocas_host::bridge::Bridge;
use mocas_host::config::Config;
use mocas_host::pipeline::frames::Notice;
use mocas_host::pipeline::tactile::TAXELS;
use mocas_protocol::{Command, CommandKind, Event};
use std::time::Duration;

/// Asks for a baseline and waits for the device to lock one.
pub async fn rebaseline(port: Option<String>) -> Result<()> {
    let config = Config::default();
    let (spec, _board) = open_target(port)?;
    let bridge = Bridge::builder(&config, spec).start();
    let mut notices = bridge.notices.subscribe();
    // Wait for the link (the hello it asks for) before sending.
    let hello = wait_for(&mut notices, Duration::from_secs(3), |n| {
        matches!(n, Notice::Hello(_)).then_some(())
    })
    .await;
    if hello.is_none() {
        let link_error = bridge.link_error();
        bridge.shutdown().await;
        return Err(no_answer(link_error, "no hello from the device within 3 s"));
    }
    bridge.send(&Command::RecaptureBaseline);
    let outcome = wait_for(&mut notices, Duration::from_secs(3), |n| match n {
        Notice::Event(Event::BaselineCaptured { baseline, spread }) => Some(Ok((*baseline, *spread))),
        Notice::Event(Event::BaselineNotAtRest { spread, electrode }) => {
            eprintln!(
                "cover moving (T{} spread {spread} counts); keep it still…",
                electrode + 1
            );
            None
        }
        Notice::Event(Event::CommandRejected {
            command: CommandKind::RecaptureBaseline,
            reason,
        }) => Some(Err(anyhow!("refused: {reason:?}"))),
        _ => None,
    })
    .await;
    bridge.shutdown().await;
    match outcome {
        Some(Ok((baseline, spread))) => {
            println!("baseline locked (spread {spread} counts): {:?}", &baseline[..TAXELS]);
            Ok(())
        }
        Some(Err(e)) => Err(e),
        None => Err(anyhow!("no baseline within 3 s")),
    }
}
