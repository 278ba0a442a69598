//! The Arrhenius law D(T) = D0 exp(−Q/(R T)) and its weighted least-squares fit.
//!
//! The fit is linear in (ln D, 1/T): ln D = ln D0 − (Q/R)(1/T). With per-point errors σ_D the
//! weights are 1/σ_lnD² with σ_lnD = σ_D/D (first order), and the parameter covariance is taken
//! as absolute (σ are standard errors); without errors the points are weighted equally and the
//! covariance is scaled by the residual variance (n − 2 degrees of freedom).

use crate::constants::R_GAS_J_PER_MOL_K;
use crate::error::InputError;
use crate::io::{fmt_num, Table};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// D0 in m²/s, Q in J/mol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arrhenius {
    pub d0_m2_s: f64,
    pub q_j_mol: f64,
}

impl Arrhenius {
    pub fn new(d0_m2_s: f64, q_j_mol: f64) -> Self {
        Arrhenius { d0_m2_s, q_j_mol }
    }
    pub fn from_kj_mol(d0_m2_s: f64, q_kj_mol: f64) -> Self {
        Arrhenius { d0_m2_s, q_j_mol: q_kj_mol * 1e3 }
    }
    /// D at absolute temperature `t_k`, in m²/s.
    pub fn eval(&self, t_k: f64) -> f64 {
        self.d0_m2_s * (-self.q_j_mol / (R_GAS_J_PER_MOL_K * t_k)).exp()
    }
    pub fn q_kj_mol(&self) -> f64 {
        self.q_j_mol / 1e3
    }
}

/// One measurement: temperature, D, and optionally its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArrheniusPoint {
    pub t_k: f64,
    pub d_m2_s: f64,
    pub d_err_m2_s: Option<f64>,
}

/// Result of [`fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArrheniusFit {
    pub law: Arrhenius,
    /// Standard error of D0 (delta method from ln D0), m²/s.
    pub d0_se_m2_s: f64,
    /// Standard error of ln D0.
    pub ln_d0_se: f64,
    /// Standard error of Q, J/mol.
    pub q_se_j_mol: f64,
    /// Covariance matrix of (ln D0, Q [J/mol]).
    pub covariance_ln_d0_q: [[f64; 2]; 2],
    /// Correlation between ln D0 and Q.
    pub correlation: f64,
    pub points: usize,
    pub weighted: bool,
    /// χ² / (n − 2) for weighted fits (≈ 1 when the errors are right); residual variance otherwise.
    pub reduced_chi2: f64,
}

impl ArrheniusFit {
    /// The Birge ratio √max(1, χ²/(n − 2)) of a weighted fit with at least one degree of freedom,
    /// else 1. The standard errors above take the points' errors as given; when the points
    /// scatter about the line more than those errors allow (MD block errors understate the
    /// run-to-run scatter of a grain boundary's D, docs/diffusion.md), the errors scaled by this
    /// factor are the ones to quote. An unweighted fit's errors already come from the scatter.
    pub fn birge_ratio(&self) -> f64 {
        if self.weighted && self.points > 2 {
            self.reduced_chi2.max(1.0).sqrt()
        } else {
            1.0
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("an Arrhenius fit needs at least 2 points at 2 different temperatures, got {0}")]
    TooFewPoints(usize),
    #[error("point {index}: {message}")]
    BadPoint { index: usize, message: String },
    #[error("all points are at the same temperature; Q cannot be determined")]
    Degenerate,
    #[error("{0}")]
    NotFinite(String),
}

/// Reads D(T) points from a CSV with columns `T_K`, `D_m2_s` and optionally `D_err_m2_s`.
pub fn read_points(path: &Path) -> Result<Vec<ArrheniusPoint>, InputError> {
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Read { path: path.to_path_buf(), source })?;
    parse_points(&text, path)
}

/// The columns of a D(T) table: (name, the name before issue 20's unit convention, which is
/// still read).
pub const POINT_COLUMNS: [(&str, &str); 3] = [("temperature_k", "T_K"), ("d_m2_per_s", "D_m2_s"), ("d_err_m2_per_s", "D_err_m2_s")];

