//! The RVE moduli study (issue 16; `sinter moduli` with an `[rve]` table): material moduli from
//! a periodic representative volume instead of the walled die specimen. For each packing seed
//! the cell is packed once ([`sinterscale_dem::process::rve::pack`]), then every stress path
//! (free sintering, hydrostatic, die, uniaxial) at every pressure runs the thermal cycle of the
//! die config; eq. 14 in principal components gives η_v, η_s and the Love–Weber σ_sint along
//! each run ([`sinterscale_continuum::rve_series`]), normalised to the hold temperature by
//! η ∝ T/D_gb(T). Reported: the collapse of η_v and η_s across the pressures of each pressed
//! path at equal density and at equal neck radius a/r, η_v of the hydrostatic path against the
//! die path at equal density, σ_sint from free sintering against the Love–Weber F_s part, a
//! moduli table from the die path (pressures pooled in density bins, each bin's mean a/r kept
//! in the provenance), the continuum closure of that table on the die path against the RVE die
//! runs, and the plots beside the die-specimen study and Skorokhod's forms, all over η_ref.
//!
//! (Over 600 lines: the study's schema, its runs, its reports and plots in one place, as the die
//! study `moduli_study` has them; a split is due when a third study joins.)
//!
//! Call it as a library: [`rve_study`] (typed setup and options in, [`RveModuliStudy`] out), or
//! [`crate::moduli_study::run_file`] on a study file with `[rve]`.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sinterscale_continuum::dem_series::{collapse_on_neck, geometric_mean_curve, spread_of_curves, NeckCollapse};
use sinterscale_continuum::moduli::{ModuliSource, Skorokhod, TemperatureScaling};
use sinterscale_continuum::neck::{exponent_through_origin, NeckDependence, NeckOffsetModuli};
use sinterscale_continuum::rve_series::{moduli_along_rve_run, rates_at_reference, sintering_stress_from_free, RveSample, RveSeries};
use sinterscale_continuum::{
    Elasticity, Interpolation, Loading, Model, ModuliFit, ModuliSample, ModuliTable, Provenance, Settings, TabulatedModuli,
};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::SourceKind;
use sinterscale_core::plot::{Figure, Series, Style};
use sinterscale_core::ranks::{Ranks, Single};
use sinterscale_core::schedule::Schedule;
use sinterscale_dem::process::rve::{self, RveRunSpec, RveSetup, RveSummary, StressPath};
use std::path::{Path, PathBuf};

/// How the study reads the runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RveStudyOptions {
    /// Moving-window width, s.
    pub window_s: f64,
    /// Windows from this temperature on the heating ramp (default: the hold only).
    pub min_temperature_k: Option<f64>,
    /// Read finished runs (OUT/<run>/rve.csv and summary.json) instead of running them again.
    pub reuse: bool,
    /// Runs at once (each on one thread; the results do not depend on it).
    pub parallel_runs: usize,
    /// Under several ranks: every run spread over all of them by domain decomposition, one run
    /// after the other (for cells too large for one process), instead of one run per rank.
    pub decompose: bool,
}

/// One run of the study.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RveStudyRun {
    pub name: String,
    pub path: StressPath,
    pub pressure_pa: f64,
    pub seed: u64,
    pub density_start: f64,
    pub density_end_of_hold: f64,
    pub neck_radius_over_r_final: f64,
    /// Largest ratios over the sintering stage (from the adaptive step's first check).
    pub max_kinetic_to_elastic_energy: f64,
    pub max_unbalanced_force_ratio: f64,
    /// Largest ratios over the rows the moduli are read from (the first window's start to the end
    /// of the hold), and whether both are under issue 15's limits (0.05, 0.01).
    pub max_kinetic_to_elastic_in_windows: f64,
    pub max_unbalanced_in_windows: f64,
    pub quasi_static: bool,
    /// The moduli are read up to here (the hold's end, or the last quasi-static row).
    pub moduli_until_s: f64,
    /// (time, density) of the first row that was not quasi-static, when the run was cut there.
    pub cut_at: Option<(f64, f64)>,
    /// A uniaxial run whose cell flattened: when it ended, and why (`RveSummary::ended_early`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended_early_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended_early: Option<String>,
    pub max_stress_error_hold: f64,
    pub dt_min_s: f64,
    pub cycle_steps: u64,
    pub wall_s: f64,
    /// Windowed samples with a volumetric modulus.
    pub samples: usize,
    /// Its moduli CSV (relative to the study directory).
    pub csv: PathBuf,
}

/// A run of the study that did not finish, with its error.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FailedRun {
    pub name: String,
    pub error: String,
}

/// The spread of one pressed path's moduli across its pressures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PathCollapse {
    pub path: StressPath,
    pub density_range: Option<(f64, f64)>,
    pub eta_v_spread_median: Option<f64>,
    pub eta_v_spread_max: Option<f64>,
    pub eta_s_spread_median: Option<f64>,
    pub eta_s_spread_max: Option<f64>,
    pub on_neck: Option<NeckCollapse>,
    /// With several seeds per pressure: the same spread measure across pressures of the seeds'
    /// geometric-mean curves, and the scatter of the seeds at one pressure beside it (the floor
    /// a pressure effect has to be told from). None with one seed.
    pub seed_mean: Option<SeedMeanCollapse>,
}

/// The collapse across pressures of seed-averaged moduli (see [`PathCollapse::seed_mean`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SeedMeanCollapse {
    pub seeds: usize,
    pub density_range: (f64, f64),
    pub eta_v_spread_median: f64,
    pub eta_v_spread_max: f64,
    pub eta_s_spread_median: Option<f64>,
    pub eta_s_spread_max: Option<f64>,
    /// Median spread (max − min)/geometric mean across the seeds at one pressure, at equal
    /// density; the largest over the pressures.
    pub eta_v_seed_scatter_median: f64,
    pub eta_s_seed_scatter_median: Option<f64>,
}

/// η_v (and η_s) of one path over another's at equal density, at one pressure.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PathRatio {
    pub numerator: StressPath,
    pub denominator: StressPath,
    pub pressure_pa: f64,
    pub density_range: (f64, f64),
    pub eta_v_ratio_median: f64,
    pub eta_v_ratio_min: f64,
    pub eta_v_ratio_max: f64,
    pub eta_s_ratio_median: Option<f64>,
}

/// σ_sint from free sintering (against the hydrostatic path at one pressure) beside the
/// Love–Weber F_s part.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SinteringStressCheck {
    pub pressure_pa: f64,
    pub density_range: (f64, f64),
    pub sigma_sint_free_median_pa: f64,
    pub sigma_sint_love_weber_free_median_pa: f64,
    pub sigma_sint_love_weber_pressed_median_pa: f64,
    /// Median of σ_sint(free) / σ_sint(Love–Weber, free run).
    pub ratio_median: f64,
}

/// The continuum die model with the study's table against one RVE die run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClosureRow {
    pub pressure_pa: f64,
    pub start_time_s: f64,
    pub start_density: f64,
    pub rve_final: f64,
    pub continuum_final: f64,
    pub max_abs_difference: f64,
}

