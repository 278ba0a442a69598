//! Calibration of the grain-boundary diffusivity against a measured densification curve, with
//! the DEM in the loop (docs/model.md §2.7; the paper's §5.2).
//!
//! The cost is the sum of squared differences between the measured and the simulated curve,
//! interpolated at the measured times (several curves may be given, e.g. at several temperatures
//! or heating rates), either of the relative densities themselves ([`CurveFit::Density`]) or of
//! the densification from each curve's first point ([`CurveFit::Densification`], the default of
//! [`calibrate_d0b`]): a DEM specimen's green density differs from the real compact's (and from
//! another packing's by ~0.005 for 300 spheres), and fitting absolute densities makes D0b absorb
//! that offset. ln D0b is bracketed and refined by golden-section search.
//!
//! Intervals. The residuals give s² (JᵀJ)⁻¹ with s² = SSR/(n − 1) and J the sensitivity of the
//! simulated curve to ln D0b at the optimum; but the spread between specimens (packings) of the
//! same powder dominates it, so [`calibrate_d0b`] fits one specimen, runs K − 1 more packings at
//! the optimum, and maps each one's curve offset to a shift of ln D0b through J (Gauss–Newton,
//! x_k = x̂ − J·δ_k/J·J). The estimate is their mean (the ensemble of K specimens); the 95 %
//! half-width is √[(1.96 s_res)² + (t_{K−1} s_spec)² (1 + 1/K)], with s_spec the standard
//! deviation of the x_k: the measured specimen is another draw of the same spread (1), and the
//! ensemble mean is known to s_spec/√K (1/K). Measured on the quick specimen (8 packings at
//! D0b = 3.1e-5, each in turn the "measured" one): densification fits hold the truth in 15 of 16
//! intervals with upper/lower 1.46 (median), density fits in 16 of 16 with 2.25.

use crate::laws::SinteringLaw;
use crate::process::hot_press::{sinter_stage, Pressed, SinterSetup};
use serde::{Deserialize, Serialize};
use sinterscale_core::io::{fmt_num, Table};
use sinterscale_core::ranks::{meet, Ranks};
use sinterscale_core::InputError;
use std::path::Path;

/// The smallest tolerance on ln D0b: the golden-section search cannot resolve ln D0b finer than
/// a few ulps (~1e-15 at |ln D0b| ~ 10), so a smaller tolerance would never end.
pub const MIN_TOL_LN: f64 = 1e-9;

/// What of a curve is fitted (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CurveFit {
    /// The relative densities.
    Density,
    /// The densification ρ(t) − ρ(t_first) from each measured curve's first point.
    #[default]
    Densification,
}

/// The densification curve is shared vocabulary (measured curves, DEM and continuum results).
pub use sinterscale_core::densification::Curve;

/// Converts a hot-press log (time, punch displacement towards the powder, m) into relative
/// density: ρ = m / (ρ_th A h), h = h_ref − (s − s_ref), with the specimen height h_ref known at
/// the log row whose displacement is s_ref (e.g. the final height measured after sintering, or
/// the height at the start). Machine compliance and die expansion are not corrected.
pub fn hot_press_to_density(
    time_s: &[f64],
    displacement_m: &[f64],
    die_diameter_m: f64,
    powder_mass_kg: f64,
    theoretical_density: f64,
    h_ref_m: f64,
    s_ref_m: f64,
) -> Curve {
    let area = std::f64::consts::PI * 0.25 * die_diameter_m * die_diameter_m;
    let rho = displacement_m
        .iter()
        .map(|&s| {
            let h = h_ref_m - (s - s_ref_m);
            powder_mass_kg / (theoretical_density * area * h)
        })
        .collect();
    Curve { time_s: time_s.to_vec(), relative_density: rho }
}

/// What converts a hot-press log into relative density (see [`hot_press_to_density`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HotPressLog {
    pub die_diameter_m: f64,
    pub powder_mass_kg: f64,
    /// The specimen height at the last log row, m.
    pub final_height_m: f64,
    pub theoretical_density_kg_m3: f64,
}

/// Reads a measured curve (see [`parse_measured`]).
pub fn read_measured(path: &Path, log: Option<&HotPressLog>) -> Result<Curve, InputError> {
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Read { path: path.to_path_buf(), source })?;
    parse_measured(&text, path, log)
}

