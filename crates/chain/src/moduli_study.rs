//! The moduli study (`sinter moduli`, and the chain's moduli stage): viscous moduli out of DEM
//! sintering runs at several pressures (the paper's §5.3, Figs. 8–9): η_s, η_v and σ_sint along
//! each run (Love–Weber stresses, boundary strain rate, eq. 14), their collapse across pressures,
//! a fitted moduli table with provenance, and the comparison with Skorokhod's forms, all
//! normalised by η_ref = k_B T r³/(D_gb δ Ω) ([`SinterParams::eta_ref`]). It uses both the DEM
//! and the continuum, so it lives in the chain rather than in a scale crate.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sinterscale_continuum::dem_series::{
    collapse, collapse_on_neck, moduli_along_run, sorted_unique, table_samples, Collapse, DieSeries, NeckCollapse, RunSample,
};
use sinterscale_continuum::moduli::{ModuliSource, Skorokhod, TemperatureScaling};
use sinterscale_continuum::{ModuliFit, ModuliSample, ModuliTable, Provenance};
use sinterscale_core::config::{load_toml, Checker};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::SourceKind;
use sinterscale_core::plot::{Figure, Series, Style};
use sinterscale_core::ranks::{Ranks, Single};
use sinterscale_dem::laws::SinterParams;
use sinterscale_dem::process::hot_press::{self, SinterSetup};
use sinterscale_dem::process::rve::{RveSection, RveSetup};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuliConfig {
    pub format_version: u32,
    /// A `sinter dem sinter` config (relative to this file) whose `sinter.pressures_pa` sweep
    /// gives the runs.
    pub sinter: PathBuf,
    /// Read finished runs' sinter.csv instead of running again (default true).
    #[serde(default = "yes")]
    pub reuse: bool,
    /// Moving-window width, s (default 120).
    #[serde(default = "default_window")]
    pub window_s: f64,
    /// Also use the end of heating above this temperature, normalised to the hold temperature
    /// by η ∝ T/D_gb(T) (default: the hold only).
    pub min_temperature_k: Option<f64>,
    /// The pressure whose run makes the table (default: the highest).
    pub fit_pressure_pa: Option<f64>,
    /// Output directory, relative to this file (default "moduli").
    #[serde(default = "default_out")]
    pub output: PathBuf,
    /// A periodic-cell (RVE) study instead of the die specimen ([`crate::moduli_rve`]): the
    /// `sinter` config then gives the material, the contact, the particle sizes and the cycle,
    /// and this table the cell, its packing, the paths and the pressures
    /// ([`sinterscale_dem::process::rve::RveSection`]); `fit_pressure_pa` is not used.
    pub rve: Option<RveSection>,
    /// RVE runs at once, one thread each (default 2).
    pub parallel_runs: Option<usize>,
}

fn yes() -> bool {
    true
}
fn default_window() -> f64 {
    120.0
}
fn default_out() -> PathBuf {
    PathBuf::from("moduli")
}

/// One run's extracted moduli.
pub struct RunModuli {
    pub pressure_pa: f64,
    pub table: Vec<ModuliSample>,
    pub csv: PathBuf,
    /// The largest kinetic/elastic and unbalanced-force ratios over the rows the windows read.
    pub window_ratios: (f64, f64),
}

/// The largest kinetic-to-elastic and unbalanced-force ratios of a die run's rows from the first
/// at `min_t` (the hold's start without it) to the end of the hold: the rows the moduli windows
/// read (docs/model.md §2.5 asks < 0.05 and < 0.01 there; issue 15 item 3).
pub fn window_ratios(s: &SinterSetup, csv: &Path, min_t: Option<f64>) -> Result<(f64, f64)> {
    let t = Table::read_csv(csv, &["time_s", "temperature_k", "kinetic_to_elastic_energy", "unbalanced_force_ratio"], &hot_press::COLUMNS)?;
    let col = |n: &str| t.column(n).expect("required column");
    let (time, temp, ke, ub) = (col("time_s"), col("temperature_k"), col("kinetic_to_elastic_energy"), col("unbalanced_force_ratio"));
    let (h0, h1) = s.hold;
    let t_from = min_t.and_then(|m| time.iter().zip(&temp).find(|(_, &x)| x >= m).map(|(&x, _)| x)).unwrap_or(h0);
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for k in (0..time.len()).filter(|&k| time[k] >= t_from - 1e-9 && time[k] <= h1 + 1e-9) {
        a = a.max(ke[k]);
        b = b.max(ub[k]);
    }
    Ok((a, b))
}

