//! Mean squared displacement and diffusion coefficients (docs/model.md §1.4, the paper's eqs. 3–4).
//!
//! (Over 600 lines: a third are the tests of the window regimes, which need the private helpers.)
//!
//! Works on unwrapped positions stored frame-major (`frames × atoms`), in Å, at a fixed frame
//! interval in ps. Three things matter for grain-boundary diffusion and are handled here:
//! - **time origins**: every `origin_stride` frames, and the atoms counted for an origin are
//!   those in the region *at that origin* (the boundary slab |z − z_gb| < δ/2, or the interiors);
//! - **drift per grain**: at 1673 K the two grains of a bicrystal slide rigidly past each other,
//!   and a single centre-of-mass correction leaves that sliding in the MSD as a spurious
//!   diffusive term. Each grain's drift is measured from its interior atoms ([`Drift::Grains`]'s
//!   `source`) and removed from the atoms labelled with that grain. The study labels every atom,
//!   boundary atoms included, with the grain it was built in (its default `own_grain` mode);
//!   atoms labelled [`BOUNDARY`] are referred to the mean of the grains' drifts instead (the
//!   study's `grains` mode, which leaves half the relative sliding in the boundary atoms);
//! - **components**: d = 2 in-plane (x, y) for a boundary normal to z, d = 3 for the bulk.
//!
//! D_avg = MSD(t)/(2 d t) at the window end (eq. 3; it carries the vibrational plateau as a bias
//! of plateau/(2 d t)); D_inst = slope/(2 d) of a straight-line fit over a diffusive window past
//! the plateau (eq. 4). Standard errors come from block averaging: the trajectory is cut into
//! contiguous blocks, each block gives its own estimate, and SE = std/√B.
//!
//! **Which regime.** Below one atomic jump (~6 Å² in NiAl) the MSD is a vibrational plateau plus
//! rare, correlated hops, and a straight line through it overestimates D. [`diffusive_window`]
//! picks the lags where the MSD grows linearly by a documented criterion: the local slope
//! d ln MSD / d ln t (a least-squares slope over lags within a factor √2 either side) stays within
//! `tolerance` of 1 from the window start to the longest lag. For MSD = P + 2 d D t that slope is
//! 2dDt/(P + 2dDt), so with tolerance 0.1 the window starts at t = 9 P/(2 d D). When no such
//! window spans a factor 2 of lags, the run has not reached the diffusive regime: the estimate
//! over the last factor 2 of lags is returned flagged [`Regime::NotReached`] (an upper bound).
//! That criterion ([`Criterion::LogSlope`]) counts the plateau against the window, so for a
//! boundary slab whose plateau is ~1 Å² it asks for an MSD near 10 Å² before it accepts a line
//! that is already straight. [`Criterion::LinearGrowth`] asks directly that the MSD grow
//! linearly: the local slope dMSD/dt (a least-squares slope over the same √2 neighbourhoods)
//! stays within `tolerance` of the window's slope at every lag of the window, and the window
//! spans a factor 4 of lags (over a factor 2 a line with a free intercept fits t^0.75 to ±9 %;
//! over 4, to ±18 %, so at tolerance 0.1 a power law t^α passes only for α above about 0.86).
//! Caged motion whose cage relaxes with time τ and amplitude σ² enters the window only after the
//! cage's share of the slope, (σ²/Dτ) e^(−t/τ), is below the tolerance (tests).
//! [`diffusion_auto`] also reports D over the two geometric halves of the window
//! (`window_scan`), which shows how the result moves with the window.
//!
//! δ·D_gb without a slab width: [`delta_d_all_atoms`] takes the in-plane MSD of all atoms, each
//! referred to its own grain's drift, and δ D_gb = Ω N · D_inst(all) / A_gb with A_gb the total
//! boundary area (both boundaries of a periodic bicrystal) and Ω the volume per atom: the summed
//! squared displacements over the boundary area (Mishin's form, Σ Δr² / (2d t A_gb n) with n =
//! 1/Ω the number density), in which the grain interiors add only their constant vibrational
//! plateau. (Before 2026-12-20 the factor Ω was missing: the values, labelled Å³/ps, were in
//! atoms/ps, 12× too small for NiAl's Ω ≈ 12 Å³.) Its window is the slab's diffusive window: diluted by the interiors'
//! plateau, the all-atom MSD's own log slope reaches 1 only much later.

use rayon::prelude::*;

/// Unwrapped trajectory: `positions[f * n_atoms + i]` is atom `i` at frame `f`, in Å.
#[derive(Debug, Clone, Copy)]
pub struct Frames<'a> {
    pub n_atoms: usize,
    pub positions: &'a [[f64; 3]],
    /// Time between frames, ps.
    pub dt_ps: f64,
}

impl Frames<'_> {
    pub fn n_frames(&self) -> usize {
        self.positions.len().checked_div(self.n_atoms).unwrap_or(0)
    }
    fn at(&self, f: usize, i: usize) -> [f64; 3] {
        self.positions[f * self.n_atoms + i]
    }
    /// The frames `[start, start + len)` as their own trajectory.
    pub fn slice(&self, start: usize, len: usize) -> Frames<'_> {
        Frames { n_atoms: self.n_atoms, positions: &self.positions[start * self.n_atoms..(start + len) * self.n_atoms], dt_ps: self.dt_ps }
    }
}

/// How the centre-of-mass drift is removed.
#[derive(Debug, Clone)]
pub enum Drift {
    /// Positions as they are.
    None,
    /// One centre-of-mass (equal weights) for all atoms.
    Global,
    /// Per grain: `grain_of_atom[i]` is the grain of atom i (0..n), or `BOUNDARY` to refer it to
    /// the mean of all grains' drifts; `source[i]` says whether atom i is used to measure its
    /// grain's drift (take the interior atoms, away from the boundary).
    Grains { grain_of_atom: Vec<u32>, source: Vec<bool> },
}

/// Grain label of atoms referred to the mean drift of the grains.
pub const BOUNDARY: u32 = u32::MAX;

