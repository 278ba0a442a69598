//! `sinter md diffusion --export-lammps DIR` (issue 18): for every run of a study, the LAMMPS data
//! file and input deck that do what sinterscale's run does, and the `sinter md msd` command that
//! analyses their dump with the study's analysis, so a user who outgrows one machine runs the MD
//! on LAMMPS (with MPI, on a cluster) and keeps this analysis.
//!
//! What carries over exactly: the relaxed structure (the study's cached bicrystal, or its bulk
//! block), the initial velocities (the study's Maxwell–Boltzmann draw for that temperature, in
//! the data file's `Velocities`), the potential file, the step, the ensembles and their damping
//! times (NPT Nosé–Hoover, anisotropic at 0 bar, then NVT; `fix npt`/`fix nvt` are the same
//! equations of motion, docs/md.md), the neighbour skin, the production length and the dump
//! interval. The trajectories then differ by round-off growing chaotically, as between two MPI
//! layouts of LAMMPS itself: D agrees within the runs' errors, not bit for bit.
//!
//! The grains of a bicrystal are told apart by atom type (types 1, 2: Ni, Al of grain A; 3, 4: of
//! grain B, all mapped to the same elements by `pair_coeff`), which is how `sinter md msd
//! --grain-b-types 3,4` removes each grain's drift.

use super::config::StudyConfig;
use super::results::GbInfo;
use super::{io_err, kind_of, tag, Kind};
use crate::io::write_lammps_data;
use crate::system::System;
use crate::MdError;
use serde::Serialize;
use sinterscale_core::io::atomic_write;
use std::path::{Path, PathBuf};

/// One exported run.
#[derive(Debug, Clone, Serialize)]
pub struct ExportedRun {
    pub system: String,
    pub t_k: f64,
    /// The run's directory: `system.data`, `in.lammps`, and for a bicrystal `analyse.sh`.
    pub dir: PathBuf,
    pub atoms: usize,
    /// Equilibration (NPT) and production (NVT) steps, and the dump interval in steps.
    pub npt_steps: u64,
    pub nvt_steps: u64,
    pub dump_every: u64,
    /// The analysis command (None for bulk, which `sinter md msd` does not analyse).
    pub analyse: Option<String>,
}

/// The system of a run as LAMMPS gets it: grain B's atoms moved to types 3, 4 (bicrystal), the
/// study's initial velocities drawn.
fn lammps_system(sys0: &System, gb: Option<&GbInfo>, t: f64, seed: u64) -> System {
    let mut sys = sys0.clone();
    sys.maxwell_boltzmann(t, seed ^ (t.round() as u64));
    if let Some(g) = gb {
        let base = sys.type_names.len() as u32;
        for i in 0..sys.len() {
            // grain_of_id is in id order, ids 1..=n
            if g.grain_of_id[(sys.id[i] - 1) as usize] == 1 {
                sys.typ[i] += base;
            }
        }
        let names = sys.type_names.clone();
        let masses = sys.type_mass.clone();
        sys.type_names.extend(names);
        sys.type_mass.extend(masses);
    }
    sys
}

