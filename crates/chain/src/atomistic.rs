//! Stage 1, `atomistic`: grain-boundary diffusion by MD (a short study by default; the potential
//! is found under SINTERSCALE_SHARED/potentials). Its output is the DEM's starting diffusivity
//! with its source: the boundary fit whose Q has the smallest relative error within
//! `max_q_relative_error`, else the card's MD values (the paper's Table 1 average); without the
//! potential, or with `study = "none"`, the card's values, marked so.

use crate::pipeline::Stage;
use crate::{Env, FigureRef};
use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_core::arrhenius::{self, Arrhenius, ArrheniusPoint, PAPER_TEMPERATURES_K};
use sinterscale_core::io::{atomic_write, Table};
use sinterscale_core::material::{DiffusionCard, MaterialCard, Quantity, SourceKind};
use sinterscale_core::units::Dimension;
use sinterscale_md::study::FitRow;
use std::path::{Path, PathBuf};

/// The grain-boundary diffusivity the DEM starts from, with its source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemStart {
    pub d0_m2_s: f64,
    pub q_kj_mol: f64,
    pub source: SourceKind,
    pub reference: String,
}

impl DemStart {
    pub fn law(&self) -> Arrhenius {
        Arrhenius::new(self.d0_m2_s, self.q_kj_mol * 1e3)
    }
}

/// A boundary's law from the card's Table 1 rows, evaluated and refitted here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CardFit {
    pub boundary: String,
    pub d0_m2_s: f64,
    pub q_kj_mol: f64,
    pub csv: String,
}

/// The stage's fits: of this MD study, or of the card's rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Fits {
    Md(Vec<FitRow>),
    Card(Vec<CardFit>),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AtomisticOut {
    pub text: String,
    /// Whether the MD study ran (false: the card's values).
    pub md_run: bool,
    pub source: SourceKind,
    pub dem_start: DemStart,
    pub fits: Fits,
    /// The study's material card (when MD ran), relative to the stage directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub card: Option<PathBuf>,
    /// The card written by the stage (when MD did not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material_card: Option<String>,
    pub figures: Vec<FigureRef>,
    /// The material constants the DEM takes from this MD study (issue 15, item 5): those of the
    /// study's card whose source is the MD (`md`) or derived from it; the rest stay the case
    /// card's. Empty when MD did not run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub md_constants: Vec<MdConstant>,
}

/// One material constant of the DEM taken from the MD study's card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MdConstant {
    /// The card's property name (`youngs_modulus`, `poisson_ratio`, `surface_energy`,
    /// `dihedral_angle`, `atomic_volume`, `lattice_constant`).
    pub name: String,
    pub quantity: Quantity,
}

/// The card properties the DEM reads that the MD study can give.
pub const MD_PROPERTIES: [&str; 6] =
    ["youngs_modulus", "poisson_ratio", "surface_energy", "dihedral_angle", "atomic_volume", "lattice_constant"];

/// The card's property of that name, and its dimension.
fn property<'a>(card: &'a mut MaterialCard, name: &str) -> Option<(&'a mut Quantity, Dimension)> {
    let p = &mut card.properties;
    Some(match name {
        "youngs_modulus" => (&mut p.youngs_modulus, Dimension::Pressure),
        "poisson_ratio" => (&mut p.poisson_ratio, Dimension::Dimensionless),
        "surface_energy" => (&mut p.surface_energy, Dimension::ArealEnergy),
        "dihedral_angle" => (&mut p.dihedral_angle, Dimension::Angle),
        "atomic_volume" => (&mut p.atomic_volume, Dimension::Volume),
        "lattice_constant" => (&mut p.lattice_constant, Dimension::Length),
        _ => return None,
    })
}

/// The constants of an MD study's card that came from the MD (source `md`, or `derived` with a
/// reference to the study), in [`MD_PROPERTIES`] order.
pub fn md_constants(md_card: &MaterialCard) -> Vec<MdConstant> {
    let mut c = md_card.clone();
    MD_PROPERTIES
        .iter()
        .filter_map(|&name| {
            let q = property(&mut c, name)?.0.clone();
            let from_md = q.source == SourceKind::Md || (q.source == SourceKind::Derived && q.reference.contains("sinterscale md"));
            from_md.then(|| MdConstant { name: name.to_string(), quantity: q })
        })
        .collect()
}

