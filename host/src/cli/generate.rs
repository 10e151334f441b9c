//! `mocas completions` and `mocas man`: generated from the argument
//! definitions, so they never drift from them.

use super::Cli;
use anyhow::Result;
use clap::CommandFactory;

/// Writes the completion script for `shell` to stdout.
pub fn completions(shell: clap_complete::Shell) -> Result<()> {
    let mut command = Cli::command();
    clap_complete::generate(shell, &mut command, "mocas", &mut std::io::stdout());
    Ok(())
}

/// Writes the manual page (roff) to stdout.
pub fn man() -> Result<()> {
    clap_mangen::Man::new(Cli::command()).render(&mut std::io::stdout())?;
    Ok(())
}
