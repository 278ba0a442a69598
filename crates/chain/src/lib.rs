//! sinterscale-chain: the multiscale chain of Rojek et al. as a library of typed stages.
//!
//! Each stage is a module with a type implementing [`pipeline::Stage`]: a function from typed
//! inputs (the [`case::Case`] and the outputs of the stages before it) to a typed, serialisable
//! output, run in its own directory and reused when its inputs are unchanged. What passes from
//! stage to stage is the material card: the atomistic stage sets the DEM's starting
//! diffusivity, the calibration writes the calibrated card, and the moduli stage reads it.
//! [`run`] lists the stages in order; adding a stage is one module and one line there (and its
//! name in [`STAGES`]). Reuse, hashing, locking ([`pipeline`]), provenance ([`provenance`]) and
//! the report ([`report`]) live here; the `sinter` command only parses arguments and prints.
//!
//! The chain's library functions that are commands of their own too: the moduli study
//! ([`moduli_study`], `sinter moduli`), from the die specimen or from a periodic cell
//! ([`moduli_rve`], `sinter moduli` with `[rve]`).

pub mod atomistic;
pub mod calibration;
pub mod case;
pub mod macroscopic;
pub mod moduli;
pub mod moduli_rve;
pub mod moduli_study;
pub mod part;
pub mod pipeline;
pub mod pressing;
pub mod provenance;
pub mod report;
pub mod sintering;

use anyhow::Result;
use case::Case;
use pipeline::{Pipeline, RunLock, Selection, Stage, StageRecord};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

pub use pipeline::{code_version, CODE_VERSION};

/// The stages, in order (their directories are `RUN/NN-name`).
pub const STAGES: [&str; 7] = [
    atomistic::Atomistic::NAME,
    pressing::Pressing::NAME,
    sintering::Sintering::NAME,
    calibration::Calibration::NAME,
    moduli::Moduli::NAME,
    macroscopic::Macro::NAME,
    part::Part::NAME,
];

/// What every stage of a chain run shares.
pub struct Env<'a> {
    pub case: &'a Case,
    /// The pool the DEM runs in (the results do not depend on its size).
    pub pool: &'a rayon::ThreadPool,
    /// Progress lines (stderr in the CLI; silent with --json).
    pub say: &'a (dyn Fn(&str) + Sync),
}

/// How to run the chain on a case.
#[derive(Debug, Clone)]
pub struct Options {
    pub out: PathBuf,
    pub selection: Selection,
    pub threads: Option<usize>,
    /// No progress lines from the pipeline itself.
    pub quiet: bool,
}

/// A figure a stage made, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureRef {
    pub title: String,
    /// Relative to the stage directory.
    pub png: String,
}

impl FigureRef {
    pub fn new(title: &str, png: &str) -> Self {
        FigureRef { title: title.into(), png: png.into() }
    }
}

/// What a chain run did: the stage records and the files written at the end.
pub struct Outcome {
    pub records: Vec<StageRecord>,
    pub report_md: PathBuf,
    pub report_html: PathBuf,
    pub provenance: PathBuf,
}

/// Runs the chain on `case` into `opts.out`.
pub fn run(case: &Case, opts: &Options, say: &(dyn Fn(&str) + Sync)) -> Result<Outcome> {
    let mut pipe = Pipeline::new(opts.out.clone(), STAGES.to_vec(), opts.selection.clone())?;
    // held until the chain ends: a second `sinter run` into this directory is refused meanwhile
    let _lock = RunLock::acquire(&opts.out)?;
    pipe.quiet = opts.quiet;
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = opts.threads.or(case.config.dem.threads) {
        b = b.num_threads(t);
    }
    let pool = b.build()?;
    let env = Env { case, pool: &pool, say };

    // The stages, in order; each passes the material card (or its output) to the next.
    let atomistic = pipe.run::<atomistic::Atomistic>(&env, &())?;
    let card = atomistic.dem_card(&case.card);
    let _pressing = pipe.run::<pressing::Pressing>(&env, &card)?;
    let sintering = pipe.run::<sintering::Sintering>(&env, &card)?;
    let calibration = pipe.run::<calibration::Calibration>(&env, &card)?;
    let calibrated = calibration.card(&pipe.stage_dir(calibration::Calibration::NAME))?;
    let moduli = pipe.run::<moduli::Moduli>(&env, &calibrated)?;
    let moduli_in = macroscopic::MacroIn { moduli: &moduli, dir: pipe.stage_dir(moduli::Moduli::NAME), moduli_hash: pipe.last_hash() };
    let macro_out = pipe.run::<macroscopic::Macro>(&env, &moduli_in)?;
    let part_out = pipe.run::<part::Part>(&env, &moduli_in)?;

    let provenance = provenance::write(case, &pipe, &atomistic, &calibration)?;
    let report = report::chain_report(case, &pipe, &atomistic, &calibration)?;
    let (report_md, report_html) = report.write(&opts.out)?;
    let _ = (sintering, macro_out, part_out);
    Ok(Outcome { records: pipe.records, report_md, report_html, provenance })
}
