//! The diffusion study behind `sinter md diffusion CONFIG.toml` (docs/model.md §1.3–1.6).
//!
//! For each system (a bicrystal boundary such as `[100-110]`, or `bulk`) and each temperature:
//! build and relax (bicrystal: translation scan + relaxation with the box along z, γ_gb; bulk: a
//! B2 block with vacancies), equilibrate (NPT, Nosé–Hoover, anisotropic), produce (NVT) while
//! recording unwrapped positions by atom id, and analyse the MSD per species and region
//! ([`crate::msd`]): the boundary slab |z − z_gb| < δ/2 at the origin with d = 2 and per-grain
//! drift removal, the grain interiors (d = 3), or the whole bulk block (d = 3, global drift, with
//! the optional vacancy-concentration correction). Then Arrhenius fits per series, CSV/JSON/plot
//! outputs and an updated material card.
//!
//! Every run lives in `OUTPUT/runs/TAG_TK/`: `md.ckpt` (the engine, written every few percent),
//! `frames.bin` (positions so far, f64 little-endian, id order) and `result.json` once finished.
//! A finished run is reused on restart; an interrupted one resumes from its checkpoint, with the
//! frames cut back to the checkpoint's step. The relaxed bicrystal is cached in
//! `OUTPUT/structures/`.
//!
//! The module is split by concern: [`config`] (the TOML schema and its checks), [`runs`] (the
//! relaxed structures and the MD runs with their checkpoints and frames), [`analysis`] (MSD → D
//! per species and region), [`results`] (what a run produces), [`report`] (D per T, the
//! Arrhenius fits, the material card, the summary).

mod analysis;
mod config;
mod export;
mod lammps;
mod report;
mod results;
mod runs;

pub use config::{load, AnalysisConfig, BicrystalConfig, BulkConfig, CardConfig, DriftMode, MdConfig, StudyConfig};
pub use export::ExportedRun;
pub use lammps::LammpsCommand;
pub use report::{FitRow, StudySummary};
pub use results::{Est, GbInfo, RunResult, ScanRow, Series};

use crate::bicrystal::parse_boundary;
use crate::eam::EamTables;
use crate::gb::{b2_potential, b2_reference};
use crate::system::System;
use crate::MdError;
use config::check;
use report::finish;
use runs::{bulk_system, one_run, structure};
use sinterscale_core::config::Checker;
use sinterscale_core::io::write_json;
use sinterscale_core::ranks::{meet, Local, Ranks, Single, FAILED_ELSEWHERE};
use sinterscale_core::InputError;
use std::path::Path;

/// A study system.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Kind {
    Boundary(String),
    Bulk,
}

pub(super) fn kind_of(name: &str) -> Result<Kind, String> {
    if name.trim().eq_ignore_ascii_case("bulk") {
        return Ok(Kind::Bulk);
    }
    parse_boundary(name)?;
    Ok(Kind::Boundary(name.trim().to_string()))
}

pub(super) fn tag(name: &str) -> String {
    name.trim().trim_start_matches('[').trim_end_matches(']').to_lowercase()
}

pub(super) fn io_err(path: &Path, e: std::io::Error) -> MdError {
    InputError::Write { path: path.to_path_buf(), source: e }.into()
}

/// Runs (or resumes) the study of a config file.
pub fn run_file(file: &Path, progress: &mut dyn FnMut(&str)) -> Result<StudySummary, MdError> {
    let cfg = load(file)?;
    run_study(&cfg, file, progress)
}

/// The potential of a checked study config (relative to the config, or under the shared
/// potentials), bound to the B2 types, and the B2 reference (a0, E_coh).
fn potential_of(cfg: &StudyConfig, file: &Path) -> Result<(std::path::PathBuf, std::sync::Arc<crate::force::Eam>, f64, f64), MdError> {
    let base = file.parent().unwrap_or(Path::new("."));
    let pot = sinterscale_core::config::resolve(base, &cfg.potential, Some("potentials"));
    if !pot.exists() {
        return Err(Checker::new(file)
            .invalid(
                "potential",
                format!(
                    "{} not found (relative to the config, or under $SINTERSCALE_SHARED/potentials = {})",
                    pot.display(),
                    crate::shared_dir().join("potentials").display()
                ),
            )
            .into());
    }
    let eam = b2_potential(EamTables::read(&pot)?)?;
    let (a0, e_coh) = b2_reference(&eam, 2.83)?;
    Ok((pot, eam, a0, e_coh))
}

