//! Viscous moduli along a DEM die-pressing run (docs/model.md §3; the paper's §5.3, Figs. 8–9).
//!
//! Input is the run's time series: temperature, relative density, punch height h, and the
//! Love–Weber averaged axial and radial stresses and sintering stress. Over a moving window the
//! stresses are averaged and the axial strain rate is the slope of ln h (a least-squares line,
//! which smooths the servo's jitter). The viscous rate removes the thermal part the DEM applied,
//! ε̇_v = ε̇ − ε̇_th I with ε̇_th the slope of its thermal strain ln(R_die/R_die,0): the die expands
//! with the compact, so the total radial rate is ε̇_th and the viscous one 0 (runs without that
//! column: ε̇_th = α Ṫ in a rigid die). The elastic part C⁻¹ : σ̇ is not removed: it vanishes where
//! the stresses are steady (the hold under a constant punch pressure), which is where the moduli
//! should be read; every sample carries the relative stress change over its window so that the
//! caller can see where that holds. Eq. 14 then gives η_s and η_v ([`crate::extract`]).

use crate::extract::moduli_from_principal;
use crate::moduli::{ModuliSample, Pchip};
use serde::{Deserialize, Serialize};

/// A DEM run's series (SI, tension positive), one entry per output row.
#[derive(Debug, Clone, Default)]
pub struct DieSeries {
    pub time_s: Vec<f64>,
    pub temperature_k: Vec<f64>,
    pub relative_density: Vec<f64>,
    pub punch_height_m: Vec<f64>,
    pub sigma_z_pa: Vec<f64>,
    pub sigma_r_pa: Vec<f64>,
    pub sigma_sint_pa: Vec<f64>,
    /// Mean neck radius over particle radius of the sintering contacts (may be empty: unknown).
    pub neck_radius_over_r: Vec<f64>,
    /// The linear thermal strain the DEM applied, ln(R_die/R_die,0) (its affine expansion of
    /// particles, die and punch). May be empty: a run from before the affine expansion, whose
    /// thermal rate is then taken as α Ṫ.
    pub thermal_strain: Vec<f64>,
}

/// One windowed sample of the moduli along a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunSample {
    pub time_s: f64,
    pub temperature_k: f64,
    pub relative_density: f64,
    pub sigma_z_pa: f64,
    pub sigma_r_pa: f64,
    pub sigma_sint_pa: f64,
    /// Total axial strain rate ḣ/h, 1/s.
    pub strain_rate_z_per_s: f64,
    pub eta_s_pa_s: Option<f64>,
    pub eta_v_pa_s: Option<f64>,
    /// |Δσ_z| over the window relative to |σ_z|: small where the elastic part is negligible.
    pub stress_change: f64,
    /// Window mean of the mean neck radius a/r (NaN when the series has none).
    pub neck_radius_over_r: f64,
}

