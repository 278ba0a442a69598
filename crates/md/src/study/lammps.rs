//! `sinter md diffusion --engine lammps` (issue 18): the study's runs on an external LAMMPS, from
//! the decks of [`super::export`], with the trajectory analysed by the study's own analysis
//! ([`super::analysis`]), so that both engines' D, fits and card come from the same code.
//!
//! LAMMPS is found as `--lammps CMD` (split on whitespace: `mpirun -np 8 lmp` works), else
//! `$SINTERSCALE_LAMMPS`, else `lmp`, `lmp_serial` or `lmp_mpi` on the PATH, else the wrapper that
//! `../shared/tools/install-lammps.sh` installs. It is checked (`-h`: `eam/alloy` and gzip dumps)
//! before any run starts. A run is one LAMMPS process in `OUTPUT/lammps/runs/TAG_TK/`
//! (`-log lammps.log -screen none`), its progress read from the log's thermo rows. LAMMPS is not
//! restarted mid-run: an interrupted run starts again; a finished one (complete log, unchanged
//! deck) is only re-analysed.

use super::analysis::analyse;
use super::config::StudyConfig;
use super::export::write_run;
use super::results::{GbInfo, RunResult};
use super::{io_err, Kind};
use crate::dump::read_dumps;
use crate::system::{SimBox, System};
use crate::MdError;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// How to start LAMMPS: the program and its leading arguments (e.g. `mpirun -np 4 lmp`).
#[derive(Debug, Clone, PartialEq)]
pub struct LammpsCommand {
    pub argv: Vec<String>,
    /// Where the command came from (`--lammps`, `$SINTERSCALE_LAMMPS`, the PATH, the peer install).
    pub found_by: String,
}

impl LammpsCommand {
    /// Finds LAMMPS (module docs for the order) and checks that it runs, has `eam/alloy` and can
    /// write gzip dumps.
    pub fn find(given: Option<&str>) -> Result<Self, MdError> {
        let split = |s: &str| s.split_whitespace().map(String::from).collect::<Vec<_>>();
        let cmd = if let Some(g) = given.filter(|g| !g.trim().is_empty()) {
            LammpsCommand { argv: split(g), found_by: "--lammps".into() }
        } else if let Some(e) = std::env::var("SINTERSCALE_LAMMPS").ok().filter(|e| !e.trim().is_empty()) {
            LammpsCommand { argv: split(&e), found_by: "$SINTERSCALE_LAMMPS".into() }
        } else if let Some(p) = ["lmp", "lmp_serial", "lmp_mpi"].iter().find_map(|n| on_path(n)) {
            LammpsCommand { argv: vec![p.display().to_string()], found_by: "the PATH".into() }
        } else if let Some(p) = peer_install().filter(|p| p.is_file()) {
            LammpsCommand { argv: vec![p.display().to_string()], found_by: "the peer install of install-lammps.sh".into() }
        } else {
            return Err(MdError::Invalid(
                "--engine lammps: no LAMMPS found (--lammps CMD, $SINTERSCALE_LAMMPS, lmp/lmp_serial/lmp_mpi on the PATH, \
                 or the wrapper of ../shared/tools/install-lammps.sh); give one, e.g. --lammps \"mpirun -np 4 lmp\""
                    .into(),
            ));
        };
        cmd.check()?;
        Ok(cmd)
    }

    fn command(&self) -> Command {
        let mut c = Command::new(&self.argv[0]);
        c.args(&self.argv[1..]);
        c
    }

    fn check(&self) -> Result<(), MdError> {
        let shown = self.argv.join(" ");
        let o = self
            .command()
            .arg("-h")
            .stdin(Stdio::null())
            .output()
            .map_err(|e| MdError::Invalid(format!("--engine lammps: `{shown}` (from {}) does not start: {e}", self.found_by)))?;
        let help = String::from_utf8_lossy(&o.stdout);
        if !help.contains("eam/alloy") {
            return Err(MdError::Invalid(format!(
                "--engine lammps: `{shown} -h` lists no pair style eam/alloy: a LAMMPS with the MANYBODY package is needed"
            )));
        }
        if !(help.contains("LAMMPS_GZIP") || help.contains("Extension: .gz")) {
            return Err(MdError::Invalid(format!(
                "--engine lammps: `{shown}` was built without gzip support (-DLAMMPS_GZIP); the decks dump traj.dump.gz"
            )));
        }
        Ok(())
    }
}

fn on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.metadata().map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0).unwrap_or(false))
}

/// Where `install-lammps.sh` puts its wrapper by default.
fn peer_install() -> Option<PathBuf> {
    let data = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(data.join("sinterscale/peers/bin/lmp-peer"))
}

/// One thermo block of a LAMMPS log: the column names and the numeric rows.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct ThermoBlock {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl ThermoBlock {
    fn col(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.eq_ignore_ascii_case(name))
    }
}

