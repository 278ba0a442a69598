//! The run directory of the chain: stages, reuse, locking.
//!
//! Each stage reads the previous stages' files and writes its own into `RUN/NN-name/`. A stage is
//! first written into `RUN/NN-name.partial/` and renamed when it completes, so an interrupted
//! run never leaves a stage that looks finished; a long stage may keep a checkpoint in its
//! partial directory and resume from it. A finished stage records the hash of its inputs (its
//! settings, the content of its input files, the code version) in `stage.json`; the next run
//! reuses it when that hash is unchanged. One process at a time works in a run directory
//! ([`RunLock`]).

use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use sinterscale_core::io::write_json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// An exclusive claim of one process on a run directory: the file `RUN/.lock` holds the owner's
/// process id and goes when the owner ends. Two runs in one directory would remove each other's
/// partial stages and checkpoints; the second is refused with the owner's pid instead. A lock
/// left by a process that is gone (killed) is taken over.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

impl RunLock {
    pub fn acquire(run_dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
        let path = run_dir.join(".lock");
        let owner = || std::fs::read_to_string(&path).ok().and_then(|s| s.trim().parse::<u32>().ok());
        for attempt in 0..4 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    use std::io::Write;
                    writeln!(f, "{}", std::process::id()).with_context(|| format!("writing {}", path.display()))?;
                    return Ok(RunLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => match owner() {
                    Some(pid) if process_alive(pid) => bail!(
                        "{} is in use by another sinter run (process {pid}); wait for it to finish or choose another --out \
                         (if no such run is going on, remove {})",
                        run_dir.display(),
                        path.display()
                    ),
                    // the owner is gone: take the lock over
                    Some(_) => {
                        let _ = std::fs::remove_file(&path);
                    }
                    // no pid yet: its owner may be writing it; a file still empty on the last try is stale
                    None if attempt < 2 => std::thread::sleep(std::time::Duration::from_millis(50)),
                    None => {
                        let _ = std::fs::remove_file(&path);
                    }
                },
                Err(e) => return Err(e).with_context(|| format!("creating {}", path.display())),
            }
        }
        bail!("{}: could not take the run directory's lock {}", run_dir.display(), path.display())
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether a process with this id runs (Linux: /proc; elsewhere every owner counts as alive, and
/// the error says which file to remove).
fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// The version of the code: crate version and the git commit it was built from (`sinter
/// --version` prints it, the report and the provenance record it).
pub const CODE_VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (", env!("SINTERSCALE_GIT_COMMIT"), ")");

/// [`CODE_VERSION`] as a `String`.
pub fn code_version() -> String {
    CODE_VERSION.to_string()
}

/// SHA-256 of a file's content, hex.
pub fn file_hash(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read to hash it", path.display()))?;
    Ok(hex(&Sha256::digest(&bytes)))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// One stage of the chain: a function from typed inputs to a typed, serialisable output, written
/// into its own directory. `Env` is what every stage of a chain shares (the case, the thread
/// pool, the progress sink); `Input` what it takes from the stages before it.
pub trait Stage {
    /// The stage's name (`--from`, `--only`, the directory `NN-name`).
    const NAME: &'static str;
    type Env<'a>;
    type Input<'a>;
    type Output: Serialize + DeserializeOwned;
    /// The values the output depends on (with the code version and `files`, its reuse hash).
    fn settings(env: &Self::Env<'_>, input: &Self::Input<'_>) -> Result<Value>;
    /// Input files whose content the output depends on.
    fn files(_env: &Self::Env<'_>, _input: &Self::Input<'_>) -> Vec<PathBuf> {
        Vec::new()
    }
    /// Runs the stage, writing into `dir` (renamed to the stage's directory when it returns).
    fn run(env: &Self::Env<'_>, input: &Self::Input<'_>, dir: &Path) -> Result<Self::Output>;
}

/// What happened to a stage in this run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StageStatus {
    Ran,
    Reused,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageRecord {
    pub name: String,
    pub dir: PathBuf,
    pub inputs_hash: String,
    pub code_version: String,
    pub status: StageStatus,
    /// Wall time of the run that produced the stage's files, s.
    pub wall_s: f64,
    /// The stage's own summary (numbers, file names, figures, notes).
    pub summary: Value,
}

/// Which stages run: all (reusing unchanged ones), from one on, or just one.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    pub force: bool,
    pub from: Option<String>,
    pub only: Option<String>,
}

pub struct Pipeline {
    pub run_dir: PathBuf,
    pub stages: Vec<&'static str>,
    pub selection: Selection,
    pub records: Vec<StageRecord>,
    pub quiet: bool,
}

impl Pipeline {
    pub fn new(run_dir: PathBuf, stages: Vec<&'static str>, selection: Selection) -> Result<Self> {
        for s in selection.from.iter().chain(selection.only.iter()) {
            if !stages.contains(&s.as_str()) {
                bail!("unknown stage `{s}`; the stages are {}", stages.join(", "));
            }
        }
        Ok(Pipeline { run_dir, stages, selection, records: Vec::new(), quiet: false })
    }

    fn index(&self, name: &str) -> usize {
        self.stages.iter().position(|s| *s == name).expect("stage names are fixed by the chain")
    }

    pub fn stage_dir(&self, name: &str) -> PathBuf {
        self.run_dir.join(format!("{:02}-{name}", self.index(name) + 1))
    }

    fn hash_inputs(settings: &Value, files: &[PathBuf]) -> Result<String> {
        let mut h = Sha256::new();
        h.update(code_version().as_bytes());
        // serde_json's maps are ordered by key, so this text is canonical.
        h.update(serde_json::to_string(settings)?.as_bytes());
        for f in files {
            h.update(file_hash(f)?.as_bytes());
        }
        Ok(hex(&h.finalize()))
    }

    fn load(dir: &Path) -> Option<StageRecord> {
        let text = std::fs::read_to_string(dir.join("stage.json")).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Runs (or reuses) a stage. `settings` are the values it depends on, `files` the input files
    /// whose content it depends on; `body` gets the directory to write into and returns the
    /// stage's summary.
    pub fn stage(
        &mut self,
        name: &'static str,
        settings: &Value,
        files: &[PathBuf],
        body: impl FnOnce(&Path) -> Result<Value>,
    ) -> Result<Value> {
        self.stage_with(name, settings, files, &|_| true, body)
    }

    /// As [`Pipeline::stage`]; a finished stage whose summary `reusable` refuses (written by
    /// another version of the stage) is run again.
    fn stage_with(
        &mut self,
        name: &'static str,
        settings: &Value,
        files: &[PathBuf],
        reusable: &dyn Fn(&Value) -> bool,
        body: impl FnOnce(&Path) -> Result<Value>,
    ) -> Result<Value> {
        let dir = self.stage_dir(name);
        let hash = Self::hash_inputs(settings, files)?;
        let i = self.index(name);
        let forced = self.selection.force
            || self.selection.from.as_deref().is_some_and(|f| i >= self.index(f))
            || self.selection.only.as_deref() == Some(name);
        let before_only = self.selection.only.as_deref().is_some_and(|o| i < self.index(o));
        if let Some(mut rec) = Self::load(&dir) {
            if (!forced && rec.inputs_hash == hash && reusable(&rec.summary)) || before_only {
                if rec.inputs_hash != hash {
                    self.say(&format!("stage {name}: reused for --only although its inputs changed since it ran"));
                } else {
                    self.say(&format!("stage {name}: inputs unchanged, reusing {}", dir.display()));
                }
                rec.status = StageStatus::Reused;
                self.records.push(rec.clone());
                return Ok(rec.summary);
            }
        } else if before_only {
            bail!(
                "--only {}: stage `{name}` has not run in {} yet; run the chain without --only first",
                self.selection.only.as_deref().unwrap_or(""),
                self.run_dir.display()
            );
        }
        let partial = dir.with_file_name(format!("{}.partial", dir.file_name().unwrap().to_string_lossy()));
        // A partial directory from an interrupted run with the same inputs may hold a checkpoint.
        let marker = partial.join(".inputs_hash");
        if partial.exists() && std::fs::read_to_string(&marker).ok().as_deref() != Some(hash.as_str()) {
            std::fs::remove_dir_all(&partial).with_context(|| format!("removing stale {}", partial.display()))?;
        }
        std::fs::create_dir_all(&partial).with_context(|| format!("creating {}", partial.display()))?;
        std::fs::write(&marker, &hash).with_context(|| format!("writing {}", marker.display()))?;
        self.say(&format!("stage {name}: running"));
        let t0 = Instant::now();
        let summary = body(&partial).with_context(|| format!("stage {name}"))?;
        let rec = StageRecord {
            name: name.to_string(),
            dir: dir.clone(),
            inputs_hash: hash,
            code_version: code_version(),
            status: StageStatus::Ran,
            wall_s: t0.elapsed().as_secs_f64(),
            summary: summary.clone(),
        };
        write_json(&partial.join("stage.json"), &rec)?;
        let _ = std::fs::remove_file(&marker);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("replacing {}", dir.display()))?;
        }
        std::fs::rename(&partial, &dir).with_context(|| format!("finishing {}", dir.display()))?;
        self.say(&format!("stage {name}: done in {:.1} s", rec.wall_s));
        self.records.push(rec);
        Ok(summary)
    }

    /// Runs (or reuses) the typed stage `S` on `input`: its settings and files make the inputs
    /// hash; a reused stage's output is read back from its `stage.json`.
    pub fn run<S: Stage>(&mut self, env: &S::Env<'_>, input: &S::Input<'_>) -> Result<S::Output> {
        let settings = S::settings(env, input)?;
        let files = S::files(env, input);
        let parses = |v: &Value| serde_json::from_value::<S::Output>(v.clone()).is_ok();
        let v = self.stage_with(S::NAME, &settings, &files, &parses, |dir| Ok(serde_json::to_value(S::run(env, input, dir)?)?))?;
        serde_json::from_value(v).with_context(|| format!("stage {}: its stage.json does not hold its output; rerun with --force", S::NAME))
    }

    /// The inputs hash of the last stage run or reused (a later stage that depends on everything
    /// it depended on can hash this).
    pub fn last_hash(&self) -> String {
        self.records.last().map(|r| r.inputs_hash.clone()).unwrap_or_default()
    }

    fn say(&self, msg: &str) {
        if !self.quiet {
            eprintln!("{msg}");
        }
    }
}

/// `path` relative to `dir` when it lies inside it or beside it (what a table or report beside it
/// cites), else as given.
pub(crate) fn beside(path: &Path, dir: &Path) -> String {
    // in `dir` or below it, else beside one of its two nearest ancestors (`../x`, `../../x`)
    for (up, base) in dir.ancestors().take(3).enumerate().filter(|(_, b)| b.parent().is_some()) {
        if let Ok(p) = path.strip_prefix(base) {
            return format!("{}{}", "../".repeat(up), p.display());
        }
    }
    path.display().to_string()
}

/// The material constants a DEM stage runs with (SI), for the stages' settings: a change of
/// them (another MD study's E, ν, γ_s, Ψ, Ω) reruns the stages.
pub fn dem_constants(card: &sinterscale_core::material::MaterialCard) -> serde_json::Value {
    let p = &card.properties;
    serde_json::json!([
        p.youngs_modulus.si,
        p.poisson_ratio.si,
        p.surface_energy.si,
        p.dihedral_angle.si,
        p.atomic_volume.si,
        p.gb_width.si,
        p.thermal_expansion.si,
        p.theoretical_density.si
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_given_relative_to_a_directory_near_them() {
        assert_eq!(beside(Path::new("/a/b/c.csv"), Path::new("/a/b")), "c.csv");
        assert_eq!(beside(Path::new("/a/b/c.toml"), Path::new("/a/b/rve")), "../c.toml");
        assert_eq!(beside(Path::new("/x/y.toml"), Path::new("/a/b/c/d")), "/x/y.toml");
        assert_eq!(beside(Path::new("/x/y.toml"), Path::new("/a/b")), "/x/y.toml");
    }

    #[test]
    fn a_run_directory_has_one_owner() {
        let d = tempfile::tempdir().unwrap();
        let run = d.path().join("run");
        let lock = RunLock::acquire(&run).unwrap();
        let e = RunLock::acquire(&run).unwrap_err().to_string();
        assert!(e.contains("in use by another sinter run") && e.contains(&std::process::id().to_string()), "{e}");
        assert!(e.contains(&run.display().to_string()), "{e}");
        drop(lock);
        assert!(!run.join(".lock").exists());
        // a lock left by a process that has ended is taken over
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let gone = child.id();
        child.wait().unwrap();
        std::fs::write(run.join(".lock"), format!("{gone}\n")).unwrap();
        let lock = RunLock::acquire(&run).unwrap();
        assert_eq!(std::fs::read_to_string(run.join(".lock")).unwrap().trim(), std::process::id().to_string());
        drop(lock);
    }
}
