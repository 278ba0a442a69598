//! The study's results: D per T (`d_per_t.csv`), Arrhenius fits per system, species and region,
//! the Arrhenius plot against the paper's Table 1, the updated material card and `summary.json`.

use super::config::StudyConfig;
use super::results::{GbInfo, RunResult};
use crate::MdError;
use serde::{Deserialize, Serialize};
use sinterscale_core::arrhenius::{self, ArrheniusPoint};
use sinterscale_core::io::{write_json, Cell, RecordTable};
use sinterscale_core::material::{DiffusionCard, MaterialCard, Quantity, SourceKind};
use sinterscale_core::units::Dimension;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FitRow {
    pub system: String,
    pub species: String,
    pub region: String,
    pub d0_m2_s: f64,
    pub d0_se_m2_s: f64,
    pub q_kj_mol: f64,
    /// Q's standard error, scaled by the fit's Birge ratio √max(1, χ²_red) (the D0 error too):
    /// the block errors of one run understate the run-to-run scatter of a boundary's D, and
    /// points that scatter about the line more than their errors say widen the fit's errors.
    pub q_se_kj_mol: f64,
    /// Q's standard error from the block errors alone (before the scale).
    pub q_se_block_kj_mol: f64,
    /// χ² / (points − 2) of the weighted fit (0 without degrees of freedom).
    pub reduced_chi2: f64,
    pub points: usize,
    /// Distinct temperatures in the fit (a two-point fit has no degrees of freedom).
    pub temperatures: usize,
    /// Every run of the fit reached the diffusive regime over its window (else D is an upper
    /// bound at some temperature, and the fit is not fit for the DEM).
    pub all_diffusive: bool,
    pub table1_d0_m2_s: Option<f64>,
    pub table1_q_kj_mol: Option<f64>,
}