/// A measured densification curve: a CSV `time_s,relative_density` (time from the start of
/// heating), or a hot-press log `time_s,temperature_k,punch_displacement_m,force_n` converted with
/// `log`. Every point is checked ([`Curve::check`]); a bad one is named by its line.
pub fn parse_measured(text: &str, file: &Path, log: Option<&HotPressLog>) -> Result<Curve, InputError> {
    let header = text.lines().find(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty()).unwrap_or("");
    let (curve, lines) = if header.contains("relative_density") {
        let (t, lines) = Table::parse_csv_lines(text, file, &["time_s", "relative_density"], &[])?;
        (Curve { time_s: t.column("time_s").expect("required"), relative_density: t.column("relative_density").expect("required") }, lines)
    } else {
        let (t, lines) = Table::parse_csv_lines(text, file, &["time_s", "temperature_k", "punch_displacement_m", "force_n"], &[])?;
        let Some(g) = log else {
            return Err(InputError::File {
                file: file.to_path_buf(),
                message: "a hot-press log (time_s, temperature_k, punch_displacement_m, force_n) is converted to relative density \
                          with the die diameter, the powder mass and the final specimen height (sinter dem calibrate \
                          --die-diameter, --powder-mass, --final-height): give all three"
                    .into(),
            });
        };
        for (name, v) in [
            ("die diameter", g.die_diameter_m),
            ("powder mass", g.powder_mass_kg),
            ("final specimen height", g.final_height_m),
            ("theoretical density", g.theoretical_density_kg_m3),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(InputError::File {
                    file: file.to_path_buf(),
                    message: format!("the hot-press log's {name} {}: expected a positive number", fmt_num(v)),
                });
            }
        }
        let s = t.column("punch_displacement_m").expect("required");
        let time = t.column("time_s").expect("required");
        let s_ref = *s.last().expect("a table has rows");
        let c = hot_press_to_density(&time, &s, g.die_diameter_m, g.powder_mass_kg, g.theoretical_density_kg_m3, g.final_height_m, s_ref);
        (c, lines)
    };
    curve.check().map_err(|(i, message)| match i {
        Some(i) => InputError::Table { file: file.to_path_buf(), line: lines[i], message },
        None => InputError::File { file: file.to_path_buf(), message },
    })?;
    Ok(curve)
}

/// Checks a calibration's settings before any DEM run: the measured curves, the bracket
/// `lo < hi` (positive, finite) holding `d0_start`, and the tolerance `tol_ln` ≥ [`MIN_TOL_LN`].
pub fn check_settings(measured: &[Curve], d0_start: f64, (lo, hi): (f64, f64), tol_ln: f64) -> Result<(), String> {
    if !(lo > 0.0 && hi.is_finite() && hi > lo && d0_start >= lo && d0_start <= hi) {
        return Err(format!(
            "the D0 bracket [{}, {}] must be positive and finite, with min < max, and contain the start {}",
            fmt_num(lo),
            fmt_num(hi),
            fmt_num(d0_start)
        ));
    }
    if !(tol_ln >= MIN_TOL_LN && tol_ln.is_finite()) {
        return Err(format!(
            "the tolerance on ln D0b = {}: expected a finite number >= {MIN_TOL_LN:e} (the search cannot resolve ln D0b more \
             finely, so it would never end)",
            fmt_num(tol_ln)
        ));
    }
    if measured.is_empty() {
        return Err("no measured curve".into());
    }
    for (k, c) in measured.iter().enumerate() {
        c.check().map_err(|(i, m)| match i {
            Some(i) => format!("measured curve {}, point {}: {m}", k + 1, i + 1),
            None => format!("measured curve {}: {m}", k + 1),
        })?;
    }
    Ok(())
}

/// What a calibration returns.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// Fitted D0b, m²/s.
    pub d0_m2_s: f64,
    /// 95 % confidence interval of D0b (from the interval of ln D0b), m²/s.
    pub d0_ci95_m2_s: (f64, f64),
    /// Standard error of ln D0b.
    pub ln_d0_se: f64,
    /// Fitted Q, J/mol, when Q was fitted.
    pub q_j_mol: Option<f64>,
    pub q_se_j_mol: Option<f64>,
    /// Root-mean-square residual in relative density.
    pub rms_residual: f64,
    pub points: usize,
    /// Number of DEM runs the calibration made.
    pub runs: usize,
    /// Every evaluated (ln D0b, SSR) pair, in order.
    pub history: Vec<(f64, f64)>,
    /// What was fitted.
    pub fit: CurveFit,
    /// The golden-section search's final bracket width on ln D0b (its resolution).
    pub tolerance_ln: f64,
    /// The spread between specimens, when several were run ([`calibrate_d0b`]).
    pub specimens: Option<SpecimenSpread>,
}

/// The specimen-to-specimen part of a calibration's uncertainty (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpecimenSpread {
    /// Packing seeds of the specimens, the fitted one first.
    pub seeds: Vec<u64>,
    /// ln D0b each specimen's curve would give (Gauss–Newton from the fitted one's optimum).
    pub ln_d0_per_specimen: Vec<f64>,
    /// Their standard deviation (K − 1 degrees of freedom).
    pub ln_d0_sd: f64,
    /// ln D0b of the fitted specimen alone, before the ensemble mean.
    pub ln_d0_first_specimen: f64,
    /// Standard error of ln D0b from the residuals alone.
    pub ln_d0_se_residual: f64,
}

/// Squared residuals of simulated curves against measured ones (relative densities).
pub fn ssr(measured: &[Curve], simulated: &[Curve]) -> f64 {
    residuals(measured, simulated, CurveFit::Density).iter().map(|r| r * r).sum()
}