/// η_ref of a setup's sintering law at temperature `t_k` for spheres of radius `r_mean`.
pub fn eta_ref(s: &SinterSetup, t_k: f64, r_mean: f64) -> f64 {
    let p: &SinterParams = &s.law.params;
    p.eta_ref(t_k, r_mean)
}

fn read_series(csv: &Path) -> Result<(DieSeries, Vec<f64>)> {
    let optional: Vec<&str> = hot_press::COLUMNS.to_vec();
    let t = Table::read_csv(
        csv,
        &["time_s", "temperature_k", "relative_density", "punch_height_m", "sigma_zz_pa", "sigma_rr_pa", "sigma_sint_pa", "stage"],
        &optional,
    )?;
    let col = |n: &str| t.column(n).expect("required column");
    Ok((
        DieSeries {
            time_s: col("time_s"),
            temperature_k: col("temperature_k"),
            relative_density: col("relative_density"),
            punch_height_m: col("punch_height_m"),
            sigma_z_pa: col("sigma_zz_pa"),
            sigma_r_pa: col("sigma_rr_pa"),
            sigma_sint_pa: col("sigma_sint_pa"),
            neck_radius_over_r: t.column("neck_radius_over_r").unwrap_or_default(),
            thermal_strain: t.column("thermal_strain").unwrap_or_default(),
        },
        col("stage"),
    ))
}

/// Moduli of one finished run, over the hold (and the hot end of heating when asked), each
/// normalised to the hold temperature.
pub fn run_moduli(s: &SinterSetup, csv: &Path, window_s: f64, min_t: Option<f64>) -> Result<Vec<RunSample>> {
    let (series, stage) = read_series(csv)?;
    let alpha = s.alpha;
    let t_hold = s.temperature.eval(s.hold.0);
    let (h0, h1) = s.hold;
    let t_from = match min_t {
        Some(tmin) => series.time_s.iter().zip(&series.temperature_k).find(|(_, &t)| t >= tmin).map(|(&x, _)| x).unwrap_or(h0),
        None => h0,
    };
    // Rows of the cooling stage (3) are not used; the window limits keep to [t_from, hold end].
    debug_assert!(stage.len() == series.time_s.len());
    let mut out =
        moduli_along_run(&series, window_s, alpha, t_from, h1).map_err(anyhow::Error::msg).with_context(|| csv.display().to_string())?;
    // At fixed microstructure η ∝ T/D_gb(T) (η_ref = k_B T r³/(D_gb δ Ω)): each window's moduli
    // are moved to the hold temperature with the continuum's temperature scaling, the one the
    // macro model applies to the table: η(T_hold) = η(T) / factor(T).
    let scaling = TemperatureScaling::Arrhenius { q_j_mol: s.law.params.material.gb_diffusion.q_j_mol, reference_temperature_k: t_hold };
    for x in out.iter_mut() {
        let f = 1.0 / scaling.factor(x.temperature_k);
        x.eta_s_pa_s = x.eta_s_pa_s.map(|v| v * f);
        x.eta_v_pa_s = x.eta_v_pa_s.map(|v| v * f);
    }
    Ok(out)
}

/// Reads and checks a study config (errors name the file and key).
pub fn load(path: &Path) -> Result<ModuliConfig> {
    let cfg: ModuliConfig = load_toml(path)?;
    let c = Checker::new(path);
    if cfg.format_version != 1 {
        return Err(c.invalid("format_version", format!("version {} is not supported; expected 1", cfg.format_version)).into());
    }
    c.positive("window_s", cfg.window_s)?;
    if let Some(t) = cfg.min_temperature_k {
        c.temperature("min_temperature_k", t)?;
    }
    if let Some(n) = cfg.parallel_runs {
        c.range("parallel_runs", n as f64, Some((1.0, true)), Some((64.0, true)))?;
    }
    Ok(cfg)
}

/// The study of a config file, die specimen or RVE (with `[rve]`), into `out` (default: the
/// config's `output`, relative to it): its text report and its JSON summary.
pub fn run_file_any(path: &Path, out: Option<&Path>, say: &(dyn Fn(&str) + Sync)) -> Result<(String, serde_json::Value)> {
    Ok(run_file_spread(path, out, &Single, false, say)?.expect("one rank is the root"))
}

