//! Stage 4, `calibration`: D0b fitted to a measured densification curve with the DEM in the loop
//! (`sinterscale_dem::process::calibrate`): the densification from the first measured point is
//! fitted on the case's specimen (cold-pressed once, the cycle repeated per trial D0b), then
//! `[calibration] specimens` − 1 more packings (seeds + 1000 k) run at the optimum, and the
//! estimate and its 95 % interval hold the specimen-to-specimen spread. The curve is the case's
//! (`--measured`, `[calibration] measured`) or a synthetic one: this DEM with the paper's fitted
//! pair (D0b = 9e-5 m²/s, Q = 213 kJ/mol) on another packing (seed + 1), each density ×
//! (1 + N(0, 0.005)) with the case seed, labelled as synthetic. The DEM's Q (the atomistic
//! stage's, or the card's) is kept in the fit, so the fitted D0b pairs with it; what a curve at
//! one hold temperature fixes whatever the pairing is D_gb(T_hold), reported with its interval.
//! The output is the calibrated material card, `material-calibrated.toml`: D0b fitted, Q the
//! one the fit was made with.

use crate::pipeline::Stage;
use crate::{Env, FigureRef};
use anyhow::Result;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_core::arrhenius::{Arrhenius, PAPER_CALIBRATED};
use sinterscale_core::densification::Curve;
use sinterscale_core::io::atomic_write;
use sinterscale_core::material::{MaterialCard, Quantity, SourceKind};
use sinterscale_core::plot::{Figure, Series, Style};
use sinterscale_core::ranks::Single;
use sinterscale_core::units::Dimension;
use sinterscale_dem::process::calibrate::{calibrate_d0b, Specimen, SpecimenSpread};
use sinterscale_dem::process::hot_press;
use std::path::{Path, PathBuf};

/// Relative noise of the synthetic curve's densities.
pub const SYNTHETIC_NOISE: f64 = 0.005;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CalibrationOut {
    pub text: String,
    pub d0b_m2_s: f64,
    pub d0b_ci95_m2_s: [f64; 2],
    pub dem_runs: usize,
    pub rms_residual: f64,
    /// What was fitted (`densification` or `density`).
    pub fit: sinterscale_dem::process::calibrate::CurveFit,
    /// The specimens' packing seeds and ln D0b, with the spread, when more than one ran.
    pub specimens: Option<SpecimenSpread>,
    /// The golden-section search's final bracket on ln D0b.
    pub optimizer_tolerance_ln: f64,
    /// Q the fitted D0b pairs with, J/mol.
    pub q_j_mol: f64,
    /// The hold temperature and D_gb there with its 95 % interval: what the curve fixes.
    pub hold_temperature_k: f64,
    pub d_gb_hold_m2_s: f64,
    pub d_gb_hold_ci95_m2_s: [f64; 2],
    /// What the curve was (a file, or the synthetic curve).
    pub measured_label: String,
    /// The calibrated card, relative to the stage directory.
    pub material_card: String,
    pub figures: Vec<FigureRef>,
}

impl CalibrationOut {
    /// The calibrated material card, read from the stage directory `dir`.
    pub fn card(&self, dir: &Path) -> Result<MaterialCard> {
        Ok(MaterialCard::from_file(&dir.join(&self.material_card))?)
    }
}

pub struct Calibration;

impl Stage for Calibration {
    const NAME: &'static str = "calibration";
    type Env<'a> = Env<'a>;
    /// The material card the DEM starts with.
    type Input<'a> = MaterialCard;
    type Output = CalibrationOut;

    fn settings(env: &Env, card: &MaterialCard) -> Result<Value> {
        let c = env.case;
        let law = card.gb_diffusion.law();
        Ok(
            json!({"sinter": c.dem.text, "start": {"d0": law.d0_m2_s, "q": law.q_j_mol}, "cal": c.config.calibration, "seed": c.config.case.seed, "constants": crate::pipeline::dem_constants(card)}),
        )
    }