/// The study's result (`moduli-rve.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RveModuliStudy {
    pub text: String,
    pub particles: usize,
    pub hold_temperature_k: f64,
    pub eta_ref_pa_s: f64,
    pub mean_radius_m: f64,
    pub packings: Vec<PackingReport>,
    pub runs: Vec<RveStudyRun>,
    /// Runs that did not finish (left out of everything below).
    pub failed_runs: Vec<FailedRun>,
    /// Every run quasi-static over its moduli windows (KE/elastic < 0.05, unbalanced < 0.01).
    pub all_quasi_static: bool,
    pub collapse: Vec<PathCollapse>,
    /// The die path's spreads (the measure), for `--json` readers.
    pub die_eta_v_spread_median: Option<f64>,
    pub die_eta_s_spread_median: Option<f64>,
    pub die_eta_v_spread_on_neck_median: Option<f64>,
    pub die_eta_s_spread_on_neck_median: Option<f64>,
    /// The die path's spreads of the seed-averaged curves, and the seeds' own scatter.
    pub die_eta_v_spread_seed_mean_median: Option<f64>,
    pub die_eta_s_spread_seed_mean_median: Option<f64>,
    pub die_eta_v_seed_scatter_median: Option<f64>,
    pub path_ratios: Vec<PathRatio>,
    pub sintering_stress: Vec<SinteringStressCheck>,
    pub closure: Vec<ClosureRow>,
    pub fit: Option<ModuliFit>,
    pub skorokhod_eta0_pa_s: Option<f64>,
    /// The mean neck radius as a second state variable of the die table (crates/continuum/src/neck.rs).
    pub neck: Option<NeckStudy>,
    /// The die path's spreads of η/(1 + δ/ā(ρ))^m at equal density, across all its runs.
    pub die_eta_v_spread_on_density_and_neck_median: Option<f64>,
    pub die_eta_s_spread_on_density_and_neck_median: Option<f64>,
    /// The moduli table of the die path (`sinter macro` reads it).
    pub table: Option<PathBuf>,
    pub figures: Vec<PathBuf>,
    pub wall_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PackingReport {
    pub seed: u64,
    pub density: f64,
    pub coordination: f64,
    pub mean_stress_pa: f64,
    pub reached_target: bool,
    pub wall_s: f64,
}

/// A die-specimen study's samples of one pressure: its label and (ρ, η_s/η_ref, η_v/η_ref).
type DieSpecimenCurve = (String, Vec<(f64, f64, f64)>);

/// The columns of a run's moduli CSV.
const SAMPLE_COLUMNS: [&str; 16] = [
    "time_s",
    "temperature_k",
    "relative_density",
    "neck_radius_over_r",
    "sigma_xx_pa",
    "sigma_yy_pa",
    "sigma_zz_pa",
    "sigma_sint_pa",
    "viscous_rate_x_per_s",
    "viscous_rate_y_per_s",
    "viscous_rate_z_per_s",
    "eta_s_pa_s",
    "eta_v_pa_s",
    "eta_s_over_eta_ref",
    "eta_v_over_eta_ref",
    "stress_change",
];

fn read_series(csv: &Path) -> Result<RveSeries> {
    let t = Table::read_csv(csv, &rve::COLUMNS, &[])?;
    let col = |n: &str| t.column(n).expect("required column");
    Ok(RveSeries {
        time_s: col("time_s"),
        temperature_k: col("temperature_k"),
        relative_density: col("relative_density"),
        lengths_m: [col("lx_m"), col("ly_m"), col("lz_m")],
        sigma_pa: [col("sigma_xx_pa"), col("sigma_yy_pa"), col("sigma_zz_pa")],
        sigma_sint_pa: col("sigma_sint_pa"),
        neck_radius_over_r: col("neck_radius_over_r"),
        thermal_strain: col("thermal_strain"),
    })
}

/// Issue 15's limits on the rows the moduli are read from.
pub const KINETIC_TO_ELASTIC_LIMIT: f64 = 0.05;
pub const UNBALANCED_LIMIT: f64 = 0.01;

/// The largest kinetic-to-elastic and unbalanced-force ratios of a run's rows from `t_from` to
/// `t_to`.
fn max_ratios(csv: &Path, t_from: f64, t_to: f64) -> Result<(f64, f64)> {
    let t = Table::read_csv(csv, &rve::COLUMNS, &[])?;
    let col = |n: &str| t.column(n).expect("required column");
    let (time, ke, ub) = (col("time_s"), col("kinetic_to_elastic_energy"), col("unbalanced_force_ratio"));
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for k in (0..time.len()).filter(|&k| time[k] >= t_from - 1e-9 && time[k] <= t_to + 1e-9) {
        a = a.max(ke[k]);
        b = b.max(ub[k]);
    }
    Ok((a, b))
}

/// The windowed samples of one finished run, at the hold temperature, and the stretch they are
/// read from.
pub struct RunWindows {
    pub samples: Vec<RveSample>,
    /// From the first row at `min_temperature_k` (or the hold's start)…
    pub t_from: f64,
    /// …to the end of the hold or to the last row before the first that is not quasi-static
    /// (KE/elastic ≥ 0.05 or unbalanced ≥ 0.01), whichever comes first.
    pub t_to: f64,
    /// The time and density of that first row, when the run was cut.
    pub cut: Option<(f64, f64)>,
}

/// The windowed samples of one finished run (see [`RunWindows`]).
///
/// `not_before`: a time the stretch may not start before (the uniaxial path: the end of its
/// lateral release, when its stress is the path's).
pub fn run_samples(s: &RveSetup, csv: &Path, opts: &RveStudyOptions, not_before: Option<f64>) -> Result<RunWindows> {
    let series = read_series(csv)?;
    let src = &s.source;
    let (h0, h1) = src.hold;
    let t_hold = src.temperature.eval(h0);
    let t_from = match opts.min_temperature_k {
        Some(tmin) => series.time_s.iter().zip(&series.temperature_k).find(|(_, &t)| t >= tmin).map(|(&x, _)| x).unwrap_or(h0),
        None => h0,
    };
    let t_from = not_before.map_or(t_from, |t| t_from.max(t));
    // a row that is not quasi-static ends the stretch: its stresses are not the material's
    // (measured: the cells become unstable where the mean neck reaches the limit r sin(Ψ/2),
    // ρ ≈ 0.90 at 30 MPa hydrostatic)
    let t = Table::read_csv(csv, &rve::COLUMNS, &[])?;
    let (ke, ub) = (t.column("kinetic_to_elastic_energy").expect("column"), t.column("unbalanced_force_ratio").expect("column"));
    // a departure is two rows in a row above a limit: one row just over it (measured: 0.0101 in a
    // 300-sphere cell that stays under it before and after) is a burst, not the cell leaving the
    // quasi-static state (which, before the tangential fix, jumped to ~2 and stayed); such rows
    // still count in the windows' reported maxima
    let off = |k: usize| {
        series.time_s[k] >= t_from - 1e-9
            && series.time_s[k] <= h1 + 1e-9
            && !(ke[k] < KINETIC_TO_ELASTIC_LIMIT && ub[k] < UNBALANCED_LIMIT)
    };
    let n = series.time_s.len();
    let bad = (0..n).find(|&k| off(k) && (k + 1 >= n || series.time_s[k + 1] > h1 + 1e-9 || off(k + 1)));
    let (t_to, cut) = match bad {
        Some(k) if k > 0 => (series.time_s[k - 1].max(t_from), Some((series.time_s[k], series.relative_density[k]))),
        Some(k) => (t_from, Some((series.time_s[k], series.relative_density[k]))),
        None => (h1, None),
    };
    // a uniaxial run that ended early (its cell flattened) has rows only to its end
    let t_to = t_to.min(series.time_s.last().copied().unwrap_or(t_to));
    let out = if t_to - t_from >= opts.window_s {
        moduli_along_rve_run(&series, opts.window_s, t_from, t_to).map_err(anyhow::Error::msg).with_context(|| csv.display().to_string())?
    } else {
        Vec::new()
    };
    let scaling = TemperatureScaling::Arrhenius { q_j_mol: src.law.params.material.gb_diffusion.q_j_mol, reference_temperature_k: t_hold };
    Ok(RunWindows { samples: out.iter().map(|x| rates_at_reference(x, scaling.factor(x.temperature_k))).collect(), t_from, t_to, cut })
}

/// A failed run's error, in its directory (`OUT/<run>/failed.txt`).
const FAILURE_NOTE: &str = "failed.txt";

/// One run into `dir`: its last summary and failure note cleared first, and on failure the note
/// written (for rank 0's report when another rank made the run) and the failure returned; a
/// process that is not the run's `writer` (a decomposed run's other ranks) leaves the files alone.
fn attempt(
    spec: &RveRunSpec,
    dir: &Path,
    writer: bool,
    say: &(dyn Fn(&str) + Sync),
    run: impl FnOnce() -> std::result::Result<rve::RveSummary, sinterscale_core::InputError>,
) -> Option<FailedRun> {
    if writer {
        let _ = std::fs::remove_file(dir.join("summary.json"));
        let _ = std::fs::remove_file(dir.join(FAILURE_NOTE));
    }
    let e = run().err()?;
    say(&format!("  {}: failed: {e}", spec.name()));
    if writer {
        let _ = std::fs::create_dir_all(dir).and_then(|()| std::fs::write(dir.join(FAILURE_NOTE), format!("{e}\n")));
    }
    Some(FailedRun { name: spec.name(), error: e.to_string() })
}

