//! `sinter moduli`: viscous moduli out of DEM sintering runs at several pressures; the study is
//! the library function [`sinterscale_chain::moduli_study`].

use crate::output::Ctx;
use anyhow::Result;
use std::path::PathBuf;

/// Micro → macro: viscous moduli out of DEM sintering runs (die specimen, or a periodic cell).
///
/// Runs (or, with `reuse = true` and finished outputs, reads) the sintering runs of a
/// `sinter dem sinter` config with a pressure sweep, extracts η_s, η_v and σ_sint over moving
/// windows of the hold (and of the end of heating, normalised to the hold temperature), measures
/// how well the pressures collapse onto one curve of density, fits one moduli table and writes it
/// with provenance for `sinter macro` (material model = "table").
///
/// With an `[rve]` table the moduli come from a periodic cell (representative volume) instead:
/// free sintering, hydrostatic, die and uniaxial paths at each pressure through the same cycle,
/// eq. 14 in principal components, the collapse across pressures at equal density and neck
/// radius, the path comparison, σ_sint from free sintering against the Love–Weber F_s part, a
/// table from the die path and its continuum closure (docs/rve.md).
///
/// Built with `--features mpi`, `mpirun -np N sinter moduli …` spreads the runs over the ranks
/// (one run each, round robin; rank 0 writes the study, identical to one process's: docs/mpi.md);
/// with --decompose each run is spread over all the ranks instead (domain decomposition of the
/// die specimen or of the periodic cell).
///
/// Example: sinter moduli examples/moduli/nial-moduli.toml --json
/// Example: sinter moduli examples/moduli/nial-moduli-rve.toml --json
/// Example: mpirun -np 3 target/release/sinter moduli examples/mpi/moduli-die.toml
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The moduli study (TOML).
    pub config: PathBuf,
    /// Output directory (default: the config's `output`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Under mpirun: spread each run over all the ranks by domain decomposition, one run after
    /// the other (for specimens or cells too large for one process), instead of one run per
    /// rank. The results are one process's to round-off (docs/mpi.md).
    #[arg(long)]
    pub decompose: bool,
}

pub fn run(args: Args, ctx: &Ctx) -> Result<()> {
    // with --json the summary is the output: stage messages only for warnings
    let say = |m: &str| {
        if !ctx.json || m.trim_start().starts_with("warning") {
            ctx.progress(m);
        }
    };
    // under MPI the runs are spread over the ranks and rank 0 writes the study
    let ranks = sinterscale_core::ranks::current();
    if let Some((text, json)) =
        sinterscale_chain::moduli_study::run_file_spread(&args.config, args.out.as_deref(), ranks, args.decompose, &say)?
    {
        ctx.report(&text, &json);
    }
    Ok(())
}
