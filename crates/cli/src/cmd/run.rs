//! `sinter run`: the multiscale chain on a case (without CONFIG: the built-in NiAl case of
//! Rojek et al.); the chain itself is the library crate `sinterscale-chain`, this command parses
//! the arguments and prints. Stages, in order, each in RUN/NN-stage/ and reused when its inputs are unchanged:
//!
//! 1. `atomistic`: grain-boundary diffusion by MD (a short study by default; the potential is found under
//!    SINTERSCALE_SHARED/potentials; without it, or when the study's D0, Q are too uncertain, the
//!    material card's MD values — the paper's Table 1 average — are used and marked so);
//! 2. `pressing`: DEM cold pressing of the specimen to the target pressure;
//! 3. `sintering`: the hot-pressing cycle with the atomistic diffusivity (the paper's Fig. 6,
//!    "initial analysis");
//! 4. `calibration`: D0b fitted to a measured curve (given, or a synthetic one made by this DEM at
//!    D0b = 9e-5 m²/s on another packing, with 0.5 % noise, labelled as such);
//! 5. `moduli`: runs at 5, 15, 30 MPa with the calibrated D0b, η_s, η_v, σ_sint vs density, the
//!    moduli table;
//! 6. `macro`: the continuum die model with that table, against the DEM runs.

use crate::output::Ctx;
use anyhow::Result;
use sinterscale_chain::case::Case;
use sinterscale_chain::pipeline::{Selection, StageStatus};
use sinterscale_chain::Options;
use std::path::PathBuf;

/// Run the multiscale chain (without CONFIG: the built-in NiAl case of Rojek et al.).
///
/// Stages: atomistic, pressing, sintering, calibration, moduli, macro. Stages whose inputs
/// (settings, input files, code version) have not changed since they last ran in the run
/// directory are reused; --force reruns all, --from STAGE reruns STAGE and those after it,
/// --only STAGE runs just that stage (the earlier ones must have run). The default profile's
/// MD study (four temperatures of 500 ps, ~15 min on two cores) gives the DEM its starting
/// D0b, Q; --quick runs a small specimen and a tiny MD study (minutes) whose fit is too
/// uncertain, so its DEM starts from the card's Table 1 values, saying so. Writes
/// RUN/provenance.json, RUN/report.md and RUN/report.html.
///
/// Example: sinter run --quick
///          sinter run my-case.toml --out runs/my-case --measured my-curve.csv --json
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The case (TOML); without it, the built-in NiAl case.
    pub config: Option<PathBuf>,
    /// Run directory for every stage's files (default runs/default, or runs/quick with --quick).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The small profile: 300 spheres, a tiny MD study (minutes on a laptop).
    #[arg(long)]
    pub quick: bool,
    /// A measured densification curve (time_s,relative_density; time from the start of heating)
    /// for the calibration stage, instead of the synthetic one.
    #[arg(long)]
    pub measured: Option<PathBuf>,
    /// Rerun every stage even if its inputs are unchanged.
    #[arg(long)]
    pub force: bool,
    /// Rerun from this stage on.
    #[arg(long, value_name = "STAGE")]
    pub from: Option<String>,
    /// Run only this stage (earlier stages must have run in the run directory).
    #[arg(long, value_name = "STAGE", conflicts_with = "from")]
    pub only: Option<String>,
    /// Worker threads (default: all cores); results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: Args, ctx: &Ctx) -> Result<()> {
    let case = Case::load(args.config.as_deref(), args.quick, args.measured.clone())?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from(if args.quick { "runs/quick" } else { "runs/default" }));
    let opts = Options {
        out: out.clone(),
        selection: Selection { force: args.force, from: args.from.clone(), only: args.only.clone() },
        threads: args.threads,
        quiet: ctx.json || ctx.verbosity == crate::output::Verbosity::Quiet,
    };
    // with --json the summary is the output: stage messages only for warnings
    let say = |m: &str| {
        if !ctx.json || m.trim_start().starts_with("warning") {
            ctx.progress(m);
        }
    };
    let done = sinterscale_chain::run(&case, &opts, &say)?;
    let mut text = String::new();
    for r in &done.records {
        text.push_str(&format!(
            "stage {:<12} {:<7} {:>8.1} s  {}\n",
            r.name,
            if r.status == StageStatus::Ran { "ran" } else { "reused" },
            r.wall_s,
            r.dir.display()
        ));
    }
    text.push('\n');
    for r in &done.records {
        if let Some(t) = r.summary["text"].as_str() {
            text.push_str(t);
        }
    }
    text.push_str(&format!(
        "\nreport: {}\n        {}\nprovenance: {}\n",
        done.report_html.display(),
        done.report_md.display(),
        done.provenance.display()
    ));
    let summary = serde_json::json!({
        "run_dir": out,
        "report_html": done.report_html, "report_md": done.report_md, "provenance": done.provenance,
        "stages": done.records.iter().map(|r| serde_json::json!({"name": r.name, "status": r.status, "wall_s": r.wall_s, "summary": r.summary})).collect::<Vec<_>>(),
    });
    ctx.report(&text, &summary);
    Ok(())
}
