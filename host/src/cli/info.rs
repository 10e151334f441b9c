//! `mocas info`: the device's hello, in words or as JSON.

use super::common::{no_answer, open_target, wait_for};
use anyhow::Result;
use mocas_host::bridge::Bridge;
use mocas_host::config::Config;
use mocas_host::pipeline::frames::Notice;
use mocas_protocol::Command;
use std::time::Duration;

/// Asks for the hello and prints it.
pub async fn info(port: Option<String>, json: bool) -> Result<()> {
    let config = Config::default();
    let (spec, _board) = open_target(port)?;
    let bridge = Bridge::builder(&config, spec).start();
    let mut notices = bridge.notices.subscribe();
    bridge.send(&Command::RequestInfo);
    let hello = wait_for(&mut notices, Duration::from_secs(3), |n| match n {
        Notice::Hello(i) => Some(i.clone()),
        _ => None,
    })
    .await;
    let link_error = bridge.link_error();
    bridge.shutdown().await;
    let info = hello.ok_or_else(|| no_answer(link_error, "no hello from the device within 3 s"))?;
    let compatible =
        info.protocol_version == mocas_protocol::PROTOCOL_VERSION && info.schema_hash == mocas_protocol::SCHEMA_HASH;
    let s = info.sensor;
    if json {
        let doc = serde_json::json!({
            "protocol_version": info.protocol_version,
            "schema_hash": info.schema_hash,
            "compatible": compatible,
            "firmware_version": [info.firmware_version.major, info.firmware_version.minor, info.firmware_version.patch],
            "electrode_count": info.electrode_count,
            "sample_period_us": info.sample_period_us,
            "filter_shift": info.filter_shift,
            "mpr121": {
                "afe1": s.afe1, "afe2": s.afe2, "ecr": s.ecr, "auto_config": s.auto_config,
                "usl": s.usl, "lsl": s.lsl, "target_level": s.target_level, "cdc": s.cdc,
            },
        });
        println!("{doc}");
        return Ok(());
    }
    println!(
        "protocol {} (schema {:#010x}){}",
        info.protocol_version,
        info.schema_hash,
        if compatible {
            ""
        } else {
            "  INCOMPATIBLE with this bridge"
        }
    );
    println!(
        "firmware {}.{}.{}",
        info.firmware_version.major, info.firmware_version.minor, info.firmware_version.patch
    );
    println!(
        "electrodes {}  sample period {} µs  filter shift {}",
        info.electrode_count, info.sample_period_us, info.filter_shift
    );
    println!(
        "MPR121: AFE1 {:#04x} AFE2 {:#04x} ECR {:#04x} (baseline tracking {}) ACCR0 {:#04x} USL {} LSL {} TL {}",
        s.afe1,
        s.afe2,
        s.ecr,
        if s.ecr & 0xC0 == 0x40 { "off" } else { "ON" },
        s.auto_config,
        s.usl,
        s.lsl,
        s.target_level
    );
    println!("charge current µA {:?}", s.cdc);
    Ok(())
}