/// Which atoms an origin counts.
#[derive(Debug, Clone)]
pub enum Region {
    All,
    /// Atoms with periodic distance |z − c| < half_width to one of the centres, at the origin.
    Slab {
        centers_z: Vec<f64>,
        half_width: f64,
        box_z: f64,
    },
    /// The complement of a slab (grain interiors).
    OutsideSlab {
        centers_z: Vec<f64>,
        half_width: f64,
        box_z: f64,
    },
}

impl Region {
    fn contains(&self, z: f64) -> bool {
        let near = |centers: &[f64], hw: f64, lz: f64| {
            centers.iter().any(|&c| {
                let mut d = z - c;
                if lz > 0.0 {
                    d -= lz * (d / lz).round();
                }
                d.abs() < hw
            })
        };
        match self {
            Region::All => true,
            Region::Slab { centers_z, half_width, box_z } => near(centers_z, *half_width, *box_z),
            Region::OutsideSlab { centers_z, half_width, box_z } => !near(centers_z, *half_width, *box_z),
        }
    }
}

#[derive(Debug, Clone)]
pub struct MsdSpec {
    /// Static atom mask (species, or any other selection); `None` = all atoms.
    pub atoms: Option<Vec<bool>>,
    pub region: Region,
    /// Which Cartesian components count: [true, true, false] for in-plane (d = 2).
    pub components: [bool; 3],
    pub drift: Drift,
    /// A new time origin every this many frames.
    pub origin_stride: usize,
    /// Largest lag, in frames.
    pub max_lag: usize,
}