/// Parses D(T) points (columns `temperature_k`, `d_m2_per_s` and optionally `d_err_m2_per_s`,
/// or the older `T_K`, `D_m2_s`, `D_err_m2_s`); every row is checked (T > 0 K; D and its error
/// positive, normal numbers) and a bad one is named by its line.
pub fn parse_points(text: &str, file: &Path) -> Result<Vec<ArrheniusPoint>, InputError> {
    let all: Vec<&str> = POINT_COLUMNS.iter().flat_map(|(n, o)| [*n, *o]).collect();
    let (t, lines) = Table::parse_csv_lines(text, file, &[], &all)?;
    // (index, the name as in the file) of a column by either name
    let col = |k: usize| {
        let (n, o) = POINT_COLUMNS[k];
        t.column_index(n).map(|i| (i, n)).or_else(|| t.column_index(o).map(|i| (i, o)))
    };
    let header_line = text.lines().position(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#')).map_or(1, |i| i + 1);
    let need = |k: usize| {
        col(k).ok_or_else(|| InputError::Table {
            file: file.to_path_buf(),
            line: header_line,
            message: format!(
                "missing column `{}` (or `{}`); the header is `{}`",
                POINT_COLUMNS[k].0,
                POINT_COLUMNS[k].1,
                t.columns.join(",")
            ),
        })
    };
    let ((it, tn), (id, dn), ie) = (need(0)?, need(1)?, col(2));
    let mut out = Vec::with_capacity(t.rows.len());
    for (r, &line) in t.rows.iter().zip(&lines) {
        let bad = |message: String| InputError::Table { file: file.to_path_buf(), line, message };
        let p = ArrheniusPoint { t_k: r[it], d_m2_s: r[id], d_err_m2_s: ie.map(|(i, _)| r[i]) };
        if p.t_k.is_nan() || p.t_k <= 0.0 {
            return Err(bad(format!("{tn} = {} is not a positive absolute temperature (K)", fmt_num(p.t_k))));
        }
        if let Some(m) = diffusivity_problem(p.d_m2_s) {
            return Err(bad(format!("{dn} = {}: {m}", fmt_num(p.d_m2_s))));
        }
        if let (Some(e), Some((_, en))) = (p.d_err_m2_s, ie) {
            if let Some(m) = diffusivity_problem(e) {
                return Err(bad(format!("{en} = {}: {m}", fmt_num(e))));
            }
        }
        out.push(p);
    }
    Ok(out)
}

/// Why `d` cannot be a diffusivity on a log scale, if it cannot: it must be positive, finite and
/// a normal double (a subnormal such as 1e-320 is no physical D, and its logarithm drove D0 to
/// infinity in a fit).
fn diffusivity_problem(d: f64) -> Option<&'static str> {
    if !(d > 0.0 && d.is_finite()) {
        Some("expected a positive number in m²/s (ln D is undefined otherwise)")
    } else if !d.is_normal() {
        Some("expected a positive number in m²/s above 2.2e-308 (this is a subnormal double, not a diffusivity)")
    } else {
        None
    }
}

