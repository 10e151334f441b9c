//! `mocas flash`: bootloader, then avrdude, with a firmware found wherever
//! `mocas` was installed from.

use anyhow::Result;
use mocas_host::link::flash::find_firmware;
use std::path::PathBuf;

/// Flashes the board on `port` (or the only Touch Board).
pub fn flash(port: Option<&str>, file: Option<PathBuf>) -> Result<()> {
    let hex = find_firmware(file).map_err(anyhow::Error::msg)?;
    mocas_host::link::flash::flash(port, &hex).map_err(anyhow::Error::msg)?;
    eprintln!("flashed {}", hex.display());
    Ok(())
}