impl MsdSpec {
    pub fn dimensionality(&self) -> usize {
        self.components.iter().filter(|c| **c).count()
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MsdCurve {
    pub lag_ps: Vec<f64>,
    pub msd_a2: Vec<f64>,
    /// Atom-origin pairs averaged at each lag.
    pub samples: Vec<u64>,
    pub dimensionality: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MsdError {
    #[error("the trajectory has {frames} frames; at least {needed} are needed for lags up to {max_lag} frames")]
    TooShort { frames: usize, needed: usize, max_lag: usize },
    #[error("no atoms were selected at any time origin (check the region and the atom mask)")]
    EmptySelection,
    #[error("{0}")]
    Invalid(String),
}

/// Per-frame drift of each grain (or the global centre), as displacement from frame 0.
fn drifts(fr: &Frames, drift: &Drift) -> (Vec<[f64; 3]>, usize) {
    let nf = fr.n_frames();
    match drift {
        Drift::None => (vec![[0.0; 3]; nf], 1),
        Drift::Global => {
            let c: Vec<[f64; 3]> = (0..nf).map(|f| mean(fr, f, |_| true)).collect();
            let c0 = c[0];
            (c.iter().map(|p| sub(*p, c0)).collect(), 1)
        }
        Drift::Grains { grain_of_atom, source } => {
            let ng = grain_of_atom.iter().filter(|g| **g != BOUNDARY).map(|g| *g as usize + 1).max().unwrap_or(0);
            let mut out = vec![[0.0; 3]; nf * ng];
            for g in 0..ng {
                let c: Vec<[f64; 3]> = (0..nf).map(|f| mean(fr, f, |i| grain_of_atom[i] == g as u32 && source[i])).collect();
                for f in 0..nf {
                    out[f * ng + g] = sub(c[f], c[0]);
                }
            }
            (out, ng)
        }
    }
}

fn mean(fr: &Frames, f: usize, pick: impl Fn(usize) -> bool) -> [f64; 3] {
    let mut s = [0.0; 3];
    let mut n = 0usize;
    for i in 0..fr.n_atoms {
        if pick(i) {
            let p = fr.at(f, i);
            for k in 0..3 {
                s[k] += p[k];
            }
            n += 1;
        }
    }
    if n == 0 {
        return [0.0; 3];
    }
    s.map(|v| v / n as f64)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// MSD(lag) averaged over atoms and time origins, with drift removed as specified.
pub fn msd(fr: &Frames, spec: &MsdSpec) -> Result<MsdCurve, MsdError> {
    let nf = fr.n_frames();
    if spec.origin_stride == 0 || spec.max_lag == 0 {
        return Err(MsdError::Invalid("origin_stride and max_lag must be at least 1".into()));
    }
    if let Some(m) = &spec.atoms {
        if m.len() != fr.n_atoms {
            return Err(MsdError::Invalid(format!("atom mask has {} entries for {} atoms", m.len(), fr.n_atoms)));
        }
    }
    if let Drift::Grains { grain_of_atom, source } = &spec.drift {
        if grain_of_atom.len() != fr.n_atoms || source.len() != fr.n_atoms {
            return Err(MsdError::Invalid("grain labels must have one entry per atom".into()));
        }
    }
    if nf < spec.max_lag + 1 {
        return Err(MsdError::TooShort { frames: nf, needed: spec.max_lag + 1, max_lag: spec.max_lag });
    }
    let (drift, ng) = drifts(fr, &spec.drift);
    // Drift of atom i at frame f.
    let atom_drift = |f: usize, i: usize| -> [f64; 3] {
        match &spec.drift {
            Drift::None => [0.0; 3],
            Drift::Global => drift[f],
            Drift::Grains { grain_of_atom, .. } => {
                let g = grain_of_atom[i];
                if g == BOUNDARY {
                    let mut s = [0.0; 3];
                    for k in 0..ng {
                        for c in 0..3 {
                            s[c] += drift[f * ng + k][c] / ng as f64;
                        }
                    }
                    s
                } else {
                    drift[f * ng + g as usize]
                }
            }
        }
    };
    // Atoms selected at each origin (fixed for all its lags).
    let origins: Vec<usize> = (0..nf - spec.max_lag).step_by(spec.origin_stride).collect();
    let selected: Vec<Vec<u32>> = origins
        .iter()
        .map(|&o| {
            (0..fr.n_atoms)
                .filter(|&i| spec.atoms.as_ref().is_none_or(|m| m[i]) && spec.region.contains(fr.at(o, i)[2]))
                .map(|i| i as u32)
                .collect()
        })
        .collect();
    if selected.iter().all(|s| s.is_empty()) {
        return Err(MsdError::EmptySelection);
    }
    let comp = spec.components;
    // Each lag is summed in a fixed order, so the result does not depend on the thread count.
    let per_lag: Vec<(f64, u64)> = (1..=spec.max_lag)
        .into_par_iter()
        .map(|lag| {
            let mut s = 0.0;
            let mut n = 0u64;
            for (oi, &o) in origins.iter().enumerate() {
                for &i in &selected[oi] {
                    let i = i as usize;
                    let (p0, p1) = (fr.at(o, i), fr.at(o + lag, i));
                    let (d0, d1) = (atom_drift(o, i), atom_drift(o + lag, i));
                    for k in 0..3 {
                        if comp[k] {
                            let d = (p1[k] - p0[k]) - (d1[k] - d0[k]);
                            s += d * d;
                        }
                    }
                    n += 1;
                }
            }
            (if n > 0 { s / n as f64 } else { f64::NAN }, n)
        })
        .collect();
    Ok(MsdCurve {
        lag_ps: (1..=spec.max_lag).map(|l| l as f64 * fr.dt_ps).collect(),
        msd_a2: per_lag.iter().map(|p| p.0).collect(),
        samples: per_lag.iter().map(|p| p.1).collect(),
        dimensionality: spec.dimensionality(),
    })
}

/// A diffusion estimate in Å²/ps with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub value: f64,
    pub std_error: f64,
}

impl Estimate {
    /// The 95 % interval value ± t SE with Student's t for `dof` degrees of freedom (blocks − 1).
    pub fn ci95(&self, dof: usize) -> (f64, f64) {
        let h = sinterscale_core::stats::t_975(dof) * self.std_error;
        (self.value - h, self.value + h)
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DiffusionResult {
    /// eq. 4: slope over the window / 2d, Å²/ps.
    pub d_inst_a2_ps: Estimate,
    /// eq. 3: MSD/(2 d t) at the window end, Å²/ps.
    pub d_avg_a2_ps: Estimate,
    /// The MSD intercept of the linear fit (the vibrational plateau), Å².
    pub plateau_a2: f64,
    pub window_ps: (f64, f64),
    pub blocks: usize,
    pub dimensionality: usize,
    pub curve: MsdCurve,
}

/// Least-squares line through (x, y): (slope, intercept).
pub fn fit_line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { f64::NAN };
    (slope, my - slope * mx)
}

fn window_estimates(c: &MsdCurve, window_ps: (f64, f64)) -> Result<(f64, f64, f64), MsdError> {
    let idx: Vec<usize> =
        (0..c.lag_ps.len()).filter(|&k| c.lag_ps[k] >= window_ps.0 - 1e-12 && c.lag_ps[k] <= window_ps.1 + 1e-12).collect();
    if idx.len() < 2 {
        return Err(MsdError::Invalid(format!(
            "the diffusive window {:?} ps holds {} lags; it must lie within the MSD's lags (up to {} ps)",
            window_ps,
            idx.len(),
            c.lag_ps.last().copied().unwrap_or(0.0)
        )));
    }
    let x: Vec<f64> = idx.iter().map(|&k| c.lag_ps[k]).collect();
    let y: Vec<f64> = idx.iter().map(|&k| c.msd_a2[k]).collect();
    let (slope, icpt) = fit_line(&x, &y);
    let d = c.dimensionality as f64;
    let last = *idx.last().unwrap();
    Ok((slope / (2.0 * d), c.msd_a2[last] / (2.0 * d * c.lag_ps[last]), icpt))
}

/// D_inst and D_avg over `window_ps` (past the ballistic/vibrational start), from the whole
/// trajectory, with standard errors from `blocks` contiguous blocks (each ≥ max_lag + 1 frames).
pub fn diffusion(fr: &Frames, spec: &MsdSpec, window_ps: (f64, f64), blocks: usize) -> Result<DiffusionResult, MsdError> {
    let curve = msd(fr, spec)?;
    let (d_inst, d_avg, plateau) = window_estimates(&curve, window_ps)?;
    let nf = fr.n_frames();
    if blocks < 2 {
        return Err(MsdError::Invalid("block averaging needs at least 2 blocks".into()));
    }
    let len = nf / blocks;
    if len < spec.max_lag + 1 {
        return Err(MsdError::TooShort { frames: len, needed: spec.max_lag + 1, max_lag: spec.max_lag });
    }
    let mut bi = Vec::with_capacity(blocks);
    let mut ba = Vec::with_capacity(blocks);
    for b in 0..blocks {
        let sub = fr.slice(b * len, len);
        let c = msd(&sub, spec)?;
        let (i, a, _) = window_estimates(&c, window_ps)?;
        bi.push(i);
        ba.push(a);
    }
    let se = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt() / n.sqrt()
    };
    Ok(DiffusionResult {
        d_inst_a2_ps: Estimate { value: d_inst, std_error: se(&bi) },
        d_avg_a2_ps: Estimate { value: d_avg, std_error: se(&ba) },
        plateau_a2: plateau,
        window_ps,
        blocks,
        dimensionality: curve.dimensionality,
        curve,
    })
}

/// How the diffusive window is recognised on an MSD curve (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// The local d ln MSD / d ln t within the tolerance of 1 over a factor 2 of lags. The
    /// plateau counts against it: for MSD = P + 2dDt the window starts near MSD = 10 P.
    #[default]
    LogSlope,
    /// Linear growth: the local slope dMSD/dt within the tolerance (relative) of the window's
    /// slope at every lag of the window, over a factor 4 of lags. Blind to a constant plateau;
    /// a power law t^α fails it for α below about 0.86 at tolerance 0.1.
    LinearGrowth,
}

impl Criterion {
    /// The factor in lag the window must span: a line with a free intercept fits a factor 2 of
    /// a t^0.75 curve to within ±9 % of its slope, a factor 4 only to ±18 %.
    pub fn min_span(self) -> f64 {
        match self {
            Criterion::LogSlope => 2.0,
            Criterion::LinearGrowth => 4.0,
        }
    }
}

/// Whether the MSD reached its diffusive (linear) regime within the lags analysed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// The window meets the criterion ([`Criterion`]).
    Diffusive,
    /// No window of the criterion's span meets it: the estimate over the last factor 2 of lags
    /// is an upper bound.
    NotReached,
}

/// The diffusive window chosen on an MSD curve and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowChoice {
    pub window_ps: (f64, f64),
    pub regime: Regime,
    pub criterion: Criterion,
    /// |d ln MSD / d ln t − 1| (log slope) or |local slope / window slope − 1| (linear growth)
    /// allowed over the window.
    pub tolerance: f64,
    /// Smallest and largest local log slope over the window (whatever the criterion).
    pub slope_range: (f64, f64),
    /// Smallest and largest local dMSD/dt over the window, relative to the window's slope.
    pub growth_range: (f64, f64),
    /// MSD increase over the window, Å² (compare with one atomic jump, ~6 Å²).
    pub increment_a2: f64,
}