/// Weighted least-squares fit of ln D against 1/T.
pub fn fit(points: &[ArrheniusPoint]) -> Result<ArrheniusFit, FitError> {
    if points.len() < 2 {
        return Err(FitError::TooFewPoints(points.len()));
    }
    let weighted = points.iter().any(|p| p.d_err_m2_s.is_some());
    let mut xs = Vec::with_capacity(points.len());
    let mut ys = Vec::with_capacity(points.len());
    let mut ws = Vec::with_capacity(points.len());
    for (index, p) in points.iter().enumerate() {
        let bad = |message: String| FitError::BadPoint { index, message };
        if !(p.t_k.is_finite() && p.t_k > 0.0) {
            return Err(bad(format!("temperature {} K is not a positive absolute temperature", p.t_k)));
        }
        if let Some(m) = diffusivity_problem(p.d_m2_s) {
            return Err(bad(format!("D = {} m²/s: {m}", fmt_num(p.d_m2_s))));
        }
        let w = if weighted {
            match p.d_err_m2_s {
                Some(e) if diffusivity_problem(e).is_none() => {
                    let s = e / p.d_m2_s;
                    1.0 / (s * s)
                }
                Some(e) => return Err(bad(format!("error {e} m²/s is not positive"))),
                None => return Err(bad("has no error while other points do; give D_err for all or none".into())),
            }
        } else {
            1.0
        };
        xs.push(1.0 / p.t_k);
        ys.push(p.d_m2_s.ln());
        ws.push(w);
    }
    let sw: f64 = ws.iter().sum();
    let xm = xs.iter().zip(&ws).map(|(x, w)| w * x).sum::<f64>() / sw;
    let ym = ys.iter().zip(&ws).map(|(y, w)| w * y).sum::<f64>() / sw;
    // Centred sums keep the 2×2 problem well conditioned (1/T varies by a few % only).
    let mut sxx = 0.0;
    let mut sxy = 0.0;
    for i in 0..xs.len() {
        let dx = xs[i] - xm;
        sxx += ws[i] * dx * dx;
        sxy += ws[i] * dx * (ys[i] - ym);
    }
    if sxx <= 1e-30 * xm * xm * sw {
        return Err(FitError::Degenerate);
    }
    let slope = sxy / sxx;
    let intercept = ym - slope * xm;
    let chi2: f64 = (0..xs.len()).map(|i| ws[i] * (ys[i] - intercept - slope * xs[i]).powi(2)).sum();
    let dof = xs.len() as f64 - 2.0;
    let reduced_chi2 = if dof > 0.0 { chi2 / dof } else { 0.0 };
    let scale = if weighted { 1.0 } else { reduced_chi2 };
    // Covariance of (intercept, slope) in the centred parametrisation, moved to x = 0.
    let var_slope = scale / sxx;
    let var_icpt = scale * (1.0 / sw + xm * xm / sxx);
    let cov_is = -scale * xm / sxx;
    let r = R_GAS_J_PER_MOL_K;
    let q = -slope * r;
    let d0 = intercept.exp();
    let cov = [[var_icpt, -r * cov_is], [-r * cov_is, r * r * var_slope]];
    let correlation = if var_icpt > 0.0 && var_slope > 0.0 { cov[0][1] / (cov[0][0] * cov[1][1]).sqrt() } else { 0.0 };
    // Points that span hundreds of orders of magnitude over a narrow 1/T range give an intercept
    // beyond f64 (D0 = inf or 0): no law to report.
    if !(d0.is_finite() && d0 > 0.0 && q.is_finite() && var_icpt.is_finite() && var_slope.is_finite()) {
        let (dmin, dmax) = points.iter().fold((f64::INFINITY, 0f64), |(a, b), p| (a.min(p.d_m2_s), b.max(p.d_m2_s)));
        return Err(FitError::NotFinite(format!(
            "the fit gives D0 = {} m²/s (ln D0 = {}), Q = {} J/mol: not a usable law; the points span D = {} .. {} m²/s, \
             {:.0} orders of magnitude (check the units of D and T)",
            fmt_num(d0),
            fmt_num(intercept),
            fmt_num(q),
            fmt_num(dmin),
            fmt_num(dmax),
            (dmax / dmin).log10()
        )));
    }
    Ok(ArrheniusFit {
        law: Arrhenius::new(d0, q),
        d0_se_m2_s: d0 * var_icpt.sqrt(),
        ln_d0_se: var_icpt.sqrt(),
        q_se_j_mol: cov[1][1].sqrt(),
        covariance_ln_d0_q: cov,
        correlation,
        points: xs.len(),
        weighted,
        reduced_chi2,
    })
}

/// A named row of the paper's Table 1 (grain-boundary diffusivity from MD).
#[derive(Debug, Clone, Copy)]
pub struct Table1Row {
    pub boundary: &'static str,
    pub law: Arrhenius,
}

/// Rojek et al., Table 1: grain-boundary diffusivity of B2 NiAl bicrystals from MD (EAM2009).
pub const TABLE1: [Table1Row; 3] = [
    Table1Row { boundary: "[100-110]", law: Arrhenius { d0_m2_s: 3.66e-7, q_j_mol: 208e3 } },
    Table1Row { boundary: "[100-111]", law: Arrhenius { d0_m2_s: 1.94e-5, q_j_mol: 214e3 } },
    Table1Row { boundary: "[110-111]", law: Arrhenius { d0_m2_s: 1.73e-5, q_j_mol: 218e3 } },
];