/// Windowed moduli along `s`: windows of `window_s`, centred every `window_s/2`, over
/// [t_from, t_to]; `alpha` the linear thermal expansion coefficient (1/K).
pub fn moduli_along_run(s: &DieSeries, window_s: f64, alpha: f64, t_from: f64, t_to: f64) -> Result<Vec<RunSample>, String> {
    let n = s.time_s.len();
    for (name, v) in [
        ("temperature_k", &s.temperature_k),
        ("relative_density", &s.relative_density),
        ("punch_height_m", &s.punch_height_m),
        ("sigma_z_pa", &s.sigma_z_pa),
        ("sigma_r_pa", &s.sigma_r_pa),
        ("sigma_sint_pa", &s.sigma_sint_pa),
    ] {
        if v.len() != n {
            return Err(format!("series column {name} has {} rows, time_s has {n}", v.len()));
        }
    }
    for (name, v) in [("neck_radius_over_r", &s.neck_radius_over_r), ("thermal_strain", &s.thermal_strain)] {
        if !v.is_empty() && v.len() != n {
            return Err(format!("series column {name} has {} rows, time_s has {n}", v.len()));
        }
    }
    if window_s.is_nan() || window_s <= 0.0 || n < 3 {
        return Err("a moduli extraction needs a positive window and at least 3 rows".into());
    }
    let mut out = Vec::new();
    let mut centre = t_from.max(s.time_s[0]) + 0.5 * window_s;
    let t_end = t_to.min(s.time_s[n - 1]);
    while centre + 0.5 * window_s <= t_end + 1e-12 * window_s {
        let (lo, hi) = (centre - 0.5 * window_s, centre + 0.5 * window_s);
        let idx: Vec<usize> = (0..n).filter(|&k| s.time_s[k] >= lo && s.time_s[k] <= hi).collect();
        centre += 0.5 * window_s;
        if idx.len() < 3 {
            continue;
        }
        let m = idx.len() as f64;
        let mean = |v: &[f64]| idx.iter().map(|&k| v[k]).sum::<f64>() / m;
        let t: Vec<f64> = idx.iter().map(|&k| s.time_s[k]).collect();
        let slope = |y: Vec<f64>| {
            let (tm, ym) = (t.iter().sum::<f64>() / m, y.iter().sum::<f64>() / m);
            let sxx: f64 = t.iter().map(|x| (x - tm) * (x - tm)).sum();
            let sxy: f64 = t.iter().zip(&y).map(|(x, v)| (x - tm) * (v - ym)).sum();
            sxy / sxx
        };
        let ez = slope(idx.iter().map(|&k| s.punch_height_m[k].ln()).collect());
        let (sz, sr, ss) = (mean(&s.sigma_z_pa), mean(&s.sigma_r_pa), mean(&s.sigma_sint_pa));
        // The viscous rate is the total minus the thermal one. With the DEM's measured thermal
        // strain, the die expands with the compact: the total radial rate is the thermal one, and
        // the viscous radial rate 0. Without it (old runs), α Ṫ against a rigid die.
        let viscous = if s.thermal_strain.is_empty() {
            let th = alpha * slope(idx.iter().map(|&k| s.temperature_k[k]).collect());
            [ez - th, -th, -th]
        } else {
            let th = slope(idx.iter().map(|&k| s.thermal_strain[k]).collect());
            [ez - th, 0.0, 0.0]
        };
        let e14 = moduli_from_principal([sz, sr, sr], viscous, ss);
        let (k0, k1) = (idx[0], idx[idx.len() - 1]);
        out.push(RunSample {
            time_s: mean(&s.time_s),
            temperature_k: mean(&s.temperature_k),
            relative_density: mean(&s.relative_density),
            sigma_z_pa: sz,
            sigma_r_pa: sr,
            sigma_sint_pa: ss,
            strain_rate_z_per_s: ez,
            eta_s_pa_s: e14.eta_s_pa_s,
            eta_v_pa_s: e14.eta_v_pa_s,
            stress_change: (s.sigma_z_pa[k1] - s.sigma_z_pa[k0]).abs() / sz.abs().max(f64::MIN_POSITIVE),
            neck_radius_over_r: if s.neck_radius_over_r.is_empty() { f64::NAN } else { mean(&s.neck_radius_over_r) },
        });
    }
    Ok(out)
}

/// The samples with both moduli positive, as moduli-table samples.
pub fn table_samples(samples: &[RunSample]) -> Vec<ModuliSample> {
    samples
        .iter()
        .filter_map(|s| match (s.eta_s_pa_s, s.eta_v_pa_s) {
            (Some(es), Some(ev)) if es > 0.0 && ev > 0.0 && s.sigma_sint_pa > 0.0 => {
                Some(ModuliSample { relative_density: s.relative_density, eta_s_pa_s: es, eta_v_pa_s: ev, sigma_sint_pa: s.sigma_sint_pa })
            }
            _ => None,
        })
        .collect()
}

/// How well several runs' moduli collapse onto one curve of density.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collapse {
    /// The common density range of the runs.
    pub density_range: (f64, f64),
    /// (max − min)/geometric mean of the runs' values at each density of the common range,
    /// for η_s and η_v: median and largest.
    pub eta_s_spread_median: f64,
    pub eta_s_spread_max: f64,
    pub eta_v_spread_median: f64,
    pub eta_v_spread_max: f64,
    pub points: usize,
}

/// The range of x that all curves (x sorted) cover.
fn common_range(curves: &[(Vec<f64>, Vec<f64>)]) -> (f64, f64) {
    let lo = curves.iter().map(|c| c.0[0]).fold(f64::MIN, f64::max);
    let hi = curves.iter().map(|c| c.0[c.0.len() - 1]).fold(f64::MAX, f64::min);
    (lo, hi)
}