/// Local slope d ln MSD / d ln t at every lag: the least-squares slope of ln MSD against ln t over
/// the lags within a factor √2 either side (one-sided near the curve's ends; at least 3 lags;
/// NaN where fewer, or MSD ≤ 0).
pub fn local_log_slope(c: &MsdCurve) -> Vec<f64> {
    let f = std::f64::consts::SQRT_2;
    let n = c.lag_ps.len();
    (0..n)
        .map(|k| {
            let t = c.lag_ps[k];
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for j in 0..n {
                let tj = c.lag_ps[j];
                if tj >= t / f - 1e-12 && tj <= t * f + 1e-12 {
                    if c.msd_a2[j] <= 0.0 || !c.msd_a2[j].is_finite() {
                        return f64::NAN;
                    }
                    x.push(tj.ln());
                    y.push(c.msd_a2[j].ln());
                }
            }
            if x.len() < 3 {
                return f64::NAN;
            }
            fit_line(&x, &y).0
        })
        .collect()
}

/// Local slope dMSD/dt (Å²/ps) at every lag, over the same neighbourhoods as
/// [`local_log_slope`] (NaN where fewer than 3 lags, or a non-finite MSD).
pub fn local_linear_slope(c: &MsdCurve) -> Vec<f64> {
    let f = std::f64::consts::SQRT_2;
    let n = c.lag_ps.len();
    (0..n)
        .map(|k| {
            let t = c.lag_ps[k];
            let js: Vec<usize> = (0..n).filter(|&j| c.lag_ps[j] >= t / f - 1e-12 && c.lag_ps[j] <= t * f + 1e-12).collect();
            if js.len() < 3 || js.iter().any(|&j| !c.msd_a2[j].is_finite()) {
                return f64::NAN;
            }
            let x: Vec<f64> = js.iter().map(|&j| c.lag_ps[j]).collect();
            let y: Vec<f64> = js.iter().map(|&j| c.msd_a2[j]).collect();
            fit_line(&x, &y).0
        })
        .collect()
}

/// The slope of the MSD over lags `k0..=k1` and the range of the local slopes there relative to
/// it ((NaN, NaN) when the window slope is not positive).
fn growth_over(c: &MsdCurve, local: &[f64], k0: usize, k1: usize) -> (f64, (f64, f64)) {
    let w = if k1 > k0 { fit_line(&c.lag_ps[k0..=k1], &c.msd_a2[k0..=k1]).0 } else { local[k1] };
    if w.is_nan() || w <= 0.0 {
        return (w, (f64::NAN, f64::NAN));
    }
    let r = local[k0..=k1].iter().filter(|v| v.is_finite()).map(|v| v / w);
    let lo = r.clone().fold(f64::INFINITY, f64::min);
    let hi = r.fold(f64::NEG_INFINITY, f64::max);
    (w, (lo, hi))
}

fn within(range: (f64, f64), tolerance: f64) -> bool {
    (range.0 - 1.0).abs() <= tolerance && (range.1 - 1.0).abs() <= tolerance
}

/// The diffusive window of `c` (module docs): from the earliest lag whose local log slope, and
/// that of every longer lag up to the curve's end, is within `tolerance` of 1, to the curve's
/// end; it must span at least a factor `min_span` in lag. Lags at the end whose slope is not
/// computable (the √2 neighbourhood runs past the curve) are not part of the window.
pub fn diffusive_window(c: &MsdCurve, criterion: Criterion, tolerance: f64) -> Result<WindowChoice, MsdError> {
    let min_span = criterion.min_span();
    if !(tolerance > 0.0 && tolerance < 1.0) {
        return Err(MsdError::Invalid(format!("window criterion: tolerance {tolerance} must be in (0, 1)")));
    }
    let slope = local_log_slope(c);
    let growth = local_linear_slope(c);
    let last = match (0..slope.len()).rev().find(|&k| slope[k].is_finite()) {
        Some(k) => k,
        None => return Err(MsdError::Invalid(format!("the MSD has {} lags: too few for a local slope", c.lag_ps.len()))),
    };
    let t_end = c.lag_ps[last];
    // Scanning back from the end, the window grows while every lag in it meets the criterion.
    // (Linear growth compares the local slopes with the window's, which is a noisy slope over
    // the last few lags until the window spans a factor 2: narrower windows are not judged.)
    let mut start = None;
    for k in (0..=last).rev() {
        let ok = match criterion {
            Criterion::LogSlope => slope[k].is_finite() && (slope[k] - 1.0).abs() <= tolerance,
            Criterion::LinearGrowth => {
                growth[k].is_finite() && (c.lag_ps[k] * 2.0 > t_end || within(growth_over(c, &growth, k, last).1, tolerance))
            }
        };
        if ok {
            start = Some(k);
        } else {
            break;
        }
    }
    let span_ok = |k: usize| c.lag_ps[k] * min_span <= t_end * (1.0 + 1e-9);
    let (k0, regime) = match start {
        Some(k) if span_ok(k) => (k, Regime::Diffusive),
        _ => {
            // The last factor 2 of lags, flagged.
            let k = (0..=last).find(|&k| c.lag_ps[k] * 2.0 >= t_end * (1.0 - 1e-9)).unwrap_or(0);
            (k, Regime::NotReached)
        }
    };
    let over = &slope[k0..=last];
    let lo = over.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = over.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    Ok(WindowChoice {
        window_ps: (c.lag_ps[k0], t_end),
        regime,
        criterion,
        tolerance,
        slope_range: (lo, hi),
        growth_range: growth_over(c, &growth, k0, last).1,
        increment_a2: c.msd_a2[last] - c.msd_a2[k0],
    })
}