/// [`run_file_any`] with the runs spread over `ranks` ([`study_spread`],
/// [`crate::moduli_rve::rve_study_spread`]): the report on rank 0, `None` on the others. With
/// `decompose`, each run is spread over all the ranks by domain decomposition instead, one run
/// after the other (the results are then the serial ones to round-off, not bit for bit).
pub fn run_file_spread(
    path: &Path,
    out: Option<&Path>,
    ranks: &dyn Ranks,
    decompose: bool,
    say: &(dyn Fn(&str) + Sync),
) -> Result<Option<(String, serde_json::Value)>> {
    let cfg = load(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| base.join(&cfg.output));
    let Some(rve) = cfg.rve.clone() else {
        let setup = hot_press::load(&base.join(&cfg.sinter))?;
        let Some(s) = study_spread(&setup, &cfg, &out, ranks, decompose, say)? else { return Ok(None) };
        return Ok(Some((s.text.clone(), serde_json::to_value(&s)?)));
    };
    let setup = RveSetup::load(&base.join(&cfg.sinter), rve, path, out.clone())?;
    let opts = crate::moduli_rve::RveStudyOptions {
        window_s: cfg.window_s,
        min_temperature_k: cfg.min_temperature_k,
        reuse: cfg.reuse,
        parallel_runs: cfg.parallel_runs.unwrap_or(2),
        decompose,
    };
    let Some(s) = crate::moduli_rve::rve_study_spread(&setup, &opts, &out, ranks, say)? else { return Ok(None) };
    Ok(Some((s.text.clone(), serde_json::to_value(&s)?)))
}

/// The die-specimen study of a config file into `out` (default: the config's `output`, relative
/// to it).
pub fn run_file(path: &Path, out: Option<&Path>, say: &dyn Fn(&str)) -> Result<ModuliStudy> {
    let cfg = load(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| base.join(&cfg.output));
    let setup = hot_press::load(&base.join(&cfg.sinter))?;
    study(&setup, &cfg, &out, say)
}

/// One pressure's run in the study.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StudyRun {
    pub pressure_pa: f64,
    /// Usable moduli samples (over the windows).
    pub samples: usize,
    /// Its moduli CSV.
    pub csv: PathBuf,
    /// Its DEM run's directory.
    pub out_dir: Option<PathBuf>,
    /// The largest kinetic/elastic and unbalanced-force ratios over the rows its windows read.
    #[serde(default)]
    pub max_kinetic_to_elastic_in_windows: f64,
    #[serde(default)]
    pub max_unbalanced_in_windows: f64,
}

/// The study's result (`moduli.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModuliStudy {
    pub text: String,
    pub hold_temperature_k: f64,
    pub eta_ref_pa_s: f64,
    pub runs: Vec<StudyRun>,
    pub collapse: Option<Collapse>,
    pub collapse_on_neck: Option<NeckCollapse>,
    pub fit_pressure_pa: f64,
    pub fit: ModuliFit,
    pub skorokhod_eta0_pa_s: f64,
    /// The moduli table (`sinter macro` reads it).
    pub table: PathBuf,
    /// The plots (PNG).
    pub figures: Vec<PathBuf>,
}

/// The whole study into `out` (runs that are not there yet are made first); `say` gets progress.
pub fn study(setup: &SinterSetup, cfg: &ModuliConfig, out: &Path, say: &dyn Fn(&str)) -> Result<ModuliStudy> {
    Ok(study_spread(setup, cfg, out, &Single, false, say)?.expect("one rank is the root"))
}