/// `sinter md diffusion CONFIG --export-lammps DIR` ([`export`]): the LAMMPS data file, input deck
/// and analysis command of every run of the study in `DIR/TAG_TK/`, without running the MD (a
/// bicrystal's relaxed structure is taken from the study's cache in OUTPUT/structures, or made
/// and cached first).
pub fn export_lammps(file: &Path, dir: &Path, progress: &mut dyn FnMut(&str)) -> Result<Vec<ExportedRun>, MdError> {
    let cfg = load(file)?;
    check(&cfg, file)?;
    let (pot, eam, a0, e_coh) = potential_of(&cfg, file)?;
    let out = file.parent().unwrap_or(Path::new(".")).join(&cfg.output);
    std::fs::create_dir_all(out.join("structures")).map_err(|e| io_err(&out, e))?;
    let mut systems = Vec::new();
    for name in &cfg.systems {
        match kind_of(name).map_err(MdError::Invalid)? {
            Kind::Boundary(b) => {
                let (sys, info) = structure(&cfg, &b, &out, &eam, a0, e_coh, progress)?;
                systems.push((name.clone(), sys, Some(info)));
            }
            Kind::Bulk => systems.push((name.clone(), bulk_system(&cfg, &eam, a0)?, None)),
        }
    }
    let elements: Vec<String> = eam.tables.elements.iter().map(|e| e.name.clone()).collect();
    export::export(&cfg, file, dir, &pot, &elements, &systems, progress)
}

/// Which MD engine runs a study's runs.
#[derive(Debug, Clone, PartialEq)]
pub enum Engine {
    /// sinterscale's own (checkpointed; `OUTPUT/runs/`).
    Native,
    /// An external LAMMPS on the exported decks (`OUTPUT/lammps/`: runs, D per T, fits, card).
    Lammps(LammpsCommand),
}

/// Runs a checked study config; `file` locates relative paths and names the config in outputs.
pub fn run_study(cfg: &StudyConfig, file: &Path, progress: &mut dyn FnMut(&str)) -> Result<StudySummary, MdError> {
    run_study_with(cfg, file, &Engine::Native, progress)
}

/// Runs (or resumes) the study of a config file on the given engine.
pub fn run_file_with(file: &Path, engine: &Engine, progress: &mut dyn FnMut(&str)) -> Result<StudySummary, MdError> {
    let cfg = load(file)?;
    run_study_with(&cfg, file, engine, progress)
}

/// [`run_study`] on the given engine. The LAMMPS engine writes its runs and results under
/// `OUTPUT/lammps/` and shares the relaxed structures of `OUTPUT/structures/`, so the two
/// engines' results of one study sit side by side.
///
/// With our engine and a thread pool of several threads ([`rayon::current_num_threads`]), the
/// study's runs are spread over the threads, one run per thread at a time ([`spread_width`]
/// of them, as ranks of a [`Local`] team, each on a pool of one thread): a bicrystal slab of a
/// few thousand atoms gains little from a second thread inside its force loops, and a whole run
/// per core is the cores' full speed. Each run is deterministic whatever its thread count, so
/// the study's outputs are those of one thread, bit for bit.
pub fn run_study_with(cfg: &StudyConfig, file: &Path, engine: &Engine, progress: &mut dyn FnMut(&str)) -> Result<StudySummary, MdError> {
    let width = match engine {
        Engine::Native => spread_width(cfg, rayon::current_num_threads()),
        // (LAMMPS spreads its own runs: --lammps "mpirun -np N lmp")
        Engine::Lammps(_) => 1,
    };
    if width <= 1 {
        let summary = run_study_spread(cfg, file, engine, &Single, progress)?;
        return Ok(summary.expect("one rank is the root"));
    }
    // the pools made before any rank starts: a rank that failed to start would leave the
    // others waiting at their first meeting
    let pools = (0..width)
        .map(|_| rayon::ThreadPoolBuilder::new().num_threads(1).build())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| MdError::Invalid(format!("starting the study's threads: {e}")))?;
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let results: Vec<Result<Option<StudySummary>, MdError>> = std::thread::scope(|s| {
        let handles: Vec<_> = Local::team(width)
            .into_iter()
            .zip(&pools)
            .map(|(rank, pool)| {
                let tx = tx.clone();
                s.spawn(move || {
                    pool.install(|| {
                        run_study_spread(cfg, file, engine, &rank, &mut |m: &str| {
                            let _ = tx.send(m.to_string());
                        })
                    })
                })
            })
            .collect();
        // the messages of every thread, in the order they come, on the caller's thread
        drop(tx);
        for m in rx {
            progress(&m);
        }
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(MdError::Invalid("a study thread panicked".into())))).collect()
    });
    // a failing rank's own error, rather than the others' "rank k failed"
    let mut first_err = None;
    let mut summary = None;
    for r in results {
        match r {
            Ok(Some(s)) => summary = Some(s),
            Ok(None) => {}
            Err(e) => {
                let meeting = e.to_string().ends_with(FAILED_ELSEWHERE);
                if first_err.as_ref().is_none_or(|(m, _)| *m && !meeting) {
                    first_err = Some((meeting, e));
                }
            }
        }
    }
    if let Some((_, e)) = first_err {
        return Err(e);
    }
    Ok(summary.expect("rank 0 returns the summary"))
}