/// Residuals at the measured points; for [`CurveFit::Densification`] of the increments from each
/// curve's first point (which then carries no information and is left out).
pub fn residuals(measured: &[Curve], simulated: &[Curve], fit: CurveFit) -> Vec<f64> {
    let mut r = Vec::new();
    for (m, s) in measured.iter().zip(simulated) {
        let (t0, y0) = (m.time_s[0], m.relative_density[0]);
        for (k, (t, y)) in m.time_s.iter().zip(&m.relative_density).enumerate() {
            match fit {
                CurveFit::Density => r.push(s.at(*t) - y),
                CurveFit::Densification if k > 0 => r.push((s.at(*t) - s.at(t0)) - (y - y0)),
                CurveFit::Densification => {}
            }
        }
    }
    r
}

/// Fits ln D0b in [ln lo, ln hi] by golden-section search on the SSR of the relative densities;
/// `simulate(d0)` runs the DEM for every measured curve and returns the simulated curves in the
/// same order.
pub fn calibrate_d0(
    measured: &[Curve],
    d0_start: f64,
    bracket: (f64, f64),
    tol_ln: f64,
    mut simulate: impl FnMut(f64) -> Result<Vec<Curve>, String>,
) -> Result<Calibration, String> {
    calibrate_d0_with(measured, d0_start, bracket, tol_ln, CurveFit::Density, |d0s: &[f64]| d0s.iter().map(|&d| simulate(d)).collect())
        .map(|r| r.0)
}

/// The step in ln D0b of the central differences that give the curve's sensitivity at the
/// optimum.
pub const SENSITIVITY_STEP_LN: f64 = 0.05;

/// DEM runs at several D0b, independent of each other: for each D0b, the simulated curves in the
/// order of the measured ones.
type Batch<'a> = dyn FnMut(&[f64]) -> Result<Vec<Vec<Curve>>, String> + 'a;

/// Where a search ended: the optimum, every evaluated (ln D0b, SSR), the final bracket width and
/// the number of fitted points.
struct Search {
    x: f64,
    history: Vec<(f64, f64)>,
    width: f64,
    points: usize,
}

/// The bracket and golden-section search of [`calibrate_d0_with`]. `batch(d0s)` runs the DEM at
/// every D0b of `d0s` (one simulated curve per measured curve each); the runs of a batch are
/// independent of each other (the first two points of the bracket, the first two of the golden
/// section), so a caller may spread them over ranks. The evaluated points, their order and the
/// result do not depend on how a batch is run.
fn search(
    measured: &[Curve],
    d0_start: f64,
    (lo, hi): (f64, f64),
    tol_ln: f64,
    fit: CurveFit,
    batch: &mut Batch,
) -> Result<Search, String> {
    check_settings(measured, d0_start, (lo, hi), tol_ln)?;
    let n: usize = measured.iter().map(|c| c.time_s.len()).sum::<usize>() - if fit == CurveFit::Densification { measured.len() } else { 0 };
    if n < 1 {
        return Err("the measured curves hold no point beyond their first: nothing to fit".into());
    }
    let mut history = Vec::new();
    let mut eval = |xs: &[f64], history: &mut Vec<(f64, f64)>| -> Result<Vec<f64>, String> {
        let sims = batch(&xs.iter().map(|x| x.exp()).collect::<Vec<_>>())?;
        Ok(xs
            .iter()
            .zip(&sims)
            .map(|(&x, sim)| {
                let s: f64 = residuals(measured, sim, fit).iter().map(|r| r * r).sum();
                history.push((x, s));
                s
            })
            .collect())
    };
    // Bracket the minimum by walking downhill from the start in steps of ln 3, within [lo, hi].
    let (xlo, xhi) = (lo.ln(), hi.ln());
    let step = 3f64.ln();
    let x0 = d0_start.ln();
    let xu = (x0 + step).min(xhi);
    let [f0, fu] = eval(&[x0, xu], &mut history)?[..] else { unreachable!("two points, two results") };
    // Downhill walk: (prev, cur) with f(cur) ≤ f(prev); stop when the next point goes uphill.
    let (dir, mut prev, mut cur, mut fcur) = if fu < f0 { (1.0, x0, xu, fu) } else { (-1.0, xu, x0, f0) };
    let (mut a, mut b) = loop {
        let next = (cur + dir * step).clamp(xlo, xhi);
        if next == cur {
            break (prev.min(cur), prev.max(cur));
        }
        let fnext = eval(&[next], &mut history)?[0];
        if fnext >= fcur {
            break (prev.min(next), prev.max(next));
        }
        (prev, cur, fcur) = (cur, next, fnext);
    };
    // Golden-section refinement on [a, b].
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let [mut fc, mut fd] = eval(&[c, d], &mut history)?[..] else { unreachable!("two points, two results") };
    // (b − a shrinks by g per step; 200 steps would shrink it by 1e-42, beyond any tol ≥ MIN_TOL_LN)
    let mut steps = 0;
    while b - a > tol_ln && steps < 200 {
        steps += 1;
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = eval(&[c], &mut history)?[0];
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = eval(&[d], &mut history)?[0];
        }
    }
    Ok(Search { x: if fc < fd { c } else { d }, history, width: b - a, points: n })
}

/// The D0b of the last runs of a calibration: at the optimum x ± h (the sensitivity) and at x.
fn sensitivity_trials(x: f64) -> [f64; 3] {
    let h = SENSITIVITY_STEP_LN;
    [(x + h).exp(), (x - h).exp(), x.exp()]
}