/// Writes the decks of every run of `cfg` into `dir` (the structures come from the study's cache,
/// relaxed first if needed); `pot` is the resolved potential file.
pub(super) fn export(
    cfg: &StudyConfig,
    file: &Path,
    dir: &Path,
    pot: &Path,
    elements: &[String],
    systems: &[(String, System, Option<GbInfo>)],
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<ExportedRun>, MdError> {
    let mut out = Vec::new();
    for (name, sys0, gb) in systems {
        for &t in &cfg.temperatures_k {
            let run = dir.join(format!("{}_{:.0}K", tag(name), t));
            let r = write_run(cfg, file, &run, pot, elements, name, sys0, gb.as_ref(), t)?;
            progress(&format!("{name} {t} K: LAMMPS data and deck in {} ({} atoms)", run.display(), r.atoms));
            out.push(r);
        }
    }
    Ok(out)
}

/// Writes one run's `system.data`, `in.lammps` and (bicrystal) `analyse.sh` into `run`.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_run(
    cfg: &StudyConfig,
    file: &Path,
    run: &Path,
    pot: &Path,
    elements: &[String],
    name: &str,
    sys0: &System,
    gb: Option<&GbInfo>,
    t: f64,
) -> Result<ExportedRun, MdError> {
    let m = &cfg.md;
    let dt_ps = m.dt_fs / 1000.0;
    let npt_steps = (m.equilibration_ps / dt_ps).round() as u64;
    let dump_every = (m.sample_every_ps / dt_ps).round() as u64;
    let frames = (m.production_ps / m.sample_every_ps).round() as u64;
    let nvt_steps = frames * dump_every;
    let pot = std::fs::canonicalize(pot).unwrap_or_else(|_| pot.to_path_buf());
    let kind = kind_of(name).map_err(MdError::Invalid)?;
    std::fs::create_dir_all(run).map_err(|e| io_err(run, e))?;
    let sys = lammps_system(sys0, gb, t, m.seed);
    let title = format!("sinterscale md diffusion --export-lammps: {name} at {t} K ({})", file.display());
    write_lammps_data(&run.join("system.data"), &sys, &title)?;
    // pair_coeff maps every type to its element (grain B's types 3, 4 to Ni, Al again)
    let map: Vec<&str> = sys.type_names.iter().map(String::as_str).collect();
    for e in &map {
        if !elements.iter().any(|x| x == e) {
            return Err(MdError::Invalid(format!("{name}: species {e} is not in the potential {}", pot.display())));
        }
    }
    let deck = format!(
        "# Written by `sinter md diffusion --export-lammps` ({version}) from {cfg_file}:\n\
         # {name} at {t} K, {atoms} atoms: NPT (Nosé–Hoover, anisotropic, 0 bar) for {eq} ps, then NVT for\n\
         # {prod} ps with unwrapped positions dumped every {sample} ps; the potential, step, damping times,\n\
         # skin and initial velocities of sinterscale's run (docs/diffusion.md, LAMMPS interoperation).\n\
         # Run:      lmp -in in.lammps        (or: mpirun -np N lmp -in in.lammps)\n\
         # Analyse:  sh analyse.sh            (sinter md msd on traj.dump.gz)\n\
         units           metal\n\
         atom_style      atomic\n\
         boundary        p p p\n\
         atom_modify     map array\n\
         read_data       system.data\n\
         pair_style      eam/alloy\n\
         pair_coeff      * * {pot} {map}\n\
         neighbor        {skin} bin\n\
         neigh_modify    every 1 delay 0 check yes\n\
         timestep        {dt}\n\
         thermo_style    custom step temp press pe lx ly lz\n\
         thermo          {thermo}\n\
         fix             eq all npt temp {t} {t} {tdamp} aniso 0.0 0.0 {pdamp}\n\
         run             {npt_steps}\n\
         unfix           eq\n\
         reset_timestep  0\n\
         thermo          {dump_every}\n\
         fix             prod all nvt temp {t} {t} {tdamp}\n\
         dump            traj all custom {dump_every} traj.dump.gz id type element xu yu zu\n\
         dump_modify     traj element {map} sort id\n\
         run             {nvt_steps}\n",
        version = env!("CARGO_PKG_VERSION"),
        cfg_file = file.display(),
        atoms = sys.len(),
        eq = m.equilibration_ps,
        prod = m.production_ps,
        sample = m.sample_every_ps,
        pot = pot.display(),
        map = map.join(" "),
        skin = m.skin_a,
        dt = dt_ps,
        thermo = (npt_steps / 100).max(1),
        tdamp = m.tdamp_ps,
        pdamp = m.pdamp_ps,
    );
    atomic_write(&run.join("in.lammps"), deck.as_bytes())?;
    let analyse = match (&kind, gb) {
        (Kind::Boundary(_), Some(_)) => {
            let a = &cfg.analysis;
            let base = sys0.type_names.len();
            let grain_b: Vec<String> = (base + 1..=2 * base).map(|k| k.to_string()).collect();
            let mut cmd = format!(
                "sinter md msd traj.dump.gz --timestep-fs {} --slab-width-nm {} --interior-distance-a {} \
                 --grain-b-types {} --blocks {} --origin-every-ps {} --tolerance {}",
                m.dt_fs,
                a.slab_width_nm,
                a.interior_distance_a,
                grain_b.join(","),
                a.blocks,
                a.origin_every_ps,
                a.slope_tolerance
            );
            if let Some(w) = a.window_ps {
                cmd.push_str(&format!(" --window {},{}", w[0], w[1]));
            }
            if let Some(l) = a.max_lag_ps {
                cmd.push_str(&format!(" --max-lag-ps {l}"));
            }
            if a.window_criterion == crate::msd::Criterion::LinearGrowth {
                cmd.push_str(" --criterion linear-growth");
            }
            cmd.push_str(" --json > msd.json");
            let script = format!(
                "#!/bin/sh\n# The study's analysis of this run's LAMMPS dump (grain B = types {}; the boundary planes are\n\
                 # located from the grains at the first frame, after the NPT equilibration moved them):\n\
                 # D_gb with its standard error, the lag window and its regime, δ·D.\n\
                 cd \"$(dirname \"$0\")\" || exit 1\n{cmd}\n",
                grain_b.join(", ")
            );
            atomic_write(&run.join("analyse.sh"), script.as_bytes())?;
            Some(cmd)
        }
        _ => None,
    };
    Ok(ExportedRun {
        system: name.to_string(),
        t_k: t,
        dir: run.to_path_buf(),
        atoms: sys.len(),
        npt_steps,
        nvt_steps,
        dump_every,
        analyse,
    })
}