/// One line saying which of the DEM's constants come from the MD study and which from the card.
pub fn constants_line(md: &[MdConstant], md_run: bool) -> String {
    let from_md: Vec<&str> = md.iter().map(|c| c.name.as_str()).collect();
    let rest: Vec<&str> = MD_PROPERTIES.iter().copied().filter(|n| !from_md.contains(n)).collect();
    if !md_run {
        return format!("DEM material constants: all from the material card ({}), MD did not run", rest.join(", "));
    }
    format!(
        "DEM material constants from this MD study: {}; from the material card: {}",
        if from_md.is_empty() { "none".to_string() } else { from_md.join(", ") },
        if rest.is_empty() { "none".to_string() } else { rest.join(", ") }
    )
}

impl AtomisticOut {
    /// The material card the DEM starts with: `base` with its grain-boundary diffusivity set to
    /// this stage's choice (and its source), and the constants the MD study gave.
    pub fn dem_card(&self, base: &MaterialCard) -> MaterialCard {
        let s = &self.dem_start;
        let mut c = base.clone();
        for m in &self.md_constants {
            if let Some((q, dim)) = property(&mut c, &m.name) {
                // built anew: the SI value is not serialised, and a reused stage reads this back
                let x = &m.quantity;
                if dim.factor_to_si(&x.unit).is_some() {
                    *q = Quantity::new(x.value, &x.unit, dim, x.source, x.reference.clone());
                    q.uncertainty = x.uncertainty;
                }
            }
        }
        c.gb_diffusion = DiffusionCard {
            boundary: "dem start".into(),
            d0: Quantity::new(s.d0_m2_s, "m2/s", Dimension::Diffusivity, s.source, s.reference.clone()),
            q: Quantity::new(s.q_kj_mol, "kJ/mol", Dimension::MolarEnergy, s.source, s.reference.clone()),
        };
        c
    }
}

pub struct Atomistic;

impl Stage for Atomistic {
    const NAME: &'static str = "atomistic";
    type Env<'a> = Env<'a>;
    type Input<'a> = ();
    type Output = AtomisticOut;

    fn settings(env: &Env, _: &()) -> Result<Value> {
        let c = env.case;
        Ok(json!({"study": c.md_study, "card": c.card.to_toml(), "max_q_err": c.max_q_relative_error()}))
    }

