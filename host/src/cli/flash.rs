//! `mocas flash`: bootloader, then avrdude, with a firmware found wherever
//! `mocas` was installed from.

use anyhow::Result;
use mocas_host::pipeline::link::flash::find_firmware;
use std::path::PathBuf;

/// Flashes the board on `port` (or the only Touch Board).
pub fn flash(port: Option<&str>, file: Option<PathBuf>) -> Result<()> {
    let hex = find_firmware(file)?;
    mocas_host::pipeline::link::flash::flash(port, &hex)?;
    eprintln!("flashed {}", hex.display());
    Ok(())
}
