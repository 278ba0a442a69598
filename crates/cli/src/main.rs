//! `sinter`: the sinterscale command line. It parses arguments, reads inputs, calls the scale
//! crates and writes outputs; the physics lives in those crates.

use clap::{CommandFactory, Parser, Subcommand};
use sinterscale_cli::cmd;
use sinterscale_cli::output::{install_progress, Ctx, Verbosity};

const ABOUT: &str = "sinterscale: a multiscale simulator of powder sintering (MD -> DEM -> continuum)";

const LONG_ABOUT: &str = "sinterscale: a multiscale simulator of powder sintering.

Atomistic diffusion (EAM molecular dynamics) gives the grain-boundary diffusivity; a discrete
element model of the powder in a die turns it into densification curves and viscous moduli; a
continuum model uses those to predict the sintering of real parts.

Examples:
  sinter run                                  # the built-in NiAl case of Rojek et al.
  sinter arrhenius fit data.csv               # D0 and Q from D(T), with an Arrhenius plot
  sinter material show NiAl                   # the material card, every value with its source";

#[derive(Parser)]
#[command(name = "sinter", version = sinterscale_chain::CODE_VERSION, about = ABOUT, long_about = LONG_ABOUT)]
struct Cli {
    /// Print a machine-readable JSON summary on standard output instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// The memory a job may need (e.g. 64GiB, 500MB): inputs whose estimate is larger are refused
    /// before anything is allocated (default 16GiB, or $SINTERSCALE_MEMORY_LIMIT).
    #[arg(long, global = true, value_name = "BYTES", value_parser = memory_limit)]
    memory_limit: Option<u64>,
    /// Say nothing on stderr but warnings and errors (no stage messages, no progress bars).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// Also log the progress of long loops as lines (every 10 %, with the rate and the time
    /// left) when stderr is not a terminal, e.g. in a batch job; on a terminal a bar shows it.
    #[arg(short, long, global = true)]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    Run(cmd::run::Args),
    /// Arrhenius laws: fit D0 and Q to a D(T) table, or evaluate D at given temperatures.
    #[command(subcommand)]
    Arrhenius(cmd::arrhenius::Cmd),
    /// Material cards: list the built-in ones, show one with every value's unit and source.
    #[command(subcommand)]
    Material(cmd::material::Cmd),
    /// Atomistic scale: EAM molecular dynamics (LAMMPS formats and numbers).
    #[command(subcommand)]
    Md(cmd::md::Cmd),
    /// Micro scale: discrete element model of the powder in a die.
    #[command(subcommand)]
    Dem(cmd::dem::Cmd),
    /// Macro scale: continuum viscous sintering of a material point along a loading path.
    Macro(cmd::macro_model::Args),
    // its about and long help (with the examples) come from cmd::moduli::Args
    Moduli(cmd::moduli::Args),
    /// Part scale: finite-element sintering of an axisymmetric part (die with friction, free, HIP).
    Part(cmd::part::Args),
    /// Shell completions for sinter's commands and options, on stdout.
    ///
    /// Examples:
    ///   sinter completions bash > ~/.local/share/bash-completion/completions/sinter
    ///   sinter completions zsh > ~/.zfunc/_sinter     # with fpath+=~/.zfunc in ~/.zshrc
    ///   sinter completions fish > ~/.config/fish/completions/sinter.fish
    #[command(verbatim_doc_comment)]
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

fn memory_limit(s: &str) -> Result<u64, String> {
    sinterscale_core::limits::parse_bytes(s).ok_or_else(|| format!("`{s}`: expected a byte count such as 64GiB, 500MB or 2e10"))
}

/// Whether a command spreads its runs over MPI ranks ([`sinterscale_core::ranks`]); the others
/// are refused under `mpirun -np N` with N > 1, rather than run N times over the same files.
fn spreads(c: &Command) -> bool {
    matches!(
        c,
        Command::Moduli(_)
            | Command::Md(cmd::md::Cmd::Diffusion { .. })
            | Command::Dem(cmd::dem::Cmd::Press { .. } | cmd::dem::Cmd::Sinter { .. } | cmd::dem::Cmd::Calibrate { .. })
    )
}

fn main() {
    let cli = Cli::parse();
    // MPI is started after the arguments parse (so `--help` needs no MPI) and ended by dropping
    // the session before the process exits
    #[cfg(feature = "mpi")]
    let session = match sinterscale_cli::mpi::start() {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("error: starting MPI: {e:#}");
            std::process::exit(1);
        }
    };
    let code = run(cli);
    #[cfg(feature = "mpi")]
    drop(session);
    std::process::exit(code);
}

fn run(cli: Cli) -> i32 {
    let verbosity = match (cli.quiet, cli.verbose) {
        (true, _) => Verbosity::Quiet,
        (_, true) => Verbosity::Verbose,
        _ => Verbosity::Normal,
    };
    let ctx = Ctx::new(cli.json, verbosity);
    install_progress(verbosity);
    sinterscale_core::limits::set_memory_limit_bytes(cli.memory_limit);
    let ranks = sinterscale_core::ranks::current();
    if ranks.size() > 1 && !spreads(&cli.command) {
        if ranks.is_root() {
            ctx.fail(&anyhow::anyhow!(
                "this command runs on one process; under MPI ({} ranks) only `sinter md diffusion`, `sinter moduli` and `sinter dem calibrate` spread their runs over the ranks, and `sinter dem press` and `sinter dem sinter` their steps (docs/mpi.md)",
                ranks.size()
            ));
        }
        return 1;
    }
    let result = match cli.command {
        Command::Run(a) => cmd::run::run(a, &ctx),
        Command::Arrhenius(c) => cmd::arrhenius::run(c, &ctx),
        Command::Material(c) => cmd::material::run(c, &ctx),
        Command::Md(c) => cmd::md::run(c, &ctx),
        Command::Dem(c) => cmd::dem::run(c, &ctx),
        Command::Macro(a) => cmd::macro_model::run(a, &ctx),
        Command::Moduli(a) => cmd::moduli::run(a, &ctx),
        Command::Part(a) => cmd::part::run(a, &ctx),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut Cli::command(), "sinter", &mut std::io::stdout());
            Ok(())
        }
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            ctx.fail(&e);
            1
        }
    }
}