/// Runs the study's missing runs that are this rank's: one packing per seed, the paths in
/// parallel (one thread each).
fn run_missing(
    s: &RveSetup,
    opts: &RveStudyOptions,
    out: &Path,
    ranks: &dyn Ranks,
    say: &(dyn Fn(&str) + Sync),
    failures: &mut Vec<FailedRun>,
) -> Result<Vec<PackingReport>> {
    let mut packings = Vec::new();
    let all = s.runs();
    let missing = |r: &RveRunSpec| {
        let d = out.join(r.name());
        !(opts.reuse && d.join("rve.csv").exists() && d.join("summary.json").exists())
    };
    // decomposed: every rank takes part in every run
    let decomposed = opts.decompose && ranks.size() > 1;
    let mine = |k: usize| decomposed || ranks.owns(k);
    for &seed in &s.rve.seeds {
        let todo: Vec<RveRunSpec> =
            all.iter().enumerate().filter(|(k, r)| r.seed == seed && mine(*k) && missing(r)).map(|(_, r)| *r).collect();
        // rank 0 packs every seed with a missing run, so the report has every packing
        if todo.is_empty() && !(ranks.is_root() && all.iter().any(|r| r.seed == seed && missing(r))) {
            continue;
        }
        let packed = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.parallel_runs.max(1))
            .build()?
            .install(|| rve::pack(s, seed, &mut |m: &str| say(&format!("  {m}"))))?;
        packings.push(PackingReport {
            seed,
            density: packed.density,
            coordination: packed.coordination,
            mean_stress_pa: packed.mean_stress_pa,
            reached_target: packed.reached_target,
            wall_s: packed.wall_s,
        });
        if todo.is_empty() {
            continue;
        }
        if decomposed {
            // one run after the other, each over all the ranks (the same packed cell on each), one
            // thread per rank (a rank per core); a run's failure is found alike on every rank
            // (from the gathered cell)
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
            for spec in &todo {
                let dir = out.join(spec.name());
                let w = packed.duplicate(s.source.law.clone());
                failures.extend(attempt(spec, &dir, ranks.is_root(), say, || {
                    pool.install(|| rve::cycle_on(s, w, *spec, packed.density, &dir, ranks, &mut |m: &str| say(&format!("  {m}"))))
                }));
            }
            continue;
        }
        // a run that fails (a cell too small for its path's deformation, an instability) is
        // reported by the study and left out of it; the other runs go on
        let next = std::sync::atomic::AtomicUsize::new(0);
        let failed = std::sync::Mutex::new(Vec::new());
        let results: Vec<Result<()>> = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..opts.parallel_runs.clamp(1, todo.len()))
                .map(|_| {
                    scope.spawn(|| -> Result<()> {
                        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
                        loop {
                            let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(spec) = todo.get(k) else { return Ok(()) };
                            let w = packed.duplicate(s.source.law.clone());
                            let dir = out.join(spec.name());
                            let run =
                                || pool.install(|| rve::cycle(s, w, *spec, packed.density, &dir, &mut |m: &str| say(&format!("  {m}"))));
                            if let Some(f) = attempt(spec, &dir, true, say, run) {
                                failed.lock().expect("failure list").push(f);
                            }
                        }
                    })
                })
                .collect();
            workers.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("an RVE run panicked")))).collect()
        });
        for r in results {
            r?;
        }
        let mut f = failed.into_inner().expect("failure list");
        f.sort_by(|a, b| a.name.cmp(&b.name));
        failures.extend(f);
    }
    Ok(packings)
}

/// The collapse across pressures of the seeds' geometric-mean curves, and the seeds' scatter at
/// one pressure (the largest over the pressures); None unless every pressure has two seeds or more.
/// The die table's neck dependence, measured on its runs (see `sinterscale_continuum::neck`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NeckStudy {
    pub dependence: NeckDependence,
    /// Spread across the runs of η/(a/ā(ρ))^m at equal density (the collapse on (ρ, a/r)),
    /// all runs as separate curves, and of the seeds' mean curves where there are several seeds.
    pub eta_v_spread_median: Option<f64>,
    pub eta_v_spread_max: Option<f64>,
    pub eta_s_spread_median: Option<f64>,
    pub eta_s_spread_max: Option<f64>,
    pub seed_mean: Option<SeedMeanCollapse>,
    /// Each run's offset δ = a/r − ā(ρ) at its first and last window.
    pub offsets: Vec<NeckOffset>,
    /// The closure of the die runs with their own offsets (δ at the first window, kept).
    pub closure: Vec<ClosureRow>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NeckOffset {
    pub name: String,
    pub pressure_pa: f64,
    pub offset_start: f64,
    pub offset_end: f64,
}

/// Fits the exponents of η_v and η_s in a/r at fixed ρ to the runs' samples against the table
/// (`tm`, at its reference temperature, which the samples are scaled to) and ā(ρ) from the pooled
/// rows, and measures the collapse of the rescaled moduli; None without three usable samples.
fn neck_study(
    pooled: &[(ModuliSample, f64)],
    tm: &TabulatedModuli,
    runs: &[&(RveRunSpec, Vec<RveSample>, RveSummary)],
    pressures: &[f64],
) -> Option<NeckStudy> {
    let rows: Vec<&(ModuliSample, f64)> = pooled.iter().filter(|p| p.1 > 0.0).collect();
    if rows.len() < 2 {
        return None;
    }
    let mut dependence = NeckDependence {
        relative_density: rows.iter().map(|p| p.0.relative_density).collect(),
        neck_radius_over_r: rows.iter().map(|p| p.1).collect(),
        eta_v_exponent: 0.0,
        eta_s_exponent: 0.0,
    };
    let abar = dependence.mean_neck();
    let t_ref = tm.table.reference_temperature_k;
    let usable =
        |s: &&RveSample| s.neck_radius_over_r > 0.0 && s.eta_v_pa_s.is_some_and(|v| v > 0.0) && s.eta_s_pa_s.is_some_and(|v| v > 0.0);
    let (mut pv, mut ps) = (Vec::new(), Vec::new());
    for r in runs {
        for x in r.1.iter().filter(usable) {
            let q = (x.neck_radius_over_r / abar.eval(x.relative_density)).ln();
            let m = tm.moduli(x.relative_density, t_ref);
            pv.push((q, (x.eta_v_pa_s.unwrap_or(f64::NAN) / m.eta_v_pa_s).ln()));
            ps.push((q, (x.eta_s_pa_s.unwrap_or(f64::NAN) / m.eta_s_pa_s).ln()));
        }
    }
    dependence.eta_v_exponent = exponent_through_origin(&pv)?;
    dependence.eta_s_exponent = exponent_through_origin(&ps)?;
    // the moduli divided by their neck factor: one curve of ρ if (ρ, a/r) is the state
    let rescaled: Vec<(f64, Vec<RveSample>)> = runs
        .iter()
        .map(|r| {
            let v = r.1.iter().filter(usable).map(|x| {
                let q = x.neck_radius_over_r / abar.eval(x.relative_density);
                RveSample {
                    eta_v_pa_s: x.eta_v_pa_s.map(|e| e / q.powf(dependence.eta_v_exponent)),
                    eta_s_pa_s: x.eta_s_pa_s.map(|e| e / q.powf(dependence.eta_s_exponent)),
                    ..*x
                }
            });
            (r.0.pressure_pa, v.collect())
        })
        .collect();
    let cv: Curves = rescaled.iter().filter_map(|r| curve_of(&r.1, |s| s.eta_v_pa_s)).collect();
    let cs: Curves = rescaled.iter().filter_map(|r| curve_of(&r.1, |s| s.eta_s_pa_s)).collect();
    let (v, sh) = (spread_of_curves(&cv, 10), spread_of_curves(&cs, 10));
    let by_run: Vec<(f64, &[RveSample])> = rescaled.iter().map(|r| (r.0, r.1.as_slice())).collect();
    let offsets = runs
        .iter()
        .map(|r| {
            let u: Vec<&RveSample> = r.1.iter().filter(usable).collect();
            let off = |x: Option<&&RveSample>| x.map_or(0.0, |x| x.neck_radius_over_r - abar.eval(x.relative_density));
            NeckOffset { name: r.0.name(), pressure_pa: r.0.pressure_pa, offset_start: off(u.first()), offset_end: off(u.last()) }
        })
        .collect();
    Some(NeckStudy {
        eta_v_spread_median: v.map(|x| x.1),
        eta_v_spread_max: v.map(|x| x.2),
        eta_s_spread_median: sh.map(|x| x.1),
        eta_s_spread_max: sh.map(|x| x.2),
        seed_mean: seed_mean_collapse(&by_run, pressures, true),
        dependence,
        offsets,
        closure: Vec::new(),
    })
}