/// The calibration at a search's optimum from the simulated curves at [`sensitivity_trials`];
/// also returns dr/d ln D0b there.
fn conclude(measured: &[Curve], fit: CurveFit, sr: Search, [plus, minus, at]: [&[Curve]; 3]) -> (Calibration, Vec<f64>) {
    let (x, n, h) = (sr.x, sr.points, SENSITIVITY_STEP_LN);
    let mut history = sr.history;
    let rp = residuals(measured, plus, fit);
    let rm = residuals(measured, minus, fit);
    let r0 = residuals(measured, at, fit);
    let ssr0: f64 = r0.iter().map(|r| r * r).sum();
    history.push((x, ssr0));
    let jac: Vec<f64> = rp.iter().zip(&rm).map(|(p, m)| (p - m) / (2.0 * h)).collect();
    let jtj: f64 = jac.iter().map(|j| j * j).sum();
    let s2 = ssr0 / (n as f64 - 1.0).max(1.0);
    let se = if jtj > 0.0 { (s2 / jtj).sqrt() } else { f64::INFINITY };
    let runs = history.len() + 2;
    (
        Calibration {
            d0_m2_s: x.exp(),
            d0_ci95_m2_s: ((x - 1.96 * se).exp(), (x + 1.96 * se).exp()),
            ln_d0_se: se,
            q_j_mol: None,
            q_se_j_mol: None,
            rms_residual: (ssr0 / n as f64).sqrt(),
            points: n,
            runs,
            history,
            fit,
            tolerance_ln: sr.width,
            specimens: None,
        },
        jac,
    )
}

/// [`calibrate_d0`] fitting `fit`; also returns the residuals' sensitivity to ln D0b at the
/// optimum, dr/d ln D0b (central differences over ±[`SENSITIVITY_STEP_LN`]). `simulate(d0s)`
/// runs the DEM at each D0b of `d0s` and returns, for each, the simulated curves in the order of
/// the measured ones; the runs of one call are independent of each other.
pub fn calibrate_d0_with(
    measured: &[Curve],
    d0_start: f64,
    bracket: (f64, f64),
    tol_ln: f64,
    fit: CurveFit,
    mut simulate: impl FnMut(&[f64]) -> Result<Vec<Vec<Curve>>, String>,
) -> Result<(Calibration, Vec<f64>), String> {
    let sr = search(measured, d0_start, bracket, tol_ln, fit, &mut simulate)?;
    let last = simulate(&sensitivity_trials(sr.x))?;
    let [p, m, a] = &last[..] else { return Err("the sensitivity runs returned another number of curves".into()) };
    Ok(conclude(measured, fit, sr, [p, m, a]))
}

/// The specimen spread (module docs): `first` is the fitted specimen's residual vector at the
/// optimum `x`, `others` those of the other specimens there, `jac` dr/d ln D0b. Returns the
/// ensemble's ln D0b and the spread.
pub fn specimen_spread(
    x: f64,
    jac: &[f64],
    first: &[f64],
    others: &[Vec<f64>],
    se_residual: f64,
    seeds: Vec<u64>,
) -> (f64, SpecimenSpread) {
    let jtj: f64 = jac.iter().map(|j| j * j).sum();
    let mut per = vec![x];
    for r in others {
        // the other specimen's residuals differ from the first's by its curve offset δ
        let jd: f64 = jac.iter().zip(r.iter().zip(first)).map(|(j, (a, b))| j * (a - b)).sum();
        per.push(if jtj > 0.0 { x - jd / jtj } else { x });
    }
    let k = per.len() as f64;
    let mean = per.iter().sum::<f64>() / k;
    let sd = if per.len() > 1 { (per.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (k - 1.0)).sqrt() } else { 0.0 };
    (mean, SpecimenSpread { seeds, ln_d0_per_specimen: per, ln_d0_sd: sd, ln_d0_first_specimen: x, ln_d0_se_residual: se_residual })
}

/// The 95 % half-width on ln D0b from the residuals and the specimen spread (module docs).
pub fn half_width_95(se_residual: f64, spread: &SpecimenSpread) -> f64 {
    let k = spread.ln_d0_per_specimen.len();
    let spec = if k > 1 { sinterscale_core::stats::t_975(k - 1) * spread.ln_d0_sd } else { 0.0 };
    ((1.96 * se_residual).powi(2) + spec * spec * (1.0 + 1.0 / k as f64)).sqrt()
}

/// The hot-pressing specimens a calibration runs: packing seed and cold-pressed compact.
pub struct Specimen {
    pub seed: u64,
    pub pressed: Pressed,
}

