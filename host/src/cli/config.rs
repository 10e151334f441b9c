//! `mocas config`: the effective configuration and where each key came
//! from.

use anyhow::Result;
use std::path::Path;

/// Prints the merged configuration as TOML, each key annotated.
pub fn show(explicit: Option<&Path>) -> Result<()> {
    let layers = super::common::load_layers(explicit)?;
    print!("{}", layers.annotated());
    Ok(())
}
