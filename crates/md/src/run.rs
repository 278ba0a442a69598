//! A run described by a TOML file: build or read a system, then minimisation and MD stages that
//! write thermo CSV, dumps, checkpoints and the final configuration. `sinter md run` is a thin
//! wrapper around [`run_file`]; Rust callers can build a [`RunConfig`] directly and call
//! [`execute`].

use crate::checkpoint::{read_checkpoint_with_config, write_checkpoint};
use crate::dynamics::{Coupling, Ensemble, Md, Thermo};
use crate::eam::EamTables;
use crate::force::Eam;
use crate::io::{dump_frame, read_lammps_data, write_lammps_data, xyz_frame};
use crate::lattice::{apply_defect, DefectSpec, Lattice, LatticeKind};
use crate::minimize::{minimize, MinResult, MinSettings};
use crate::system::System;
use crate::MdError;
use serde::{Deserialize, Serialize};
use sinterscale_core::config::{load_toml, Checker};
use sinterscale_core::InputError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub potential: PotentialConfig,
    pub system: SystemConfig,
    #[serde(default)]
    pub velocities: Option<VelocityConfig>,
    #[serde(default)]
    pub neighbor: NeighborConfig,
    #[serde(default, rename = "stage")]
    pub stages: Vec<StageConfig>,
    #[serde(default)]
    pub output: OutputConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PotentialConfig {
    /// setfl (`.eam.alloy`) or funcfl (`.eam`) file: a path relative to the config file, or a
    /// name under `$SINTERSCALE_SHARED/potentials`.
    pub file: PathBuf,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    /// Build a lattice (b2, fcc, bcc, sc) ...
    #[serde(default)]
    pub lattice: Option<LatticeKind>,
    /// ... with lattice constant (Å) ...
    #[serde(default)]
    pub a: Option<f64>,
    /// ... and this many cubic cells along x, y, z.
    #[serde(default)]
    pub cells: Option<[usize; 3]>,
    /// Or read a LAMMPS data file.
    #[serde(default)]
    pub data: Option<PathBuf>,
    /// Species of the atom types in order (potential element names); default: the potential's
    /// elements in file order.
    #[serde(default)]
    pub species: Option<Vec<String>>,
    #[serde(default)]
    pub defects: Vec<DefectSpec>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityConfig {
    pub temperature_k: f64,
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// `gaussian` (Maxwell–Boltzmann, the default) or `uniform` (LAMMPS `velocity create`'s
    /// default distribution, for like-for-like benchmarks).
    #[serde(default)]
    pub distribution: VelocityDistribution,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VelocityDistribution {
    #[default]
    Gaussian,
    Uniform,
}
fn d_seed() -> u64 {
    12345
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeighborConfig {
    /// Verlet skin, Å.
    #[serde(default = "d_skin")]
    pub skin: f64,
}
fn d_skin() -> f64 {
    1.0
}
impl Default for NeighborConfig {
    fn default() -> Self {
        NeighborConfig { skin: d_skin() }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StageKind {
    Minimize,
    Nve,
    Nvt,
    Npt,
    Langevin,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    pub kind: StageKind,
    #[serde(default)]
    pub steps: u64,
    #[serde(default = "d_dt")]
    pub dt_ps: f64,
    #[serde(default)]
    pub temperature_k: Option<f64>,
    #[serde(default = "d_tdamp")]
    pub tdamp_ps: f64,
    #[serde(default)]
    pub pressure_bar: f64,
    #[serde(default = "d_pdamp")]
    pub pdamp_ps: f64,
    #[serde(default = "d_coupling")]
    pub coupling: Coupling,
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Thermo row every so many steps (0: only the last).
    #[serde(default)]
    pub thermo_every: u64,
    /// Dump frame every so many steps (0: none); `.xyz` extension gives extended XYZ.
    #[serde(default)]
    pub dump_every: u64,
    #[serde(default)]
    pub dump_file: Option<PathBuf>,
    #[serde(default)]
    pub min: Option<MinSettings>,
}
fn d_dt() -> f64 {
    0.001
}
fn d_tdamp() -> f64 {
    0.1
}
fn d_pdamp() -> f64 {
    1.0
}
fn d_coupling() -> Coupling {
    Coupling::Iso
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Output directory (relative to the current directory).
    #[serde(default = "d_dir")]
    pub dir: PathBuf,
    /// Write OUT/thermo.csv.
    #[serde(default = "d_true")]
    pub thermo_csv: bool,
    /// Write OUT/final.data.
    #[serde(default = "d_true")]
    pub final_data: bool,
    /// Checkpoint OUT/md.ckpt every so many steps (0: only at the end).
    #[serde(default)]
    pub checkpoint_every: u64,
    #[serde(default = "d_true")]
    pub checkpoint: bool,
}
fn d_dir() -> PathBuf {
    PathBuf::from("md-run")
}
fn d_true() -> bool {
    true
}
impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig { dir: d_dir(), thermo_csv: true, final_data: true, checkpoint_every: 0, checkpoint: true }
    }
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub atoms: usize,
    /// MD steps of the run (a resumed run counts the steps before its checkpoint too).
    pub steps: u64,
    /// Wall time of the MD steps (setup, minimisation and output excluded), s.
    pub md_wall_s: f64,
    /// Total wall time, s.
    pub wall_s: f64,
    pub atom_steps_per_s: f64,
    pub threads: usize,
    pub neighbor_builds: u64,
    pub minimizations: Vec<MinResult>,
    pub final_thermo: Thermo,
    pub output_dir: PathBuf,
}

/// Loads the potential and the system of a config (without running anything).
pub fn setup(cfg: &RunConfig, file: &Path) -> Result<(System, Arc<Eam>), MdError> {
    let base = file.parent().unwrap_or(Path::new("."));
    let chk = Checker::new(file);
    let pot = sinterscale_core::config::resolve(base, &cfg.potential.file, Some("potentials"));
    let tables = EamTables::read(&pot)?;
    let sc = &cfg.system;
    let mut sys = match (&sc.data, sc.lattice) {
        (Some(d), None) => {
            let mut s = read_lammps_data(&sinterscale_core::config::resolve(base, d, Some("reference")))?;
            if let Some(sp) = &sc.species {
                if sp.len() != s.ntypes() {
                    return Err(chk
                        .invalid("system.species", format!("{} names for {} atom types in the data file", sp.len(), s.ntypes()))
                        .into());
                }
                s.type_names = sp.clone();
            } else if s.type_names.iter().any(|n| tables.element_index(n).is_none()) {
                // Types named by number: map them to the potential's elements in file order.
                if s.ntypes() > tables.elements.len() {
                    return Err(chk.invalid("system.species", "more atom types than the potential has elements; give `species`").into());
                }
                s.type_names = tables.elements[..s.ntypes()].iter().map(|e| e.name.clone()).collect();
            }
            s
        }
        (None, Some(kind)) => {
            let a = chk.positive(
                "system.a",
                sc.a.ok_or_else(|| InputError::MissingKey {
                    file: file.into(),
                    key: "system.a".into(),
                    expected: "the lattice constant in Å".into(),
                })?,
            )?;
            let cells = sc.cells.ok_or_else(|| InputError::MissingKey {
                file: file.into(),
                key: "system.cells".into(),
                expected: "[nx, ny, nz]".into(),
            })?;
            if cells.contains(&0) {
                return Err(chk.invalid("system.cells", "every count must be at least 1").into());
            }
            let lat = Lattice::new(kind, a);
            lat.check_supercell(cells, tables.cut, cfg.neighbor.skin, "system.a", "system.cells").map_err(|(k, m)| chk.invalid(&k, m))?;
            let species =
                sc.species.clone().unwrap_or_else(|| tables.elements.iter().take(lat.sublattices()).map(|e| e.name.clone()).collect());
            if species.len() != lat.sublattices() {
                return Err(chk
                    .invalid(
                        "system.species",
                        format!("lattice {kind:?} has {} sublattice(s), {} species given", lat.sublattices(), species.len()),
                    )
                    .into());
            }
            let map = tables.map_elements(&species)?;
            let masses: Vec<f64> = map.iter().map(|&e| tables.elements[e].mass).collect();
            lat.build(cells, &species, &masses)
        }
        _ => return Err(chk.invalid("system", "give either `lattice` (with `a` and `cells`) or `data`, not both").into()),
    };
    for (k, d) in sc.defects.iter().enumerate() {
        apply_defect(&mut sys, d).map_err(|e| chk.invalid(&format!("system.defects[{k}]"), e.to_string()))?;
    }
    let eam = Arc::new(Eam::for_species(tables, &sys.type_names)?);
    Ok((sys, eam))
}

/// Reads and validates a config file.
pub fn load(file: &Path) -> Result<RunConfig, MdError> {
    let cfg: RunConfig = load_toml(file)?;
    let chk = Checker::new(file);
    chk.positive("neighbor.skin", cfg.neighbor.skin)?;
    for (k, s) in cfg.stages.iter().enumerate() {
        let key = |n: &str| format!("stage[{k}].{n}");
        chk.positive(&key("dt_ps"), s.dt_ps)?;
        chk.positive(&key("tdamp_ps"), s.tdamp_ps)?;
        chk.positive(&key("pdamp_ps"), s.pdamp_ps)?;
        match s.kind {
            StageKind::Nvt | StageKind::Npt | StageKind::Langevin => {
                let t = s.temperature_k.ok_or_else(|| InputError::MissingKey {
                    file: file.into(),
                    key: key("temperature_k"),
                    expected: "the thermostat's target in K".into(),
                })?;
                chk.temperature(&key("temperature_k"), t)?;
            }
            _ => {}
        }
        if s.dump_every > 0 && s.dump_file.is_none() {
            return Err(chk.invalid(&key("dump_file"), "dump_every > 0 needs a dump_file").into());
        }
        if s.kind == StageKind::Minimize && s.steps > 0 {
            return Err(chk.invalid(&key("steps"), "a minimize stage has no steps; set [stage.min] max_iter").into());
        }
    }
    if let Some(v) = &cfg.velocities {
        if v.temperature_k != 0.0 {
            chk.temperature("velocities.temperature_k", v.temperature_k)?;
        }
    }
    Ok(cfg)
}

fn ensemble(s: &StageConfig) -> Ensemble {
    let t = s.temperature_k.unwrap_or(0.0);
    match s.kind {
        StageKind::Nve | StageKind::Minimize => Ensemble::Nve,
        StageKind::Nvt => Ensemble::Nvt { t_k: t, tdamp_ps: s.tdamp_ps },
        StageKind::Npt => Ensemble::Npt { t_k: t, tdamp_ps: s.tdamp_ps, p_bar: s.pressure_bar, pdamp_ps: s.pdamp_ps, coupling: s.coupling },
        StageKind::Langevin => Ensemble::Langevin { t_k: t, damp_ps: s.tdamp_ps, seed: s.seed },
    }
}

/// Runs a config file; `resume` continues from a checkpoint written by the same config.
pub fn run_file(file: &Path, resume: Option<&Path>, progress: &mut dyn FnMut(&str)) -> Result<RunSummary, MdError> {
    let cfg = load(file)?;
    execute(&cfg, file, resume, progress)
}

/// Runs a loaded config (`file` names it in messages and anchors relative paths).
/// thermo.csv, atomically.
fn write_thermo(path: &Path, rows: &[String]) -> Result<(), MdError> {
    let mut s = String::from(Thermo::CSV_HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(r);
        s.push('\n');
    }
    sinterscale_core::io::atomic_write(path, s.as_bytes())?;
    Ok(())
}

/// Opens a stage's dump for appending: new (truncated) at the stage's start, or, resuming at
/// `resume_step`, cut back after the last frame at or before that step.
fn open_dump(path: &Path, xyz: bool, resume_step: Option<u64>) -> Result<std::io::BufWriter<std::fs::File>, MdError> {
    let werr = |e| MdError::Input(InputError::Write { path: path.to_path_buf(), source: e });
    let keep = match resume_step {
        None => 0,
        Some(step) => match std::fs::read_to_string(path) {
            Ok(text) => frames_through(&text, xyz, step),
            Err(_) => 0,
        },
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(werr)?;
    }
    let f = std::fs::OpenOptions::new().create(true).write(true).truncate(false).open(path).map_err(werr)?;
    f.set_len(keep as u64).map_err(werr)?;
    let mut w = std::io::BufWriter::new(f);
    use std::io::Seek;
    w.seek(std::io::SeekFrom::End(0)).map_err(werr)?;
    Ok(w)
}

/// Byte length of the frames of a dump (LAMMPS text or extended XYZ) whose timestep is ≤ `step`.
fn frames_through(text: &str, xyz: bool, step: u64) -> usize {
    let mut end = 0;
    let mut pos = 0;
    let mut lines = text.split_inclusive('\n').peekable();
    while let Some(l) = lines.next() {
        let start = pos;
        pos += l.len();
        let frame_step = if xyz {
            // a frame: the atom count, then the comment line with Timestep=N
            match (l.trim().parse::<u64>(), lines.peek()) {
                (Ok(_), Some(c)) if c.contains("Timestep=") => {
                    c.split("Timestep=").nth(1).and_then(|r| r.split_whitespace().next()).and_then(|v| v.parse::<u64>().ok())
                }
                _ => None,
            }
        } else if l.trim() == "ITEM: TIMESTEP" {
            lines.peek().and_then(|n| n.trim().parse::<u64>().ok())
        } else {
            None
        };
        if let Some(fs) = frame_step {
            if fs > step {
                return start;
            }
            end = text.len();
        }
    }
    end.min(pos)
}

pub fn execute(cfg: &RunConfig, file: &Path, resume: Option<&Path>, progress: &mut dyn FnMut(&str)) -> Result<RunSummary, MdError> {
    let t_start = std::time::Instant::now();
    let (sys, eam) = setup(cfg, file)?;
    let out = cfg.output.dir.clone();
    // the checkpoint carries the hash of the config file it was made with
    let config_hash = sinterscale_core::checkpoint::ConfigHash::of_file(file);
    let mut md = match resume {
        Some(ck) => {
            let (md, made_with) = read_checkpoint_with_config(ck, eam.clone())?;
            let c = sinterscale_core::checkpoint::Checkpoint::new("md", 0, made_with, Vec::new());
            c.check_config(&config_hash).map_err(|m| {
                MdError::Invalid(format!(
                    "{}: {m}: resume with the config {} was made with, or start afresh without --resume",
                    ck.display(),
                    ck.display()
                ))
            })?;
            if md.sys.len() != sys.len() {
                return Err(MdError::Invalid(format!(
                    "{}: the checkpoint holds {} atoms, {} builds {}: resume with the config it was made with",
                    ck.display(),
                    md.sys.len(),
                    file.display(),
                    sys.len()
                )));
            }
            md
        }
        None => {
            let mut sys = sys;
            if let Some(v) = &cfg.velocities {
                match v.distribution {
                    VelocityDistribution::Gaussian => sys.maxwell_boltzmann(v.temperature_k, v.seed),
                    VelocityDistribution::Uniform => sys.uniform_velocities(v.temperature_k, v.seed),
                }
            }
            Md::new(sys, eam.clone(), cfg.neighbor.skin)?
        }
    };
    let start_step = md.step;
    let thermo_path = out.join("thermo.csv");
    let mut thermo_rows: Vec<String> = if resume.is_some() && thermo_path.exists() {
        std::fs::read_to_string(&thermo_path)
            .map_err(|e| InputError::Read { path: thermo_path.clone(), source: e })?
            .lines()
            .skip(1)
            .filter(|l| l.split(',').next().and_then(|s| s.parse::<u64>().ok()).is_some_and(|s| s <= start_step))
            .map(String::from)
            .collect()
    } else {
        Vec::new()
    };
    let mut mins = Vec::new();
    let mut md_wall = 0.0;
    let mut steps_run = 0u64;
    let mut stage_begin = 0u64;
    let ckpt_path = out.join("md.ckpt");
    let mut last_ens = Ensemble::Nve;
    for (k, st) in cfg.stages.iter().enumerate() {
        let stage_end = stage_begin + st.steps;
        if st.kind == StageKind::Minimize {
            if start_step > stage_begin || (start_step == stage_begin && resume.is_some() && start_step > 0) {
                continue;
            }
            let s = st.min.clone().unwrap_or_default();
            let r = minimize(&mut md, &s)?;
            progress(&format!("stage {k} minimize: E = {:.8} eV, max force {:.2e} eV/Å, {}", r.energy_ev, r.max_force, r.reason));
            mins.push(r);
            continue;
        }
        if stage_end <= start_step {
            stage_begin = stage_end;
            continue;
        }
        let ens = ensemble(st);
        last_ens = ens.clone();
        let todo = stage_end - md.step.max(stage_begin);
        // Dumps are appended as they are written; a resumed stage cuts its dump back to the
        // checkpoint's frame and continues it, so the file is the uninterrupted run's.
        let mut dump = match (&st.dump_file, st.dump_every) {
            (Some(p), e) if e > 0 => {
                let path = out.join(p);
                let xyz = p.extension().is_some_and(|x| x == "xyz" || x == "extxyz");
                Some((open_dump(&path, xyz, (md.step > stage_begin).then_some(md.step))?, path, xyz))
            }
            _ => None,
        };
        let thermo_every = if st.thermo_every == 0 { st.steps.max(1) } else { st.thermo_every };
        if md.step == stage_begin {
            md.compute_forces(true)?;
            thermo_rows.push(md.thermo(&ens).csv_row());
            // a frame of the stage's start state
            if let Some((f, path, xyz)) = dump.as_mut() {
                let r = if *xyz { xyz_frame(f, &md.sys, md.step) } else { dump_frame(f, &md.sys, md.step) };
                r.map_err(|e| InputError::Write { path: path.clone(), source: e })?;
            }
        }
        let ck_every = cfg.output.checkpoint_every;
        let t0 = std::time::Instant::now();
        let mut io_time = 0.0;
        let task = format!("MD stage {k} ({:?})", st.kind);
        md.run(&ens, st.dt_ps, todo, thermo_every, |m| {
            let local = m.step - stage_begin;
            sinterscale_core::progress::advance(&task, local as f64, st.steps as f64, "steps");
            if m.step.is_multiple_of(thermo_every) || m.step == stage_end {
                let t = std::time::Instant::now();
                thermo_rows.push(m.thermo(&ens).csv_row());
                io_time += t.elapsed().as_secs_f64();
            }
            if let Some((f, path, xyz)) = dump.as_mut() {
                if local.is_multiple_of(st.dump_every) {
                    let t = std::time::Instant::now();
                    let r = if *xyz { xyz_frame(f, &m.sys, m.step) } else { dump_frame(f, &m.sys, m.step) };
                    r.map_err(|e| InputError::Write { path: path.clone(), source: e })?;
                    io_time += t.elapsed().as_secs_f64();
                }
            }
            if ck_every > 0 && m.step.is_multiple_of(ck_every) && cfg.output.checkpoint {
                let t = std::time::Instant::now();
                // the outputs as far as the checkpoint, then the checkpoint: a run killed after
                // it resumes to the uninterrupted run's files
                if let Some((f, path, _)) = dump.as_mut() {
                    f.flush().and_then(|_| f.get_ref().sync_data()).map_err(|e| InputError::Write { path: path.clone(), source: e })?;
                }
                if cfg.output.thermo_csv {
                    write_thermo(&thermo_path, &thermo_rows)?;
                }
                write_checkpoint(&ckpt_path, m, config_hash)?;
                io_time += t.elapsed().as_secs_f64();
            }
            Ok(())
        })
        .map_err(|e| match e {
            MdError::Unstable(m) => MdError::Unstable(format!(
                "{}: [[stage]] {} ({:?}, dt_ps = {}): {m}; the last good checkpoint is kept",
                file.display(),
                k + 1,
                st.kind,
                st.dt_ps
            )),
            e => e,
        })?;
        // A final thermo row with energies, if the last step did not compute them.
        if !md.ev_valid {
            md.compute_forces(true)?;
            let row = md.thermo(&ens).csv_row();
            if let Some(last) = thermo_rows.last_mut() {
                *last = row;
            }
        }
        sinterscale_core::progress::finish(&task);
        md_wall += t0.elapsed().as_secs_f64() - io_time;
        steps_run += todo;
        if let Some((mut f, path, _)) = dump {
            f.flush().map_err(|e| InputError::Write { path, source: e })?;
        }
        progress(&format!(
            "stage {k} {:?}: {} steps, T = {:.2} K, E = {:.6} eV",
            st.kind,
            todo,
            md.sys.temperature(),
            md.thermo(&ens).etotal_ev
        ));
        stage_begin = stage_end;
    }
    if !md.ev_valid {
        md.compute_forces(true)?;
    }
    if cfg.output.thermo_csv {
        write_thermo(&thermo_path, &thermo_rows)?;
    }
    if cfg.output.final_data {
        write_lammps_data(&out.join("final.data"), &md.sys, &format!("sinterscale md run {} step {}", file.display(), md.step))?;
    }
    if cfg.output.checkpoint {
        write_checkpoint(&ckpt_path, &md, config_hash)?;
    }
    let atoms = md.sys.len();
    Ok(RunSummary {
        atoms,
        steps: md.step,
        md_wall_s: md_wall,
        wall_s: t_start.elapsed().as_secs_f64(),
        atom_steps_per_s: if md_wall > 0.0 { atoms as f64 * steps_run as f64 / md_wall } else { 0.0 },
        threads: rayon::current_num_threads(),
        neighbor_builds: md.nl.builds,
        minimizations: mins,
        final_thermo: md.thermo(&last_ens),
        output_dir: out,
    })
}
