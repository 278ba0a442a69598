//! Grain-boundary diffusion from any unwrapped trajectory of a flat boundary normal to z (ours, or
//! a LAMMPS dump read by [`crate::dump`]): the MSD of the atoms in the slab |z − z_gb| < δ/2 at
//! each time origin, in-plane (d = 2), each atom referred to the drift of its own grain (measured
//! from the grain's interior atoms), over the diffusive window ([`crate::msd::diffusive_window`])
//! or a given one; δ·D_gb from the slab (D δ) and, without a slab width, from all atoms over the
//! boundary area ([`crate::msd::delta_d_all_atoms`]).
//!
//! Grains are given by the boundary planes (one plane: below is grain A, above grain B; two
//! planes of a periodic bicrystal: between them is grain B, outside grain A, at the first frame),
//! or by atom types (LAMMPS users often give each grain its own types).

use crate::gb::dz_periodic;
use crate::msd::{
    delta_d_all_atoms, diffusion, diffusion_auto, diffusion_fixed, msd, Criterion, Drift, Estimate, Frames, MsdError, MsdSpec, Regime,
    Region, WindowChoice,
};
use serde::Serialize;

/// How atoms are assigned to the two grains.
#[derive(Debug, Clone, PartialEq)]
pub enum GrainsBy {
    /// By position at the first frame relative to the boundary planes.
    Planes,
    /// Grain B holds these types (1-based LAMMPS types); every other type is grain A.
    Types(Vec<u32>),
}

/// Which lags the slope is fitted over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Window {
    /// The diffusive window by this criterion and tolerance.
    Auto { criterion: Criterion, tolerance: f64 },
    /// Given lags, ps.
    Fixed(f64, f64),
}

#[derive(Debug, Clone, PartialEq)]
pub struct BoundarySpec {
    /// Boundary planes (z, Å) at the first frame: one, or two for a periodic bicrystal.
    pub planes_z_a: Vec<f64>,
    /// z period (Å) for distances to the planes; 0 for a non-periodic z.
    pub box_z_a: f64,
    /// In-plane box area, Å² (one boundary's area).
    pub area_a2: f64,
    pub slab_width_a: f64,
    /// Atoms farther than this from every plane measure their grain's drift.
    pub interior_distance_a: f64,
    pub grains: GrainsBy,
    pub window: Window,
    /// Largest lag, ps.
    pub max_lag_ps: f64,
    pub origin_every_ps: f64,
    pub blocks: usize,
}

/// One series (all atoms of the slab, or one species) at one temperature.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundarySeries {
    pub label: String,
    /// D_gb (eq. 4), Å²/ps, with its block standard error.
    pub d_a2_ps: Estimate,
    /// 95 % interval of D (Student's t with blocks − 1 degrees of freedom), Å²/ps.
    pub ci95_a2_ps: (f64, f64),
    pub window_ps: (f64, f64),
    pub regime: Regime,
    /// D over the window's two geometric halves.
    pub window_scan: Vec<((f64, f64), Estimate)>,
    pub plateau_a2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundaryResult {
    pub atoms: usize,
    pub frames: usize,
    pub frame_interval_ps: f64,
    pub slab_atoms_first_origin: usize,
    pub choice: WindowChoice,
    pub series: Vec<BoundarySeries>,
    /// δ·D_gb = D δ from the slab, Å³/ps.
    pub delta_d_slab_a3_ps: Estimate,
    /// δ·D_gb from all atoms over the boundary area, Å³/ps.
    pub delta_d_all_a3_ps: Estimate,
    /// Mean in-plane displacement of grain B's interior relative to grain A's over the run, Å.
    pub grain_sliding_a: [f64; 2],
    /// The slab's MSD over the whole run (all atoms of the slab).
    pub curve: crate::msd::MsdCurve,
}

fn invalid(m: impl Into<String>) -> MsdError {
    MsdError::Invalid(m.into())
}