/// Presses the specimen of packing seed `seed` from a die config (the packing seed replaced),
/// into `out/press-SEED`.
pub fn press_specimen(
    cfg: &crate::process::config::DieConfig,
    path: &Path,
    seed: u64,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<Specimen, InputError> {
    let mut c = cfg.clone();
    c.particles.seed = seed;
    let mut s = crate::process::hot_press::setup(c, path)?;
    s.press.out_dir = out.join(format!("press-{seed}"));
    progress(&format!("calibration: pressing the specimen with packing seed {seed}"));
    Ok(Specimen { seed, pressed: crate::process::hot_press::press_stage(&s, &mut |_m: &str| {})? })
}

/// Presses one specimen per seed ([`press_specimen`]).
pub fn press_specimens(
    cfg: &crate::process::config::DieConfig,
    path: &Path,
    seeds: &[u64],
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Specimen>, InputError> {
    seeds.iter().map(|&seed| press_specimen(cfg, path, seed, out, progress)).collect()
}

/// `k` specimens pressed over `ranks`: specimen j by rank j mod N (`press(j)`), then every rank
/// gets all of them, in order, through the checkpoint format (bit for bit, so a specimen is the
/// same whichever rank pressed it). One rank presses them all in turn. `law` is the law the
/// received worlds are read with (the calibration runs replace it with their own).
pub fn press_spread(
    k: usize,
    ranks: &dyn Ranks,
    law: &SinteringLaw,
    mut press: impl FnMut(usize) -> Result<Specimen, String>,
) -> Result<Vec<Specimen>, String> {
    if ranks.size() <= 1 {
        return (0..k).map(press).collect();
    }
    let mine: Result<Vec<u8>, String> = (|| {
        let mut bytes = Vec::new();
        for j in (0..k).filter(|&j| ranks.owns(j)) {
            let sp = press(j)?;
            let p = &sp.pressed;
            let extra =
                serde_json::json!({"specimen": j, "seed": sp.seed, "green": p.green, "stage_wall": p.stage_wall, "press_csv": p.press_csv});
            let b = crate::engine::checkpoint::to_bytes(&p.world, &extra);
            bytes.extend_from_slice(&(b.len() as u64).to_le_bytes());
            bytes.extend_from_slice(&b);
        }
        Ok(bytes)
    })();
    meet(ranks, "the calibration's cold pressings", mine.as_ref().map(|_| ()).map_err(Clone::clone), |m| m)?;
    let mut got: Vec<Option<Specimen>> = (0..k).map(|_| None).collect();
    for m in ranks.gather_bytes(&mine?) {
        let mut rest = &m[..];
        while rest.len() >= 8 {
            let (len, tail) = rest.split_at(8);
            let len = u64::from_le_bytes(len.try_into().expect("8 bytes")) as usize;
            let (b, tail) = tail.split_at(len.min(tail.len()));
            rest = tail;
            let (world, extra) = crate::engine::checkpoint::from_bytes(b, law.clone())?;
            let de = |key: &str| extra.get(key).cloned().ok_or_else(|| format!("a pressed specimen arrived without its {key}"));
            let j = de("specimen")?.as_u64().ok_or("a pressed specimen's index is not an integer")? as usize;
            let seed = de("seed")?.as_u64().ok_or("a pressed specimen's seed is not an integer")?;
            let green = serde_json::from_value(de("green")?).map_err(|e| e.to_string())?;
            let stage_wall = serde_json::from_value(de("stage_wall")?).map_err(|e| e.to_string())?;
            let press_csv = serde_json::from_value(de("press_csv")?).map_err(|e| e.to_string())?;
            if let Some(slot) = got.get_mut(j) {
                *slot = Some(Specimen { seed, pressed: Pressed { world, green, stage_wall, press_csv } });
            }
        }
    }
    got.into_iter().enumerate().map(|(j, s)| s.ok_or_else(|| format!("specimen {j} was not pressed by any rank"))).collect()
}

/// Calibration of D0b with the DEM in the loop (module docs): ln D0b fitted on the first
/// specimen (the cycle repeated for every evaluated D0b, into `out/run-NN`), then the other
/// specimens run at the optimum (`out/specimen-SEED`) for the ensemble estimate and the specimen
/// spread in the interval. Returns the fit and every simulated curve with its D0b, in evaluation
/// order (the other specimens' curves at the optimum last). The caller picks the thread pool.
///
/// Over several `ranks` (every rank calls it with the same arguments and specimens), the runs
/// that do not wait on each other are spread: the search's first two points of the bracket and
/// of the golden section, and the last batch (the sensitivity runs at the optimum ± h, the
/// optimum itself and the other specimens there). Run j of a batch is rank j mod N's; its curve
/// goes to every rank. Every run is deterministic and made by one rank whatever N, so the result
/// is the serial one bit for bit.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_d0b(
    s: &SinterSetup,
    specimens: &[Specimen],
    measured: &Curve,
    d0_start: f64,
    bracket: (f64, f64),
    tol_ln: f64,
    fit: CurveFit,
    out: &Path,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<(Calibration, Vec<(f64, Curve)>), String> {
    let seeds: Vec<u64> = specimens.iter().map(|sp| sp.seed).collect();
    calibrate_specimens(&seeds, measured, d0_start, bracket, tol_ln, fit, ranks, &mut |d0, j, k| {
        let sp = &specimens[j];
        let (dir, label) = if j == 0 {
            (out.join(format!("run-{k:02}")), format!("run {}", k + 1))
        } else {
            (out.join(format!("specimen-{}", sp.seed)), format!("specimen {}", sp.seed))
        };
        let mut r = s.clone();
        r.law.params.material.gb_diffusion.d0_m2_s = d0;
        r.press.out_dir = dir;
        let sum = sinter_stage(&r, sp.pressed.duplicate(r.law.clone()), &mut |_m: &str| {}).map_err(|e| e.to_string())?;
        progress(&format!("calibration: {label}, D0b = {d0:.4e} m²/s, final ρ {:.4}", sum.relative_density_final));
        Ok(sum.curve)
    })
}

/// [`calibrate_d0b`] with the DEM as `run(d0, j, k)`: the curve of specimen j (packing seed
/// `seeds[j]`) at D0b `d0`, the calibration's k-th run (k numbers the runs in the serial order).
#[allow(clippy::too_many_arguments)]
pub fn calibrate_specimens(
    seeds: &[u64],
    measured: &Curve,
    d0_start: f64,
    bracket: (f64, f64),
    tol_ln: f64,
    fit: CurveFit,
    ranks: &dyn Ranks,
    run: &mut dyn FnMut(f64, usize, usize) -> Result<Curve, String>,
) -> Result<(Calibration, Vec<(f64, Curve)>), String> {
    let n_specimens = seeds.len();
    if n_specimens == 0 {
        return Err("a calibration needs at least one specimen".into());
    }
    let mut sims: Vec<(f64, Curve)> = Vec::new();
    // runs j = 0.. of a batch: (D0b, specimen); rank j mod N runs j and sends its curve to all
    let mut batch = |trials: &[(f64, usize)], sims: &mut Vec<(f64, Curve)>| -> Result<Vec<Curve>, String> {
        let base = sims.len();
        let mine: Result<Vec<f64>, String> = (|| {
            let mut words = Vec::new();
            for (j, &(d0, sp)) in trials.iter().enumerate().filter(|(j, _)| ranks.owns(*j)) {
                let c = run(d0, sp, base + j)?;
                words.extend([j as f64, c.time_s.len() as f64]);
                words.extend_from_slice(&c.time_s);
                words.extend_from_slice(&c.relative_density);
            }
            Ok(words)
        })();
        meet(ranks, "the calibration's DEM runs", mine.as_ref().map(|_| ()).map_err(Clone::clone), |m| m)?;
        let mut got: Vec<Option<Curve>> = vec![None; trials.len()];
        for m in ranks.gather_all(&mine?) {
            let mut rest = &m[..];
            while rest.len() >= 2 {
                let (j, n) = (rest[0] as usize, rest[1] as usize);
                let c = rest.get(2..2 + 2 * n).ok_or("a calibration run's curve arrived cut short")?;
                got[j] = Some(Curve { time_s: c[..n].to_vec(), relative_density: c[n..].to_vec() });
                rest = &rest[2 + 2 * n..];
            }
        }
        let curves: Vec<Curve> = got.into_iter().collect::<Option<_>>().ok_or("a calibration run's curve did not arrive")?;
        sims.extend(trials.iter().zip(&curves).map(|(t, c)| (t.0, c.clone())));
        Ok(curves)
    };
    let ms = std::slice::from_ref(measured);
    let sr = search(ms, d0_start, bracket, tol_ln, fit, &mut |d0s: &[f64]| {
        let trials: Vec<(f64, usize)> = d0s.iter().map(|&d| (d, 0)).collect();
        Ok(batch(&trials, &mut sims)?.into_iter().map(|c| vec![c]).collect())
    })?;
    // the last batch: the sensitivity runs and the optimum on the first specimen, the others there
    let x = sr.x;
    let mut trials: Vec<(f64, usize)> = sensitivity_trials(x).iter().map(|&d| (d, 0)).collect();
    trials.extend((1..n_specimens).map(|j| (x.exp(), j)));
    let last = batch(&trials, &mut sims)?;
    let one = |c: &Curve| std::slice::from_ref(c).to_vec();
    let (pm, rest) = last.split_at(3);
    let (mut cal, jac) = conclude(ms, fit, sr, [&one(&pm[0]), &one(&pm[1]), &one(&pm[2])]);
    if n_specimens > 1 {
        let r0 = residuals(ms, &one(&pm[2]), fit);
        let others: Vec<Vec<f64>> = rest.iter().map(|c| residuals(ms, &one(c), fit)).collect();
        let (mean, spread) = specimen_spread(x, &jac, &r0, &others, cal.ln_d0_se, seeds.to_vec());
        let hw = half_width_95(cal.ln_d0_se, &spread);
        cal.d0_m2_s = mean.exp();
        cal.d0_ci95_m2_s = ((mean - hw).exp(), (mean + hw).exp());
        cal.ln_d0_se = hw / 1.96;
        cal.runs += n_specimens - 1;
        cal.specimens = Some(spread);
    }
    Ok((cal, sims))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in for the DEM whose densification rate scales with D0 (as the sintering law's
    /// does through η_n ∝ 1/D_eff): ρ(t) = 1 − (1 − ρ0) exp(−k D0 t).
    fn model(d0: f64, times: &[f64]) -> Curve {
        Curve { time_s: times.to_vec(), relative_density: times.iter().map(|t| 1.0 - 0.4 * (-20.0 * d0 * t).exp()).collect() }
    }

    #[test]
    fn interpolation() {
        let c = Curve { time_s: vec![0.0, 1.0, 3.0], relative_density: vec![0.6, 0.7, 0.9] };
        assert_eq!(c.at(-1.0), 0.6);
        assert!((c.at(2.0) - 0.8).abs() < 1e-15);
        assert_eq!(c.at(5.0), 0.9);
    }

    #[test]
    fn recovers_d0_from_a_noisy_curve_within_its_interval() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let truth = 9e-5;
        let times: Vec<f64> = (1..=60).map(|k| k as f64 * 30.0).collect();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.005).unwrap();
        let mut m = model(truth, &times);
        for y in m.relative_density.iter_mut() {
            *y *= 1.0 + noise.sample(&mut rng);
        }
        let sim_times: Vec<f64> = (0..=400).map(|k| k as f64 * 5.0).collect();
        let c = calibrate_d0(&[m], 1.24e-5, (1e-6, 1e-3), 1e-3, |d0| Ok(vec![model(d0, &sim_times)])).unwrap();
        assert!((c.d0_m2_s / truth - 1.0).abs() < 0.05, "{c:?}");
        assert!(c.d0_ci95_m2_s.0 < truth && truth < c.d0_ci95_m2_s.1, "{c:?}");
        assert!(c.rms_residual < 0.01 && c.runs < 40, "{c:?}");
    }

    /// The spread calibration is the serial one bit for bit, every run made once, by the rank the
    /// batch gives it, and the independent runs really spread. The stand-in DEM: specimen j is a
    /// packing whose curve sits 0.004 j higher (a green-density offset) and densifies (1 + 0.03 j)
    /// times faster.
    #[test]
    fn a_calibration_spread_over_ranks_is_the_serial_one() {
        use sinterscale_core::ranks::{Local, Single};
        use std::sync::Mutex;
        let times: Vec<f64> = (1..=40).map(|k| k as f64 * 45.0).collect();
        let measured = model(7e-5, &times);
        let sim_times: Vec<f64> = (0..=400).map(|k| k as f64 * 5.0).collect();
        let dem = |d0: f64, j: usize| {
            let mut c = model(d0 * (1.0 + 0.03 * j as f64), &sim_times);
            c.relative_density.iter_mut().for_each(|y| *y += 0.004 * j as f64);
            c
        };
        let seeds = [11, 12, 13, 14];
        let calibrate = |ranks: &dyn Ranks, made: &Mutex<Vec<(usize, usize, usize)>>| {
            calibrate_specimens(&seeds, &measured, 1.24e-5, (1e-6, 1e-3), 0.01, CurveFit::Densification, ranks, &mut |d0, j, k| {
                made.lock().unwrap().push((ranks.rank(), j, k));
                Ok(dem(d0, j))
            })
        };
        let serial_made = Mutex::new(Vec::new());
        let serial = calibrate(&Single, &serial_made).unwrap();
        let serial_made = serial_made.into_inner().unwrap();
        // the serial numbering is 0, 1, 2, … in evaluation order
        assert_eq!(serial_made.iter().map(|m| m.2).collect::<Vec<_>>(), (0..serial_made.len()).collect::<Vec<_>>());
        assert_eq!(serial.0.specimens.as_ref().unwrap().seeds, seeds);
        assert_eq!(serial.0.runs, serial_made.len());
        for size in [2, 3] {
            let team = Local::team(size);
            let made = Mutex::new(Vec::new());
            let got: Vec<_> = std::thread::scope(|s| {
                let hs: Vec<_> = team.iter().map(|r| s.spawn(|| calibrate(r, &made).unwrap())).collect();
                hs.into_iter().map(|h| h.join().unwrap()).collect()
            });
            for (rank, g) in got.iter().enumerate() {
                assert_eq!(g.0, serial.0, "{size} ranks, rank {rank}: the calibration");
                assert_eq!(g.1, serial.1, "{size} ranks, rank {rank}: the simulated curves");
            }
            let mut made = made.into_inner().unwrap();
            made.sort_by_key(|m| m.2);
            // every run made once, with the serial numbering and specimen
            assert_eq!(made.iter().map(|m| (m.1, m.2)).collect::<Vec<_>>(), serial_made.iter().map(|m| (m.1, m.2)).collect::<Vec<_>>());
            // the batches spread: the first two runs, and the last batch (3 + 3 specimens)
            assert_eq!((made[0].0, made[1].0), (0, 1), "{size} ranks");
            let last: Vec<usize> = made[made.len() - 6..].iter().map(|m| m.0).collect();
            assert_eq!(last, (0..6).map(|j| j % size).collect::<Vec<_>>(), "{size} ranks");
        }
    }

    #[test]
    fn hot_press_log_conversion() {
        // A cylinder of 10 g in a 20 mm die: at h = 10 mm, ρ = m/(ρ_th A h).
        let (d, m, rho) = (0.02, 0.01, 5910.0);
        let c = hot_press_to_density(&[0.0, 1.0], &[0.0, 1e-3], d, m, rho, 9e-3, 1e-3);
        let a = std::f64::consts::PI * 1e-4;
        assert!((c.relative_density[1] - m / (rho * a * 9e-3)).abs() < 1e-12);
        assert!((c.relative_density[0] - m / (rho * a * 10e-3)).abs() < 1e-12);
    }

    #[test]
    fn bad_bracket() {
        let c = Curve { time_s: vec![0.0, 1.0], relative_density: vec![0.6, 0.7] };
        assert!(calibrate_d0(std::slice::from_ref(&c), 1.0, (2.0, 3.0), 1e-3, |_| Ok(vec![])).is_err());
        let e = calibrate_d0(&[c], 2.5, (3.0, 2.0), 1e-3, |_| Ok(vec![])).unwrap_err();
        assert!(e.contains("min < max"), "{e}");
    }

    /// Issue 13: `--tol 0` (or negative, or below what the search resolves) never ended; it is
    /// refused before the first DEM run (the stand-in model counts its calls).
    #[test]
    fn tolerances_that_cannot_end_are_refused_before_any_run() {
        let m = model(9e-5, &[60.0, 120.0, 180.0]);
        for tol in [0.0, -0.01, 1e-300, f64::NAN, f64::INFINITY] {
            let mut runs = 0;
            let e = calibrate_d0(std::slice::from_ref(&m), 1.24e-5, (1e-6, 1e-3), tol, |d0| {
                runs += 1;
                Ok(vec![model(d0, &m.time_s)])
            })
            .unwrap_err();
            assert!(e.contains("tolerance on ln D0b") && e.contains(">= 1e-9"), "{e}");
            assert_eq!(runs, 0);
        }
        // the smallest allowed tolerance ends (at most 200 golden-section steps)
        let c = calibrate_d0(std::slice::from_ref(&m), 1.24e-5, (1e-6, 1e-3), MIN_TOL_LN, |d0| Ok(vec![model(d0, &m.time_s)])).unwrap();
        assert!((c.d0_m2_s / 9e-5 - 1.0).abs() < 1e-6, "{c:?}");
    }

    /// Issue 13: measured curves with densities > 1 (percent), ≤ 0, negative, unsorted or
    /// repeated times were accepted (a percent curve "calibrated" to the bracket edge).
    #[test]
    fn bad_measured_curves_are_refused_by_line() {
        let f = Path::new("m.csv");
        let good = "# a comment\ntime_s,relative_density\n0,0.62\n60,0.70\n120,0.78\n";
        assert_eq!(parse_measured(good, f, None).unwrap().time_s, vec![0.0, 60.0, 120.0]);
        for (from, to, line, needle) in [
            ("60,0.70", "60,70", 4, "relative_density = 70: expected a fraction in (0, 1] (a percentage? divide by 100)"),
            ("60,0.70", "60,1.5", 4, "relative_density = 1.5: expected a fraction in (0, 1] (a percentage"),
            ("60,0.70", "60,250", 4, "relative_density = 250: expected a fraction in (0, 1]"),
            ("60,0.70", "60,0", 4, "relative_density = 0: expected a fraction in (0, 1]"),
            ("60,0.70", "60,-0.7", 4, "relative_density = -0.7"),
            ("0,0.62", "-60,0.62", 3, "time_s = -60: expected a time >= 0 s"),
            ("120,0.78", "30,0.78", 5, "time_s = 30 comes before the previous point's 60: expected strictly increasing times"),
            ("120,0.78", "60,0.78", 5, "time_s = 60 repeats the previous point's 60"),
        ] {
            let e = parse_measured(&good.replace(from, to), f, None).unwrap_err().to_string();
            assert!(e.starts_with(&format!("m.csv:{line}: ")) && e.contains(needle), "{e}");
        }
        let e = parse_measured("time_s,relative_density\n0,0.6\n", f, None).unwrap_err().to_string();
        assert!(e.contains("at least 2 points"), "{e}");
        // a hot-press log: converted, then checked the same way
        let log = "time_s,temperature_k,punch_displacement_m,force_n\n0,293,0,1000\n60,1000,1e-3,1000\n";
        let e = parse_measured(log, f, None).unwrap_err().to_string();
        assert!(e.contains("--die-diameter"), "{e}");
        let g = HotPressLog { die_diameter_m: 0.02, powder_mass_kg: 0.01, final_height_m: 9e-3, theoretical_density_kg_m3: 5910.0 };
        let c = parse_measured(log, f, Some(&g)).unwrap();
        assert!((c.relative_density[1] - 0.01 / (5910.0 * std::f64::consts::PI * 1e-4 * 9e-3)).abs() < 1e-12);
        // a powder mass in grams instead of kg: densities of ~60, refused at the first row
        let e = parse_measured(log, f, Some(&HotPressLog { powder_mass_kg: 10.0, ..g })).unwrap_err().to_string();
        assert!(e.starts_with("m.csv:2: relative_density = 5") && e.contains("expected a fraction"), "{e}");
        // the same checks apply to curves given to the calibration directly
        let pct = Curve { time_s: vec![0.0, 60.0], relative_density: vec![62.0, 70.0] };
        let e = calibrate_d0(&[pct], 1.24e-5, (1e-6, 1e-3), 1e-3, |_| Ok(vec![])).unwrap_err();
        assert!(e.starts_with("measured curve 1, point 1: relative_density = 62"), "{e}");
    }
}
