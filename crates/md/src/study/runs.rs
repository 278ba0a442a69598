//! The MD runs of the study: the relaxed bicrystal (cached in `OUTPUT/structures/`), the bulk
//! block, and one run per system and temperature (NPT equilibration, NVT production recording
//! unwrapped positions in `frames.bin`, checkpoints in `md.ckpt` so an interrupted run resumes).

use super::analysis::analyse;
use super::config::StudyConfig;
use super::results::{GbInfo, RunResult, ScanRow};
use super::{io_err, tag, Kind};
use crate::bicrystal::BicrystalSpec;
use crate::checkpoint::{read_checkpoint, read_checkpoint_with_config, write_checkpoint};
use crate::dynamics::{Coupling, Ensemble, Md};
use crate::force::Eam;
use crate::gb::{dz_periodic, scan_and_relax, ScanSettings, B2_SPECIES};
use crate::lattice::{make_vacancies, random_ids, Lattice, LatticeKind};
use crate::minimize::{fire, MinSettings};
use crate::system::System;
use crate::MdError;
use serde::{Deserialize, Serialize};
use sinterscale_core::checkpoint::ConfigHash;
use sinterscale_core::io::{atomic_write, write_json};
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Arc;

/// The relaxed bicrystal (cached in OUTPUT/structures).
pub(super) fn structure(
    cfg: &StudyConfig,
    boundary: &str,
    out: &Path,
    eam: &Arc<Eam>,
    a0: f64,
    e_coh: f64,
    progress: &mut dyn FnMut(&str),
) -> Result<(System, GbInfo), MdError> {
    let stem = out.join("structures").join(tag(boundary));
    let (ck, js) = (stem.with_extension("ckpt"), stem.with_extension("json"));
    if let (Ok(text), true) = (std::fs::read_to_string(&js), ck.exists()) {
        if let Ok(info) = serde_json::from_str::<GbInfo>(&text) {
            if info.made_with.as_ref().is_some_and(|m| *m != cfg.bicrystal) || info.a0_a != a0 {
                return Err(MdError::Invalid(format!(
                    "{}: this relaxed {boundary} was made with other [bicrystal] settings or another potential than the \
                     study's; delete it (and the runs made from it), or change `output`",
                    js.display()
                )));
            }
            let md = read_checkpoint(&ck, eam.clone())?;
            progress(&format!("{boundary}: relaxed structure reused from {}", js.display()));
            return Ok((md.sys, info));
        }
    }
    let bc = &cfg.bicrystal;
    let mut spec = BicrystalSpec::new(boundary, a0).map_err(MdError::Invalid)?;
    spec.strain_tolerance = bc.strain_tolerance;
    spec.min_length = bc.min_length_a;
    spec.max_length = bc.max_length_a;
    spec.grain_thickness = bc.grain_thickness_a;
    spec.min_distance = bc.min_distance_a;
    let scan = ScanSettings { grid: bc.translation_grid, scan_max_iter: bc.scan_max_iter, ..Default::default() };
    progress(&format!("{boundary}: translation scan on a {}×{} grid", scan.grid[0], scan.grid[1]));
    let g = scan_and_relax(&spec, eam, e_coh, &scan, progress)?;
    let mut sys = g.system;
    let mut grain_of_id = g.grain_of_id;
    if bc.gb_vacancies > 0 {
        let lz = sys.bx.len[2];
        let hw = 0.5 * cfg.analysis.slab_width_nm * 10.0;
        let cand: Vec<u64> = (0..sys.len())
            .filter(|&i| g.boundary_z.iter().any(|&c| dz_periodic(sys.x[i][2], c, lz).abs() < hw))
            .map(|i| sys.id[i])
            .collect();
        if cand.len() < bc.gb_vacancies {
            return Err(MdError::Invalid(format!(
                "{boundary}: {} gb_vacancies asked, only {} sites in the slab",
                bc.gb_vacancies,
                cand.len()
            )));
        }
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(cfg.md.seed);
        let ids: Vec<u64> = cand.choose_multiple(&mut rng, bc.gb_vacancies).copied().collect();
        make_vacancies(&mut sys, &ids)?;
        let mut kept: Vec<u64> = sys.id.clone();
        kept.sort_unstable();
        grain_of_id = kept.iter().map(|&id| grain_of_id[(id - 1) as usize]).collect();
        sys.renumber();
        let mut md = Md::new(sys, eam.clone(), cfg.md.skin_a)?;
        fire(&mut md, &MinSettings { ftol: 1e-3, max_iter: 4000, ..Default::default() })?;
        sys = md.sys;
        progress(&format!("{boundary}: {} vacancies in the boundary slabs, relaxed", bc.gb_vacancies));
    }
    let info = GbInfo {
        boundary: boundary.to_string(),
        a0_a: a0,
        e_coh_ev: e_coh,
        gamma_gb_j_m2: g.gamma_j_m2,
        shift_a: g.shift_a,
        area_a2: g.area_a2,
        atoms: sys.len(),
        removed: g.removed,
        counts_ni_al: g.counts,
        gb_vacancies: bc.gb_vacancies,
        max_strain: g.cell.max_strain(),
        box_a: sys.bx.len,
        boundary_z_a: g.boundary_z,
        grain_of_id,
        orientation_a: [g.cell.a.x, g.cell.a.y, g.cell.a.z],
        orientation_b: [g.cell.b.x, g.cell.b.y, g.cell.b.z],
        scan: g.scan.iter().map(ScanRow::from).collect(),
        made_with: Some(cfg.bicrystal.clone()),
    };
    let md = Md::new(sys, eam.clone(), cfg.md.skin_a)?;
    write_checkpoint(&ck, &md, ConfigHash::of_value(&(boundary, &cfg.bicrystal, cfg.md.seed, cfg.md.skin_a)))?;
    write_json(&js, &info)?;
    // The system as the cache holds it (wrapped and sorted by the list build), not as it was
    // before: a study that reuses the cache (a rerun, another rank or thread) must start from the
    // very same atoms in the same order, or its runs differ from a fresh study's in the last
    // digits and then, by chaos, entirely.
    Ok((md.sys, info))
}