/// Curves y(ρ), one per run.
type Curves = Vec<(Vec<f64>, Vec<f64>)>;

fn seed_mean_collapse(runs: &[(f64, &[RveSample])], pressures: &[f64], shear: bool) -> Option<SeedMeanCollapse> {
    const POINTS: usize = 10;
    let at = |p: f64, y: fn(&RveSample) -> Option<f64>| -> Curves {
        runs.iter().filter(|r| r.0 == p).filter_map(|r| curve_of(r.1, y)).collect()
    };
    let per_pressure = |y: fn(&RveSample) -> Option<f64>| -> Option<(Curves, f64, usize)> {
        let mut means = Vec::new();
        let (mut scatter, mut seeds) = (0.0f64, usize::MAX);
        for &p in pressures {
            let replicas = at(p, y);
            if replicas.len() < 2 {
                return None;
            }
            seeds = seeds.min(replicas.len());
            scatter = scatter.max(spread_of_curves(&replicas, POINTS)?.1);
            means.push(geometric_mean_curve(&replicas, 2 * POINTS)?);
        }
        Some((means, scatter, seeds))
    };
    let (v_means, v_scatter, seeds) = per_pressure(|s| s.eta_v_pa_s)?;
    let ((lo, hi), v_med, v_max) = spread_of_curves(&v_means, POINTS)?;
    let s_part = if shear {
        per_pressure(|s| s.eta_s_pa_s).and_then(|(m, sc, _)| spread_of_curves(&m, POINTS).map(|x| (x.1, x.2, sc)))
    } else {
        None
    };
    Some(SeedMeanCollapse {
        seeds,
        density_range: (lo, hi),
        eta_v_spread_median: v_med,
        eta_v_spread_max: v_max,
        eta_s_spread_median: s_part.map(|x| x.0),
        eta_s_spread_max: s_part.map(|x| x.1),
        eta_v_seed_scatter_median: v_scatter,
        eta_s_seed_scatter_median: s_part.map(|x| x.2),
    })
}

fn curve_of(samples: &[RveSample], y: impl Fn(&RveSample) -> Option<f64>) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut v: Vec<(f64, f64)> =
        samples.iter().filter_map(|s| y(s).filter(|v| *v > 0.0 && v.is_finite()).map(|v| (s.relative_density, v))).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v.dedup_by(|b, a| b.0 - a.0 < 1e-9);
    (v.len() >= 2).then(|| (v.iter().map(|p| p.0).collect(), v.iter().map(|p| p.1).collect()))
}

fn interp(c: &(Vec<f64>, Vec<f64>)) -> sinterscale_continuum::moduli::Pchip {
    sinterscale_continuum::moduli::Pchip::new(c.0.clone(), c.1.iter().map(|v| v.ln()).collect())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    0.5 * (v[(v.len() - 1) / 2] + v[v.len() / 2])
}

/// The die path's samples of all pressures pooled in density bins of 0.01: each bin's geometric
/// means of η_s and η_v, mean σ_sint and a/r.
fn pooled_table(runs: &[&[RveSample]]) -> Vec<(ModuliSample, f64)> {
    let all: Vec<&RveSample> = runs
        .iter()
        .flat_map(|r| r.iter())
        .filter(|s| s.eta_s_pa_s.is_some_and(|v| v > 0.0) && s.eta_v_pa_s.is_some_and(|v| v > 0.0) && s.sigma_sint_pa > 0.0)
        .collect();
    let mut bins: std::collections::BTreeMap<i64, Vec<&RveSample>> = Default::default();
    for s in all {
        bins.entry((s.relative_density / 0.01).floor() as i64).or_default().push(s);
    }
    bins.values()
        .filter(|v| !v.is_empty())
        .map(|v| {
            let n = v.len() as f64;
            let gm = |f: &dyn Fn(&RveSample) -> f64| (v.iter().map(|s| f(s).ln()).sum::<f64>() / n).exp();
            let am = |f: &dyn Fn(&RveSample) -> f64| v.iter().map(|s| f(s)).sum::<f64>() / n;
            (
                ModuliSample {
                    relative_density: am(&|s| s.relative_density),
                    eta_s_pa_s: gm(&|s| s.eta_s_pa_s.unwrap_or(f64::NAN)),
                    eta_v_pa_s: gm(&|s| s.eta_v_pa_s.unwrap_or(f64::NAN)),
                    sigma_sint_pa: am(&|s| s.sigma_sint_pa),
                },
                am(&|s| s.neck_radius_over_r),
            )
        })
        .collect()
}

/// Where the chain's moduli table comes from (`[moduli] source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TableSource {
    #[default]
    Rve,
    Die,
}

impl TableSource {
    /// The name the case file and the summaries use.
    pub fn name(self) -> &'static str {
        match self {
            TableSource::Rve => "rve",
            TableSource::Die => "die",
        }
    }
}

/// The whole study into `out`: runs that are not there yet (or all, without reuse) are made
/// first. `say` gets progress lines.
pub fn rve_study(s: &RveSetup, opts: &RveStudyOptions, out: &Path, say: &(dyn Fn(&str) + Sync)) -> Result<RveModuliStudy> {
    Ok(rve_study_spread(s, opts, out, &Single, say)?.expect("one rank is the root"))
}