/// Median and largest spread, (max − min)/geometric mean, of the curves (x sorted and distinct,
/// y > 0, each interpolated monotonically in ln y) at `points` abscissae across their common
/// range, and that range; None when the ranges do not overlap.
fn spread_over_common_range(curves: &[(Vec<f64>, Vec<f64>)], points: usize) -> Option<((f64, f64), f64, f64)> {
    let (lo, hi) = common_range(curves);
    if hi <= lo || points == 0 {
        return None;
    }
    let interp: Vec<Pchip> = curves.iter().map(|(xs, ys)| Pchip::new(xs.clone(), ys.iter().map(|v| v.ln()).collect())).collect();
    let mut v: Vec<f64> = (0..points)
        .map(|k| {
            let x = lo + (hi - lo) * (k as f64 + 0.5) / points as f64;
            let vals: Vec<f64> = interp.iter().map(|p| p.eval(x).exp()).collect();
            let (a, b) = vals.iter().fold((f64::INFINITY, 0f64), |(a, b), &v| (a.min(v), b.max(v)));
            let gm = (vals.iter().map(|v| v.ln()).sum::<f64>() / vals.len() as f64).exp();
            (b - a) / gm
        })
        .collect();
    v.sort_by(f64::total_cmp);
    Some(((lo, hi), v[v.len() / 2], v[v.len() - 1]))
}

/// The spread measure of [`collapse`] for any curves y(x) (x sorted and distinct, y > 0): the
/// common x range and the median and largest (max − min)/geometric mean at `points` abscissae
/// across it; None when the ranges do not overlap.
pub fn spread_of_curves(curves: &[(Vec<f64>, Vec<f64>)], points: usize) -> Option<((f64, f64), f64, f64)> {
    if curves.len() < 2 || curves.iter().any(|c| c.0.len() < 2 || c.0.len() != c.1.len()) {
        return None;
    }
    spread_over_common_range(curves, points)
}

/// The geometric-mean curve of replicas of one run (seeds at one pressure): ln y averaged at
/// `points` abscissae across their common range (each replica interpolated monotonically in
/// ln y); a single replica is returned as it is; None when the ranges do not overlap. Averaging
/// the seeds before comparing pressures keeps the seed-to-seed scatter of small cells out of a
/// collapse measure that asks whether the *pressure* changes the moduli at equal state.
pub fn geometric_mean_curve(replicas: &[(Vec<f64>, Vec<f64>)], points: usize) -> Option<(Vec<f64>, Vec<f64>)> {
    if replicas.is_empty() || replicas.iter().any(|c| c.0.len() < 2 || c.0.len() != c.1.len()) || points < 2 {
        return None;
    }
    if replicas.len() == 1 {
        return Some(replicas[0].clone());
    }
    let (lo, hi) = common_range(replicas);
    if hi <= lo {
        return None;
    }
    let interp: Vec<Pchip> = replicas.iter().map(|(xs, ys)| Pchip::new(xs.clone(), ys.iter().map(|v| v.ln()).collect())).collect();
    let xs: Vec<f64> = (0..points).map(|k| lo + (hi - lo) * k as f64 / (points - 1) as f64).collect();
    let ys = xs.iter().map(|&x| (interp.iter().map(|p| p.eval(x)).sum::<f64>() / interp.len() as f64).exp()).collect();
    Some((xs, ys))
}

/// The curve y(x) of samples, sorted by x with one sample per distinct x (the first).
fn curve<T>(samples: &[&T], x: impl Fn(&T) -> f64, y: impl Fn(&T) -> f64) -> (Vec<f64>, Vec<f64>) {
    let mut v: Vec<&T> = samples.to_vec();
    v.sort_by(|a, b| x(a).total_cmp(&x(b)));
    v.dedup_by(|b, a| x(b) - x(a) < 1e-12);
    (v.iter().map(|s| x(s)).collect(), v.iter().map(|s| y(s)).collect())
}

/// How well the runs' moduli collapse onto one curve of the mean neck radius a/r instead of the
/// density. In the viscous contact law the normal dashpot is η_n = π a⁴/(8 D_eff), so runs that
/// reach a density along different paths (pressure against time at temperature) with different
/// necks need not share η_v(ρ); if they share η_v(a/r), the neck, not the density, is the state
/// variable that the spread on density is missing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeckCollapse {
    /// The common range of a/r.
    pub neck_range: (f64, f64),
    pub eta_v_spread_median: f64,
    pub eta_v_spread_max: f64,
    pub eta_s_spread_median: f64,
    pub eta_s_spread_max: f64,
    /// Spread of a/r itself at equal density (over the common density range).
    pub neck_at_equal_density_spread_median: f64,
    pub points: usize,
}

