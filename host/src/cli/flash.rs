//! `mocas flash`: bootloader, then avrdude, with a firmware found wherever
//! `mocas` was installed from.

use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// The firmware image's file name.
pub const HEX_NAME: &str = "mocas-touchboard.hex";

/// Where a firmware image is looked for, in order: `$MOCAS_FIRMWARE`;
/// beside the executable, and in `../share/mocas/` from it (where a
/// package or `cargo install --root` plus a copy puts it); the checkout
/// this `mocas` was built from, when it is still there.
pub fn candidates(exe: Option<&Path>, env: Option<PathBuf>) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Some(p) = env {
        out.push(p);
    }
    if let Some(dir) = exe.and_then(Path::parent) {
        out.push(dir.join(HEX_NAME));
        out.push(dir.join("../share/mocas").join(HEX_NAME));
    }
    let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| checkout.join("target"));
    out.push(target.join("avr/avr-none/release").join(HEX_NAME));
    out
}

/// The HEX to flash: `file` if given, else the first candidate that exists.
pub fn find_firmware(file: Option<PathBuf>) -> Result<PathBuf> {
    if let Some(f) = file {
        if !f.is_file() {
            bail!("{}: no such firmware file", f.display());
        }
        return Ok(f);
    }
    let exe = std::env::current_exe().ok();
    let tried = candidates(exe.as_deref(), std::env::var_os("MOCAS_FIRMWARE").map(PathBuf::from));
    match tried.iter().find(|p| p.is_file()) {
        Some(p) => Ok(p.clone()),
        None => bail!(
            "no firmware image found; looked at:\n{}\nbuild it with `cargo xtask firmware` in the mocas checkout, \
             or name the file: `mocas flash FILE.hex` (or set MOCAS_FIRMWARE)",
            tried
                .iter()
                .map(|p| format!("  {}", p.display()))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    }
}

/// Flashes the board on `port` (or the only Touch Board).
pub fn flash(port: Option<&str>, file: Option<PathBuf>) -> Result<()> {
    let hex = find_firmware(file)?;
    mocas_host::link::flash::flash(port, &hex).map_err(anyhow::Error::msg)?;
    eprintln!("flashed {}", hex.display());
    Ok(())
}