/// The paper's "average" of Table 1 used as the DEM's initial guess: D0 = 1.24e-5 m²/s (the
/// arithmetic mean of the rows' D0, rounded as the paper gives it), Q = 213 kJ/mol.
pub const TABLE1_AVERAGE: Arrhenius = Arrhenius { d0_m2_s: 1.24e-5, q_j_mol: 213e3 };

/// The paper's fit to the experiment: D0b = 9e-5 m²/s, Q = 213 kJ/mol.
pub const PAPER_CALIBRATED: Arrhenius = Arrhenius { d0_m2_s: 9e-5, q_j_mol: 213e3 };

/// The temperatures of the paper's MD study, K.
pub const PAPER_TEMPERATURES_K: [f64; 3] = [1573.0, 1623.0, 1673.0];

/// An Arrhenius plot (log D against 10⁴/T): measured points, fitted laws, and optionally the
/// paper's Table 1 rows as dashed lines for comparison, over `t_range_k`.
pub fn figure(
    title: &str,
    data: &[(String, Vec<ArrheniusPoint>)],
    laws: &[(String, Arrhenius)],
    show_table1: bool,
    t_range_k: (f64, f64),
) -> crate::plot::Figure {
    use crate::plot::{Figure, Series, Style};
    let mut f = Figure::new(title, "10⁴/T [1/K]", "D [m²/s]").log_y();
    let line = |law: &Arrhenius| -> Vec<(f64, f64)> {
        (0..=20)
            .map(|k| {
                let t = t_range_k.0 + (t_range_k.1 - t_range_k.0) * k as f64 / 20.0;
                (1e4 / t, law.eval(t))
            })
            .collect()
    };
    let mut color = 0;
    for (label, pts) in data {
        f.add(Series::new(label.clone(), pts.iter().map(|p| (1e4 / p.t_k, p.d_m2_s)).collect(), Style::Points).color(color));
        color += 1;
    }
    for (label, law) in laws {
        f.add(Series::new(label.clone(), line(law), Style::Line).color(color));
        color += 1;
    }
    if show_table1 {
        for row in TABLE1 {
            let label = format!("Table 1 {}: D0={:.3e}, Q={:.0} kJ/mol", row.boundary, row.law.d0_m2_s, row.law.q_kj_mol());
            f.add(Series::new(label, line(&row.law), Style::Dashed).color(color));
            color += 1;
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn pts(law: &Arrhenius, ts: &[f64]) -> Vec<ArrheniusPoint> {
        ts.iter().map(|&t| ArrheniusPoint { t_k: t, d_m2_s: law.eval(t), d_err_m2_s: None }).collect()
    }

    #[test]
    fn exact_points_recover_each_table1_row() {
        for row in TABLE1 {
            let f = fit(&pts(&row.law, &PAPER_TEMPERATURES_K)).unwrap();
            assert!((f.law.d0_m2_s / row.law.d0_m2_s - 1.0).abs() < 1e-9, "{}", row.boundary);
            assert!((f.law.q_j_mol / row.law.q_j_mol - 1.0).abs() < 1e-10, "{}", row.boundary);
            assert!(f.q_se_j_mol < 1e-3);
        }
    }

    #[test]
    fn table1_average_is_mean_of_rows() {
        let mean_d0 = TABLE1.iter().map(|r| r.law.d0_m2_s).sum::<f64>() / 3.0;
        let mean_q = TABLE1.iter().map(|r| r.law.q_j_mol).sum::<f64>() / 3.0;
        assert!((mean_d0 - TABLE1_AVERAGE.d0_m2_s).abs() < 0.005e-5);
        assert!((mean_q - TABLE1_AVERAGE.q_j_mol).abs() < 1e3 / 3.0 + 1e-9);
    }

    /// Synthetic data with known D0, Q and 10 % log-normal noise: over many independent data
    /// sets the true values fall within 1 σ about 68 % of the time and within 3 σ nearly always,
    /// for both the weighted (known errors) and the unweighted (residual-scaled) fit.
    #[test]
    fn noisy_fit_recovers_truth_within_reported_error() {
        let truth = Arrhenius::from_kj_mol(2.5e-5, 210.0);
        let ts: Vec<f64> = (0..8).map(|i| 1500.0 + 30.0 * i as f64).collect();
        let sigma = 0.10;
        let noise: Normal<f64> = Normal::new(0.0, sigma).unwrap();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(42);
        for weighted in [true, false] {
            let trials = 400;
            let (mut within1, mut within3) = (0, 0);
            for _ in 0..trials {
                let p: Vec<_> = ts
                    .iter()
                    .map(|&t| {
                        let d = truth.eval(t) * noise.sample(&mut rng).exp();
                        ArrheniusPoint { t_k: t, d_m2_s: d, d_err_m2_s: weighted.then_some(sigma * d) }
                    })
                    .collect();
                let f = fit(&p).unwrap();
                let zq = (f.law.q_j_mol - truth.q_j_mol) / f.q_se_j_mol;
                let zd = (f.law.d0_m2_s.ln() - truth.d0_m2_s.ln()) / f.ln_d0_se;
                if zq.abs() < 1.0 {
                    within1 += 1;
                }
                if zq.abs() < 3.0 && zd.abs() < 3.5 {
                    within3 += 1;
                }
                assert!(f.correlation > 0.99, "ln D0 and Q are strongly correlated over a narrow T range");
            }
            let frac1 = within1 as f64 / trials as f64;
            // Weighted: exact Gaussian, 68.3 %; unweighted: Student t with 6 dof, ~64 %.
            assert!((0.58..0.76).contains(&frac1), "weighted={weighted}: {frac1}");
            assert!(within3 as f64 / trials as f64 > 0.96, "weighted={weighted}: {within3}");
        }
    }

    /// Errors that understate the scatter 3× (as one MD run's block errors understate the
    /// seed-to-seed scatter of a boundary's D): the fit's own Q error then covers the truth in
    /// about a quarter of the data sets, the Birge-scaled one in about 64 % (Student's t with the
    /// fit's 6 degrees of freedom); with right errors the scale only widens (1σ coverage ≥ 68 %).
    #[test]
    fn the_birge_ratio_restores_the_coverage_of_understated_errors() {
        let truth = Arrhenius::from_kj_mol(2.5e-5, 210.0);
        let ts: Vec<f64> = (0..8).map(|i| 1500.0 + 30.0 * i as f64).collect();
        let sigma = 0.30;
        let noise: Normal<f64> = Normal::new(0.0, sigma).unwrap();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for (stated, raw_range, scaled_range) in [(sigma / 3.0, 0.15..0.40, 0.56..0.74), (sigma, 0.60..0.76, 0.66..0.86)] {
            let trials = 600;
            let (mut raw, mut scaled) = (0, 0);
            for _ in 0..trials {
                let p: Vec<_> = ts
                    .iter()
                    .map(|&t| {
                        let d = truth.eval(t) * noise.sample(&mut rng).exp();
                        ArrheniusPoint { t_k: t, d_m2_s: d, d_err_m2_s: Some(stated * d) }
                    })
                    .collect();
                let f = fit(&p).unwrap();
                let z = ((f.law.q_j_mol - truth.q_j_mol) / f.q_se_j_mol).abs();
                raw += (z < 1.0) as usize;
                scaled += (z < f.birge_ratio()) as usize;
            }
            let (raw, scaled) = (raw as f64 / trials as f64, scaled as f64 / trials as f64);
            assert!(raw_range.contains(&raw), "stated error {stated}: unscaled 1σ coverage {raw}");
            assert!(scaled_range.contains(&scaled), "stated error {stated}: Birge-scaled 1σ coverage {scaled}");
        }
        // no degrees of freedom, or no stated errors: no scale
        let two = [
            ArrheniusPoint { t_k: 1500.0, d_m2_s: 1e-12, d_err_m2_s: Some(1e-15) },
            ArrheniusPoint { t_k: 1600.0, d_m2_s: 1e-11, d_err_m2_s: Some(1e-14) },
        ];
        assert_eq!(fit(&two).unwrap().birge_ratio(), 1.0);
    }

    /// Issue 13: a point at D = 1e-320 gave D0 = inf with exit 0. Subnormal, zero, negative,
    /// infinite and NaN diffusivities and non-positive temperatures are refused by row, and a fit
    /// whose result is not finite is refused as a whole.
    #[test]
    fn extreme_points_are_refused_never_an_infinite_d0() {
        let f = Path::new("d.csv");
        let good = "T_K,D_m2_s\n1573,1e-13\n1623,2e-13\n1673,3.5e-13\n";
        assert_eq!(parse_points(good, f).unwrap().len(), 3);
        // issue 20's names read the same points as the older ones
        let renamed = good.replace("T_K,D_m2_s", "temperature_k,d_m2_per_s");
        assert_eq!(parse_points(&renamed, f).unwrap(), parse_points(good, f).unwrap());
        let e = parse_points("temperature_k\n1573\n", f).unwrap_err().to_string();
        assert!(e.contains("d.csv:1") && e.contains("missing column `d_m2_per_s` (or `D_m2_s`)"), "{e}");
        for (from, to, line, needle) in [
            ("1623,2e-13", "1623,1e-320", 3, "D_m2_s = 1e-320: expected a positive number in m²/s above 2.2e-308"),
            ("1623,2e-13", "1623,0", 3, "D_m2_s = 0: expected a positive number"),
            ("1623,2e-13", "1623,-2e-13", 3, "D_m2_s = -2e-13: expected a positive number"),
            ("1623,2e-13", "1623,inf", 3, "is not finite"),
            ("1623,2e-13", "1623,NaN", 3, "is not finite"),
            ("1573,1e-13", "0,1e-13", 2, "T_K = 0 is not a positive absolute temperature"),
            ("1573,1e-13", "-5,1e-13", 2, "T_K = -5 is not a positive absolute temperature"),
        ] {
            let e = parse_points(&good.replace(from, to), f).unwrap_err().to_string();
            assert!(e.starts_with(&format!("d.csv:{line}: ")) && e.contains(needle), "{e}");
        }
        let e = parse_points("T_K,D_m2_s,D_err_m2_s\n1573,1e-13,0\n1623,2e-13,1e-14\n", f).unwrap_err().to_string();
        assert!(e.starts_with("d.csv:2: D_err_m2_s = 0"), "{e}");
        // the fit itself: 1e-300 next to 1e-13 a few kelvin apart puts D0 beyond f64
        let p = [
            ArrheniusPoint { t_k: 1573.0, d_m2_s: 1e-300, d_err_m2_s: None },
            ArrheniusPoint { t_k: 1574.0, d_m2_s: 1e-13, d_err_m2_s: None },
        ];
        let e = fit(&p).unwrap_err();
        assert!(matches!(e, FitError::NotFinite(_)) && e.to_string().contains("D0 = inf"), "{e}");
        let p = [
            ArrheniusPoint { t_k: 1573.0, d_m2_s: 1e-320, d_err_m2_s: None },
            ArrheniusPoint { t_k: 1673.0, d_m2_s: 1e-13, d_err_m2_s: None },
        ];
        assert!(matches!(fit(&p), Err(FitError::BadPoint { index: 0, .. })));
    }

    #[test]
    fn bad_points_are_named() {
        let law = TABLE1_AVERAGE;
        let mut p = pts(&law, &PAPER_TEMPERATURES_K);
        p[1].t_k = -10.0;
        assert!(matches!(fit(&p), Err(FitError::BadPoint { index: 1, .. })));
        let mut p = pts(&law, &PAPER_TEMPERATURES_K);
        p[2].d_m2_s = 0.0;
        assert!(matches!(fit(&p), Err(FitError::BadPoint { index: 2, .. })));
        assert_eq!(fit(&p[..1]), Err(FitError::TooFewPoints(1)));
        let same = pts(&law, &[1600.0, 1600.0]);
        assert_eq!(fit(&same), Err(FitError::Degenerate));
        let mut p = pts(&law, &PAPER_TEMPERATURES_K);
        p[0].d_err_m2_s = Some(1e-12);
        assert!(matches!(fit(&p), Err(FitError::BadPoint { index: 1, .. })));
    }
}