/// The assessment of a given window by the criterion of [`diffusive_window`] (every computable
/// local slope in the window within `tolerance`; the span is not required of a given window).
pub fn assess_window(c: &MsdCurve, window_ps: (f64, f64), criterion: Criterion, tolerance: f64) -> WindowChoice {
    let slope = local_log_slope(c);
    let growth = local_linear_slope(c);
    let idx: Vec<usize> =
        (0..c.lag_ps.len()).filter(|&k| c.lag_ps[k] >= window_ps.0 - 1e-12 && c.lag_ps[k] <= window_ps.1 + 1e-12).collect();
    let over: Vec<f64> = idx.iter().map(|&k| slope[k]).filter(|v| v.is_finite()).collect();
    let lo = over.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = over.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let growth_range = match (idx.first(), idx.last()) {
        (Some(&a), Some(&b)) => growth_over(c, &growth, a, b).1,
        _ => (f64::NAN, f64::NAN),
    };
    let ok = !over.is_empty()
        && match criterion {
            Criterion::LogSlope => within((lo, hi), tolerance),
            Criterion::LinearGrowth => within(growth_range, tolerance),
        };
    let inc = match (idx.first(), idx.last()) {
        (Some(&a), Some(&b)) => c.msd_a2[b] - c.msd_a2[a],
        _ => 0.0,
    };
    WindowChoice {
        window_ps,
        regime: if ok { Regime::Diffusive } else { Regime::NotReached },
        criterion,
        tolerance,
        slope_range: if over.is_empty() { (0.0, 0.0) } else { (lo, hi) },
        growth_range,
        increment_a2: inc,
    }
}

/// [`diffusion`] over a given window, with its [`assess_window`] and the estimates over its two
/// geometric halves.
pub fn diffusion_fixed(
    fr: &Frames,
    spec: &MsdSpec,
    window_ps: (f64, f64),
    criterion: Criterion,
    tolerance: f64,
    blocks: usize,
) -> Result<AutoDiffusion, MsdError> {
    let result = diffusion(fr, spec, window_ps, blocks)?;
    let choice = assess_window(&result.curve, window_ps, criterion, tolerance);
    let window_scan = halves(fr, spec, window_ps, blocks);
    Ok(AutoDiffusion { result, choice, window_scan })
}

fn halves(fr: &Frames, spec: &MsdSpec, (t0, t1): (f64, f64), blocks: usize) -> Vec<((f64, f64), Estimate)> {
    let mid = (t0 * t1).sqrt();
    [(t0, mid), (mid, t1)].into_iter().filter_map(|w| diffusion(fr, spec, w, blocks).ok().map(|r| (w, r.d_inst_a2_ps))).collect()
}

/// [`diffusion`] over the window [`diffusive_window`] picks on the whole trajectory's MSD, with
/// the estimates over the window's two geometric halves (how D moves with the window).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AutoDiffusion {
    pub result: DiffusionResult,
    pub choice: WindowChoice,
    /// (window, D_inst) over [t0, √(t0 t1)] and [√(t0 t1), t1].
    pub window_scan: Vec<((f64, f64), Estimate)>,
}

pub fn diffusion_auto(fr: &Frames, spec: &MsdSpec, criterion: Criterion, tolerance: f64, blocks: usize) -> Result<AutoDiffusion, MsdError> {
    let curve = msd(fr, spec)?;
    let choice = diffusive_window(&curve, criterion, tolerance)?;
    let result = diffusion(fr, spec, choice.window_ps, blocks)?;
    let window_scan = halves(fr, spec, choice.window_ps, blocks);
    Ok(AutoDiffusion { result, choice, window_scan })
}

