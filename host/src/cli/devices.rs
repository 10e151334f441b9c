//! `mocas devices`: the serial ports, Touch Boards marked.

use anyhow::Result;
use mocas_host::pipeline::link::ports;

/// Lists the ports as a table, or as one JSON document.
pub fn devices(json: bool) -> Result<()> {
    let list = ports::list();
    if json {
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    if list.is_empty() {
        println!("no serial ports found");
        return Ok(());
    }
    for p in list {
        let ids = match (p.vid, p.pid) {
            (Some(v), Some(d)) => format!("{v:04x}:{d:04x}"),
            _ => "-".into(),
        };
        let mark = if p.bootloader {
            "Touch Board (bootloader)"
        } else if p.touch_board {
            "Touch Board"
        } else {
            ""
        };
        println!(
            "{:<24} {:<10} {:<28} {}",
            p.path,
            ids,
            p.product.unwrap_or_default(),
            mark
        );
    }
    Ok(())
}