/// How many threads a study's runs are spread over on `threads` cores: one run each, no more
/// threads than runs.
pub fn spread_width(cfg: &StudyConfig, threads: usize) -> usize {
    threads.min(cfg.systems.len() * cfg.temperatures_k.len()).max(1)
}

/// [`run_study_with`] spread over `ranks` ([`sinterscale_core::ranks`]): the boundaries are
/// relaxed and the (system, temperature) runs made each by one rank, round robin in the study's
/// order, into the same directories as the serial study; then rank 0 reads every run back and
/// writes the study's outputs. Returns the summary on rank 0, `None` on the others. The runs are
/// the serial study's bit for bit (each is deterministic and made by one rank), so are the outputs.
pub fn run_study_spread(
    cfg: &StudyConfig,
    file: &Path,
    engine: &Engine,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<Option<StudySummary>, MdError> {
    check(cfg, file)?;
    let base = file.parent().unwrap_or(Path::new("."));
    let structures_out = base.join(&cfg.output);
    let out = match engine {
        Engine::Native => structures_out.clone(),
        Engine::Lammps(_) => structures_out.join("lammps"),
    };
    std::fs::create_dir_all(out.join("runs")).map_err(|e| io_err(&out, e))?;
    std::fs::create_dir_all(structures_out.join("structures")).map_err(|e| io_err(&structures_out, e))?;
    let (pot, eam, a0, e_coh) = potential_of(cfg, file)?;
    let elements: Vec<String> = eam.tables.elements.iter().map(|e| e.name.clone()).collect();
    // One run on the chosen engine: sinterscale's (checkpointed) or LAMMPS's deck.
    let run_one =
        |name: &str, kind: &Kind, t: f64, sys0: &System, gb: Option<&GbInfo>, dir: &Path, progress: &mut dyn FnMut(&str)| match engine {
            Engine::Native => one_run(cfg, name, kind, t, sys0, gb, &eam, dir, &out, progress),
            Engine::Lammps(lmp) => lammps::lammps_run(cfg, file, lmp, &pot, &elements, name, kind, t, sys0, gb, dir, &out, progress),
        };
    if ranks.is_root() {
        progress(&format!("B2 reference: a0 = {a0:.6} Å, E_coh = {e_coh:.6} eV/atom"));
    }
    // (rank 0's: they only enter the summary)
    let statics = if cfg.static_properties && ranks.is_root() {
        let el = crate::elastic::elastic_constants(&eam, a0, 1e-4)?;
        let su = crate::elastic::surface_energies(&eam, a0, e_coh)?;
        progress(&format!(
            "C11, C12, C44 = {:.2}, {:.2}, {:.2} GPa → E = {:.1} GPa, ν = {:.3} (VRH); γ_s {}",
            el.c11_gpa,
            el.c12_gpa,
            el.c44_gpa,
            el.youngs_gpa,
            el.poisson,
            su.iter().map(|x| format!("{} {:.3} J/m²", x.plane, x.gamma_j_m2)).collect::<Vec<_>>().join(", ")
        ));
        Some((el, su))
    } else {
        None
    };
    let kinds: Vec<Kind> = cfg.systems.iter().map(|n| kind_of(n).map_err(MdError::Invalid)).collect::<Result<_, _>>()?;
    // The runs in the study's order: (system, temperature).
    let jobs: Vec<(usize, f64)> = (0..cfg.systems.len()).flat_map(|s| cfg.temperatures_k.iter().map(move |&t| (s, t))).collect();
    let dir_of = |s: usize, t: f64| out.join("runs").join(format!("{}_{:.0}K", tag(&cfg.systems[s]), t));
    let finished = |s: usize, t: f64| -> Option<RunResult> {
        let text = std::fs::read_to_string(dir_of(s, t).join("result.json")).ok()?;
        serde_json::from_str::<RunResult>(&text).ok()
    };
    // counted before any rank writes a result (the first meeting comes after)
    let reused = jobs.iter().filter(|&&(s, t)| finished(s, t).is_some()).count();
    if ranks.size() > 1 {
        // each boundary relaxed (and cached) by one rank, so no two relax the same one
        let mut mine = || -> Result<(), MdError> {
            for (k, b) in kinds.iter().filter_map(|k| if let Kind::Boundary(b) = k { Some(b) } else { None }).enumerate() {
                if ranks.owns(k) {
                    structure(cfg, b, &structures_out, &eam, a0, e_coh, progress)?;
                }
            }
            Ok(())
        };
        let mine = mine();
        meet(ranks, "relaxing the bicrystals", mine, MdError::Invalid)?;
    }
    let mut structures = Vec::new();
    let mut systems = Vec::new();
    for kind in &kinds {
        systems.push(match kind {
            Kind::Boundary(b) => {
                let (sys, info) = structure(cfg, b, &structures_out, &eam, a0, e_coh, progress)?;
                structures.push(info.clone());
                (sys, Some(info))
            }
            Kind::Bulk => (bulk_system(cfg, &eam, a0)?, None),
        });
    }
    let mut made = Vec::new();
    let mut share = || -> Result<(), MdError> {
        for (j, &(s, t)) in jobs.iter().enumerate() {
            if !ranks.owns(j) {
                continue;
            }
            let (name, kind, (sys0, gb)) = (&cfg.systems[s], &kinds[s], &systems[s]);
            let dir = dir_of(s, t);
            let done = dir.join("result.json");
            if let Some(r) = finished(s, t) {
                // a run is reused only with the settings it was made with (the cell's are absent
                // from results written before 2026-12-24)
                let changed = [
                    ("[md]", r.md != cfg.md),
                    ("[bicrystal]", r.bicrystal.as_ref().is_some_and(|b| *b != cfg.bicrystal)),
                    ("[bulk]", r.bulk.as_ref().is_some_and(|b| *b != cfg.bulk)),
                ];
                if let Some((what, _)) = changed.iter().find(|c| c.1) {
                    return Err(MdError::Invalid(format!(
                        "{} was made with other {what} settings than {}; delete {} or change `output`",
                        done.display(),
                        file.display(),
                        dir.display()
                    )));
                }
                if r.analysis == cfg.analysis {
                    progress(&format!("{name} {t} K: finished earlier, reusing {}", done.display()));
                    made.push((j, r));
                } else {
                    progress(&format!("{name} {t} K: finished earlier, re-analysing its frames with the new [analysis]"));
                    let mut r2 = run_one(name, kind, t, sys0, gb.as_ref(), &dir, progress)?;
                    r2.wall_s = r.wall_s;
                    r2.mean_temperature_k = r.mean_temperature_k;
                    r2.npt_mean_box_a = r.npt_mean_box_a;
                    r2.npt_box_samples = r.npt_box_samples;
                    write_json(&done, &r2)?;
                    made.push((j, r2));
                }
                continue;
            }
            let r = run_one(name, kind, t, sys0, gb.as_ref(), &dir, progress)?;
            write_json(&done, &r)?;
            made.push((j, r));
        }
        Ok(())
    };
    let share = share();
    let runs: Vec<RunResult> = if ranks.size() == 1 {
        share?;
        made.into_iter().map(|(_, r)| r).collect()
    } else {
        meet(ranks, "the MD runs", share, MdError::Invalid)?;
        if !ranks.is_root() {
            return Ok(None);
        }
        // rank 0 reads back the runs of the others (the JSON round trip is exact: serde_json's
        // float_roundtrip)
        let mut made = made.into_iter().peekable();
        let mut runs = Vec::with_capacity(jobs.len());
        for (j, &(s, t)) in jobs.iter().enumerate() {
            if made.peek().is_some_and(|(k, _)| *k == j) {
                runs.push(made.next().expect("peeked").1);
            } else {
                let path = dir_of(s, t).join("result.json");
                runs.push(
                    finished(s, t)
                        .ok_or_else(|| MdError::Invalid(format!("{}: missing or unreadable after its rank finished it", path.display())))?,
                );
            }
        }
        runs
    };
    finish(cfg, file, &out, a0, e_coh, structures, runs, reused, statics, progress).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinterscale_core::material::{MaterialCard, SourceKind};
    use std::path::PathBuf;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const TINY: &str = r#"
output = "out"
systems = ["[100-110]"]
temperatures_k = [1623, 1673]
[md]
equilibration_ps = 0.2
production_ps = 0.8
sample_every_ps = 0.02
checkpoints = 4
[bicrystal]
grain_thickness_a = 8
min_length_a = 10
max_length_a = 21
translation_grid = [2, 1]
scan_max_iter = 100
[analysis]
blocks = 2
origin_every_ps = 0.04
interior_distance_a = 3.0
window_ps = [0.05, 0.2]
"#;

    fn have_potential() -> bool {
        sinterscale_core::test_support::shared_file(sinterscale_core::test_support::NIAL_POTENTIAL).is_some()
    }

    /// A tiny study (316 atoms, 500 steps per run) writes every output; the card reads back; an
    /// interrupted study resumes: the finished run is reused and the interrupted one continues
    /// from its checkpoint to exactly the result of an uninterrupted study.
    #[test]
    fn tiny_study_runs_writes_outputs_and_resumes() {
        if !have_potential() {
            return;
        }
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("a");
        let b = d.path().join("b");
        std::fs::create_dir_all(&a).unwrap();
        std::fs::create_dir_all(&b).unwrap();
        let fa = write(&a, "study.toml", TINY);
        let fb = write(&b, "study.toml", TINY);
        let full = run_file(&fa, &mut |_| {}).unwrap();
        let out = a.join("out");
        for f in ["d_per_t.csv", "summary.json", "arrhenius.png", "arrhenius.svg", "NiAl-md.toml", "msd_100-110_1673K.csv"] {
            assert!(out.join(f).exists(), "{f} missing");
        }
        let card = MaterialCard::from_file(&full.card).unwrap();
        let g = card.properties.gb_energy.as_ref().unwrap();
        assert_eq!(g.source, SourceKind::Md);
        assert!((g.value - full.structures[0].gamma_gb_j_m2).abs() < 1e-12);
        assert!(g.value > 0.2 && g.value < 3.0, "γ_gb {}", g.value);
        // E, ν from the potential's C_ij (LAMMPS reference 190.87, 142.91, 121.49 GPa); Ψ obeys Young.
        let e_ref = crate::properties::vrh_cubic(190.87, 142.91, 121.49);
        assert_eq!(card.properties.youngs_modulus.source, SourceKind::Md);
        assert!((card.properties.youngs_modulus.si / 1e9 - e_ref.youngs).abs() < 1.0);
        assert!((card.properties.poisson_ratio.si - e_ref.poisson).abs() < 0.005);
        let psi = card.properties.dihedral_angle.si;
        assert!((2.0 * card.properties.surface_energy.si * (psi / 2.0).cos() - g.si).abs() < 1e-9);
        // Two temperatures give a fit and an md row; the DEM's gb_diffusion stays the base card's.
        let fit = full.fits.iter().find(|f| f.species == "all" && f.region == "gb").expect("a gb fit from two temperatures");
        let row = card.md_gb_diffusion.iter().find(|r| r.d0.source == SourceKind::Md && r.boundary == "[100-110]");
        if fit.q_kj_mol > 0.0 {
            let row = row.expect("an md row");
            assert!((row.q.value - fit.q_kj_mol).abs() < 1e-9 * fit.q_kj_mol && (row.d0.si / fit.d0_m2_s - 1.0).abs() < 1e-12);
        } else {
            assert!(row.is_none() && full.fit_notes.iter().any(|n| n.contains("not physical")), "{:?}", full.fit_notes);
        }
        assert_eq!(card.gb_diffusion, MaterialCard::builtin("NiAl").unwrap().gb_diffusion);
        let csv = std::fs::read_to_string(out.join("d_per_t.csv")).unwrap();
        assert!(csv.starts_with("system,temperature_k,species,region,d,d_inst_m2_per_s"));
        assert_eq!(csv.lines().count(), 1 + 2 * 6);
        // 0.8 ps of MD is all vibration: the window is flagged, and so is the fit.
        assert!(csv.lines().skip(1).all(|l| l.contains(",not_reached,")), "{csv}");
        assert!(!fit.all_diffusive && fit.temperatures == 2);
        assert!(full.fit_notes.iter().filter(|n| n.contains("upper bounds")).count() == 2, "{:?}", full.fit_notes);
        // Interrupt the second run halfway through its production (on one thread: spread over
        // several, the other thread's run would go on to its end while this one unwinds).
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            one.install(|| {
                run_file(&fb, &mut |m: &str| {
                    if m.contains("1673 K: production (NVT) 50 %") {
                        panic!("interrupted");
                    }
                })
            })
        }));
        assert!(r.is_err());
        assert!(b.join("out/runs/100-110_1623K/result.json").exists());
        assert!(!b.join("out/runs/100-110_1673K/result.json").exists());
        let mut log = Vec::new();
        let resumed = run_file(&fb, &mut |m: &str| log.push(m.to_string())).unwrap();
        assert!(log.iter().any(|m| m.contains("1623 K: finished earlier")), "{log:?}");
        assert!(log.iter().any(|m| m.contains("1673 K: resuming from")), "{log:?}");
        assert!(!log.iter().any(|m| m.contains("translation scan")), "the relaxed structure is reused: {log:?}");
        assert_eq!(resumed.reused_runs, 1);
        for (x, y) in full.runs.iter().zip(&resumed.runs) {
            for (s, t) in x.series.iter().zip(&y.series) {
                // Bit for bit up to the JSON round trip of the reused run (serde_json's float
                // parsing may move the last digit).
                let same = |p: f64, q: f64| (p - q).abs() <= 1e-14 * p.abs().max(q.abs());
                assert!(same(s.d_inst_m2_s.value, t.d_inst_m2_s.value), "{} {} {}", x.t_k, s.species, s.region);
                assert!(same(s.d_avg_m2_s.value, t.d_avg_m2_s.value));
            }
        }
        // A changed [analysis] re-analyses the stored frames without new MD.
        let text = TINY.replace("interior_distance_a = 3.0", "interior_distance_a = 3.0\nextra_slab_widths_nm = [1.0]");
        write(&b, "study.toml", &text);
        let mut log = Vec::new();
        let re = run_file(&fb, &mut |m: &str| log.push(m.to_string())).unwrap();
        assert!(log.iter().filter(|m| m.contains("re-analysing")).count() == 2, "{log:?}");
        assert!(!log.iter().any(|m| m.contains("production (NVT)")), "{log:?}");
        assert!(re.runs[0].series.iter().any(|s| s.region == "gb@1nm"));
        // The window on the all-atom MSD: each run adds D_gb = δ·D_gb(all atoms)/δ, whose δ·D
        // is the run's all-atom δ·D (computed apart, by msd::delta_d_all_atoms), and the card
        // takes that series' fit.
        let text = text.replace("[analysis]", "[analysis]\nwindow_criterion = \"linear_growth\"\nwindow_reference = \"all_atoms\"");
        write(&b, "study.toml", &text);
        let re = run_file(&fb, &mut |_| {}).unwrap();
        for r in &re.runs {
            let w = r.window.as_ref().unwrap();
            assert!(w.reference == "all atoms" && w.criterion == crate::msd::Criterion::LinearGrowth, "{w:?}");
            let s = r.series.iter().find(|s| s.region == "gb_delta").expect("a gb_delta series");
            let (dd, all) = (s.delta_d_m3_s.unwrap(), r.delta_d_all_atoms_m3_s.unwrap().value);
            assert!((dd - all).abs() <= 1e-12 * all.abs(), "{} K: δ·D {dd} vs all atoms {all}", r.t_k);
        }
        let fit = re.fits.iter().find(|f| f.species == "all" && f.region == "gb_delta").expect("a gb_delta fit");
        let card = MaterialCard::from_file(&re.card).unwrap();
        if let Some(row) = card.md_gb_diffusion.iter().find(|r| r.d0.source == SourceKind::Md) {
            assert!((row.q.value - fit.q_kj_mol).abs() < 1e-9 * fit.q_kj_mol.abs(), "{} vs {}", row.q.value, fit.q_kj_mol);
        }
        // Another cell is refused, not reused: first by the cached structure, then, with the
        // structure gone, by each finished run (which recorded the [bicrystal] it was made with).
        let other = text.replace("grain_thickness_a = 8", "grain_thickness_a = 9");
        assert_ne!(other, text);
        write(&b, "study.toml", &other);
        let e = run_file(&fb, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("structures") && e.contains("[bicrystal]"), "{e}");
        std::fs::remove_dir_all(b.join("out/structures")).unwrap();
        let e = run_file(&fb, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("result.json") && e.contains("other [bicrystal] settings"), "{e}");
    }

    /// The outputs of the study in `dir`, minus its wall times and its own path: the table, the
    /// card and every run's result.
    fn outputs(dir: &Path) -> Vec<(String, String)> {
        let out = dir.join("out");
        let mut files = vec![out.join("d_per_t.csv"), out.join("NiAl-md.toml")];
        let mut runs: Vec<PathBuf> = std::fs::read_dir(out.join("runs")).unwrap().map(|e| e.unwrap().path().join("result.json")).collect();
        runs.sort();
        files.extend(runs);
        files
            .iter()
            .map(|f| {
                let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
                let text = if f.extension().is_some_and(|x| x == "json") {
                    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
                    v.as_object_mut().unwrap().remove("wall_s");
                    v.to_string()
                } else {
                    text
                };
                (f.file_name().unwrap().to_string_lossy().into_owned(), text.replace(dir.to_string_lossy().as_ref(), "DIR"))
            })
            .collect()
    }

    /// A study spread over two threads (one run each) is the study made on one thread, bit for
    /// bit; and so is a study that starts from the relaxed structure another study cached (a
    /// rerun, another rank or thread): the cache held the atoms as the list build had reordered
    /// them, while a fresh study ran from the unordered ones, so the two differed after a few
    /// hundred steps.
    #[test]
    fn a_study_on_two_threads_or_from_the_cache_is_the_one_thread_study() {
        if !have_potential() {
            return;
        }
        let d = tempfile::tempdir().unwrap();
        let study = |name: &str, threads: usize, cache_from: Option<&Path>| {
            let dir = d.path().join(name);
            std::fs::create_dir_all(&dir).unwrap();
            if let Some(src) = cache_from {
                std::fs::create_dir_all(dir.join("out/structures")).unwrap();
                for e in std::fs::read_dir(src.join("out/structures")).unwrap() {
                    let e = e.unwrap();
                    std::fs::copy(e.path(), dir.join("out/structures").join(e.file_name())).unwrap();
                }
            }
            let file = write(&dir, "study.toml", TINY);
            let mut log = Vec::new();
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| run_file(&file, &mut |m: &str| log.push(m.to_string()))).unwrap();
            // relaxed once (by one thread when spread), or not at all from the cache
            let scans = log.iter().filter(|m| m.contains("translation scan")).count();
            assert_eq!(scans, usize::from(cache_from.is_none()), "{name}: {log:?}");
            (dir, log)
        };
        let (one, _) = study("one", 1, None);
        let cfg = load(&one.join("study.toml")).unwrap();
        assert_eq!(spread_width(&cfg, 2), 2, "two runs on two threads");
        assert_eq!(spread_width(&cfg, 8), 2, "no more threads than runs");
        assert_eq!(spread_width(&cfg, 1), 1);
        let want = outputs(&one);
        assert_eq!(want.len(), 4);
        let (two, log) = study("two", 2, None);
        // both runs' messages came through, from their two threads
        assert!(["1623 K", "1673 K"].iter().all(|t| log.iter().any(|m| m.contains(t) && m.contains("production"))), "{log:?}");
        let same = |got: Vec<(String, String)>, what: &str| {
            assert_eq!(got.len(), want.len(), "{what}");
            for ((f, a), (_, b)) in got.iter().zip(&want) {
                assert!(a == b, "{what}: {f} differs:\n{a}\n--- one thread:\n{b}");
            }
        };
        same(outputs(&two), "two threads");
        let (cached, _) = study("cached", 1, Some(&one));
        same(outputs(&cached), "from the cached structure");
    }
}