/// δ·D_gb in Å³/ps from the in-plane MSD of all atoms (module docs): Ω N · D_inst / A over
/// `window_ps`, with `area_a2` the total boundary area and `volume_per_atom_a3` Ω (the box
/// volume over the atom count). `spec` must select all atoms ([`Region::All`], no mask) with
/// in-plane components; its drift refers each atom to its grain.
pub fn delta_d_all_atoms(
    fr: &Frames,
    spec: &MsdSpec,
    area_a2: f64,
    volume_per_atom_a3: f64,
    window_ps: (f64, f64),
    blocks: usize,
) -> Result<Estimate, MsdError> {
    if !matches!(spec.region, Region::All) || spec.atoms.is_some() || spec.dimensionality() != 2 {
        return Err(MsdError::Invalid("δ·D from all atoms needs every atom (Region::All, no mask) and d = 2".into()));
    }
    if !(area_a2 > 0.0 && area_a2.is_finite()) {
        return Err(MsdError::Invalid(format!("boundary area {area_a2} Å² must be positive")));
    }
    if !(volume_per_atom_a3 > 0.0 && volume_per_atom_a3.is_finite()) {
        return Err(MsdError::Invalid(format!("volume per atom {volume_per_atom_a3} Å³ must be positive")));
    }
    let r = diffusion(fr, spec, window_ps, blocks)?;
    let k = volume_per_atom_a3 * fr.n_atoms as f64 / area_a2;
    Ok(Estimate { value: k * r.d_inst_a2_ps.value, std_error: k * r.d_inst_a2_ps.std_error })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// Walkers on a random walk with diffusivity `d` (Å²/ps) per component, vibrating about
    /// their walk with amplitude `vib` (Å, per component): MSD = 2 vib² + 2 D t per component.
    fn walk(n: usize, frames: usize, dt: f64, d: f64, vib: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let step = Normal::new(0.0, (2.0 * d * dt).sqrt()).unwrap();
        let shake = Normal::new(0.0, vib).unwrap();
        let mut site = vec![[0.0f64; 3]; n];
        let mut out = Vec::with_capacity(n * frames);
        for f in 0..frames {
            for s in site.iter_mut() {
                if f > 0 {
                    for v in s.iter_mut() {
                        *v += step.sample(&mut rng);
                    }
                }
                out.push([s[0] + shake.sample(&mut rng), s[1] + shake.sample(&mut rng), s[2] + shake.sample(&mut rng)]);
            }
        }
        out
    }

    fn spec(components: [bool; 3]) -> MsdSpec {
        MsdSpec { atoms: None, region: Region::All, components, drift: Drift::None, origin_stride: 5, max_lag: 50 }
    }

    #[test]
    fn recovers_d_in_3d_with_vibrational_plateau() {
        let (d, vib) = (0.02, 0.3);
        let pos = walk(400, 1000, 0.5, d, vib, 1);
        let fr = Frames { n_atoms: 400, positions: &pos, dt_ps: 0.5 };
        let r = diffusion(&fr, &spec([true; 3]), (5.0, 25.0), 8).unwrap();
        let e = r.d_inst_a2_ps;
        assert!((e.value - d).abs() < 3.0 * e.std_error, "{e:?}");
        assert!(e.std_error < 0.1 * d, "the error is meaningful: {e:?}");
        // The intercept is the plateau 3 · 2 vib².
        assert!((r.plateau_a2 - 6.0 * vib * vib).abs() < 0.05, "{}", r.plateau_a2);
        // D_avg carries the plateau bias plateau/(2 d t) at the window end (t = 25 ps).
        let bias = 6.0 * vib * vib / (6.0 * 25.0);
        assert!((r.d_avg_a2_ps.value - (d + bias)).abs() < 3.0 * r.d_avg_a2_ps.std_error + 1e-4, "{:?}", r.d_avg_a2_ps);
    }

    #[test]
    fn recovers_d_in_plane_only() {
        // Fast motion along z (normal to the boundary) must not leak into the in-plane D.
        let mut pos = walk(300, 800, 0.5, 0.01, 0.2, 2);
        let z = walk(300, 800, 0.5, 0.5, 0.0, 3);
        for (p, q) in pos.iter_mut().zip(&z) {
            p[2] = q[2];
        }
        let fr = Frames { n_atoms: 300, positions: &pos, dt_ps: 0.5 };
        let r = diffusion(&fr, &spec([true, true, false]), (5.0, 25.0), 8).unwrap();
        assert_eq!(r.dimensionality, 2);
        let e = r.d_inst_a2_ps;
        assert!((e.value - 0.01).abs() < 3.0 * e.std_error && e.std_error < 0.002, "{e:?}");
    }

    /// Two grains slide rigidly (each with its own random drift); atoms of a thin slab between
    /// them diffuse. Per-grain drift removal gives D ≈ 0 in the grains and the right D in the
    /// slab; a single centre-of-mass correction leaves a large spurious D in the grains.
    #[test]
    fn per_grain_drift_removal() {
        let (n, frames, dt) = (600, 800, 0.5);
        let mut pos = walk(n, frames, dt, 0.0, 0.2, 4);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let slide = Normal::new(0.0, (2.0 * 0.5 * dt).sqrt()).unwrap();
        let gb = walk(n, frames, dt, 0.015, 0.0, 6);
        let lz = 60.0;
        let z0: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) * lz / n as f64).collect();
        let grain = |z: f64| if z < lz / 2.0 { 0u32 } else { 1 };
        let in_gb = |z: f64| (z - lz / 2.0).abs() < 2.0;
        let mut drift = [[0.0f64; 3]; 2];
        for f in 0..frames {
            if f > 0 {
                for g in drift.iter_mut() {
                    g[0] += slide.sample(&mut rng);
                    g[1] += slide.sample(&mut rng);
                }
            }
            for i in 0..n {
                let p = &mut pos[f * n + i];
                let g = grain(z0[i]) as usize;
                let own = if in_gb(z0[i]) {
                    [(drift[0][0] + drift[1][0]) / 2.0, (drift[0][1] + drift[1][1]) / 2.0]
                } else {
                    [drift[g][0], drift[g][1]]
                };
                p[0] += own[0];
                p[1] += own[1];
                p[2] += z0[i];
                if in_gb(z0[i]) {
                    p[0] += gb[f * n + i][0];
                    p[1] += gb[f * n + i][1];
                }
            }
        }
        let fr = Frames { n_atoms: n, positions: &pos, dt_ps: dt };
        let labels: Vec<u32> = z0.iter().map(|&z| if in_gb(z) { BOUNDARY } else { grain(z) }).collect();
        let source: Vec<bool> = z0.iter().map(|&z| (z - lz / 2.0).abs() > 5.0).collect();
        let grains = Drift::Grains { grain_of_atom: labels, source };
        let slab = Region::Slab { centers_z: vec![lz / 2.0], half_width: 2.0, box_z: 0.0 };
        let interior = Region::OutsideSlab { centers_z: vec![lz / 2.0], half_width: 5.0, box_z: 0.0 };
        let mk = |region: Region, drift: Drift| MsdSpec { region, drift, ..spec([true, true, false]) };
        let w = (5.0, 25.0);
        let gbd = diffusion(&fr, &mk(slab, grains.clone()), w, 8).unwrap().d_inst_a2_ps;
        assert!((gbd.value - 0.015).abs() < 3.0 * gbd.std_error + 5e-4, "{gbd:?}");
        let inside = diffusion(&fr, &mk(interior.clone(), grains), w, 8).unwrap().d_inst_a2_ps;
        assert!(inside.value.abs() < 3.0 * inside.std_error + 2e-4, "{inside:?}");
        let global = diffusion(&fr, &mk(interior, Drift::Global), w, 8).unwrap().d_inst_a2_ps;
        // Each grain moves as a walker with D = 0.5 relative to the common centre: D ≈ 0.25.
        assert!(global.value > 0.05, "a single COM correction leaves the sliding in: {global:?}");
    }

    #[test]
    fn periodic_slab_selection_and_errors() {
        let r = Region::Slab { centers_z: vec![0.0], half_width: 1.0, box_z: 10.0 };
        assert!(r.contains(9.5) && r.contains(0.5) && !r.contains(5.0));
        let pos = walk(10, 20, 1.0, 0.1, 0.0, 7);
        let fr = Frames { n_atoms: 10, positions: &pos, dt_ps: 1.0 };
        assert!(matches!(msd(&fr, &spec([true; 3])), Err(MsdError::TooShort { .. })));
        let none = MsdSpec { atoms: Some(vec![false; 10]), max_lag: 5, ..spec([true; 3]) };
        assert_eq!(msd(&fr, &none), Err(MsdError::EmptySelection));
    }

    #[test]
    fn identical_across_thread_counts() {
        let pos = walk(200, 300, 0.5, 0.02, 0.2, 8);
        let fr = Frames { n_atoms: 200, positions: &pos, dt_ps: 0.5 };
        let s = spec([true; 3]);
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| msd(&fr, &s).unwrap());
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(|| msd(&fr, &s).unwrap());
        assert_eq!(one, two);
    }

    /// The window starts where the local log slope of P + 2dDt reaches 0.9: t = 9 P/(2 d D).
    #[test]
    fn diffusive_window_starts_where_the_slope_reaches_one() {
        let (d, vib) = (0.03, 0.3);
        let pos = walk(400, 2400, 0.5, d, vib, 11);
        let fr = Frames { n_atoms: 400, positions: &pos, dt_ps: 0.5 };
        let s = MsdSpec { max_lag: 300, origin_stride: 4, ..spec([true, true, false]) };
        let a = diffusion_auto(&fr, &s, Criterion::LogSlope, 0.1, 4).unwrap();
        assert_eq!(a.choice.regime, Regime::Diffusive);
        // P = 2 · 2 vib² in-plane; 2dD = 4D.
        let t_expected = 9.0 * (4.0 * vib * vib) / (4.0 * d);
        let t0 = a.choice.window_ps.0;
        assert!((t0 / t_expected - 1.0).abs() < 0.3, "window start {t0} ps, expected ≈ {t_expected} ps");
        // The window runs to the longest lag (one-sided slopes near the end).
        assert!((a.choice.window_ps.1 - 150.0).abs() < 1e-9, "{:?}", a.choice);
        let e = a.result.d_inst_a2_ps;
        assert!((e.value - d).abs() < 3.0 * e.std_error && e.std_error < 0.15 * d, "{e:?}");
        assert_eq!(a.window_scan.len(), 2);
        for (w, e) in &a.window_scan {
            assert!((e.value - d).abs() < 3.0 * e.std_error + 0.05 * d, "{w:?}: {e:?}");
        }
    }

    /// Atoms bound to their sites by a harmonic well (an Ornstein–Uhlenbeck walk with a 2 ps
    /// relaxation) never diffuse: the MSD saturates, and the window is flagged.
    #[test]
    fn trapped_atoms_are_not_diffusive() {
        let (n, frames, dt) = (200usize, 1200usize, 0.5f64);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
        let tau = 2.0f64;
        let a = (-dt / tau).exp();
        let kick = Normal::new(0.0, 0.5 * (1.0 - a * a).sqrt()).unwrap();
        let mut x = vec![[0.0f64; 3]; n];
        let mut pos = Vec::with_capacity(n * frames);
        for _ in 0..frames {
            for p in x.iter_mut() {
                for v in p.iter_mut() {
                    *v = a * *v + kick.sample(&mut rng);
                }
                pos.push(*p);
            }
        }
        let fr = Frames { n_atoms: n, positions: &pos, dt_ps: dt };
        let s = MsdSpec { max_lag: 200, ..spec([true, true, false]) };
        let c = msd(&fr, &s).unwrap();
        let w = diffusive_window(&c, Criterion::LogSlope, 0.1).unwrap();
        assert_eq!(w.regime, Regime::NotReached, "{w:?}");
        assert!(w.slope_range.1 < 0.5, "{w:?}");
        assert!(w.increment_a2.abs() < 0.05, "{w:?}");
        let w = diffusive_window(&c, Criterion::LinearGrowth, 0.1).unwrap();
        assert_eq!(w.regime, Regime::NotReached, "{w:?}");
    }

    /// A plateau too high for the log slope (P + 2dDt reaches slope 0.9 only at 9P/(2dD) =
    /// 108 ps, beyond half the longest lag) is no obstacle to the linear-growth criterion: the
    /// MSD grows linearly from the first lags, so the window spans nearly all of them and its D
    /// is the walk's.
    #[test]
    fn linear_growth_sees_through_a_high_plateau() {
        let (d, vib) = (0.03, 0.6);
        let pos = walk(400, 2400, 0.5, d, vib, 15);
        let fr = Frames { n_atoms: 400, positions: &pos, dt_ps: 0.5 };
        let s = MsdSpec { max_lag: 300, origin_stride: 4, ..spec([true, true, false]) };
        let log = diffusion_auto(&fr, &s, Criterion::LogSlope, 0.1, 4).unwrap();
        assert_eq!(log.choice.regime, Regime::NotReached, "{:?}", log.choice);
        let lin = diffusion_auto(&fr, &s, Criterion::LinearGrowth, 0.1, 4).unwrap();
        assert_eq!(lin.choice.regime, Regime::Diffusive, "{:?}", lin.choice);
        assert!(lin.choice.window_ps.0 <= 10.0 && (lin.choice.window_ps.1 - 150.0).abs() < 1e-9, "{:?}", lin.choice);
        let e = lin.result.d_inst_a2_ps;
        assert!((e.value - d).abs() < 3.0 * e.std_error && e.std_error < 0.1 * d, "{e:?}");
        // the plateau is the intercept: 2 components × 2 vib²
        assert!((lin.result.plateau_a2 - 4.0 * vib * vib).abs() < 0.1, "{}", lin.result.plateau_a2);
    }

    /// Atoms caged (a harmonic well with a 5 ps relaxation, 0.5 Å wide) about a centre that
    /// itself walks with D: MSD = 2σ²(1 − e^(−t/τ)) + 2Dt per component. The cage's share of the
    /// local slope, (σ²/Dτ) e^(−t/τ), falls under 10 % at t = τ ln(10σ²/Dτ) = 23 ps: the window
    /// must start there, not in the cage, and give the centre's D.
    #[test]
    fn linear_growth_starts_past_the_cage() {
        let (n, frames, dt, tau, sigma, d) = (300usize, 4000usize, 0.5f64, 5.0f64, 0.5f64, 0.005f64);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(16);
        let a = (-dt / tau).exp();
        let kick = Normal::new(0.0, sigma * (1.0 - a * a).sqrt()).unwrap();
        let step = Normal::new(0.0, (2.0 * d * dt).sqrt()).unwrap();
        let (mut u, mut c) = (vec![[0.0f64; 3]; n], vec![[0.0f64; 3]; n]);
        let mut pos = Vec::with_capacity(n * frames);
        for _ in 0..frames {
            for (ui, ci) in u.iter_mut().zip(c.iter_mut()) {
                for k in 0..3 {
                    ui[k] = a * ui[k] + kick.sample(&mut rng);
                    ci[k] += step.sample(&mut rng);
                }
                pos.push([ci[0] + ui[0], ci[1] + ui[1], ci[2] + ui[2]]);
            }
        }
        let fr = Frames { n_atoms: n, positions: &pos, dt_ps: dt };
        let s = MsdSpec { max_lag: 400, origin_stride: 4, ..spec([true, true, false]) };
        let lin = diffusion_auto(&fr, &s, Criterion::LinearGrowth, 0.1, 4).unwrap();
        assert_eq!(lin.choice.regime, Regime::Diffusive, "{:?}", lin.choice);
        let t_cage = tau * (10.0 * sigma * sigma / (d * tau)).ln();
        assert!((0.6 * t_cage..1.8 * t_cage).contains(&lin.choice.window_ps.0), "window {:?}, cage ends near {t_cage} ps", lin.choice);
        let e = lin.result.d_inst_a2_ps;
        assert!((e.value - d).abs() < 3.0 * e.std_error + 0.05 * d, "{e:?}");
    }

    /// MSD ∝ t^α, no plateau: sub-diffusion with α = 0.75 fails the linear-growth criterion over
    /// any factor 4 of lags; α = 0.95 passes it (the local slope changes by 4^−0.05, 7 %).
    #[test]
    fn linear_growth_refuses_a_sub_diffusive_power_law() {
        let curve = |alpha: f64| {
            let lag_ps: Vec<f64> = (1..=1000).map(|k| 0.1 * k as f64).collect();
            MsdCurve { msd_a2: lag_ps.iter().map(|t| t.powf(alpha)).collect(), samples: vec![100; 1000], lag_ps, dimensionality: 2 }
        };
        let w = diffusive_window(&curve(0.75), Criterion::LinearGrowth, 0.1).unwrap();
        assert_eq!(w.regime, Regime::NotReached, "{w:?}");
        let w = diffusive_window(&curve(0.95), Criterion::LinearGrowth, 0.1).unwrap();
        assert_eq!(w.regime, Regime::Diffusive, "{w:?}");
        assert!(w.window_ps.0 * 4.0 <= w.window_ps.1 && within(w.growth_range, 0.1), "{w:?}");
        // the log slope agrees on both
        assert_eq!(diffusive_window(&curve(0.75), Criterion::LogSlope, 0.1).unwrap().regime, Regime::NotReached);
        assert_eq!(diffusive_window(&curve(0.95), Criterion::LogSlope, 0.1).unwrap().regime, Regime::Diffusive);
    }

    /// M of N atoms diffuse with D in-plane (a slab), the rest only vibrate: the diffusing layer
    /// holds M Ω of volume over the boundary area A, so it is δ = M Ω / A thick and δ·D = M Ω D / A,
    /// whatever slab width one would have chosen.
    #[test]
    fn delta_d_from_all_atoms() {
        let (n, m, frames, dt, d) = (500, 100, 1200, 0.5, 0.02);
        let moving = walk(m, frames, dt, d, 0.2, 13);
        let still = walk(n - m, frames, dt, 0.0, 0.2, 14);
        let mut pos = Vec::with_capacity(n * frames);
        for f in 0..frames {
            pos.extend_from_slice(&moving[f * m..(f + 1) * m]);
            pos.extend_from_slice(&still[f * (n - m)..(f + 1) * (n - m)]);
        }
        let fr = Frames { n_atoms: n, positions: &pos, dt_ps: dt };
        let area = 800.0;
        let s = MsdSpec { max_lag: 100, ..spec([true, true, false]) };
        let omega = 12.0;
        let e = delta_d_all_atoms(&fr, &s, area, omega, (10.0, 50.0), 4).unwrap();
        let truth = m as f64 * omega * d / area;
        assert!((e.value - truth).abs() < 3.0 * e.std_error && e.std_error < 0.2 * truth, "{e:?} vs {truth}");
        assert!(delta_d_all_atoms(&fr, &s, area, 0.0, (10.0, 50.0), 4).is_err());
        let slab = MsdSpec { atoms: Some((0..n).map(|i| i < m).collect()), ..s };
        assert!(delta_d_all_atoms(&fr, &slab, area, omega, (10.0, 50.0), 4).is_err());
    }
}