/// [`rve_study`] spread over `ranks` ([`sinterscale_core::ranks`]): each (seed, path, pressure)
/// run made by one rank, round robin in the study's order (each rank packs the seeds of its runs;
/// rank 0 packs every seed with a missing run, for the report); then rank 0 reads them all and
/// writes the study: `None` on the other ranks. A run is deterministic whatever rank or thread
/// makes it, so the outputs are the serial study's.
pub fn rve_study_spread(
    s: &RveSetup,
    opts: &RveStudyOptions,
    out: &Path,
    ranks: &dyn Ranks,
    say: &(dyn Fn(&str) + Sync),
) -> Result<Option<RveModuliStudy>> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(out).with_context(|| out.display().to_string())?;
    let mut failed = Vec::new();
    let packings = run_missing(s, opts, out, ranks, say, &mut failed);
    sinterscale_core::ranks::meet(
        ranks,
        "the RVE study's runs",
        packings.as_ref().map(|_| ()).map_err(|e| anyhow::anyhow!("{e:#}")),
        anyhow::Error::msg,
    )?;
    let packings = packings?;
    if !ranks.is_root() {
        return Ok(None);
    }
    let src = &s.source;
    let t_hold = src.temperature.eval(src.hold.0);
    let r_mean = {
        let v = s.sizes.sample_n(4000, 0x5eed);
        v.iter().sum::<f64>() / v.len() as f64
    };
    let eref = src.law.params.eta_ref(t_hold, r_mean);
    let mut runs = Vec::new();
    let mut samples: Vec<(RveRunSpec, Vec<RveSample>, RveSummary)> = Vec::new();
    for spec in s.runs() {
        let dir = out.join(spec.name());
        if !dir.join("summary.json").exists() {
            if !failed.iter().any(|f| f.name == spec.name()) {
                // another rank's failure, from the note it left
                let error = std::fs::read_to_string(dir.join(FAILURE_NOTE))
                    .map(|t| t.trim().to_string())
                    .unwrap_or_else(|_| "no summary.json (the run did not finish)".into());
                failed.push(FailedRun { name: spec.name(), error });
            }
            continue;
        }
        let sum: RveSummary =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?).with_context(|| dir.display().to_string())?;
        // the uniaxial path is the path only once its lateral stress is released (before, it is
        // hydrostatic, with no shear: η_s from it was noise, spreads of 60–170 % measured)
        let released = sum.lateral_release_s.map(|t| t + rve::UNIAXIAL_RELEASE_S);
        let rw = run_samples(
            s,
            &dir.join("rve.csv"),
            opts,
            if spec.path == StressPath::Uniaxial { released.or(Some(f64::INFINITY)) } else { None },
        )?;
        let mut x = rw.samples;
        // an isotropic path has no deviatoric stress to drive a shear rate: the cell's fabric
        // anisotropy gives one (a few %, tests/rve.rs), and η_s from it is noise (measured: a
        // "collapse" spread of 155 % across pressures), so these paths give no η_s
        if matches!(spec.path, StressPath::Free | StressPath::Hydrostatic) {
            for y in x.iter_mut() {
                y.eta_s_pa_s = None;
            }
        }
        let mut t = Table::new(SAMPLE_COLUMNS);
        for y in &x {
            let (es, ev) = (y.eta_s_pa_s.unwrap_or(f64::NAN), y.eta_v_pa_s.unwrap_or(f64::NAN));
            t.push(vec![
                y.time_s,
                y.temperature_k,
                y.relative_density,
                y.neck_radius_over_r,
                y.sigma_pa[0],
                y.sigma_pa[1],
                y.sigma_pa[2],
                y.sigma_sint_pa,
                y.viscous_rate_per_s[0],
                y.viscous_rate_per_s[1],
                y.viscous_rate_per_s[2],
                es,
                ev,
                es / eref,
                ev / eref,
                y.stress_change,
            ]);
        }
        let csv = PathBuf::from(format!("moduli-{}.csv", spec.name()));
        t.write_csv(&out.join(&csv))?;
        let (ke_w, ub_w) = max_ratios(&dir.join("rve.csv"), rw.t_from, src.hold.1)?;
        runs.push(RveStudyRun {
            name: spec.name(),
            path: spec.path,
            pressure_pa: spec.pressure_pa,
            seed: spec.seed,
            density_start: sum.density_cold_loaded,
            density_end_of_hold: sum.density_end_of_hold,
            neck_radius_over_r_final: sum.neck_radius_over_r_final,
            max_kinetic_to_elastic_energy: sum.max_kinetic_to_elastic_energy,
            max_unbalanced_force_ratio: sum.max_unbalanced_force_ratio,
            max_kinetic_to_elastic_in_windows: ke_w,
            max_unbalanced_in_windows: ub_w,
            quasi_static: ke_w < KINETIC_TO_ELASTIC_LIMIT && ub_w < UNBALANCED_LIMIT,
            moduli_until_s: rw.t_to,
            cut_at: rw.cut,
            ended_early_s: sum.ended_early_s,
            ended_early: sum.ended_early.clone(),
            max_stress_error_hold: sum.max_stress_error_hold,
            dt_min_s: sum.dt_min_s,
            cycle_steps: sum.cycle_steps,
            wall_s: sum.wall_s,
            samples: x.iter().filter(|y| y.eta_v_pa_s.is_some()).count(),
            csv,
        });
        samples.push((spec, x, sum));
    }
    let of = |path: StressPath| -> Vec<&(RveRunSpec, Vec<RveSample>, RveSummary)> { samples.iter().filter(|r| r.0.path == path).collect() };
    // collapse across pressures, per pressed path (seeds pooled as separate curves)
    let mut collapse = Vec::new();
    for path in [StressPath::Hydrostatic, StressPath::Die, StressPath::Uniaxial] {
        let rs = of(path);
        if rs.len() < 2 {
            continue;
        }
        let cv: Vec<_> = rs.iter().filter_map(|r| curve_of(&r.1, |s| s.eta_v_pa_s)).collect();
        let cs: Vec<_> = rs.iter().filter_map(|r| curve_of(&r.1, |s| s.eta_s_pa_s)).collect();
        let v = spread_of_curves(&cv, 10);
        let sh = spread_of_curves(&cs, 10);
        let on_neck = if path == StressPath::Hydrostatic {
            None
        } else {
            collapse_on_neck(&rs.iter().map(|r| r.1.iter().map(|s| s.as_run_sample()).collect()).collect::<Vec<_>>(), 10)
        };
        let runs: Vec<(f64, &[RveSample])> = rs.iter().map(|r| (r.0.pressure_pa, r.1.as_slice())).collect();
        let seed_mean = seed_mean_collapse(&runs, &s.rve.pressures_pa, path != StressPath::Hydrostatic);
        collapse.push(PathCollapse {
            path,
            density_range: v.map(|x| x.0),
            eta_v_spread_median: v.map(|x| x.1),
            eta_v_spread_max: v.map(|x| x.2),
            eta_s_spread_median: sh.map(|x| x.1),
            eta_s_spread_max: sh.map(|x| x.2),
            on_neck,
            seed_mean,
        });
    }
    let die_c = collapse.iter().find(|c| c.path == StressPath::Die);
    // path ratios at equal density, per pressure (first seed)
    let mut path_ratios = Vec::new();
    for (num, den) in [(StressPath::Hydrostatic, StressPath::Die), (StressPath::Uniaxial, StressPath::Die)] {
        for &p in &s.rve.pressures_pa {
            let find = |path| samples.iter().find(|r| r.0.path == path && r.0.pressure_pa == p && r.0.seed == s.rve.seeds[0]);
            let (Some(a), Some(b)) = (find(num), find(den)) else { continue };
            let (Some(ca), Some(cb)) = (curve_of(&a.1, |s| s.eta_v_pa_s), curve_of(&b.1, |s| s.eta_v_pa_s)) else { continue };
            let (lo, hi) = (ca.0[0].max(cb.0[0]), ca.0[ca.0.len() - 1].min(cb.0[cb.0.len() - 1]));
            if hi <= lo {
                continue;
            }
            let (ia, ib) = (interp(&ca), interp(&cb));
            let grid: Vec<f64> = (0..10).map(|k| lo + (hi - lo) * (k as f64 + 0.5) / 10.0).collect();
            let r: Vec<f64> = grid.iter().map(|&x| (ia.eval(x) - ib.eval(x)).exp()).collect();
            let rs_ = match (curve_of(&a.1, |s| s.eta_s_pa_s), curve_of(&b.1, |s| s.eta_s_pa_s)) {
                (Some(sa), Some(sb)) => {
                    let (l2, h2) = (sa.0[0].max(sb.0[0]), sa.0[sa.0.len() - 1].min(sb.0[sb.0.len() - 1]));
                    (h2 > l2).then(|| {
                        let (ja, jb) = (interp(&sa), interp(&sb));
                        median((0..10).map(|k| l2 + (h2 - l2) * (k as f64 + 0.5) / 10.0).map(|x| (ja.eval(x) - jb.eval(x)).exp()).collect())
                    })
                }
                _ => None,
            };
            path_ratios.push(PathRatio {
                numerator: num,
                denominator: den,
                pressure_pa: p,
                density_range: (lo, hi),
                eta_v_ratio_median: median(r.clone()),
                eta_v_ratio_min: r.iter().copied().fold(f64::INFINITY, f64::min),
                eta_v_ratio_max: r.iter().copied().fold(0.0, f64::max),
                eta_s_ratio_median: rs_,
            });
        }
    }
    // σ_sint from free sintering against each hydrostatic run
    let mut sintering_stress = Vec::new();
    if let Some(free) = samples.iter().find(|r| r.0.path == StressPath::Free) {
        for h in of(StressPath::Hydrostatic).iter().filter(|r| r.0.seed == free.0.seed) {
            if let Some(v) = sintering_stress_from_free(&free.1, &h.1, 10) {
                sintering_stress.push(SinteringStressCheck {
                    pressure_pa: h.0.pressure_pa,
                    density_range: (v[0].relative_density, v[v.len() - 1].relative_density),
                    sigma_sint_free_median_pa: median(v.iter().map(|x| x.sigma_sint_from_free_pa).collect()),
                    sigma_sint_love_weber_free_median_pa: median(v.iter().map(|x| x.sigma_sint_love_weber_free_pa).collect()),
                    sigma_sint_love_weber_pressed_median_pa: median(v.iter().map(|x| x.sigma_sint_love_weber_pressed_pa).collect()),
                    ratio_median: median(v.iter().map(|x| x.sigma_sint_from_free_pa / x.sigma_sint_love_weber_free_pa).collect()),
                });
            }
        }
    }
    // the table from the die path, the closure, the plots
    let die_runs = of(StressPath::Die);
    let pooled = pooled_table(&die_runs.iter().map(|r| r.1.as_slice()).collect::<Vec<_>>());
    let (mut fit, mut table_path, mut closure, mut eta0, mut neck) = (None, None, Vec::new(), None, None);
    if pooled.len() >= 3 {
        let prov = Provenance {
            source: SourceKind::Dem,
            description: format!(
                "DEM periodic cell (RVE) of {} particles, die path (lateral strain rate 0, σ_z = −P) at {} MPa pooled in density bins of 0.01, {} K hold; eq. 14 over {} s windows (die config {})",
                s.rve.particles,
                s.rve.pressures_pa.iter().map(|p| format!("{}", p / 1e6)).collect::<Vec<_>>().join(", "),
                t_hold,
                opts.window_s,
                crate::pipeline::beside(&src.press.config, out)
            ),
            created_by: format!("sinter moduli {}", crate::code_version()),
            material: String::new(),
            particle_radius_m: Some(r_mean),
            activation_energy_kj_mol: Some(src.law.params.material.gb_diffusion.q_kj_mol()),
            runs: die_runs.iter().map(|r| r.0.name()).collect(),
            parameters: [
                ("rve_particles".to_string(), toml::Value::Integer(s.rve.particles as i64)),
                (
                    "neck_radius_over_r".to_string(),
                    toml::Value::Array(pooled.iter().map(|p| toml::Value::Float((p.1 * 1e4).round() / 1e4)).collect()),
                ),
            ]
            .into_iter()
            .collect(),
        };
        let mut table = ModuliTable::from_samples(t_hold, prov, pooled.iter().map(|p| p.0).collect()).map_err(anyhow::Error::msg)?;
        let tp = out.join("moduli-table-rve.csv");
        fit = Some(table.fit);
        let scaling =
            TemperatureScaling::Arrhenius { q_j_mol: src.law.params.material.gb_diffusion.q_j_mol, reference_temperature_k: t_hold };
        let tm = TabulatedModuli::new(table.clone(), Interpolation::Pchip, scaling);
        // the neck as a second state variable: the exponents (written with the table, beside
        // its rows' mean a/r), the collapse on (ρ, a/r) and the offsets' drift along the runs
        let mut neck_found = neck_study(&pooled, &tm, &die_runs, &s.rve.pressures_pa);
        if let Some(n) = &neck_found {
            let round = |x: f64| toml::Value::Float((x * 1e4).round() / 1e4);
            table.provenance.parameters.insert("eta_v_neck_exponent".into(), round(n.dependence.eta_v_exponent));
            table.provenance.parameters.insert("eta_s_neck_exponent".into(), round(n.dependence.eta_s_exponent));
        }
        table.write(&tp)?;
        // closure: the continuum die path from each RVE die run's state at the start of the
        // windows (its density, the cycle's T(t) and P), through the hold
        let close = |r: &(RveRunSpec, Vec<RveSample>, RveSummary), moduli: &dyn ModuliSource| -> anyhow::Result<Option<ClosureRow>> {
            let series = read_series(&out.join(r.0.name()).join("rve.csv"))?;
            let t_start = r.1.first().map_or(src.hold.0, |x| x.time_s - 0.5 * opts.window_s);
            let k0 = series.time_s.iter().position(|&t| t >= t_start).unwrap_or(0);
            let (t_a, rho_a) = (series.time_s[k0], series.relative_density[k0]);
            // to the end of the stretch the moduli were read from
            let t_end = runs.iter().find(|x| x.name == r.0.name()).map_or(src.hold.1, |x| x.moduli_until_s);
            if t_end <= t_a + opts.window_s {
                return Ok(None);
            }
            let temp = Schedule::new(
                std::iter::once((0.0, src.temperature.eval(t_a)))
                    .chain(src.temperature.points.iter().filter(|p| p.0 > t_a && p.0 <= t_end).map(|p| (p.0 - t_a, p.1)))
                    .collect(),
            )
            .map_err(anyhow::Error::msg)?;
            let model = Model { moduli, elasticity: Elasticity::Rigid, thermal_expansion_per_k: 0.0 };
            let rec = model
                .simulate(&Loading::die(Schedule::constant(r.0.pressure_pa), temp), rho_a, t_end - t_a, &Settings::new(5.0))
                .map_err(|e| anyhow::anyhow!("closure of {}: {e}", r.0.name()))?;
            let ct: Vec<f64> = rec.iter().map(|x| x.time_s + t_a).collect();
            let cr: Vec<f64> = rec.iter().map(|x| x.relative_density).collect();
            let at = |t: f64| {
                let k = ct.partition_point(|&x| x < t).clamp(1, ct.len() - 1);
                let w = (t - ct[k - 1]) / (ct[k] - ct[k - 1]);
                cr[k - 1] + w * (cr[k] - cr[k - 1])
            };
            let mut dmax: f64 = 0.0;
            let mut last = (rho_a, rho_a);
            for k in k0..series.time_s.len() {
                let t = series.time_s[k];
                if t > t_end + 1e-9 {
                    break;
                }
                let c = at(t);
                dmax = dmax.max((c - series.relative_density[k]).abs());
                last = (series.relative_density[k], c);
            }
            Ok(Some(ClosureRow {
                pressure_pa: r.0.pressure_pa,
                start_time_s: t_a,
                start_density: rho_a,
                rve_final: last.0,
                continuum_final: last.1,
                max_abs_difference: dmax,
            }))
        };
        for r in &die_runs {
            closure.extend(close(r, &tm)?);
        }
        // and the closure with each run's own neck offset, kept from its first window
        if let Some(n) = neck_found.as_mut() {
            for (r, o) in die_runs.iter().zip(n.offsets.clone()) {
                let m = NeckOffsetModuli::new(Box::new(tm.clone()), n.dependence.clone(), o.offset_start);
                n.closure.extend(close(r, &m)?);
            }
        }
        neck = neck_found;
        table_path = Some(tp);
        let unit = Skorokhod { eta0_pa_s: 1.0, k_pa: 0.0, scaling: TemperatureScaling::None };
        let mid = pooled[pooled.len() / 2].0;
        eta0 = Some(mid.eta_v_pa_s / unit.moduli(mid.relative_density, t_hold).eta_v_pa_s);
    }
    let figures = plots(&samples, eref, t_hold, fit.as_ref(), eta0, out)?;
    // the report
    let mut text = format!(
        "RVE moduli study: {} particles, {} packing(s), {} runs, hold {t_hold} K, η_ref = k_B T r³/(D_gb δ Ω) = {eref:.3e} Pa·s\n",
        s.rve.particles,
        s.rve.seeds.len(),
        runs.len()
    );
    for p in &packings {
        text.push_str(&format!(
            "  packing seed {}: ρ {:.4}, coordination {:.2}, mean stress {:.3e} Pa{}\n",
            p.seed,
            p.density,
            p.coordination,
            p.mean_stress_pa,
            if p.reached_target { "" } else { " (jammed before ρ0)" }
        ));
    }
    for f in &failed {
        text.push_str(&format!("  {:<22} FAILED, left out: {}\n", f.name, f.error));
    }
    for r in &runs {
        text.push_str(&format!(
            "  {:<22} ρ {:.4} → {:.4}, a/r {:.3}; in the windows KE/elastic ≤ {:.3}, unbalanced ≤ {:.4}{}, servo ≤ {:.3}; {} steps (Δt ≥ {:.3} s) in {:.1} s; {} samples\n",
            r.name,
            r.density_start,
            r.density_end_of_hold,
            r.neck_radius_over_r_final,
            r.max_kinetic_to_elastic_in_windows,
            r.max_unbalanced_in_windows,
            match (r.cut_at, r.ended_early_s) {
                (Some((t, rho)), _) => format!(" (NOT quasi-static from t = {t:.0} s, ρ {rho:.4}: moduli read to t = {:.0} s)", r.moduli_until_s),
                (None, Some(t)) => format!(" (ended at t = {t:.0} s: the compact failed and the cell flattened)"),
                (None, None) => String::new(),
            },
            r.max_stress_error_hold,
            r.cycle_steps,
            r.dt_min_s,
            r.wall_s,
            r.samples
        ));
    }
    let pct = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{:.1} %", 100.0 * v));
    for c in &collapse {
        text.push_str(&format!(
            "  collapse across pressures, {} path{}: η_v spread median {} (max {}), η_s median {} (max {})",
            c.path.name(),
            c.density_range.map_or(String::new(), |(a, b)| format!(" over ρ {a:.4}..{b:.4}")),
            pct(c.eta_v_spread_median),
            pct(c.eta_v_spread_max),
            pct(c.eta_s_spread_median),
            pct(c.eta_s_spread_max)
        ));
        if let Some(n) = &c.on_neck {
            text.push_str(&format!(
                "; on a/r {:.3}..{:.3}: η_v {} , η_s {}",
                n.neck_range.0,
                n.neck_range.1,
                pct(Some(n.eta_v_spread_median)),
                pct(Some(n.eta_s_spread_median))
            ));
        }
        if let Some(m) = &c.seed_mean {
            text.push_str(&format!(
                "; the {} seeds' mean curves over ρ {:.4}..{:.4}: η_v {} (max {}), η_s {} (max {}), against a scatter of the seeds at one pressure of η_v {}, η_s {}",
                m.seeds,
                m.density_range.0,
                m.density_range.1,
                pct(Some(m.eta_v_spread_median)),
                pct(Some(m.eta_v_spread_max)),
                pct(m.eta_s_spread_median),
                pct(m.eta_s_spread_max),
                pct(Some(m.eta_v_seed_scatter_median)),
                pct(m.eta_s_seed_scatter_median)
            ));
        }
        text.push('\n');
    }
    for r in &path_ratios {
        text.push_str(&format!(
            "  η_v {}/{} at {:.0} MPa over ρ {:.4}..{:.4}: median {:.3} ({:.3}..{:.3}){}\n",
            r.numerator.name(),
            r.denominator.name(),
            r.pressure_pa / 1e6,
            r.density_range.0,
            r.density_range.1,
            r.eta_v_ratio_median,
            r.eta_v_ratio_min,
            r.eta_v_ratio_max,
            r.eta_s_ratio_median.map_or(String::new(), |v| format!("; η_s ratio {v:.3}"))
        ));
    }
    for x in &sintering_stress {
        text.push_str(&format!(
            "  σ_sint from free sintering (against hydrostatic {:.0} MPa) over ρ {:.4}..{:.4}: {:.3e} Pa; Love–Weber F_s part {:.3e} Pa (free run), {:.3e} Pa (pressed run); ratio {:.3}\n",
            x.pressure_pa / 1e6,
            x.density_range.0,
            x.density_range.1,
            x.sigma_sint_free_median_pa,
            x.sigma_sint_love_weber_free_median_pa,
            x.sigma_sint_love_weber_pressed_median_pa,
            x.ratio_median
        ));
    }
    for c in &closure {
        text.push_str(&format!(
            "  closure (continuum die path with the RVE table) at {:.0} MPa from t = {:.0} s, ρ {:.4}: RVE {:.4}, continuum {:.4}, max |Δρ| {:.4}\n",
            c.pressure_pa / 1e6,
            c.start_time_s,
            c.start_density,
            c.rve_final,
            c.continuum_final,
            c.max_abs_difference
        ));
    }
    if let Some(n) = &neck {
        let d = &n.dependence;
        text.push_str(&format!(
            "  neck as a second state variable: at fixed ρ, η_v ∝ (a/r)^{:.2}, η_s ∝ (a/r)^{:.2}; the collapse of η/(a/ā(ρ))^m across the die runs: η_v {} (max {}), η_s {} (max {}){}\n",
            d.eta_v_exponent,
            d.eta_s_exponent,
            pct(n.eta_v_spread_median),
            pct(n.eta_v_spread_max),
            pct(n.eta_s_spread_median),
            pct(n.eta_s_spread_max),
            n.seed_mean.as_ref().map_or(String::new(), |m| format!(
                "; the seeds' mean curves: η_v {} (max {}), η_s {}",
                pct(Some(m.eta_v_spread_median)),
                pct(Some(m.eta_v_spread_max)),
                pct(m.eta_s_spread_median)
            ))
        ));
        for o in &n.offsets {
            text.push_str(&format!(
                "    {}: a/r − ā(ρ) {:+.4} at the first window, {:+.4} at the last\n",
                o.name, o.offset_start, o.offset_end
            ));
        }
        for c in &n.closure {
            text.push_str(&format!(
                "    closure with the run's own neck offset at {:.0} MPa: RVE {:.4}, continuum {:.4}, max |Δρ| {:.4}\n",
                c.pressure_pa / 1e6,
                c.rve_final,
                c.continuum_final,
                c.max_abs_difference
            ));
        }
    }
    if let (Some(f), Some(tp)) = (&fit, &table_path) {
        text.push_str(&format!(
            "  table (die path): η_s = {:.3e} ρ^{:.2}, η_v = {:.3e} ρ^{:.2}/(1−ρ)^{:.2}, σ_sint = {:.3e} ρ^{:.2} → {}\n",
            f.eta_s.a,
            f.eta_s.b,
            f.eta_v.a,
            f.eta_v.b,
            f.eta_v.e,
            f.sigma_sint.a,
            f.sigma_sint.b,
            tp.display()
        ));
    }
    let study = RveModuliStudy {
        text,
        particles: s.rve.particles,
        hold_temperature_k: t_hold,
        eta_ref_pa_s: eref,
        mean_radius_m: r_mean,
        packings,
        all_quasi_static: runs.iter().all(|r| r.quasi_static),
        failed_runs: failed,
        runs,
        die_eta_v_spread_median: die_c.and_then(|c| c.eta_v_spread_median),
        die_eta_s_spread_median: die_c.and_then(|c| c.eta_s_spread_median),
        die_eta_v_spread_on_neck_median: die_c.and_then(|c| c.on_neck.as_ref().map(|n| n.eta_v_spread_median)),
        die_eta_s_spread_on_neck_median: die_c.and_then(|c| c.on_neck.as_ref().map(|n| n.eta_s_spread_median)),
        die_eta_v_spread_seed_mean_median: die_c.and_then(|c| c.seed_mean.as_ref().map(|m| m.eta_v_spread_median)),
        die_eta_s_spread_seed_mean_median: die_c.and_then(|c| c.seed_mean.as_ref().and_then(|m| m.eta_s_spread_median)),
        die_eta_v_seed_scatter_median: die_c.and_then(|c| c.seed_mean.as_ref().map(|m| m.eta_v_seed_scatter_median)),
        collapse,
        path_ratios,
        sintering_stress,
        closure,
        fit,
        skorokhod_eta0_pa_s: eta0,
        die_eta_v_spread_on_density_and_neck_median: neck.as_ref().and_then(|n| n.eta_v_spread_median),
        die_eta_s_spread_on_density_and_neck_median: neck.as_ref().and_then(|n| n.eta_s_spread_median),
        neck,
        table: table_path,
        figures,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    write_json(&out.join("moduli-rve.json"), &study)?;
    Ok(Some(study))
}