    fn files(env: &Env, _: &MaterialCard) -> Vec<PathBuf> {
        env.case.measured.iter().cloned().collect()
    }

    fn run(env: &Env, card: &MaterialCard, dir: &Path) -> Result<CalibrationOut> {
        let (case, pool, say) = (env.case, env.pool, env.say);
        let start = card.gb_diffusion.law();
        let (curve, label) = match &case.measured {
            Some(p) => (Curve::read_csv(p)?, format!("measured curve {}", p.display())),
            None => synthetic_curve(env, card, dir)?,
        };
        let mut setup = case.dem.setup_card(card, dir, "sinter.toml", &dir.join("press"), 0, true)?;
        setup.law.params.material.gb_diffusion = start;
        let k = case.calibration_specimens();
        let base_seed = case.dem.config.particles.seed;
        let mut specimens = Vec::with_capacity(k);
        for j in 0..k as u64 {
            say(&format!("calibration: cold pressing specimen {} of {k} (packing seed {})", j + 1, base_seed + 1000 * j));
            let s = if j == 0 {
                setup.clone()
            } else {
                case.dem.setup_card(card, dir, &format!("sinter-specimen-{j}.toml"), &dir.join(format!("press-{j}")), 1000 * j, true)?
            };
            let pressed = pool.install(|| hot_press::press_stage(&s, &mut |_m: &str| {}))?;
            specimens.push(Specimen { seed: base_seed + 1000 * j, pressed });
        }
        let t_hold = case.dem.as_given()?.hold_temperature();
        let ((lo, hi), tol) = case.calibration_bracket_for(start.q_j_mol, t_hold);
        let fit = case.calibration_fit();
        let (result, sims) = pool
            .install(|| {
                calibrate_d0b(&setup, &specimens, &curve, start.d0_m2_s.clamp(lo, hi), (lo, hi), tol, fit, dir, &Single, &mut |m: &str| {
                    say(m)
                })
            })
            .map_err(anyhow::Error::msg)?;
        // the fitted specimen's curve at its own optimum (the others ran there too)
        let x_first = result.specimens.as_ref().map_or(result.d0_m2_s, |s| s.ln_d0_first_specimen.exp());
        let best = sims.iter().rev().find(|x| x.0 == x_first).map(|x| x.1.clone()).unwrap_or_default();
        let first = sims.first().map(|x| x.1.clone()).unwrap_or_default();
        let d_hold = |d0: f64| Arrhenius::new(d0, start.q_j_mol).eval(t_hold);
        let minutes = |c: &Curve| c.time_s.iter().zip(&c.relative_density).map(|(t, y)| (t / 60.0, *y)).collect::<Vec<_>>();
        let mut f =
            Figure::new("Densification: DEM vs measured (the paper's Fig. 6)", "time from the start of heating [min]", "relative density");
        f.add(Series::new(label.split(':').next().unwrap_or("measured").to_string(), minutes(&curve), Style::Points));
        f.add(Series::new(format!("DEM, D0b = {:.3e} (start)", start.d0_m2_s), minutes(&first), Style::Dashed));
        f.add(Series::new(format!("DEM, D0b = {x_first:.3e} (fitted specimen)"), minutes(&best), Style::Line));
        for (j, (_, c)) in sims.iter().rev().take(k - 1).rev().enumerate() {
            f.add(Series::new(format!("specimen {} at that D0b", j + 2), minutes(c), Style::Dashed));
        }
        f.save(&dir.join("calibration"))?;
        // The calibrated card: the stage's card (the case's, with the constants the MD gave) with
        // the fitted D0b and the Q the fit was made with.
        let mut c = card.clone();
        c.gb_diffusion.d0 = Quantity::new(
            result.d0_m2_s,
            "m2/s",
            Dimension::Diffusivity,
            SourceKind::Fit,
            format!("sinter run calibration stage against the {label}"),
        )
        .with_uncertainty(result.d0_m2_s * result.ln_d0_se);
        if c.gb_diffusion.q.si != start.q_j_mol {
            c.gb_diffusion.q = card.gb_diffusion.q.clone();
        }
        c.write(&dir.join("material-calibrated.toml"))?;
        Ok(CalibrationOut {
            text: format!(
                "calibration against the {label} ({k} specimens, fit: {fit:?}):\n  D0b = {:.4e} m²/s with Q = {:.0} kJ/mol, 95 % interval [{:.3e}, {:.3e}]; D_gb({t_hold:.0} K) = {:.3e} m²/s [{:.3e}, {:.3e}]; rms residual {:.2e}, {} DEM runs\n",
                result.d0_m2_s,
                start.q_j_mol / 1e3,
                result.d0_ci95_m2_s.0,
                result.d0_ci95_m2_s.1,
                d_hold(result.d0_m2_s),
                d_hold(result.d0_ci95_m2_s.0),
                d_hold(result.d0_ci95_m2_s.1),
                result.rms_residual,
                result.runs
            ),
            d0b_m2_s: result.d0_m2_s,
            d0b_ci95_m2_s: [result.d0_ci95_m2_s.0, result.d0_ci95_m2_s.1],
            dem_runs: result.runs,
            rms_residual: result.rms_residual,
            fit,
            specimens: result.specimens.clone(),
            optimizer_tolerance_ln: result.tolerance_ln,
            q_j_mol: start.q_j_mol,
            hold_temperature_k: t_hold,
            d_gb_hold_m2_s: d_hold(result.d0_m2_s),
            d_gb_hold_ci95_m2_s: [d_hold(result.d0_ci95_m2_s.0), d_hold(result.d0_ci95_m2_s.1)],
            measured_label: label,
            material_card: "material-calibrated.toml".into(),
            figures: vec![FigureRef::new("Densification: DEM before and after calibration vs the measured curve", "calibration.png")],
        })
    }
}