/// The analysis of `fr` (positions by atom, any fixed order) with `types` (1-based, same order)
/// and species `names` for series per type group (`(label, types)`; the whole slab is always the
/// first series, labelled `all`).
pub fn analyse_boundary(
    fr: &Frames,
    types: &[u32],
    species: &[(String, Vec<u32>)],
    spec: &BoundarySpec,
) -> Result<BoundaryResult, MsdError> {
    let n = fr.n_atoms;
    if types.len() != n {
        return Err(invalid(format!("{} types for {n} atoms", types.len())));
    }
    if spec.planes_z_a.is_empty() || spec.planes_z_a.len() > 2 || spec.planes_z_a.iter().any(|z| !z.is_finite()) {
        return Err(invalid("give one boundary plane, or two for a periodic bicrystal"));
    }
    let positive = |v: f64| v > 0.0 && v.is_finite();
    if !positive(spec.slab_width_a) || !positive(spec.area_a2) || !positive(spec.max_lag_ps) || !positive(spec.origin_every_ps) {
        return Err(invalid("the slab width, boundary area, longest lag and origin interval must be positive"));
    }
    if spec.interior_distance_a.is_nan() || spec.interior_distance_a < 0.5 * spec.slab_width_a {
        return Err(invalid(format!(
            "drift sources must lie outside the slab: interior distance {} Å is less than half the slab width {} Å",
            spec.interior_distance_a, spec.slab_width_a
        )));
    }
    let max_lag = (spec.max_lag_ps / fr.dt_ps).round() as usize;
    let stride = ((spec.origin_every_ps / fr.dt_ps).round() as usize).max(1);
    if max_lag < 4 {
        return Err(invalid(format!("the longest lag {} ps is under 4 frames of {} ps", spec.max_lag_ps, fr.dt_ps)));
    }
    let lz = spec.box_z_a;
    let dz = |z: f64, c: f64| if lz > 0.0 { dz_periodic(z, c, lz) } else { z - c };
    let first = &fr.positions[..n];
    let grain: Vec<u32> = match &spec.grains {
        GrainsBy::Types(b) => types.iter().map(|t| u32::from(b.contains(t))).collect(),
        GrainsBy::Planes => first
            .iter()
            .map(|p| match spec.planes_z_a.as_slice() {
                [c] => u32::from(p[2] > *c),
                [c0, c1] => {
                    // Grain B lies above plane 0 and below plane 1 (periodic).
                    let above0 = dz(p[2], *c0) > 0.0;
                    let below1 = dz(p[2], *c1) < 0.0;
                    u32::from(above0 && below1)
                }
                _ => unreachable!(),
            })
            .collect(),
    };
    let dist: Vec<f64> = first.iter().map(|p| spec.planes_z_a.iter().map(|&c| dz(p[2], c).abs()).fold(f64::INFINITY, f64::min)).collect();
    let interior: Vec<bool> = dist.iter().map(|&d| d > spec.interior_distance_a).collect();
    for g in 0..2 {
        if !(0..n).any(|i| interior[i] && grain[i] == g) {
            return Err(invalid(format!(
                "grain {} has no atom farther than {} Å from the boundary to measure its drift",
                ["A", "B"][g as usize],
                spec.interior_distance_a
            )));
        }
    }
    let drift = Drift::Grains { grain_of_atom: grain.clone(), source: interior.clone() };
    let slab = Region::Slab { centers_z: spec.planes_z_a.clone(), half_width: 0.5 * spec.slab_width_a, box_z: lz };
    let base = MsdSpec { atoms: None, region: slab, components: [true, true, false], drift: drift.clone(), origin_stride: stride, max_lag };
    let all = match spec.window {
        Window::Auto { criterion, tolerance } => diffusion_auto(fr, &base, criterion, tolerance, spec.blocks)?,
        Window::Fixed(t0, t1) => diffusion_fixed(fr, &base, (t0, t1), Criterion::LogSlope, 0.1, spec.blocks)?,
    };
    let w = all.choice.window_ps;
    let mut series = vec![BoundarySeries {
        label: "all".into(),
        d_a2_ps: all.result.d_inst_a2_ps,
        ci95_a2_ps: all.result.d_inst_a2_ps.ci95(spec.blocks - 1),
        window_ps: w,
        regime: all.choice.regime,
        window_scan: all.window_scan.clone(),
        plateau_a2: all.result.plateau_a2,
    }];
    for (label, ts) in species {
        let spec_s = MsdSpec { atoms: Some(types.iter().map(|t| ts.contains(t)).collect()), ..base.clone() };
        match diffusion(fr, &spec_s, w, spec.blocks) {
            Ok(r) => series.push(BoundarySeries {
                label: label.clone(),
                d_a2_ps: r.d_inst_a2_ps,
                ci95_a2_ps: r.d_inst_a2_ps.ci95(spec.blocks - 1),
                window_ps: w,
                regime: all.choice.regime,
                window_scan: Vec::new(),
                plateau_a2: r.plateau_a2,
            }),
            Err(MsdError::EmptySelection) => {}
            Err(e) => return Err(e),
        }
    }
    let n_planes = spec.planes_z_a.len() as f64;
    let d = all.result.d_inst_a2_ps;
    let delta_d_slab = Estimate { value: d.value * spec.slab_width_a, std_error: d.std_error * spec.slab_width_a };
    let every = MsdSpec { atoms: None, region: Region::All, components: [true, true, false], drift, origin_stride: stride, max_lag };
    // Ω: the periodic box's volume per atom, or (z not periodic) the first frame's z extent
    // over the area per atom
    let first = &fr.positions[..n];
    let height = if spec.box_z_a > 0.0 {
        spec.box_z_a
    } else {
        first.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max) - first.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min)
    };
    let omega = spec.area_a2 * height / n as f64;
    let delta_d_all = delta_d_all_atoms(fr, &every, n_planes * spec.area_a2, omega, w, spec.blocks)?;
    // Sliding of grain B against grain A (interiors, first to last frame).
    let last = &fr.positions[(fr.n_frames() - 1) * n..];
    let mut s = [[0.0f64; 2]; 2];
    let mut c = [0usize; 2];
    for i in 0..n {
        if interior[i] {
            let g = grain[i] as usize;
            c[g] += 1;
            for k in 0..2 {
                s[g][k] += last[i][k] - first[i][k];
            }
        }
    }
    let sliding = [0, 1].map(|k| s[1][k] / c[1] as f64 - s[0][k] / c[0] as f64);
    let slab_atoms = msd(&fr.slice(0, max_lag + 1), &MsdSpec { origin_stride: max_lag + 1, ..base })?.samples[0] as usize;
    Ok(BoundaryResult {
        atoms: n,
        frames: fr.n_frames(),
        frame_interval_ps: fr.dt_ps,
        slab_atoms_first_origin: slab_atoms,
        choice: all.choice,
        series,
        delta_d_slab_a3_ps: delta_d_slab,
        delta_d_all_a3_ps: delta_d_all,
        grain_sliding_a: sliding,
        curve: all.result.curve,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// A synthetic bicrystal: atoms on z layers 1 Å apart in a periodic box of 40 Å with planes at
    /// 10 and 30 Å; atoms within 1.5 Å of a plane (the two layers at ±0.5 Å) diffuse in-plane with D, every atom vibrates,
    /// and each grain drifts (slides) as a random walk of its own. Returns (positions, types).
    pub(crate) fn bicrystal(n_per_layer: usize, frames: usize, dt: f64, d: f64, seed: u64) -> (Vec<[f64; 3]>, Vec<u32>, Vec<bool>) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let layers = 40;
        let n = n_per_layer * layers;
        let hop = Normal::new(0.0, (2.0 * d * dt).sqrt()).unwrap();
        let slide = Normal::new(0.0, (2.0 * 0.2 * dt).sqrt()).unwrap();
        let vib = Normal::new(0.0, 0.15).unwrap();
        let site: Vec<[f64; 3]> = (0..n).map(|i| [(i % n_per_layer) as f64 * 0.7, 0.0, (i / n_per_layer) as f64 + 0.5]).collect();
        let grain_b: Vec<bool> = site.iter().map(|p| p[2] > 10.0 && p[2] < 30.0).collect();
        let in_gb: Vec<bool> = site.iter().map(|p| (p[2] - 10.0).abs() < 1.5 || (p[2] - 30.0).abs() < 1.5).collect();
        let types: Vec<u32> = (0..n).map(|i| if grain_b[i] { 3 } else { 1 } + (i % 2) as u32).collect();
        let mut walk = vec![[0.0f64; 2]; n];
        let mut drift = [[0.0f64; 2]; 2];
        let mut out = Vec::with_capacity(n * frames);
        for f in 0..frames {
            if f > 0 {
                for g in drift.iter_mut() {
                    g[0] += slide.sample(&mut rng);
                    g[1] += slide.sample(&mut rng);
                }
                for i in 0..n {
                    if in_gb[i] {
                        walk[i][0] += hop.sample(&mut rng);
                        walk[i][1] += hop.sample(&mut rng);
                    }
                }
            }
            for i in 0..n {
                let g = usize::from(grain_b[i]);
                out.push([
                    site[i][0] + walk[i][0] + drift[g][0] + vib.sample(&mut rng),
                    site[i][1] + walk[i][1] + drift[g][1] + vib.sample(&mut rng),
                    site[i][2] + vib.sample(&mut rng),
                ]);
            }
        }
        (out, types, in_gb)
    }

    fn spec(grains: GrainsBy) -> BoundarySpec {
        BoundarySpec {
            planes_z_a: vec![10.0, 30.0],
            box_z_a: 40.0,
            area_a2: 100.0,
            slab_width_a: 2.0,
            interior_distance_a: 4.0,
            grains,
            window: Window::Auto { criterion: Criterion::LogSlope, tolerance: 0.1 },
            max_lag_ps: 30.0,
            origin_every_ps: 1.0,
            blocks: 8,
        }
    }

    /// D of the slab and δ·D from all atoms come back within their errors, with planes or types
    /// labelling the grains, although the grains slide with D_slide = 0.2 Å²/ps ≫ D.
    #[test]
    fn recovers_d_and_delta_d_of_a_sliding_bicrystal() {
        let (d, dt) = (0.05, 0.5);
        let (pos, types, in_gb) = bicrystal(8, 1000, dt, d, 21);
        let fr = Frames { n_atoms: types.len(), positions: &pos, dt_ps: dt };
        let species = vec![("odd".to_string(), vec![1, 3]), ("even".to_string(), vec![2, 4])];
        for grains in [GrainsBy::Planes, GrainsBy::Types(vec![3, 4])] {
            let r = analyse_boundary(&fr, &types, &species, &spec(grains.clone())).unwrap();
            assert_eq!(r.choice.regime, Regime::Diffusive, "{grains:?}: {:?}", r.choice);
            assert_eq!(r.series.len(), 3);
            for s in &r.series {
                assert!(s.ci95_a2_ps.0 <= d && d <= s.ci95_a2_ps.1, "{grains:?} {}: {:?}", s.label, s.ci95_a2_ps);
                assert!(s.d_a2_ps.std_error < 0.15 * d, "{grains:?} {}: {:?}", s.label, s.d_a2_ps);
            }
            // Truth: the diffusing atoms are the 2 layers (1 Å apart) around each plane, so each
            // boundary is δ = 2 Å thick: δ·D = 2 Å × D (check: the 32 diffusing atoms at 12.5 Å³
            // each, over the two boundaries' 200 Å², are 2 Å thick)
            let m = in_gb.iter().filter(|b| **b).count() as f64;
            let truth = 2.0 * d;
            assert!((m * 12.5 / 200.0 - 2.0).abs() < 1e-12, "{m}");
            let e = r.delta_d_all_a3_ps;
            let (lo, hi) = e.ci95(7);
            assert!(lo <= truth && truth <= hi && e.std_error < 0.15 * truth, "{grains:?}: {e:?} vs {truth}");
        }
    }

    #[test]
    fn bad_specs_are_refused() {
        let (pos, types, _) = bicrystal(4, 100, 0.5, 0.05, 22);
        let fr = Frames { n_atoms: types.len(), positions: &pos, dt_ps: 0.5 };
        let mut s = spec(GrainsBy::Planes);
        s.interior_distance_a = 0.5;
        assert!(analyse_boundary(&fr, &types, &[], &s).unwrap_err().to_string().contains("outside the slab"));
        let mut s = spec(GrainsBy::Planes);
        s.interior_distance_a = 15.0;
        assert!(analyse_boundary(&fr, &types, &[], &s).unwrap_err().to_string().contains("to measure its drift"));
        let s = BoundarySpec { planes_z_a: vec![], ..spec(GrainsBy::Planes) };
        assert!(analyse_boundary(&fr, &types, &[], &s).is_err());
    }

    /// An uncertainty is a promise: over 12 independent specimens the 95 % intervals of the three
    /// series hold the true D at least 31 times in 36 (were the 36 independent, binomial with
    /// p = 0.95 gives fewer with probability 0.8 %; the three series of a specimen share atoms, so
    /// this is approximate; 35 of 36 when this was written).
    #[test]
    fn intervals_cover_the_truth() {
        let (d, dt) = (0.05, 0.5);
        let species = vec![("odd".to_string(), vec![1, 3]), ("even".to_string(), vec![2, 4])];
        let mut inside = 0;
        for seed in 0..12 {
            let (pos, types, _) = bicrystal(8, 1000, dt, d, 100 + seed);
            let fr = Frames { n_atoms: types.len(), positions: &pos, dt_ps: dt };
            let r = analyse_boundary(&fr, &types, &species, &spec(GrainsBy::Planes)).unwrap();
            inside += r.series.iter().filter(|s| s.ci95_a2_ps.0 <= d && d <= s.ci95_a2_ps.1).count();
        }
        assert!(inside >= 31, "{inside} of 36 intervals hold the truth");
    }
}