/// The thermo blocks of a log (`Step …` header to `Loop time of …`); a line that is not all
/// numbers with the header's width (a warning) is skipped.
pub(super) fn thermo_blocks(log: &str) -> Vec<ThermoBlock> {
    let mut out = Vec::new();
    let mut cur: Option<ThermoBlock> = None;
    for line in log.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.first() == Some(&"Step") {
            cur = Some(ThermoBlock { columns: words.iter().map(|w| w.to_string()).collect(), rows: Vec::new() });
        } else if line.starts_with("Loop time of") {
            if let Some(b) = cur.take() {
                out.push(b);
            }
        } else if let Some(b) = cur.as_mut() {
            let v: Result<Vec<f64>, _> = words.iter().map(|w| w.parse::<f64>()).collect();
            if let Ok(v) = v {
                if v.len() == b.columns.len() {
                    b.rows.push(v);
                }
            }
        }
    }
    // A block still open (the run in progress) counts too.
    out.extend(cur);
    out
}

/// The last step written to the log so far, counted over both runs (NPT, then NVT from 0).
fn steps_done(log: &str, npt_steps: u64) -> u64 {
    let b = thermo_blocks(log);
    let last = |blk: &ThermoBlock| blk.col("Step").and_then(|c| blk.rows.last().map(|r| r[c] as u64)).unwrap_or(0);
    match b.len() {
        0 => 0,
        1 => last(&b[0]),
        _ => npt_steps + last(&b[1]),
    }
}