/// The synthetic curve (see the module doc), written as `measured-synthetic.csv`.
fn synthetic_curve(env: &Env, card: &MaterialCard, dir: &Path) -> Result<(Curve, String)> {
    let mut s = env.case.dem.setup_card(card, dir, "synthetic-sinter.toml", &dir.join("synthetic"), 1, true)?;
    s.law.params.material.gb_diffusion = PAPER_CALIBRATED;
    (env.say)("calibration: making the synthetic measured curve (DEM at D0b = 9e-5 m²/s, Q = 213 kJ/mol, another packing, 0.5 % noise)");
    let sum = env.pool.install(|| hot_press::run(&s, &mut |_m: &str| {}))?;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(env.case.config.case.seed);
    let noise = Normal::new(0.0, SYNTHETIC_NOISE).expect("a valid normal");
    let mut c = sum.curve.clone();
    for y in c.relative_density.iter_mut() {
        *y *= 1.0 + noise.sample(&mut rng);
    }
    // the CSV stays plain (pandas reads it with its defaults); what it is goes in its sidecar
    let csv = dir.join("measured-synthetic.csv");
    sinterscale_core::io::write_sidecar(
        &csv,
        &serde_json::json!({
            "synthetic": true,
            "description": "SYNTHETIC curve, not a measurement: made by sinterscale's DEM at the paper's fitted pair, on a packing with particles.seed + 1, relative density x (1 + N(0, noise)); time from the start of heating",
            "d0b_m2_per_s": PAPER_CALIBRATED.d0_m2_s,
            "q_kj_per_mol": PAPER_CALIBRATED.q_kj_mol(),
            "relative_noise": SYNTHETIC_NOISE,
            "packing_seed": "particles.seed + 1",
            "created_by": format!("sinter run {}", crate::code_version()),
        }),
    )?;
    atomic_write(&csv, c.to_table().to_csv().as_bytes())?;
    Ok((
        c,
        "SYNTHETIC curve (this DEM at D0b = 9e-5 m²/s, Q = 213 kJ/mol, another packing, 0.5 % noise): measured-synthetic.csv".to_string(),
    ))
}