    fn run(env: &Env, _: &(), dir: &Path) -> Result<AtomisticOut> {
        let c = env.case;
        let (card, max_q_err, say) = (&c.card, c.max_q_relative_error(), env.say);
        // the card's MD average: the DEM's start when MD gives none (no silent default: another
        // material's card must say its own)
        let average = || -> Result<Arrhenius> {
            card.md_gb_diffusion_average.as_ref().map(|a| a.law()).ok_or_else(|| {
                anyhow::anyhow!(
                    "material card {}: no [md_gb_diffusion_average], the DEM's starting D0b and Q when the MD study gives none; \
                     add it to the card, or give an [atomistic] study whose boundary fit has a Q error within max_q_relative_error",
                    card.name
                )
            })
        };
        let table1 = |note: String, reference: &str| -> Result<AtomisticOut> {
            let avg = average()?;
            let mut v = from_card(card, &PAPER_TEMPERATURES_K, dir)?;
            v.text = format!("{note}\n{}", v.text);
            v.dem_start =
                DemStart { d0_m2_s: avg.d0_m2_s, q_kj_mol: avg.q_kj_mol(), source: SourceKind::Paper, reference: reference.into() };
            Ok(v)
        };
        const CARD_AVERAGE: &str = "material card md_gb_diffusion_average (Table 1 of Rojek et al.)";
        let Some(text) = c.md_study.as_deref() else {
            return table1(
                "atomistic: MD switched off (atomistic.study = \"none\"): using the material card's MD values (Table 1 average)".into(),
                CARD_AVERAGE,
            );
        };
        let study_file = dir.join("study.toml");
        atomic_write(&study_file, text.as_bytes())?;
        let mut cfg = sinterscale_md::study::load(&study_file)?;
        cfg.output = PathBuf::from("md");
        let pot = if cfg.potential.is_absolute() {
            cfg.potential.clone()
        } else {
            sinterscale_core::config::shared_dir().join("potentials").join(&cfg.potential)
        };
        let local = dir.join(&cfg.potential);
        if !pot.exists() && !local.exists() {
            let line = format!(
                "atomistic: potential {} not found (set SINTERSCALE_SHARED); using the material card's MD values (Table 1 average)",
                pot.display()
            );
            say(&line);
            return table1(line, CARD_AVERAGE);
        }
        // on the chain's threads (--threads), its runs spread over them
        let summary = env.pool.install(|| sinterscale_md::study::run_study(&cfg, &study_file, &mut |m: &str| say(&format!("  {m}"))))?;
        // The boundaries' fits of the series the study hands on (all atoms of the slab, or δ·D_gb
        // from all atoms over δ: `analysis.window_reference`), not the per-species ones.
        let region = cfg.analysis.dem_region();
        let gb: Vec<_> = summary.fits.iter().filter(|f| f.system.starts_with('[') && f.species == "all" && f.region == region).collect();
        // Fit for the DEM: Q known to max_q_err (its error scaled by the fit's Birge ratio), at
        // least three temperatures (a two-point fit has no degrees of freedom left for its error),
        // and every run in the diffusive regime (else its D values are upper bounds).
        let usable = |f: &&&sinterscale_md::study::FitRow| {
            f.q_se_kj_mol.is_finite()
                && f.q_kj_mol > 0.0
                && f.q_se_kj_mol / f.q_kj_mol <= max_q_err
                && f.temperatures >= 3
                && f.all_diffusive
        };
        let best = gb.iter().filter(usable).min_by(|a, b| (a.q_se_kj_mol / a.q_kj_mol).total_cmp(&(b.q_se_kj_mol / b.q_kj_mol)));
        let mut lines = format!(
            "atomistic: MD diffusion study ({} runs, {} reused), a0 = {:.5} Å\n",
            summary.runs.len(),
            summary.reused_runs,
            summary.a0_a
        );
        for f in &summary.fits {
            lines.push_str(&format!(
                "  {} ({} temperatures, {})\n",
                f.law_text(),
                f.temperatures,
                if f.all_diffusive { "every run diffusive" } else { "not every run in the diffusive regime: upper bounds" }
            ));
        }
        for n in &summary.fit_notes {
            lines.push_str(&format!("  note: {n}\n"));
        }
        let dem_start = match best {
            Some(f) => {
                lines.push_str(&format!("  the DEM starts from this MD fit: {} {} {}\n", f.system, f.species, f.region));
                DemStart {
                    d0_m2_s: f.d0_m2_s,
                    q_kj_mol: f.q_kj_mol,
                    source: SourceKind::Md,
                    reference: format!("MD study of this run: {} {} {}", f.system, f.species, f.region),
                }
            }
            None => {
                let avg = average()?;
                let why = if c.quick && c.config.atomistic.study.is_none() {
                    " (the quick profile's study, two temperatures of 6 ps, cannot give one; the default profile's does)"
                } else {
                    ""
                };
                lines.push_str(&format!(
                    "  no grain-boundary fit has a Q error within {:.0} % from three or more temperatures in the diffusive regime{why}: the DEM starts from the card's MD values (Table 1 average, D0 = {:.3e} m²/s, Q = {:.0} kJ/mol)\n",
                    100.0 * max_q_err,
                    avg.d0_m2_s,
                    avg.q_kj_mol()
                ));
                DemStart {
                    d0_m2_s: avg.d0_m2_s,
                    q_kj_mol: avg.q_kj_mol(),
                    source: SourceKind::Paper,
                    reference: "material card md_gb_diffusion_average (Table 1); the MD fit was too uncertain".into(),
                }
            }
        };
        let plot = summary.plot.as_ref().map(|p| p[0].strip_prefix(dir).unwrap_or(&p[0]).display().to_string());
        let md_constants = md_constants(&MaterialCard::from_file(&summary.card)?);
        let line = constants_line(&md_constants, true);
        say(&format!("  {line}"));
        let lines = format!("{lines}{line}\n");
        Ok(AtomisticOut {
            md_constants,
            text: lines,
            md_run: true,
            source: dem_start.source,
            dem_start,
            fits: Fits::Md(summary.fits.clone()),
            card: Some(summary.card.strip_prefix(dir).unwrap_or(&summary.card).to_path_buf()),
            material_card: None,
            figures: plot
                .map(|p| vec![FigureRef::new("Arrhenius plot of grain-boundary diffusion (this MD study), with the paper's Table 1", &p)])
                .unwrap_or_default(),
        })
    }
}

