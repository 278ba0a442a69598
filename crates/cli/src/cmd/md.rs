//! `sinter md`: owned by the md crate's work; placeholder until its first command lands.

use crate::output::Ctx;
use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum Cmd {
    /// Print what this command group will contain (it is being built).
    Status,
}

pub fn run(cmd: Cmd, _ctx: &Ctx) -> Result<()> {
    match cmd {
        Cmd::Status => anyhow::bail!("`sinter md` has no commands yet"),
    }
}