impl FitRow {
    /// `SYSTEM SPECIES REGION: D0 = … ± … m²/s, Q = … ± … kJ/mol`, as the study and the chain print it.
    pub fn law_text(&self) -> String {
        format!(
            "{} {} {}: D0 = {:.3e} ± {:.1e} m²/s, Q = {:.1} ± {:.1} kJ/mol",
            self.system, self.species, self.region, self.d0_m2_s, self.d0_se_m2_s, self.q_kj_mol, self.q_se_kj_mol
        )
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct StudySummary {
    pub config: PathBuf,
    pub output: PathBuf,
    pub a0_a: f64,
    pub e_coh_ev: f64,
    pub structures: Vec<GbInfo>,
    pub runs: Vec<RunResult>,
    pub fits: Vec<FitRow>,
    pub fit_notes: Vec<String>,
    pub card: PathBuf,
    pub plot: Option<[PathBuf; 2]>,
    pub reused_runs: usize,
    pub elastic: Option<crate::elastic::Elastic>,
    pub surfaces: Vec<crate::elastic::Surface>,
    /// Ψ from 2 γ_s cos(Ψ/2) = γ_gb with the mean γ_s and the mean γ_gb, degrees.
    pub dihedral_angle_deg: Option<f64>,
    /// Bulk: (T [K], a [Å], Ω = a³/2 [Å³]) from the NPT mean box.
    pub lattice_vs_t: Vec<[f64; 3]>,
    /// Tangent α = (1/a) da/dT over the bulk temperatures (1/K), when ≥ 2 temperatures.
    pub alpha_per_k: Option<f64>,
}

/// `diffusive`, `not_reached` (an upper bound) or `unknown` (a run analysed before windows
/// were assessed).
fn regime_word(r: &RunResult) -> &'static str {
    match r.window.as_ref().map(|w| w.regime) {
        Some(crate::msd::Regime::Diffusive) => "diffusive",
        Some(crate::msd::Regime::NotReached) => "not_reached",
        None => "unknown",
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) fn finish(
    cfg: &StudyConfig,
    file: &Path,
    out: &Path,
    a0: f64,
    e_coh: f64,
    structures: Vec<GbInfo>,
    runs: Vec<RunResult>,
    reused: usize,
    statics: Option<(crate::elastic::Elastic, Vec<crate::elastic::Surface>)>,
    progress: &mut dyn FnMut(&str),
) -> Result<StudySummary, MdError> {
    // D per T.
    let mut csv = RecordTable::new([
        "system",
        "temperature_k",
        "species",
        "region",
        "d",
        "d_inst_m2_per_s",
        "d_inst_se_m2_per_s",
        "d_avg_m2_per_s",
        "d_avg_se_m2_per_s",
        "plateau_a2",
        "delta_d_m3_per_s",
        "d_vac_corrected_m2_per_s",
        "d_inst_ci95_lo_m2_per_s",
        "d_inst_ci95_hi_m2_per_s",
        "window_start_ps",
        "window_end_ps",
        "regime",
        "delta_d_all_atoms_m3_per_s",
    ]);
    for r in &runs {
        for s in &r.series {
            csv.push(vec![
                Cell::Name(r.system.clone()),
                Cell::Num(r.t_k),
                Cell::Word(s.species.clone()),
                Cell::Word(s.region.clone()),
                Cell::Int(s.dimensionality as i64),
                Cell::Sci(s.d_inst_m2_s.value),
                Cell::Sci(s.d_inst_m2_s.std_error),
                Cell::Sci(s.d_avg_m2_s.value),
                Cell::Sci(s.d_avg_m2_s.std_error),
                Cell::Sci(s.plateau_a2),
                Cell::sci_opt(s.delta_d_m3_s),
                Cell::sci_opt(s.d_vacancy_corrected_m2_s),
                Cell::sci_opt(s.ci95_m2_s.map(|c| c[0])),
                Cell::sci_opt(s.ci95_m2_s.map(|c| c[1])),
                Cell::Num(r.window_ps[0]),
                Cell::Num(r.window_ps[1]),
                Cell::Word(regime_word(r).into()),
                Cell::sci_opt(if s.species == "all" && s.region == "gb" { r.delta_d_all_atoms_m3_s.map(|e| e.value) } else { None }),
            ]);
        }
    }
    csv.write_csv(&out.join("d_per_t.csv"))?;
    let mut notes = Vec::new();
    for r in runs.iter().filter(|r| regime_word(r) == "not_reached") {
        notes.push(format!(
            "{} {} K: the MSD is not linear over the window [{:.4}, {:.4}] ps: its D values are upper bounds (run longer, or hotter)",
            r.system, r.t_k, r.window_ps[0], r.window_ps[1]
        ));
    }
    // Arrhenius fits per system, species and region (D_inst with its block SE as weight).
    let mut fits = Vec::new();
    let mut plot_data = Vec::new();
    let mut laws = Vec::new();
    for name in &cfg.systems {
        let keys: Vec<(String, String)> = runs
            .iter()
            .filter(|r| &r.system == name)
            .flat_map(|r| r.series.iter().map(|s| (s.species.clone(), s.region.clone())))
            .fold(Vec::new(), |mut v, k| {
                if !v.contains(&k) {
                    v.push(k);
                }
                v
            });
        for (sp, reg) in keys {
            let pts: Vec<ArrheniusPoint> = runs
                .iter()
                .filter(|r| &r.system == name)
                .filter_map(|r| r.series.iter().find(|s| s.species == sp && s.region == reg).map(|s| (r.t_k, s)))
                .filter(|(_, s)| s.d_inst_m2_s.value > 0.0)
                .map(|(t, s)| {
                    let e = s.d_inst_m2_s.std_error;
                    ArrheniusPoint { t_k: t, d_m2_s: s.d_inst_m2_s.value, d_err_m2_s: (e.is_finite() && e > 0.0).then_some(e) }
                })
                .collect();
            let dem_region = cfg.analysis.dem_region();
            if sp == "all" && (reg == dem_region || reg == "bulk") {
                let label = match reg.as_str() {
                    "bulk" => "bulk, volume D (this study)".to_string(),
                    "gb_delta" => format!("{name} D_gb = δ·D_gb(all atoms)/δ (this study)"),
                    _ => format!("{name} D_gb (this study)"),
                };
                plot_data.push((label, pts.clone()));
            }
            let temps = pts.iter().map(|p| p.t_k).fold(Vec::<f64>::new(), |mut v, t| {
                if !v.contains(&t) {
                    v.push(t);
                }
                v
            });
            if temps.len() < 2 {
                notes.push(format!("{name} {sp} {reg}: {} temperature(s) with D > 0; no Arrhenius fit", temps.len()));
                continue;
            }
            match arrhenius::fit(&pts) {
                Ok(f) => {
                    let t1 = arrhenius::TABLE1.iter().find(|r| r.boundary == name.trim());
                    if sp == "all" && (reg == dem_region || reg == "bulk") {
                        laws.push((format!("{name} {reg} fit: D0={:.3e}, Q={:.0} kJ/mol", f.law.d0_m2_s, f.law.q_kj_mol()), f.law));
                    }
                    fits.push(FitRow {
                        system: name.clone(),
                        species: sp,
                        region: reg,
                        d0_m2_s: f.law.d0_m2_s,
                        d0_se_m2_s: f.d0_se_m2_s * f.birge_ratio(),
                        q_kj_mol: f.law.q_kj_mol(),
                        q_se_kj_mol: f.q_se_j_mol * f.birge_ratio() / 1e3,
                        q_se_block_kj_mol: f.q_se_j_mol / 1e3,
                        reduced_chi2: f.reduced_chi2,
                        points: f.points,
                        temperatures: temps.len(),
                        all_diffusive: runs
                            .iter()
                            .filter(|r| &r.system == name)
                            .all(|r| r.window.as_ref().is_some_and(|w| w.regime == crate::msd::Regime::Diffusive)),
                        table1_d0_m2_s: t1.map(|r| r.law.d0_m2_s),
                        table1_q_kj_mol: t1.map(|r| r.law.q_kj_mol()),
                    });
                }
                Err(e) => notes.push(format!("{name} {sp} {reg}: no Arrhenius fit: {e}")),
            }
        }
    }
    let tmin = cfg.temperatures_k.iter().copied().fold(f64::INFINITY, f64::min).min(1573.0);
    let tmax = cfg.temperatures_k.iter().copied().fold(0.0, f64::max).max(1673.0);
    let fig =
        arrhenius::figure("Diffusion in B2 NiAl (EAM2009), this study vs Rojek et al. Table 1", &plot_data, &laws, true, (tmin, tmax));
    let plot = match fig.save(&out.join("arrhenius")) {
        Ok((png, svg)) => Some([png, svg]),
        Err(e) => {
            notes.push(format!("Arrhenius plot not written: {e}"));
            None
        }
    };
    // The material card.
    let base = file.parent().unwrap_or(Path::new("."));
    let mut card = match MaterialCard::builtin(&cfg.card.base) {
        Some(c) => c,
        None => MaterialCard::from_file(&base.join(&cfg.card.base))?,
    };
    let run_ref = |what: &str| format!("sinterscale md diffusion {} ({what})", file.display());
    let mut gb_fits = Vec::new();
    for f in fits.iter().filter(|f| f.species == "all" && f.region == cfg.analysis.dem_region()) {
        if !(f.q_kj_mol > 0.0 && f.d0_m2_s > 0.0 && f.d0_m2_s.is_finite()) {
            notes.push(format!(
                "{}: fit D0 = {:.3e} m²/s, Q = {:.1} kJ/mol is not physical (noise larger than the temperature effect); not written to the card",
                f.system, f.d0_m2_s, f.q_kj_mol
            ));
            continue;
        }
        let runs_t: Vec<String> = runs.iter().filter(|r| r.system == f.system).map(|r| format!("{:.0}", r.t_k)).collect();
        let estimator = match cfg.analysis.window_reference {
            super::config::WindowReference::Slab => format!("D_inst of the δ = {} nm slab, all atoms", cfg.analysis.slab_width_nm),
            super::config::WindowReference::AllAtoms => {
                format!("δ·D_gb from all atoms over the boundary area ÷ δ = {} nm, linear-growth window", cfg.analysis.slab_width_nm)
            }
        };
        let what =
            format!("{}, {estimator}, drift {:?}, {} K, {} ps each", f.system, cfg.analysis.drift, runs_t.join("/"), cfg.md.production_ps);
        let row = DiffusionCard {
            boundary: f.system.clone(),
            d0: Quantity::new(f.d0_m2_s, "m2/s", Dimension::Diffusivity, SourceKind::Md, run_ref(&what)).with_uncertainty(f.d0_se_m2_s),
            q: Quantity::new(f.q_kj_mol, "kJ/mol", Dimension::MolarEnergy, SourceKind::Md, run_ref(&what)).with_uncertainty(f.q_se_kj_mol),
        };
        card.md_gb_diffusion.push(row);
        gb_fits.push(f);
    }
    if !structures.is_empty() {
        let mean = structures.iter().map(|s| s.gamma_gb_j_m2).sum::<f64>() / structures.len() as f64;
        let list: Vec<String> = structures.iter().map(|s| format!("{} {:.3}", s.boundary, s.gamma_gb_j_m2)).collect();
        card.properties.gb_energy = Some(Quantity::new(
            mean,
            "J/m2",
            Dimension::ArealEnergy,
            SourceKind::Md,
            run_ref(&format!("0 K γ_gb after the translation scan, mean of {}", list.join(", "))),
        ));
    }
    card.properties.lattice_constant =
        Quantity::new(a0, "Å", Dimension::Length, SourceKind::Md, run_ref("B2 relaxed to zero pressure at 0 K"));
    card.properties.atomic_volume =
        Quantity::new(crate::properties::atomic_volume_b2(a0), "Å3", Dimension::Volume, SourceKind::Derived, run_ref("Ω = a³/2 at 0 K"));
    let mut dihedral = None;
    if let Some((el, su)) = &statics {
        let what = format!(
            "C11, C12, C44 = {:.2}, {:.2}, {:.2} GPa at 0 K by ±1e-4 strains, Voigt–Reuss–Hill",
            el.c11_gpa, el.c12_gpa, el.c44_gpa
        );
        card.properties.youngs_modulus = Quantity::new(el.youngs_gpa, "GPa", Dimension::Pressure, SourceKind::Md, run_ref(&what));
        card.properties.poisson_ratio = Quantity::new(el.poisson, "1", Dimension::Dimensionless, SourceKind::Md, run_ref(&what));
        let gs = su.iter().map(|x| x.gamma_j_m2).sum::<f64>() / su.len() as f64;
        let list = su.iter().map(|x| format!("{} {:.3}", x.plane, x.gamma_j_m2)).collect::<Vec<_>>().join(", ");
        card.properties.surface_energy =
            Quantity::new(gs, "J/m2", Dimension::ArealEnergy, SourceKind::Md, run_ref(&format!("0 K relaxed slabs, mean of {list} J/m²")));
        if !structures.is_empty() {
            let gg = structures.iter().map(|s| s.gamma_gb_j_m2).sum::<f64>() / structures.len() as f64;
            match crate::properties::dihedral_angle(gs, gg) {
                Ok(psi) => {
                    dihedral = Some(psi.to_degrees());
                    card.properties.dihedral_angle = Quantity::new(
                        psi.to_degrees(),
                        "deg",
                        Dimension::Angle,
                        SourceKind::Derived,
                        run_ref(&format!("Young: 2 γ_s cos(Ψ/2) = γ_gb with γ_s = {gs:.3}, γ_gb = {gg:.3} J/m² (0 K)")),
                    );
                }
                Err(e) => notes.push(e),
            }
        }
    }
    if cfg.card.use_for_dem && !gb_fits.is_empty() {
        let k = gb_fits.len() as f64;
        let d0 = gb_fits.iter().map(|f| f.d0_m2_s).sum::<f64>() / k;
        let q = gb_fits.iter().map(|f| f.q_kj_mol).sum::<f64>() / k;
        let what = format!("mean of the boundary fits of {}", gb_fits.iter().map(|f| f.system.as_str()).collect::<Vec<_>>().join(", "));
        card.gb_diffusion = DiffusionCard {
            boundary: "md".into(),
            d0: Quantity::new(d0, "m2/s", Dimension::Diffusivity, SourceKind::Md, run_ref(&what)),
            q: Quantity::new(q, "kJ/mol", Dimension::MolarEnergy, SourceKind::Md, run_ref(&what)),
        };
        card.properties.gb_width =
            Quantity::new(cfg.analysis.slab_width_nm, "nm", Dimension::Length, SourceKind::Md, run_ref("the MSD slab width δ"));
    }
    let lattice_vs_t: Vec<[f64; 3]> = runs
        .iter()
        .filter(|r| r.system.trim().eq_ignore_ascii_case("bulk"))
        .filter_map(|r| r.npt_mean_box_a.map(|b| (r.t_k, b)))
        .map(|(t, b)| {
            let a = (b[0] / cfg.bulk.cells[0] as f64 * b[1] / cfg.bulk.cells[1] as f64 * b[2] / cfg.bulk.cells[2] as f64).cbrt();
            [t, a, crate::properties::atomic_volume_b2(a)]
        })
        .collect();
    let alpha = if lattice_vs_t.len() >= 2 {
        let (ts, as_): (Vec<f64>, Vec<f64>) = lattice_vs_t.iter().map(|r| (r[0], r[1])).unzip();
        let tm = ts.iter().sum::<f64>() / ts.len() as f64;
        crate::properties::thermal_expansion(&ts, &as_, tm).ok().map(|x| x.0)
    } else {
        None
    };
    // Ω at the highest temperature of the study's bulk NPT runs (the sintering temperature where
    // the study includes it: 1673 K for the paper's): the DEM's D_eff = D δ Ω/(k_B T) wants Ω there,
    // not at 0 K (issue 15, item 5)
    if let Some(hot) = lattice_vs_t.iter().max_by(|a, b| a[0].total_cmp(&b[0])) {
        card.properties.atomic_volume = Quantity::new(
            hot[2],
            "Å3",
            Dimension::Volume,
            SourceKind::Md,
            run_ref(&format!(
                "Ω = a³/2 with a = {:.5} Å from the bulk NPT mean box at {:.0} K, the study's highest temperature",
                hot[1], hot[0]
            )),
        );
    }
    let card_path = out.join(format!("{}-md.toml", card.name));
    card.write(&card_path)?;
    MaterialCard::from_file(&card_path)?;
    for f in &fits {
        progress(&format!(
            "fit {} ({} points, χ²/dof = {:.2}{})",
            f.law_text(),
            f.points,
            f.reduced_chi2,
            if f.q_se_kj_mol > f.q_se_block_kj_mol {
                format!(", errors scaled from ± {:.1} by √(χ²/dof)", f.q_se_block_kj_mol)
            } else {
                String::new()
            }
        ));
    }
    for r in &lattice_vs_t {
        progress(&format!("bulk NPT {} K: a = {:.5} Å, Ω = {:.4} Å³", r[0], r[1], r[2]));
    }
    if let Some(al) = alpha {
        progress(&format!("bulk: α = {:.2e} 1/K (tangent over the study's temperatures; not written to the card)", al));
    }
    let summary = StudySummary {
        config: file.to_path_buf(),
        output: out.to_path_buf(),
        a0_a: a0,
        e_coh_ev: e_coh,
        structures,
        runs,
        fits,
        fit_notes: notes,
        card: card_path,
        plot,
        reused_runs: reused,
        elastic: statics.as_ref().map(|s| s.0.clone()),
        surfaces: statics.map(|s| s.1).unwrap_or_default(),
        dihedral_angle_deg: dihedral,
        lattice_vs_t,
        alpha_per_k: alpha,
    };
    write_json(&out.join("summary.json"), &summary)?;
    Ok(summary)
}