/// The collapse on neck radius of several runs' windowed samples (those with both moduli positive
/// and a known neck radius); None when fewer than two runs have 3 such samples or the ranges do
/// not overlap. Each run's neck radius must grow along the run (it does: necks only grow).
pub fn collapse_on_neck(runs: &[Vec<RunSample>], points: usize) -> Option<NeckCollapse> {
    let usable: Vec<Vec<&RunSample>> = runs
        .iter()
        .map(|r| {
            r.iter()
                .filter(|s| s.neck_radius_over_r > 0.0 && s.eta_s_pa_s.is_some_and(|e| e > 0.0) && s.eta_v_pa_s.is_some_and(|e| e > 0.0))
                .collect::<Vec<_>>()
        })
        .filter(|v| v.len() >= 3)
        .collect();
    if usable.len() < 2 {
        return None;
    }
    let neck = |s: &RunSample| s.neck_radius_over_r;
    let curves = |x: fn(&RunSample) -> f64, y: fn(&RunSample) -> f64| -> Vec<(Vec<f64>, Vec<f64>)> {
        usable.iter().map(|r| curve(r, x, y)).collect()
    };
    let (range, vm, vx) = spread_over_common_range(&curves(neck, |s| s.eta_v_pa_s.unwrap_or(f64::NAN)), points)?;
    let (_, sm, sx) = spread_over_common_range(&curves(neck, |s| s.eta_s_pa_s.unwrap_or(f64::NAN)), points)?;
    let (_, nm, _) = spread_over_common_range(&curves(|s| s.relative_density, neck), points)?;
    Some(NeckCollapse {
        neck_range: range,
        eta_v_spread_median: vm,
        eta_v_spread_max: vx,
        eta_s_spread_median: sm,
        eta_s_spread_max: sx,
        neck_at_equal_density_spread_median: nm,
        points,
    })
}

/// Spread of the runs' moduli at `points` densities across their common range. Each run's
/// samples must be sorted by density with distinct densities; runs whose densities do not
/// overlap give an error.
pub fn collapse(runs: &[Vec<ModuliSample>], points: usize) -> Result<Collapse, String> {
    if runs.len() < 2 || runs.iter().any(|r| r.len() < 2) {
        return Err("the collapse measure needs at least 2 runs with 2 or more samples each".into());
    }
    let on_density = |pick: fn(&ModuliSample) -> f64| -> Vec<(Vec<f64>, Vec<f64>)> {
        runs.iter().map(|r| (r.iter().map(|s| s.relative_density).collect(), r.iter().map(pick).collect())).collect()
    };
    let eta_s = on_density(|s| s.eta_s_pa_s);
    let Some(((lo, hi), sm, sx)) = spread_over_common_range(&eta_s, points) else {
        let (lo, hi) = common_range(&eta_s);
        return Err(format!("the runs' density ranges do not overlap (common range [{lo:.4}, {hi:.4}])"));
    };
    let (_, vm, vx) = spread_over_common_range(&on_density(|s| s.eta_v_pa_s), points).expect("the same densities");
    Ok(Collapse {
        density_range: (lo, hi),
        eta_s_spread_median: sm,
        eta_s_spread_max: sx,
        eta_v_spread_median: vm,
        eta_v_spread_max: vx,
        points,
    })
}