/// Runs (or re-analyses) one run of the study on LAMMPS in `dir`, and analyses its dump.
#[allow(clippy::too_many_arguments)]
pub(super) fn lammps_run(
    cfg: &StudyConfig,
    file: &Path,
    lmp: &LammpsCommand,
    pot: &Path,
    elements: &[String],
    name: &str,
    kind: &Kind,
    t: f64,
    sys0: &System,
    gb: Option<&GbInfo>,
    dir: &Path,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<RunResult, MdError> {
    let start = std::time::Instant::now();
    let label = format!("{name} {t} K");
    let deck_path = dir.join("in.lammps");
    let log_path = dir.join("lammps.log");
    let old_deck = std::fs::read_to_string(&deck_path).ok();
    let run = write_run(cfg, file, dir, pot, elements, name, sys0, gb, t)?;
    let deck = std::fs::read_to_string(&deck_path).map_err(|e| io_err(&deck_path, e))?;
    let finished = |log: &str| log.contains("Total wall time");
    let dump = dir.join("traj.dump.gz");
    let reuse = old_deck.as_deref() == Some(deck.as_str())
        && dump.is_file()
        && std::fs::read_to_string(&log_path).map(|l| finished(&l)).unwrap_or(false);
    if reuse {
        progress(&format!("{label}: LAMMPS finished this deck earlier; analysing its dump"));
    } else {
        if dump.exists() || log_path.exists() {
            progress(&format!("{label}: an unfinished or outdated LAMMPS run in {}: starting it again", dir.display()));
            for p in [&dump, &log_path] {
                if p.exists() {
                    std::fs::remove_file(p).map_err(|e| io_err(p, e))?;
                }
            }
        }
        let total = run.npt_steps + run.nvt_steps;
        progress(&format!("{label}: LAMMPS `{}` on {} atoms, {total} steps", lmp.argv.join(" "), run.atoms));
        let err_path = dir.join("lmp.err");
        let err_file = std::fs::File::create(&err_path).map_err(|e| io_err(&err_path, e))?;
        let mut child = lmp
            .command()
            .args(["-in", "in.lammps", "-log", "lammps.log", "-screen", "none"])
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err_file)
            .spawn()
            .map_err(|e| MdError::Invalid(format!("{label}: LAMMPS `{}` does not start: {e}", lmp.argv.join(" "))))?;
        let task = format!("{label} LAMMPS");
        // A progress line every 10 % of the steps (the native runs write one per checkpoint),
        // and the live progress bar on a terminal.
        let mut reported = 0;
        let status = loop {
            if let Some(s) = child.try_wait().map_err(|e| io_err(dir, e))? {
                break s;
            }
            std::thread::sleep(std::time::Duration::from_millis(500));
            if let Ok(log) = std::fs::read_to_string(&log_path) {
                let done = steps_done(&log, run.npt_steps);
                sinterscale_core::progress::advance(&task, done as f64, total as f64, "steps");
                let tenth = (10 * done / total.max(1)) as usize;
                if tenth > reported && tenth < 10 {
                    reported = tenth;
                    let stage = if done <= run.npt_steps { "equilibration (NPT)" } else { "production (NVT)" };
                    progress(&format!("{label}: LAMMPS {stage}, {} % of {total} steps", 10 * tenth));
                }
            }
        };
        sinterscale_core::progress::finish(&task);
        let log = std::fs::read_to_string(&log_path).unwrap_or_default();
        if !status.success() || !finished(&log) {
            let err = std::fs::read_to_string(&err_path).unwrap_or_default();
            let why = log
                .lines()
                .chain(err.lines())
                .find(|l| l.starts_with("ERROR"))
                .map(str::to_string)
                .or_else(|| err.lines().last().map(str::to_string))
                .unwrap_or_else(|| format!("exit status {status}"));
            return Err(MdError::Invalid(format!("{label}: LAMMPS failed in {}: {why} (see lammps.log, lmp.err)", dir.display())));
        }
    }
    let log = std::fs::read_to_string(&log_path).map_err(|e| io_err(&log_path, e))?;
    let tr = read_dumps(std::slice::from_ref(&dump))?;
    let n = sys0.len();
    let want_frames = (run.nvt_steps / run.dump_every) as usize + 1;
    if tr.n_atoms() != n || tr.n_frames() != want_frames {
        return Err(MdError::Invalid(format!(
            "{}: {} atoms and {} frames, the run has {n} atoms and writes {want_frames} frames",
            dump.display(),
            tr.n_atoms(),
            tr.n_frames()
        )));
    }
    // The study's analysis on LAMMPS's trajectory: the system at the first production frame, in
    // the box LAMMPS's NPT left (NVT keeps it), the species back from grain B's types.
    let mut sys = sys0.clone();
    sys.bx = SimBox::orthogonal(tr.box_lo[0], tr.box_len[0]);
    let order = sys.id_order();
    let base = sys0.type_names.len() as u32;
    for (k, &i) in order.iter().enumerate() {
        if tr.ids[k] != sys.id[i] || (tr.types[k] - 1) % base != sys.typ[i] {
            return Err(MdError::Invalid(format!(
                "{}: atom id {} has type {}, the study's atom {} species {}",
                dump.display(),
                tr.ids[k],
                tr.types[k],
                sys.id[i],
                sys.typ[i]
            )));
        }
        sys.x[i] = tr.positions[k];
    }
    sys.wrap_all();
    let mut r = analyse(cfg, name, kind, t, &sys, gb, &tr.positions, n, out, progress)?;
    // Means as the native run takes them: T over the production frames after the first, the box
    // over the second half of the equilibration.
    let blocks = thermo_blocks(&log);
    if let Some(nvt) = blocks.get(1) {
        if let Some(c) = nvt.col("Temp") {
            let v: Vec<f64> = nvt.rows.iter().skip(1).map(|row| row[c]).collect();
            if !v.is_empty() {
                r.mean_temperature_k = v.iter().sum::<f64>() / v.len() as f64;
            }
        }
    }
    if let Some(npt) = blocks.first() {
        if let (Some(s), Some(x), Some(y), Some(z)) = (npt.col("Step"), npt.col("Lx"), npt.col("Ly"), npt.col("Lz")) {
            let rows: Vec<&Vec<f64>> = npt.rows.iter().filter(|row| 2 * (row[s] as u64) > run.npt_steps).collect();
            if !rows.is_empty() {
                let m = |c: usize| rows.iter().map(|row| row[c]).sum::<f64>() / rows.len() as f64;
                r.npt_mean_box_a = Some([m(x), m(y), m(z)]);
                r.npt_box_samples = rows.len();
            }
        }
    }
    r.wall_s = start.elapsed().as_secs_f64();
    r.engine = Some(format!("lammps ({})", lmp.argv.join(" ")));
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A log as LAMMPS writes it (two runs, a warning inside one) gives both blocks' rows, and
    /// the steps done count the NPT run before the NVT one.
    #[test]
    fn thermo_blocks_and_progress_from_a_lammps_log() {
        let log = "LAMMPS (22 Jul 2025)\nStep Temp Press PotEng Lx Ly Lz\n0 1573 -12 -8000 10 11 12\n\
                   WARNING: something (src/x.cpp:1)\n50 1560 3 -7990 10.1 11.1 12.1\n100 1570 1 -7995 10.2 11.2 12.2\n\
                   Loop time of 1.2 on 1 procs for 100 steps with 900 atoms\n\nStep Temp Press PotEng Lx Ly Lz\n\
                   0 1570 1 -7995 10.2 11.2 12.2\n25 1580 0 -7994 10.2 11.2 12.2\n";
        let b = thermo_blocks(log);
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].rows.len(), 3);
        assert_eq!(b[0].rows[2][b[0].col("Lx").unwrap()], 10.2);
        assert_eq!(b[1].rows.len(), 2);
        assert_eq!(steps_done(log, 100), 125);
        assert_eq!(steps_done("LAMMPS (22 Jul 2025)\n", 100), 0);
    }
}
