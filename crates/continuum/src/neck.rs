//! The mean neck radius a/r as a second state variable of the moduli (issue 16; docs/rve.md).
//!
//! The RVE die path at 5, 15 and 30 MPa does not give one η_v(ρ): at equal density the 5 MPa
//! cells are ~12 % stiffer, the same for every seed, and their necks are larger (a/r higher by
//! ~0.015). Two measurements make a/r usable as a state variable without a rate law of its own:
//! - at fixed ρ, ln η is linear in ln(a/r) across the pressures, with one exponent m over the
//!   density range (η_v: m ≈ 2.9 at ρ 0.70 and at 0.76), and
//! - along each run a/r runs nearly parallel to the pooled mean neck ā(ρ) of the table: the
//!   offset δ = a/r − ā(ρ) is set early (by the pressure during heating) and then drifts by about
//!   +0.01 over the moduli windows, alike for every run (+0.009 to +0.016, 1000 spheres,
//!   5/15/30 MPa; the differences between runs change by < 0.008).
//!
//! So a material point is described by (ρ, δ) with δ kept at its initial value (the drift is the
//! approximation; the RVE study's closure with it measures what it costs), and its moduli are the
//! table's scaled by (1 + δ/ā(ρ))^m. With δ = 0 they are the table's own.
//!
//! The table carries ā(ρ) and the exponents in its provenance parameters (`neck_radius_over_r`,
//! one per row, `eta_v_neck_exponent`, `eta_s_neck_exponent`; written by `sinter moduli` for an
//! RVE study), and a `sinter macro` case with `material.initial_neck_radius_over_r` uses them.

use crate::moduli::{Moduli, ModuliSource, Pchip};
use crate::table::ModuliTable;
use serde::{Deserialize, Serialize};

/// The neck dependence of a moduli table: ā(ρ) and the exponents of η_v and η_s in a/r at fixed ρ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeckDependence {
    /// Densities and the mean a/r of the samples pooled into the table's rows there.
    pub relative_density: Vec<f64>,
    pub neck_radius_over_r: Vec<f64>,
    /// ∂ ln η_v / ∂ ln(a/r) at fixed ρ.
    pub eta_v_exponent: f64,
    /// ∂ ln η_s / ∂ ln(a/r) at fixed ρ.
    pub eta_s_exponent: f64,
}

impl NeckDependence {
    /// ā(ρ), monotone cubic through the rows, clamped at the ends.
    pub fn mean_neck(&self) -> Pchip {
        Pchip::new(self.relative_density.clone(), self.neck_radius_over_r.clone())
    }

    /// The offset δ = a/r − ā(ρ) of a state.
    pub fn offset(&self, rho: f64, neck_radius_over_r: f64) -> f64 {
        neck_radius_over_r - self.mean_neck().eval(rho)
    }

    /// The neck dependence a table carries in its provenance parameters; None when it carries
    /// none of them, an error naming the parameter when it carries some but not all, or they do
    /// not fit the rows.
    pub fn from_table(table: &ModuliTable) -> Result<Option<NeckDependence>, String> {
        let p = &table.provenance.parameters;
        let keys = ["neck_radius_over_r", "eta_v_neck_exponent", "eta_s_neck_exponent"];
        if keys.iter().all(|k| !p.contains_key(*k)) {
            return Ok(None);
        }
        let number = |k: &str| -> Result<f64, String> {
            match p.get(k) {
                Some(toml::Value::Float(x)) if x.is_finite() => Ok(*x),
                Some(toml::Value::Integer(x)) => Ok(*x as f64),
                Some(v) => Err(format!("provenance parameter `{k}` is {v}, expected a number")),
                None => Err(format!("provenance parameter `{k}` is missing (the table gives the neck dependence only in part)")),
            }
        };
        let necks: Vec<f64> = match p.get(keys[0]) {
            Some(toml::Value::Array(a)) => a
                .iter()
                .map(|v| match v {
                    toml::Value::Float(x) if *x > 0.0 && *x < 1.0 => Ok(*x),
                    _ => Err(format!("provenance parameter `{}` has {v}, expected a/r in (0, 1)", keys[0])),
                })
                .collect::<Result<_, _>>()?,
            Some(v) => return Err(format!("provenance parameter `{}` is {v}, expected one a/r per row", keys[0])),
            None => {
                return Err(format!("provenance parameter `{}` is missing (the table gives the neck dependence only in part)", keys[0]))
            }
        };
        if necks.len() != table.samples.len() {
            return Err(format!("provenance parameter `{}` has {} values for {} rows", keys[0], necks.len(), table.samples.len()));
        }
        Ok(Some(NeckDependence {
            relative_density: table.samples.iter().map(|s| s.relative_density).collect(),
            neck_radius_over_r: necks,
            eta_v_exponent: number(keys[1])?,
            eta_s_exponent: number(keys[2])?,
        }))
    }
}