/// η_v and η_s over η_ref against density: every RVE run (by path and pressure), the fitted die
/// table, Skorokhod's forms with η0 matched to the table at its middle density, and the
/// die-specimen study's samples when a finished one lies in `OUT/../moduli` or `OUT/die` (its
/// moduli-*MPa.csv files).
fn plots(
    samples: &[(RveRunSpec, Vec<RveSample>, RveSummary)],
    eref: f64,
    t_hold: f64,
    fit: Option<&ModuliFit>,
    eta0: Option<f64>,
    out: &Path,
) -> Result<Vec<PathBuf>> {
    let die_specimen = die_specimen_samples(out);
    let (mut lo, mut hi) = (1.0f64, 0.0f64);
    for (_, v, _) in samples {
        for x in v {
            lo = lo.min(x.relative_density);
            hi = hi.max(x.relative_density);
        }
    }
    if hi <= lo {
        return Ok(Vec::new());
    }
    let grid: Vec<f64> = (0..=40).map(|k| lo + (hi - lo) * k as f64 / 40.0).collect();
    let unit = Skorokhod { eta0_pa_s: 1.0, k_pa: 0.0, scaling: TemperatureScaling::None };
    let mut figs = Vec::new();
    for which in ["eta_v", "eta_s"] {
        let pick = |x: &RveSample| if which == "eta_v" { x.eta_v_pa_s } else { x.eta_s_pa_s };
        let mut f = Figure::new(
            format!(
                "{} / η_ref: periodic cell (RVE), die specimen, Skorokhod ({t_hold} K)",
                if which == "eta_v" { "Bulk viscous modulus η_v" } else { "Shear viscous modulus η_s" }
            ),
            "relative density",
            if which == "eta_v" { "η_v / η_ref" } else { "η_s / η_ref" },
        )
        .log_y();
        for (k, (spec, v, _)) in samples.iter().enumerate() {
            let pts: Vec<(f64, f64)> =
                v.iter().filter_map(|x| pick(x).filter(|e| *e > 0.0).map(|e| (x.relative_density, e / eref))).collect();
            if !pts.is_empty() {
                f.add(Series::new(format!("RVE {}", spec.name()), pts, Style::Points).color(k % 8));
            }
        }
        for (k, (name, v)) in die_specimen.iter().enumerate() {
            let pts: Vec<(f64, f64)> = v
                .iter()
                .filter_map(|&(r, es, ev)| {
                    let e = if which == "eta_v" { ev } else { es };
                    (e > 0.0 && e.is_finite()).then_some((r, e))
                })
                .collect();
            if !pts.is_empty() {
                f.add(Series::new(format!("die specimen {name}"), pts, Style::Dashed).color((k + 3) % 8));
            }
        }
        if let Some(fit) = fit {
            let g: Vec<(f64, f64)> =
                grid.iter().map(|&r| (r, if which == "eta_v" { fit.eta_v.eval(r) } else { fit.eta_s.eval(r) } / eref)).collect();
            f.add(Series::new("RVE table (die path)", g, Style::Line).color(5));
        }
        if let Some(e0) = eta0 {
            let g: Vec<(f64, f64)> = grid
                .iter()
                .map(|&r| {
                    let m = unit.moduli(r, t_hold);
                    (r, e0 * if which == "eta_v" { m.eta_v_pa_s } else { m.eta_s_pa_s } / eref)
                })
                .collect();
            f.add(Series::new(format!("Skorokhod, η0 = {e0:.3e} Pa·s"), g, Style::Dashed).color(6));
        }
        let (png, _) = f.save(&out.join(format!("{which}-rve")))?;
        figs.push(png);
    }
    Ok(figs)
}