pub(super) fn bulk_system(cfg: &StudyConfig, eam: &Arc<Eam>, a0: f64) -> Result<System, MdError> {
    let names: Vec<String> = B2_SPECIES.iter().map(|s| s.to_string()).collect();
    let masses: Vec<f64> = eam.type_elem().iter().map(|&e| eam.tables.elements[e].mass).collect();
    let mut sys = Lattice::new(LatticeKind::B2, a0).build(cfg.bulk.cells, &names, &masses);
    if cfg.bulk.vacancies > 0 {
        let t = B2_SPECIES.iter().position(|s| *s == cfg.bulk.vacancy_species).unwrap_or(0) as u32;
        let ids = random_ids(&sys, Some(t), cfg.bulk.vacancies, cfg.md.seed)?;
        make_vacancies(&mut sys, &ids)?;
        sys.renumber();
    }
    Ok(sys)
}

fn record(md: &Md, buf: &mut Vec<[f64; 3]>) {
    for i in md.sys.id_order() {
        buf.push(md.sys.unwrapped(i));
    }
}

fn to_bytes(v: &[[f64; 3]]) -> Vec<u8> {
    let mut b = Vec::with_capacity(v.len() * 24);
    for p in v {
        for c in p {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    b
}

#[allow(clippy::too_many_arguments)]
pub(super) fn one_run(
    cfg: &StudyConfig,
    name: &str,
    kind: &Kind,
    t: f64,
    sys0: &System,
    gb: Option<&GbInfo>,
    eam: &Arc<Eam>,
    dir: &Path,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<RunResult, MdError> {
    let start = std::time::Instant::now();
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let m = &cfg.md;
    let dt = m.dt_fs / 1000.0;
    let eq_steps = (m.equilibration_ps / dt).round() as u64;
    let sample = (m.sample_every_ps / dt).round() as u64;
    let n_frames = (m.production_ps / m.sample_every_ps).round() as usize + 1;
    let prod_steps = (n_frames as u64 - 1) * sample;
    let n = sys0.len();
    let ck = dir.join("md.ckpt");
    let fpath = dir.join("frames.bin");
    let label = format!("{name} {t} K");
    // what the run's state depends on: its system, temperature and [md] settings
    let run_hash = ConfigHash::of_value(&(name, t, m));
    let mut md = if ck.exists() {
        let (md, made_with) = read_checkpoint_with_config(&ck, eam.clone())?;
        sinterscale_core::checkpoint::Checkpoint::new("md", 0, made_with, Vec::new()).check_config(&run_hash).map_err(|e| {
            MdError::Invalid(format!("{}: {e} (other [md] settings or temperature); delete {}", ck.display(), dir.display()))
        })?;
        progress(&format!("{label}: resuming from {} at step {}", ck.display(), md.step));
        md
    } else {
        let mut sys = sys0.clone();
        sys.maxwell_boltzmann(t, m.seed ^ (t.round() as u64));
        let mut md = Md::new(sys, eam.clone(), m.skin_a)?;
        md.step = 0;
        md.time_ps = 0.0;
        md
    };
    if md.sys.len() != n {
        return Err(MdError::Invalid(format!(
            "{}: checkpoint has {} atoms, the system {}; delete {}",
            ck.display(),
            md.sys.len(),
            n,
            dir.display()
        )));
    }
    let npt = Ensemble::Npt { t_k: t, tdamp_ps: m.tdamp_ps, p_bar: 0.0, pdamp_ps: m.pdamp_ps, coupling: Coupling::Aniso };
    let nvt = Ensemble::Nvt { t_k: t, tdamp_ps: m.tdamp_ps };
    let nck = m.checkpoints as u64;
    // The running sums of the NPT box and of the production temperature travel with the
    // checkpoint (samples.json, written just before it), so a resumed run sums the same samples
    // in the same order as an uninterrupted one.
    let spath = dir.join("samples.json");
    let mut sums = match std::fs::read_to_string(&spath).ok().and_then(|t| serde_json::from_str::<RunSums>(&t).ok()) {
        Some(s) if s.step == md.step => s,
        _ => {
            if md.step > 0 {
                progress(&format!(
                    "{label}: {} is missing or older than the checkpoint: the samples before step {} are not in the means",
                    spath.display(),
                    md.step
                ));
            }
            RunSums::default()
        }
    };
    let save = |md: &Md, sums: &mut RunSums| -> Result<(), MdError> {
        sums.step = md.step;
        sinterscale_core::io::write_json(&spath, &*sums)?;
        write_checkpoint(&ck, md, run_hash)
    };
    let (npt_task, nvt_task) = (format!("{label} NPT"), format!("{label} NVT"));
    // Equilibration.
    while md.step < eq_steps {
        let chunk = eq_steps.div_ceil(nck).min(eq_steps - md.step);
        md.run(&npt, dt, chunk, 0, |m| {
            sinterscale_core::progress::advance(&npt_task, m.step as f64, eq_steps as f64, "steps");
            if 2 * m.step > eq_steps && m.step.is_multiple_of(10) {
                for d in 0..3 {
                    sums.box_sum[d] += m.sys.bx.len[d];
                }
                sums.box_n += 1;
            }
            Ok(())
        })?;
        save(&md, &mut sums)?;
        let th = md.thermo(&npt);
        progress(&format!(
            "{label}: equilibration (NPT) {:.0} %: T = {:.0} K, P = {:.0} bar, box {:.3} × {:.3} × {:.3} Å",
            100.0 * md.step as f64 / eq_steps as f64,
            th.temp_k,
            th.press_bar,
            th.lx,
            th.ly,
            th.lz
        ));
    }
    // Production: frames so far.
    let done = ((md.step - eq_steps) / sample) as usize + 1;
    let mut frames: Vec<[f64; 3]> = Vec::with_capacity(n * n_frames);
    if fpath.exists() {
        let mut b = Vec::new();
        std::fs::File::open(&fpath).and_then(|mut f| f.read_to_end(&mut b)).map_err(|e| io_err(&fpath, e))?;
        let have = b.len() / (24 * n);
        let keep = have.min(done);
        for k in 0..keep * n {
            let c = |j: usize| f64::from_le_bytes(b[(3 * k + j) * 8..(3 * k + j + 1) * 8].try_into().unwrap());
            frames.push([c(0), c(1), c(2)]);
        }
    }
    let have = frames.len() / n;
    if have < done {
        if md.step == eq_steps && have == 0 {
            record(&md, &mut frames);
        } else {
            return Err(MdError::Invalid(format!(
                "{}: {have} frames on disk but the checkpoint is at frame {done}; delete {} to redo this run",
                fpath.display(),
                dir.display()
            )));
        }
    }
    atomic_write(&fpath, &to_bytes(&frames))?;
    let mut file = std::fs::OpenOptions::new().append(true).open(&fpath).map_err(|e| io_err(&fpath, e))?;
    let chunk_frames = (n_frames - 1).div_ceil(m.checkpoints).max(1);
    while frames.len() / n < n_frames {
        let before = frames.len();
        let todo = chunk_frames.min(n_frames - frames.len() / n);
        for _ in 0..todo {
            md.run(&nvt, dt, sample, 0, |_| Ok(()))?;
            sinterscale_core::progress::advance(&nvt_task, (md.step - eq_steps) as f64, prod_steps as f64, "steps");
            record(&md, &mut frames);
            sums.temp_sum += md.sys.temperature();
            sums.temp_n += 1;
        }
        file.write_all(&to_bytes(&frames[before..])).and_then(|_| file.sync_data()).map_err(|e| io_err(&fpath, e))?;
        save(&md, &mut sums)?;
        progress(&format!(
            "{label}: production (NVT) {:.0} % ({:.1} of {} ps), T = {:.0} K",
            100.0 * (md.step - eq_steps) as f64 / prod_steps as f64,
            (md.step - eq_steps) as f64 * dt,
            m.production_ps,
            md.sys.temperature()
        ));
    }
    drop(file);
    sinterscale_core::progress::finish(&nvt_task);
    let mean_t = if sums.temp_n == 0 { md.sys.temperature() } else { sums.temp_sum / sums.temp_n as f64 };
    progress(&format!("{label}: analysing {} frames", frames.len() / n));
    let mut r = analyse(cfg, name, kind, t, &md.sys, gb, &frames, n, out, progress)?;
    r.mean_temperature_k = mean_t;
    r.wall_s = start.elapsed().as_secs_f64();
    r.npt_box_samples = sums.box_n;
    r.npt_mean_box_a = (sums.box_n > 0).then(|| sums.box_sum.map(|b| b / sums.box_n as f64));
    Ok(r)
}

/// Running sums of a run that must survive a restart (see `one_run`); the sums are stored as
/// their bits (a JSON decimal round trip could move the last digit).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct RunSums {
    /// The checkpoint step these sums belong to.
    step: u64,
    #[serde(with = "bits3")]
    box_sum: [f64; 3],
    box_n: usize,
    #[serde(with = "bits")]
    temp_sum: f64,
    temp_n: usize,
}

mod bits {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(v.to_bits())
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(f64::from_bits(u64::deserialize(d)?))
    }
}

mod bits3 {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer>(v: &[f64; 3], s: S) -> Result<S::Ok, S::Error> {
        v.map(f64::to_bits).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        Ok(<[u64; 3]>::deserialize(d)?.map(f64::from_bits))
    }
}
