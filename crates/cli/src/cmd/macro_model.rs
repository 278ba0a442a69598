//! `sinter macro`: placeholder until the continuum crate's command lands.

use crate::output::Ctx;
use anyhow::Result;
use std::path::PathBuf;

/// Continuum material-point model along a loading path.
#[derive(clap::Args)]
pub struct Args {
    /// The case file (TOML).
    pub config: PathBuf,
}

pub fn run(_args: Args, _ctx: &Ctx) -> Result<()> {
    anyhow::bail!("`sinter macro` has no implementation yet")
}