/// The die-specimen study's windowed moduli over η_ref (its moduli-<P>MPa.csv files beside the
/// RVE study: `OUT/die/`, `OUT/../moduli/` or `OUT/..`), as (ρ, η_s/η_ref, η_v/η_ref) per file, each over
/// the η_ref its own study reports (moduli.json's `eta_ref_pa_s`).
fn die_specimen_samples(out: &Path) -> Vec<DieSpecimenCurve> {
    let mut v = Vec::new();
    // beside the study (`OUT/die`), a `moduli` run beside it, or the chain's moduli stage
    // (the RVE study in `05-moduli/rve`, the die specimen's in `05-moduli`)
    for dir in [out.join("die"), out.join("..").join("moduli"), out.join("..")] {
        let Ok(study) = std::fs::read_to_string(dir.join("moduli.json")) else { continue };
        let Ok(j) = serde_json::from_str::<serde_json::Value>(&study) else { continue };
        let eref = j["eta_ref_pa_s"].as_f64().unwrap_or(f64::NAN);
        for r in j["runs"].as_array().into_iter().flatten() {
            let Some(csv) = r["csv"].as_str() else { continue };
            let p = r["pressure_pa"].as_f64().unwrap_or(f64::NAN);
            let path =
                if Path::new(csv).is_absolute() { PathBuf::from(csv) } else { dir.join(Path::new(csv).file_name().unwrap_or_default()) };
            // the die study's sample columns (docs/continuum.md), any of them empty where a window
            // gave no modulus
            let Ok(head) = std::fs::read_to_string(&path) else { continue };
            let cols: Vec<&str> = head.lines().next().unwrap_or("").split(',').collect();
            let Ok(t) = Table::read_csv(&path, &["relative_density"], &cols) else { continue };
            let (Some(r_), Some(es), Some(ev)) = (t.column("relative_density"), t.column("eta_s_pa_s"), t.column("eta_v_pa_s")) else {
                continue;
            };
            v.push((format!("{:.0} MPa", p / 1e6), (0..r_.len()).map(|k| (r_[k], es[k] / eref, ev[k] / eref)).collect()));
        }
        break;
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples of one run with η_v = k eᵖ and η_s = k eᵖ/2 at ρ 0.70..0.80.
    fn run(k: f64) -> Vec<RveSample> {
        (0..=10)
            .map(|i| {
                let rho = 0.70 + 0.01 * i as f64;
                RveSample {
                    time_s: i as f64,
                    temperature_k: 1673.0,
                    relative_density: rho,
                    neck_radius_over_r: 0.4,
                    sigma_pa: [0.0; 3],
                    sigma_sint_pa: 1e6,
                    viscous_rate_per_s: [0.0; 3],
                    eta_s_pa_s: Some(0.5 * k * rho.exp()),
                    eta_v_pa_s: Some(k * rho.exp()),
                    stress_change: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn the_seed_mean_collapse_separates_the_pressure_effect_from_the_seeds_scatter() {
        // seeds scale the moduli by 0.95 and 1.05 at every pressure, 30 MPa by 1.1 over 5 MPa:
        // the seeds' mean curves differ by 0.1/√1.1, the seeds by 0.1/√(0.95·1.05)
        let rs: Vec<(f64, Vec<RveSample>)> =
            [(5e6, 0.95), (5e6, 1.05), (30e6, 0.95 * 1.1), (30e6, 1.05 * 1.1)].iter().map(|&(p, k)| (p, run(k))).collect();
        let runs: Vec<(f64, &[RveSample])> = rs.iter().map(|r| (r.0, r.1.as_slice())).collect();
        let m = seed_mean_collapse(&runs, &[5e6, 30e6], true).unwrap();
        let pressure = 0.1 / 1.1f64.sqrt();
        let seeds = 0.1 / (0.95f64 * 1.05).sqrt();
        assert_eq!(m.seeds, 2);
        assert!((m.eta_v_spread_median - pressure).abs() < 1e-9, "{m:?}");
        assert!((m.eta_s_spread_max.unwrap() - pressure).abs() < 1e-9, "{m:?}");
        assert!((m.eta_v_seed_scatter_median - seeds).abs() < 1e-9, "{m:?}");
        assert!((m.density_range.0 - 0.70).abs() < 1e-12 && (m.density_range.1 - 0.80).abs() < 1e-12);
        // one seed at a pressure: nothing to average, no seed-mean collapse
        assert!(seed_mean_collapse(&runs[..3], &[5e6, 30e6], true).is_none());
        // isotropic paths give no η_s
        assert!(seed_mean_collapse(&runs, &[5e6, 30e6], false).unwrap().eta_s_spread_median.is_none());
    }
}