/// The stage from the card's per-boundary MD laws (the paper's Table 1): each law evaluated at
/// `temps`, written, refitted and plotted; the card written as it is.
fn from_card(card: &MaterialCard, temps: &[f64], dir: &Path) -> Result<AtomisticOut> {
    let mut text = String::from("atomistic: grain-boundary diffusivity from the material card's MD values (Table 1 of Rojek et al.)\n");
    let mut fits = Vec::new();
    let mut data = Vec::new();
    for row in &card.md_gb_diffusion {
        let law = row.law();
        let pts: Vec<ArrheniusPoint> = temps.iter().map(|&t| ArrheniusPoint { t_k: t, d_m2_s: law.eval(t), d_err_m2_s: None }).collect();
        let slug = row.boundary.trim_matches(['[', ']']).to_string();
        let mut table = Table::new(["temperature_k", "d_m2_per_s"]);
        for p in &pts {
            table.push(vec![p.t_k, p.d_m2_s]);
        }
        table.write_csv(&dir.join(format!("gb-{slug}.csv")))?;
        let fit = arrhenius::fit(&pts)?;
        text.push_str(&format!("  {:<10} D0 = {:.4e} m²/s, Q = {:.2} kJ/mol\n", row.boundary, fit.law.d0_m2_s, fit.law.q_kj_mol()));
        fits.push(CardFit {
            boundary: row.boundary.clone(),
            d0_m2_s: fit.law.d0_m2_s,
            q_kj_mol: fit.law.q_kj_mol(),
            csv: format!("gb-{slug}.csv"),
        });
        data.push((row.boundary.clone(), pts));
    }
    let (tmin, tmax) = temps.iter().fold((f64::INFINITY, 0f64), |(a, b), &t| (a.min(t), b.max(t)));
    let fig = arrhenius::figure("Grain-boundary diffusion in B2 NiAl", &data, &[], true, (tmin - 25.0, tmax + 25.0));
    fig.save(&dir.join("arrhenius"))?;
    card.write(&dir.join("material.toml"))?;
    text.push_str(&format!("{}\n", constants_line(&[], false)));
    Ok(AtomisticOut {
        md_constants: Vec::new(),
        text,
        md_run: false,
        source: SourceKind::Paper,
        // set by the caller
        dem_start: DemStart { d0_m2_s: f64::NAN, q_kj_mol: f64::NAN, source: SourceKind::Paper, reference: String::new() },
        fits: Fits::Card(fits),
        card: None,
        material_card: Some("material.toml".into()),
        figures: vec![FigureRef::new("Arrhenius plot of grain-boundary diffusion, with the paper's Table 1", "arrhenius.png")],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The card the DEM starts with carries the stage's D0b and Q exactly, with their source.
    #[test]
    fn the_dem_card_carries_the_start_law() {
        let base = MaterialCard::builtin("NiAl").unwrap();
        let start = DemStart { d0_m2_s: 3.7e-6, q_kj_mol: 187.25, source: SourceKind::Md, reference: "this study".into() };
        let out = AtomisticOut {
            text: String::new(),
            md_run: true,
            source: SourceKind::Md,
            dem_start: start.clone(),
            fits: Fits::Card(vec![]),
            card: None,
            material_card: None,
            figures: vec![],
            md_constants: vec![],
        };
        let card = out.dem_card(&base);
        assert_eq!(card.gb_diffusion.law(), start.law());
        assert_eq!(card.gb_diffusion.d0.source, SourceKind::Md);
        assert_eq!(card.properties, base.properties);
        // the output reads back from its JSON (a reused stage)
        let back: AtomisticOut = serde_json::from_value(serde_json::to_value(&out).unwrap()).unwrap();
        assert_eq!(back.dem_start, start);
    }

    /// An MD study's card with E, ν, γ_s and Ψ from its static properties (source md, and Ψ
    /// derived from the study) hands exactly those to the DEM's card, with their sources; the
    /// literature values it did not compute stay the base card's, and the line says which.
    #[test]
    fn the_dem_card_takes_the_constants_the_md_gave() {
        let base = MaterialCard::builtin("NiAl").unwrap();
        let mut md = base.clone();
        let q = |v: f64, unit: &str, dim: Dimension, src: SourceKind| {
            Quantity::new(v, unit, dim, src, "sinterscale md diffusion study.toml (test)".to_string())
        };
        md.properties.youngs_modulus = q(175.5, "GPa", Dimension::Pressure, SourceKind::Md);
        md.properties.poisson_ratio = q(0.3, "1", Dimension::Dimensionless, SourceKind::Md);
        md.properties.dihedral_angle = q(131.0, "deg", Dimension::Angle, SourceKind::Derived);
        // a derived value that is not the study's (the built-in Ω = a³/2) is not taken as MD
        md.properties.atomic_volume.reference = "Ω = a³/2 with the 0 K lattice constant".into();
        let got = md_constants(&md);
        let names: Vec<&str> = got.iter().map(|c| c.name.as_str()).collect();
        // the built-in card's lattice constant is an MD value (LAMMPS relaxation) too
        assert_eq!(names, ["youngs_modulus", "poisson_ratio", "dihedral_angle", "lattice_constant"]);
        let start = DemStart { d0_m2_s: 3.7e-6, q_kj_mol: 187.25, source: SourceKind::Md, reference: "this study".into() };
        let out = AtomisticOut {
            text: String::new(),
            md_run: true,
            source: SourceKind::Md,
            dem_start: start,
            fits: Fits::Card(vec![]),
            card: None,
            material_card: None,
            figures: vec![],
            md_constants: got.clone(),
        };
        let card = out.dem_card(&base);
        assert_eq!(card.properties.youngs_modulus.si, 175.5e9);
        assert_eq!(card.properties.poisson_ratio.si, 0.3);
        assert!((card.properties.dihedral_angle.si - 131f64.to_radians()).abs() < 1e-12);
        assert_eq!(card.properties.dihedral_angle.source, SourceKind::Derived);
        assert_eq!(card.properties.surface_energy, base.properties.surface_energy);
        assert_eq!(card.properties.atomic_volume, base.properties.atomic_volume);
        let line = constants_line(&got, true);
        assert!(
            line.contains("from this MD study: youngs_modulus, poisson_ratio, dihedral_angle")
                && line.contains("from the material card: surface_energy, atomic_volume"),
            "{line}"
        );
        // a reused stage reads its output back from JSON, without the SI values: its DEM card
        // is the same
        let back: AtomisticOut = serde_json::from_value(serde_json::to_value(&out).unwrap()).unwrap();
        assert_eq!(back.dem_card(&base).properties, card.properties);
    }

    /// Without MD, the DEM starts from the card's MD average; a card without one is an error
    /// naming the card, not the NiAl paper's values in disguise.
    #[test]
    fn the_start_without_md_is_the_cards_own() {
        let d = tempfile::tempdir().unwrap();
        let case_file = d.path().join("case.toml");
        std::fs::write(&case_file, "[atomistic]\nstudy = \"none\"\n").unwrap();
        let case = crate::case::Case::load(Some(&case_file), true, None).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let env = Env { case: &case, pool: &pool, say: &|_| {} };
        let out = Atomistic::run(&env, &(), d.path()).unwrap();
        let avg = case.card.md_gb_diffusion_average.as_ref().unwrap().law();
        assert!(!out.md_run && out.dem_start.law() == Arrhenius::new(avg.d0_m2_s, avg.q_kj_mol() * 1e3));
        assert_eq!(out.dem_start.source, SourceKind::Paper);
        let mut bare = case.clone();
        bare.card.md_gb_diffusion_average = None;
        bare.card.name = "Bare".into();
        let env = Env { case: &bare, pool: &pool, say: &|_| {} };
        let e = Atomistic::run(&env, &(), d.path()).unwrap_err().to_string();
        assert!(e.contains("material card Bare") && e.contains("md_gb_diffusion_average"), "{e}");
    }
}