/// Sorts samples by density and keeps one per distinct density (the later one).
pub fn sorted_unique(mut v: Vec<ModuliSample>) -> Vec<ModuliSample> {
    v.sort_by(|a, b| a.relative_density.total_cmp(&b.relative_density));
    v.dedup_by(|b, a| (b.relative_density - a.relative_density).abs() < 1e-12);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_geometric_mean_of_replicas_is_the_mean_of_their_logarithms_on_the_common_range() {
        // y = 2 eˣ and y = 8 eˣ (ln y linear, which the monotone cubic reproduces exactly), sampled
        // on different ranges; the mean curve is 4 eˣ on the common range [0.6, 0.9]
        let xa: Vec<f64> = (0..=8).map(|k| 0.5 + 0.05 * k as f64).collect();
        let xb: Vec<f64> = (0..=6).map(|k| 0.6 + 0.05 * k as f64).collect();
        let a = (xa.clone(), xa.iter().map(|x| 2.0 * x.exp()).collect::<Vec<_>>());
        let b = (xb.clone(), xb.iter().map(|x| 8.0 * x.exp()).collect::<Vec<_>>());
        let (x, y) = geometric_mean_curve(&[a.clone(), b], 7).unwrap();
        assert!((x[0] - 0.6).abs() < 1e-12 && (x[6] - 0.9).abs() < 1e-12);
        for (x, y) in x.iter().zip(&y) {
            assert!((y / (4.0 * x.exp()) - 1.0).abs() < 1e-9, "{x} {y}");
        }
        assert_eq!(geometric_mean_curve(std::slice::from_ref(&a), 7), Some(a.clone()));
        let far = (vec![0.95, 0.97], vec![1.0, 2.0]);
        assert_eq!(geometric_mean_curve(&[a, far], 7), None);
    }
    use crate::moduli::{ModuliSource, Skorokhod, TemperatureScaling};

    /// A die run made by the closed-form model: ρ̇ = ρ (P + σ_sint)/(η_v + 4η_s/3), with the
    /// wall stress of the model; the windowed extraction must return the model's moduli.
    #[test]
    fn recovers_the_moduli_of_a_synthetic_die_run() {
        let m = Skorokhod::new(4e10, 2.0, 4e-6, TemperatureScaling::None);
        let p = 30e6;
        let (mut rho, mut h, dt) = (0.6, 30e-6, 0.5);
        let mut s = DieSeries::default();
        for k in 0..4000 {
            let mo = m.moduli(rho, 1673.0);
            let (es, ev, ss) = (mo.eta_s_pa_s, mo.eta_v_pa_s, mo.sigma_sint_pa);
            let rate = rho * (p + ss) / (ev + 4.0 * es / 3.0);
            let sz = -p;
            let sr = ss + (ev - 2.0 * es / 3.0) / (ev + 4.0 * es / 3.0) * (sz - ss);
            s.time_s.push(k as f64 * dt);
            s.temperature_k.push(1673.0);
            s.relative_density.push(rho);
            s.punch_height_m.push(h);
            s.sigma_z_pa.push(sz);
            s.sigma_r_pa.push(sr);
            s.sigma_sint_pa.push(ss);
            // exact for this step to first order; the window fit is second order in dt
            let r_new = rho + rate * dt;
            h *= rho / r_new;
            rho = r_new;
        }
        let out = moduli_along_run(&s, 50.0, 15e-6, 0.0, 2000.0).unwrap();
        assert!(out.len() > 50);
        for x in &out {
            let mo = m.moduli(x.relative_density, 1673.0);
            assert!((x.eta_v_pa_s.unwrap() / mo.eta_v_pa_s - 1.0).abs() < 2e-3, "{x:?} vs {mo:?}");
            assert!((x.eta_s_pa_s.unwrap() / mo.eta_s_pa_s - 1.0).abs() < 2e-3, "{x:?} vs {mo:?}");
        }
        let samples = table_samples(&out);
        let c = collapse(&[sorted_unique(samples.clone()), sorted_unique(samples)], 10).unwrap();
        assert!(c.eta_v_spread_max < 1e-12);
    }

    /// The same die run on a heating ramp (5 K/s, α = 15e-6 1/K): the DEM's affine expansion
    /// lengthens the column by exp(ε_th) with ε_th = α (T − T0), recorded as `thermal_strain`,
    /// while ρ and the stresses follow the viscous flow alone. The moduli come back to 2e-3; the
    /// thermal rate, 7.5e-5 1/s, is comparable with the viscous one, so leaving it in would not.
    #[test]
    fn removes_the_measured_thermal_strain_of_an_expanding_die() {
        let m = Skorokhod::new(4e10, 2.0, 4e-6, TemperatureScaling::None);
        let p = 30e6;
        let (alpha, rate_t) = (15e-6, 5.0);
        let (mut rho, mut hv, dt) = (0.6, 30e-6, 0.5);
        let mut s = DieSeries::default();
        for k in 0..4000 {
            let t = k as f64 * dt;
            let mo = m.moduli(rho, 1673.0);
            let (es, ev, ss) = (mo.eta_s_pa_s, mo.eta_v_pa_s, mo.sigma_sint_pa);
            let rate = rho * (p + ss) / (ev + 4.0 * es / 3.0);
            let sz = -p;
            let sr = ss + (ev - 2.0 * es / 3.0) / (ev + 4.0 * es / 3.0) * (sz - ss);
            let eth = alpha * rate_t * t;
            s.time_s.push(t);
            s.temperature_k.push(293.0 + rate_t * t);
            s.relative_density.push(rho);
            s.punch_height_m.push(hv * eth.exp());
            s.sigma_z_pa.push(sz);
            s.sigma_r_pa.push(sr);
            s.sigma_sint_pa.push(ss);
            s.thermal_strain.push(eth);
            let r_new = rho + rate * dt;
            hv *= rho / r_new;
            rho = r_new;
        }
        let out = moduli_along_run(&s, 50.0, alpha, 0.0, 2000.0).unwrap();
        assert!(out.len() > 50);
        for x in &out {
            let mo = m.moduli(x.relative_density, 1673.0);
            assert!((x.eta_v_pa_s.unwrap() / mo.eta_v_pa_s - 1.0).abs() < 2e-3, "{x:?} vs {mo:?}");
            assert!((x.eta_s_pa_s.unwrap() / mo.eta_s_pa_s - 1.0).abs() < 2e-3, "{x:?} vs {mo:?}");
        }
        // Without the thermal strain the same series gives moduli off by tens of percent.
        let mut blind = s.clone();
        blind.thermal_strain.clear();
        let wrong = moduli_along_run(&blind, 50.0, 0.0, 0.0, 2000.0).unwrap();
        let x = &wrong[wrong.len() / 2];
        let mo = m.moduli(x.relative_density, 1673.0);
        assert!((x.eta_v_pa_s.unwrap() / mo.eta_v_pa_s - 1.0).abs() > 0.1, "{x:?}");
    }

    #[test]
    fn collapse_measures_a_known_offset() {
        let mk = |f: f64| -> Vec<ModuliSample> {
            (0..10)
                .map(|k| {
                    let r = 0.6 + 0.03 * k as f64;
                    ModuliSample { relative_density: r, eta_s_pa_s: f * r, eta_v_pa_s: f * r / (1.0 - r), sigma_sint_pa: 1e6 }
                })
                .collect()
        };
        // Two runs differing by a factor 1.1 everywhere: spread (1.1 − 1)/sqrt(1.1).
        let c = collapse(&[mk(1.0), mk(1.1)], 8).unwrap();
        let expect = 0.1 / 1.1f64.sqrt();
        assert!((c.eta_s_spread_median - expect).abs() < 1e-12 && (c.eta_v_spread_max - expect).abs() < 1e-12, "{c:?}");
        assert!(collapse(&[mk(1.0)], 8).is_err());
    }

    /// Runs whose η_v = C (a/r)⁴ but whose necks at equal density differ by a factor f per run:
    /// on density they spread by (f⁴ − 1)/f² (two runs), on neck radius not at all.
    #[test]
    fn collapse_on_neck_finds_the_state_variable() {
        let run = |f: f64| -> Vec<RunSample> {
            (0..12)
                .map(|k| {
                    let rho = 0.58 + 0.01 * k as f64;
                    let a = f * (0.3 + 2.0 * (rho - 0.58));
                    RunSample {
                        time_s: k as f64,
                        temperature_k: 1673.0,
                        relative_density: rho,
                        sigma_z_pa: -1e7,
                        sigma_r_pa: -5e6,
                        sigma_sint_pa: 1e6,
                        strain_rate_z_per_s: -1e-4,
                        eta_s_pa_s: Some(3e10 * a * a),
                        eta_v_pa_s: Some(2e12 * a.powi(4)),
                        stress_change: 0.0,
                        neck_radius_over_r: a,
                    }
                })
                .collect()
        };
        let runs = [run(1.0), run(1.05)];
        let c = collapse_on_neck(&runs, 8).unwrap();
        // the runs' a/r grids differ, so the residue is the monotone cubic's interpolation error
        // of ln a⁴ between samples 0.02 apart (~1e-4), against 0.2 on density
        assert!(c.eta_v_spread_max < 1e-3 && c.eta_s_spread_max < 1e-3, "{c:?}");
        let nd = 0.05 / 1.05f64.sqrt();
        assert!((c.neck_at_equal_density_spread_median - nd).abs() < 1e-9, "{c:?}");
        let on_density = collapse(&runs.iter().map(|r| sorted_unique(table_samples(r))).collect::<Vec<_>>(), 8).unwrap();
        let expect = (1.05f64.powi(4) - 1.0) / 1.05f64.powi(2);
        assert!((on_density.eta_v_spread_median - expect).abs() < 1e-9, "{on_density:?}");
        // without necks there is nothing to say
        let bare: Vec<Vec<RunSample>> =
            runs.iter().map(|r| r.iter().map(|s| RunSample { neck_radius_over_r: f64::NAN, ..*s }).collect()).collect();
        assert!(collapse_on_neck(&bare, 8).is_none());
    }
}