/// Least-squares slope through the origin of y on x: the exponent m in ln(η/η_table) = m ln(a/ā).
/// None with fewer than 3 points or no spread in x.
pub fn exponent_through_origin(points: &[(f64, f64)]) -> Option<f64> {
    let sxx: f64 = points.iter().map(|p| p.0 * p.0).sum();
    let sxy: f64 = points.iter().map(|p| p.0 * p.1).sum();
    (points.len() >= 3 && sxx > 0.0 && sxy.is_finite()).then(|| sxy / sxx)
}

/// A moduli source for a material point whose necks sit `offset` (δ) above the table's mean
/// neck ā(ρ): η_v and η_s of `base` times (1 + δ/ā(ρ))^m; σ_sint as the base's.
pub struct NeckOffsetModuli {
    base: Box<dyn ModuliSource>,
    mean_neck: Pchip,
    dependence: NeckDependence,
    offset: f64,
}

impl NeckOffsetModuli {
    pub fn new(base: Box<dyn ModuliSource>, dependence: NeckDependence, offset: f64) -> Self {
        NeckOffsetModuli { base, mean_neck: dependence.mean_neck(), dependence, offset }
    }

    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// (1 + δ/ā(ρ)): the state's neck over the table's at ρ.
    pub fn neck_ratio(&self, rho: f64) -> f64 {
        1.0 + self.offset / self.mean_neck.eval(rho)
    }
}

impl ModuliSource for NeckOffsetModuli {
    fn moduli(&self, rho: f64, t_k: f64) -> Moduli {
        let m = self.base.moduli(rho, t_k);
        let q = self.neck_ratio(rho);
        Moduli {
            eta_s_pa_s: m.eta_s_pa_s * q.powf(self.dependence.eta_s_exponent),
            eta_v_pa_s: m.eta_v_pa_s * q.powf(self.dependence.eta_v_exponent),
            sigma_sint_pa: m.sigma_sint_pa,
        }
    }

    fn describe(&self) -> String {
        format!(
            "{} with necks δ = {:+.4} off the table's mean a/r (η_v ∝ (a/r)^{:.2}, η_s ∝ (a/r)^{:.2} at fixed ρ)",
            self.base.describe(),
            self.offset,
            self.dependence.eta_v_exponent,
            self.dependence.eta_s_exponent
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::moduli::{Skorokhod, TemperatureScaling};

    #[test]
    fn the_exponent_is_recovered_from_states_off_the_mean_neck() {
        // η = η_table(ρ) (a/ā)^2.9 exactly: the slope through the origin is 2.9
        let pts: Vec<(f64, f64)> = [0.97f64, 0.99, 1.02, 1.04].iter().map(|q| (q.ln(), 2.9 * q.ln())).collect();
        assert!((exponent_through_origin(&pts).unwrap() - 2.9).abs() < 1e-12);
        assert_eq!(exponent_through_origin(&pts[..2]), None);
        assert_eq!(exponent_through_origin(&[(0.0, 1.0); 4]), None);
    }

    #[test]
    fn necks_above_the_mean_stiffen_the_point_by_the_power_law_and_zero_offset_is_the_table() {
        let base = Skorokhod::new(1e10, 2.0, 2e-6, TemperatureScaling::None);
        let dep = NeckDependence {
            relative_density: vec![0.6, 0.7, 0.8, 0.9],
            neck_radius_over_r: vec![0.3, 0.4, 0.5, 0.6],
            eta_v_exponent: 3.0,
            eta_s_exponent: 1.0,
        };
        let at = |d: f64| NeckOffsetModuli::new(Box::new(base), dep.clone(), d).moduli(0.7, 1673.0);
        let (m0, m1) = (base.moduli(0.7, 1673.0), at(0.02));
        assert_eq!(at(0.0), m0);
        // at ρ 0.7, ā = 0.4: a/r 0.42 is 1.05 ā
        assert!((m1.eta_v_pa_s / m0.eta_v_pa_s - 1.05f64.powi(3)).abs() < 1e-12);
        assert!((m1.eta_s_pa_s / m0.eta_s_pa_s - 1.05).abs() < 1e-12);
        assert_eq!(m1.sigma_sint_pa, m0.sigma_sint_pa);
        assert!((dep.offset(0.8, 0.52) - 0.02).abs() < 1e-12);
    }
}
