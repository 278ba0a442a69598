//! How commands talk to the user: text or a JSON summary on stdout; progress, warnings and
//! errors on stderr. Progress of the long loops (the physics crates report it through
//! `sinterscale_core::progress`) is a bar with the rate and the time left when stderr is a
//! terminal (indicatif), a line every 10 % with `-v` when it is not (batch jobs, logs), and
//! nothing with `--quiet`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::Value;
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Instant;

/// How much a command says on stderr.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verbosity {
    /// `--quiet`: warnings and errors only.
    Quiet,
    /// The default: stage messages, and a progress bar on a terminal.
    #[default]
    Normal,
    /// `-v`: also the progress as lines (every 10 %) when stderr is not a terminal.
    Verbose,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct Ctx {
    pub json: bool,
    pub verbosity: Verbosity,
}

/// The bar (or the line log) of the task in progress, shared by the sink and by
/// [`Ctx::progress`], which prints above the bar instead of through it.
struct Active {
    task: String,
    bar: Option<ProgressBar>,
    started: Instant,
    /// The last tenth logged (line mode).
    logged_tenth: i64,
}

static ACTIVE: Mutex<Option<Active>> = Mutex::new(None);

/// Writes `msg` and a newline to stderr in one write, so that the lines of several processes
/// (MPI ranks, whose stderr `mpirun` merges) do not interleave within a line.
fn write_line(msg: &str) {
    use std::io::Write;
    let line = format!("{msg}\n");
    let _ = std::io::stderr().lock().write_all(line.as_bytes());
}

/// Prints a line on stderr above the bar, if one is drawn.
fn eprint_line(msg: &str) {
    let guard = ACTIVE.lock().unwrap_or_else(|p| p.into_inner());
    match guard.as_ref().and_then(|a| a.bar.as_ref()) {
        Some(bar) => bar.suspend(|| write_line(msg)),
        None => write_line(msg),
    }
}

/// The progress sink of the command line (installed by [`install_progress`]).
struct BarSink {
    terminal: bool,
    verbosity: Verbosity,
}

fn human(v: f64) -> String {
    if v >= 1e4 {
        format!("{v:.3e}")
    } else {
        format!("{v:.0}")
    }
}

impl sinterscale_core::progress::Sink for BarSink {
    fn advance(&self, task: &str, done: f64, total: f64, unit: &str) {
        if total.is_nan() || total <= 0.0 {
            return;
        }
        let mut guard = ACTIVE.lock().unwrap_or_else(|p| p.into_inner());
        if guard.as_ref().is_none_or(|a| a.task != task) {
            if let Some(old) = guard.take().and_then(|a| a.bar) {
                old.finish_and_clear();
            }
            let bar = self.terminal.then(|| {
                let b = ProgressBar::with_draw_target(Some(total.ceil() as u64), ProgressDrawTarget::stderr_with_hz(5));
                let style = ProgressStyle::with_template(&format!(
                    "{{msg}} [{{bar:30}}] {{percent:>3}}% {{human_pos}}/{{human_len}} {unit} ({{rate}} {unit}/s, {{eta}} left)"
                ))
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .with_key("rate", |st: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = write!(w, "{}", human(st.per_sec()));
                })
                .progress_chars("=> ");
                b.set_style(style);
                b.set_message(task.to_string());
                b
            });
            *guard = Some(Active { task: task.to_string(), bar, started: Instant::now(), logged_tenth: 0 });
        }
        let a = guard.as_mut().expect("set above");
        let frac = (done / total).clamp(0.0, 1.0);
        match &a.bar {
            Some(b) => b.set_position(done.max(0.0).round() as u64),
            None if self.verbosity == Verbosity::Verbose => {
                let tenth = (frac * 10.0).floor() as i64;
                if tenth > a.logged_tenth {
                    a.logged_tenth = tenth;
                    let wall = a.started.elapsed().as_secs_f64();
                    let rate = if wall > 0.0 { done / wall } else { 0.0 };
                    let left = if frac > 0.0 { wall * (1.0 - frac) / frac } else { f64::NAN };
                    write_line(&format!(
                        "{}{task}: {:.0} % ({} of {} {unit}), {} {unit}/s, {left:.0} s left",
                        sinterscale_core::ranks::current().label(),
                        100.0 * frac,
                        human(done),
                        human(total),
                        human(rate)
                    ));
                }
            }
            None => {}
        }
    }

    fn finish(&self, task: &str) {
        let mut guard = ACTIVE.lock().unwrap_or_else(|p| p.into_inner());
        if guard.as_ref().is_some_and(|a| a.task == task) {
            if let Some(bar) = guard.take().and_then(|a| a.bar) {
                bar.finish_and_clear();
            }
        }
    }
}

/// Installs the progress display for this process (once; later calls do nothing).
pub fn install_progress(verbosity: Verbosity) {
    let terminal = std::io::stderr().is_terminal();
    // no sink where nothing would be shown (--quiet, or no terminal without -v): the loops'
    // reports then cost one atomic load instead of a lock per MD step
    if verbosity == Verbosity::Quiet || !(terminal || verbosity == Verbosity::Verbose) {
        return;
    }
    sinterscale_core::progress::set_sink(Box::new(BarSink { terminal, verbosity }));
}

impl Ctx {
    pub fn new(json: bool, verbosity: Verbosity) -> Self {
        Ctx { json, verbosity }
    }

    /// Prints the human-readable text, or the JSON summary with `--json`.
    pub fn report(&self, text: &str, summary: &Value) {
        // under MPI the study's summary is rank 0's alone (the others return none)
        if !sinterscale_core::ranks::current().is_root() {
            return;
        }
        if self.json {
            println!("{}", serde_json::to_string_pretty(summary).expect("JSON values serialise"));
        } else {
            print!("{text}");
            if !text.ends_with('\n') {
                println!();
            }
        }
    }

    /// A progress message on stderr (kept off stdout so `--json` output stays parseable); with
    /// `--quiet` only warnings.
    pub fn progress(&self, msg: &str) {
        if self.verbosity == Verbosity::Quiet && !msg.trim_start().starts_with("warning") {
            return;
        }
        let ranks = sinterscale_core::ranks::current();
        if ranks.size() > 1 {
            eprint_line(&format!("{}{msg}", ranks.label()));
        } else {
            eprint_line(msg);
        }
    }

    /// Reports an error: the whole cause chain on stderr, and a JSON object on stdout with `--json`.
    pub fn fail(&self, e: &anyhow::Error) {
        if let Some(bar) = ACTIVE.lock().unwrap_or_else(|p| p.into_inner()).take().and_then(|a| a.bar) {
            bar.finish_and_clear();
        }
        // thiserror messages already include their source; drop causes repeated verbatim.
        let mut chain: Vec<String> = Vec::new();
        for c in e.chain() {
            let s = c.to_string();
            if !chain.last().is_some_and(|prev| prev.ends_with(&s)) {
                chain.push(s);
            }
        }
        let ranks = sinterscale_core::ranks::current();
        write_line(&format!("{}error: {}", ranks.label(), chain.join(": ")));
        if self.json && ranks.is_root() {
            let kind = e.downcast_ref::<sinterscale_core::InputError>().map(|i| i.kind()).unwrap_or("error");
            println!("{}", serde_json::json!({ "error": chain.join(": "), "kind": kind }));
        }
    }
}