/// [`study`] spread over `ranks` ([`sinterscale_core::ranks`]): each pressure's DEM run made by
/// one rank (round robin), then rank 0 reads them all and writes the study; `None` on the other
/// ranks. The outputs are the serial study's: every run is deterministic and read back from its
/// files on one rank as on several.
pub fn study_spread(
    setup: &SinterSetup,
    cfg: &ModuliConfig,
    out: &Path,
    ranks: &dyn Ranks,
    decompose: bool,
    say: &dyn Fn(&str),
) -> Result<Option<ModuliStudy>> {
    let runs = setup.runs();
    anyhow::ensure!(!runs.is_empty(), "the sinter config gives no runs");
    let r_mean = {
        let r = &setup.press.packing.radii;
        r.iter().sum::<f64>() / r.len().max(1) as f64
    };
    // the DEM runs first, each pressure by one rank (all by this process on one rank), or with
    // `decompose` each over all the ranks
    let decomposed = decompose && ranks.size() > 1;
    let share = || -> Result<()> {
        for (k, s) in runs.iter().enumerate() {
            let csv = s.press.out_dir.join("sinter.csv");
            if (decomposed || ranks.owns(k)) && !(cfg.reuse && csv.exists() && s.press.out_dir.join("summary.json").exists()) {
                say(&format!("moduli: running the DEM at {:.1} MPa into {}", s.pressure.eval(s.hold.0) / 1e6, s.press.out_dir.display()));
                if decomposed {
                    hot_press::run_on(s, ranks, &mut |m: &str| say(&format!("  {m}")))?;
                } else {
                    hot_press::run(s, &mut |m: &str| say(&format!("  {m}")))?;
                }
            }
        }
        Ok(())
    };
    sinterscale_core::ranks::meet(ranks, "the moduli study's DEM runs", share(), anyhow::Error::msg)?;
    if !ranks.is_root() {
        return Ok(None);
    }
    let mut per_run = Vec::new();
    let mut windowed = Vec::new();
    for s in &runs {
        let p = s.pressure.eval(s.hold.0);
        let csv = s.press.out_dir.join("sinter.csv");
        let samples = run_moduli(s, &csv, cfg.window_s, cfg.min_temperature_k)?;
        let ratios = window_ratios(s, &csv, cfg.min_temperature_k)?;
        let table = sorted_unique(table_samples(&samples));
        let mut t = Table::new([
            "time_s",
            "temperature_k",
            "relative_density",
            "sigma_z_pa",
            "sigma_r_pa",
            "sigma_sint_pa",
            "strain_rate_z_per_s",
            "eta_s_pa_s",
            "eta_v_pa_s",
            "stress_change",
            "neck_radius_over_r",
        ]);
        for x in &samples {
            t.push(vec![
                x.time_s,
                x.temperature_k,
                x.relative_density,
                x.sigma_z_pa,
                x.sigma_r_pa,
                x.sigma_sint_pa,
                x.strain_rate_z_per_s,
                x.eta_s_pa_s.unwrap_or(f64::NAN),
                x.eta_v_pa_s.unwrap_or(f64::NAN),
                x.stress_change,
                x.neck_radius_over_r,
            ]);
        }
        let csv_out = out.join(format!("moduli-{}MPa.csv", p / 1e6));
        t.write_csv(&csv_out)?;
        per_run.push(RunModuli { pressure_pa: p, table, csv: csv_out, window_ratios: ratios });
        windowed.push(samples);
    }
    let t_hold = setup.temperature.eval(setup.hold.0);
    let eref = eta_ref(setup, t_hold, r_mean);
    // Collapse across pressures.
    let tables: Vec<Vec<ModuliSample>> = per_run.iter().filter(|r| r.table.len() >= 2).map(|r| r.table.clone()).collect();
    let coll = if tables.len() >= 2 { collapse(&tables, 10).ok() } else { None };
    let neck_coll = collapse_on_neck(&windowed, 10);
    // The table from the chosen run.
    let fit_p = cfg.fit_pressure_pa.unwrap_or_else(|| per_run.iter().map(|r| r.pressure_pa).fold(0.0, f64::max));
    let fit_run =
        per_run.iter().min_by(|a, b| (a.pressure_pa - fit_p).abs().total_cmp(&(b.pressure_pa - fit_p).abs())).expect("at least one run");
    anyhow::ensure!(
        fit_run.table.len() >= 3,
        "the {:.1} MPa run gives {} usable moduli samples over its hold; a table needs 3 or more (lengthen the hold or shorten window_s)",
        fit_run.pressure_pa / 1e6,
        fit_run.table.len()
    );
    let prov = Provenance {
        source: SourceKind::Dem,
        description: format!(
            "DEM die sintering at {:.1} MPa, {} K hold (sinter config {}); eq. 14 over {} s windows",
            fit_run.pressure_pa / 1e6,
            t_hold,
            crate::pipeline::beside(&setup.press.config, out),
            cfg.window_s
        ),
        created_by: format!("sinter moduli {}", crate::code_version()),
        material: String::new(),
        particle_radius_m: Some(r_mean),
        activation_energy_kj_mol: Some(setup.law.params.material.gb_diffusion.q_kj_mol()),
        // relative to the table's directory: right after the stage's directory is renamed from
        // its `.partial` name, or the run moved (issue 20)
        runs: vec![crate::pipeline::beside(&fit_run.csv, out)],
        parameters: Default::default(),
    };
    let table = ModuliTable::from_samples(t_hold, prov, fit_run.table.clone())
        .map_err(|e| anyhow::anyhow!("fitting the moduli of the {:.1} MPa run: {e}", fit_run.pressure_pa / 1e6))?;
    let fit = table.fit;
    let table_path = out.join("moduli-table.csv");
    table.write(&table_path)?;
    // Plots, normalised by η_ref; Skorokhod's forms with η0 matched to the table's η_v at its
    // middle density, for the shape comparison.
    // Skorokhod's forms per unit η0 (continuum's closed forms)
    let unit = Skorokhod { eta0_pa_s: 1.0, k_pa: 0.0, scaling: TemperatureScaling::None };
    let mid = fit_run.table[fit_run.table.len() / 2];
    let eta0 = mid.eta_v_pa_s / unit.moduli(mid.relative_density, t_hold).eta_v_pa_s;
    let (rlo, rhi) =
        per_run.iter().flat_map(|r| r.table.iter().map(|s| s.relative_density)).fold((1.0f64, 0.0f64), |(a, b), r| (a.min(r), b.max(r)));
    let grid: Vec<f64> = (0..=40).map(|k| rlo + (rhi - rlo) * k as f64 / 40.0).collect();
    let mut figs = Vec::new();
    for (name, label, pick, sk) in [
        (
            "eta_v",
            "η_v / η_ref",
            (|s: &ModuliSample| s.eta_v_pa_s) as fn(&ModuliSample) -> f64,
            (|m: &sinterscale_continuum::Moduli| m.eta_v_pa_s) as fn(&sinterscale_continuum::Moduli) -> f64,
        ),
        ("eta_s", "η_s / η_ref", |s: &ModuliSample| s.eta_s_pa_s, |m: &sinterscale_continuum::Moduli| m.eta_s_pa_s),
    ] {
        let mut f = Figure::new(
            format!(
                "{} vs relative density (DEM, {t_hold} K)",
                if name == "eta_v" { "Bulk viscous modulus" } else { "Shear viscous modulus" }
            ),
            "relative density",
            label,
        )
        .log_y();
        for (k, r) in per_run.iter().enumerate() {
            f.add(
                Series::new(
                    format!("DEM {:.0} MPa", r.pressure_pa / 1e6),
                    r.table.iter().map(|s| (s.relative_density, pick(s) / eref)).collect(),
                    Style::Points,
                )
                .color(k),
            );
        }
        let fitted: Vec<(f64, f64)> =
            grid.iter().map(|&r| (r, if name == "eta_v" { fit.eta_v.eval(r) } else { fit.eta_s.eval(r) } / eref)).collect();
        f.add(Series::new("fitted table", fitted, Style::Line).color(5));
        f.add(
            Series::new(
                format!("Skorokhod, η0 = {eta0:.3e} Pa·s"),
                grid.iter().map(|&r| (r, eta0 * sk(&unit.moduli(r, t_hold)) / eref)).collect(),
                Style::Dashed,
            )
            .color(6),
        );
        let (png, _) = f.save(&out.join(name))?;
        figs.push(png);
    }
    let mut text = format!("moduli from {} DEM runs at {t_hold} K (η_ref = k_B T r³/(D_gb δ Ω) = {eref:.3e} Pa·s)\n", per_run.len());
    for r in &per_run {
        text.push_str(&format!(
            "  {:>5.1} MPa: {} samples, ρ {:.4}..{:.4}; in the windows KE/elastic ≤ {:.3}, unbalanced ≤ {:.4}{}\n",
            r.pressure_pa / 1e6,
            r.table.len(),
            r.table.first().map_or(f64::NAN, |s| s.relative_density),
            r.table.last().map_or(f64::NAN, |s| s.relative_density),
            r.window_ratios.0,
            r.window_ratios.1,
            if r.window_ratios.0 < 0.05 && r.window_ratios.1 < 0.01 { "" } else { " (not quasi-static: above 0.05 / 0.01)" }
        ));
    }
    match &coll {
        Some(c) => text.push_str(&format!(
            "  collapse over ρ {:.4}..{:.4}: η_v spread median {:.1} % (max {:.1} %), η_s median {:.1} % (max {:.1} %)\n",
            c.density_range.0,
            c.density_range.1,
            100.0 * c.eta_v_spread_median,
            100.0 * c.eta_v_spread_max,
            100.0 * c.eta_s_spread_median,
            100.0 * c.eta_s_spread_max
        )),
        None => text.push_str("  collapse: the runs' density ranges do not overlap; compare the plots\n"),
    }
    if let Some(c) = &neck_coll {
        text.push_str(&format!(
            "  collapse on neck radius a/r {:.4}..{:.4}: η_v spread median {:.1} % (max {:.1} %), η_s median {:.1} % (max {:.1} %); a/r at equal ρ spreads {:.1} %\n",
            c.neck_range.0,
            c.neck_range.1,
            100.0 * c.eta_v_spread_median,
            100.0 * c.eta_v_spread_max,
            100.0 * c.eta_s_spread_median,
            100.0 * c.eta_s_spread_max,
            100.0 * c.neck_at_equal_density_spread_median
        ));
    }
    text.push_str(&format!(
        "  table ({:.0} MPa run): η_s = {:.3e} ρ^{:.2}, η_v = {:.3e} ρ^{:.2}/(1−ρ)^{:.2}, σ_sint = {:.3e} ρ^{:.2} → {}\n",
        fit_run.pressure_pa / 1e6,
        fit.eta_s.a,
        fit.eta_s.b,
        fit.eta_v.a,
        fit.eta_v.b,
        fit.eta_v.e,
        fit.sigma_sint.a,
        fit.sigma_sint.b,
        table_path.display()
    ));
    let summary = ModuliStudy {
        text,
        hold_temperature_k: t_hold,
        eta_ref_pa_s: eref,
        runs: per_run
            .iter()
            .map(|r| StudyRun {
                pressure_pa: r.pressure_pa,
                samples: r.table.len(),
                csv: r.csv.clone(),
                out_dir: runs.iter().find(|s| (s.pressure.eval(s.hold.0) - r.pressure_pa).abs() < 1.0).map(|s| s.press.out_dir.clone()),
                max_kinetic_to_elastic_in_windows: r.window_ratios.0,
                max_unbalanced_in_windows: r.window_ratios.1,
            })
            .collect(),
        collapse: coll,
        collapse_on_neck: neck_coll,
        fit_pressure_pa: fit_run.pressure_pa,
        fit,
        skorokhod_eta0_pa_s: eta0,
        table: table_path,
        figures: figs,
    };
    write_json(&out.join("moduli.json"), &summary)?;
    Ok(Some(summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinterscale_core::arrhenius::Arrhenius;
    use sinterscale_dem::laws::SinterMaterial;

    /// The moduli source's name is what the case file and the summaries spell (serde's).
    #[test]
    fn table_source_names_are_the_case_files() {
        use crate::moduli_rve::TableSource;
        for s in [TableSource::Rve, TableSource::Die] {
            assert_eq!(serde_json::to_value(s).unwrap(), s.name());
        }
    }

    /// Every shipped study file loads, with its die config (and its `[rve]` section) checked as
    /// `sinter moduli` checks them before it runs.
    #[test]
    fn the_example_studies_load() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/moduli");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let path = e.unwrap().path();
            if path.extension().is_none_or(|x| x != "toml") {
                continue;
            }
            let cfg = load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let die = path.parent().unwrap().join(&cfg.sinter);
            match cfg.rve.clone() {
                Some(rve) => {
                    RveSetup::load(&die, rve, &path, std::env::temp_dir()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                }
                None => {
                    sinterscale_dem::process::hot_press::load(&die).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                }
            }
            n += 1;
        }
        assert!(n >= 5, "{n} study files");
    }

    /// The one temperature normalisation: the continuum's scaling factor η(T)/η(T_hold) is the
    /// ratio of the DEM's η_ref = k_B T r³/(D_gb δ Ω) at the two temperatures (D0, δ, Ω, r
    /// cancel), to round-off.
    #[test]
    fn temperature_scaling_is_the_eta_ref_ratio() {
        let p = SinterParams::new(SinterMaterial {
            gb_diffusion: Arrhenius::new(9e-5, 213e3),
            gb_width: 0.5e-9,
            atomic_volume: 1.2e-29,
            surface_energy: 2.0,
            dihedral_angle: 150f64.to_radians(),
        });
        let scaling = TemperatureScaling::Arrhenius { q_j_mol: 213e3, reference_temperature_k: 1673.0 };
        for t in [1523.0, 1600.0, 1673.0, 1700.0] {
            let ratio = p.eta_ref(t, 4e-6) / p.eta_ref(1673.0, 4e-6);
            assert!((scaling.factor(t) / ratio - 1.0).abs() < 1e-13, "{t}: {} vs {ratio}", scaling.factor(t));
        }
    }
}
