//! MSD analysis of a finished run's frames ([`crate::msd`]): D per species (all, Ni, Al) and
//! region (the boundary slab with d = 2 and the chosen drift removal, the grain interiors,
//! the bulk block), D_inst and D_avg with block standard errors, and the run's MSD CSV.

use super::config::{max_lag_ps, DriftMode, StudyConfig, WindowReference};
use super::results::{Est, GbInfo, RunResult, Series, WindowInfo};
use super::{tag, Kind};
use crate::gb::{dz_periodic, locate_boundaries, B2_SPECIES};
use crate::msd::{
    delta_d_all_atoms, diffusion, diffusion_auto, diffusion_fixed, AutoDiffusion, Drift, Frames, MsdSpec, Regime, Region, BOUNDARY,
};
use crate::system::System;
use crate::MdError;
use sinterscale_core::io::Table;
use sinterscale_core::units::a2_ps_to_m2_s;
use std::path::Path;

/// Atom masks (by id order) of the species: all, Ni, Al.
fn species_masks(sys: &System) -> Vec<(String, Option<Vec<bool>>)> {
    let order = sys.id_order();
    let mut v = vec![("all".to_string(), None)];
    for (t, s) in B2_SPECIES.iter().enumerate() {
        v.push((s.to_string(), Some(order.iter().map(|&i| sys.typ[i] == t as u32).collect())));
    }
    v
}

#[allow(clippy::too_many_arguments)]
pub(super) fn analyse(
    cfg: &StudyConfig,
    name: &str,
    kind: &Kind,
    t: f64,
    sys: &System,
    gb: Option<&GbInfo>,
    frames: &[[f64; 3]],
    n: usize,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<RunResult, MdError> {
    let a = &cfg.analysis;
    let fr = Frames { n_atoms: n, positions: frames, dt_ps: cfg.md.sample_every_ps };
    let max_lag = (max_lag_ps(cfg) / cfg.md.sample_every_ps).round() as usize;
    // The window: fixed, or the diffusive window of the reference series (all atoms of the
    // boundary slab or of the bulk block); every series of the run uses the same one.
    let pick = |spec: &MsdSpec| -> Result<AutoDiffusion, crate::msd::MsdError> {
        match a.window_ps {
            Some(w) => diffusion_fixed(&fr, spec, (w[0], w[1]), a.window_criterion, a.slope_tolerance, a.blocks),
            None => diffusion_auto(&fr, spec, a.window_criterion, a.slope_tolerance, a.blocks),
        }
    };
    let stride = ((a.origin_every_ps / cfg.md.sample_every_ps).round() as usize).max(1);
    let lz = sys.bx.len[2];
    let masks = species_masks(sys);
    let mut series = Vec::new();
    let mut table = Table::new(vec!["lag_ps".to_string()]);
    let mut curves: Vec<Vec<f64>> = Vec::new();
    let mut push = |label: &str, s: Series, c: &crate::msd::MsdCurve| {
        table.columns.push(format!("msd_{}_a2", column_token(label)));
        if curves.is_empty() {
            curves.push(c.lag_ps.clone());
        }
        curves.push(c.msd_a2.clone());
        series.push(s);
    };
    let est = |e: crate::msd::Estimate| Est { value: a2_ps_to_m2_s(e.value), std_error: a2_ps_to_m2_s(e.std_error) };
    let err = |e: crate::msd::MsdError| MdError::Invalid(format!("{name} {t} K: MSD analysis: {e}"));
    let ci = |e: crate::msd::Estimate| {
        let (lo, hi) = e.ci95(a.blocks - 1);
        Some([a2_ps_to_m2_s(lo), a2_ps_to_m2_s(hi)])
    };
    let info = |label: &str, x: &AutoDiffusion| WindowInfo {
        mode: if a.window_ps.is_some() { "fixed" } else { "auto" }.into(),
        reference: label.into(),
        regime: x.choice.regime,
        criterion: x.choice.criterion,
        local_slope_range: [x.choice.slope_range.0, x.choice.slope_range.1],
        growth_range: Some([x.choice.growth_range.0, x.choice.growth_range.1]).filter(|g| g.iter().all(|v| v.is_finite())),
        msd_increment_a2: x.choice.increment_a2,
        window_scan: x.window_scan.iter().map(|(w, e)| ([w.0, w.1], est(*e))).collect(),
    };
    let window_info;
    let w;
    let mut delta_d_all = None;
    let mut boundary_z = None;
    let mut sliding = None;
    let mut vacancy_fraction = None;
    match kind {
        Kind::Boundary(_) => {
            let g = gb.expect("boundary info");
            // Boundary planes at the start of production: the relaxed ones scaled with the box,
            // refined from the grain labels.
            let f0: Vec<[f64; 3]> = frames[..n].to_vec();
            let mut s0 = sys.clone();
            let order = s0.id_order();
            for (k, &i) in order.iter().enumerate() {
                s0.x[i] = f0[k];
            }
            s0.wrap_all();
            let scale = lz / g.box_a[2];
            let guess = [g.boundary_z_a[0] * scale, g.boundary_z_a[1] * scale];
            let zb = locate_boundaries(&s0, &g.grain_of_id, guess);
            boundary_z = Some(zb);
            let dist: Vec<f64> =
                f0.iter().map(|p| zb.iter().map(|&c| dz_periodic(p[2], c, lz).abs()).fold(f64::INFINITY, f64::min)).collect();
            let interior: Vec<bool> = dist.iter().map(|&d| d > a.interior_distance_a).collect();
            let grain_of_atom: Vec<u32> = (0..n).map(|k| if interior[k] { g.grain_of_id[k] as u32 } else { BOUNDARY }).collect();
            // Sliding: mean in-plane displacement of grain B's interior minus grain A's.
            let last = &frames[(fr.n_frames() - 1) * n..];
            let mut dsum = [[0.0f64; 2]; 2];
            let mut cnt = [0usize; 2];
            for k in 0..n {
                if interior[k] {
                    let gi = g.grain_of_id[k] as usize;
                    cnt[gi] += 1;
                    for d in 0..2 {
                        dsum[gi][d] += last[k][d] - f0[k][d];
                    }
                }
            }
            if cnt[0] > 0 && cnt[1] > 0 {
                sliding = Some([0, 1].map(|d| dsum[1][d] / cnt[1] as f64 - dsum[0][d] / cnt[0] as f64));
            }
            let drift = match a.drift {
                DriftMode::Grains => Drift::Grains { grain_of_atom, source: interior },
                DriftMode::OwnGrain => Drift::Grains { grain_of_atom: g.grain_of_id.iter().map(|&x| x as u32).collect(), source: interior },
                DriftMode::Global => Drift::Global,
                DriftMode::None => Drift::None,
            };
            let hw = 0.5 * a.slab_width_nm * 10.0;
            let slab = MsdSpec {
                atoms: None,
                region: Region::Slab { centers_z: zb.to_vec(), half_width: hw, box_z: lz },
                components: [true, true, false],
                drift: drift.clone(),
                origin_stride: stride,
                max_lag,
            };
            // δ·D_gb from all atoms over both boundaries' area (no slab width).
            let every = MsdSpec { region: Region::All, ..slab.clone() };
            let area = 2.0 * sys.bx.len[0] * sys.bx.len[1];
            // the volume per atom of the (NVT) box
            let omega = sys.bx.len[0] * sys.bx.len[1] * sys.bx.len[2] / n as f64;
            let (reference, label) = match a.window_reference {
                WindowReference::Slab => (pick(&slab).map_err(err)?, "gb all"),
                WindowReference::AllAtoms => (pick(&every).map_err(err)?, "all atoms"),
            };
            w = [reference.choice.window_ps.0, reference.choice.window_ps.1];
            window_info = Some(info(label, &reference));
            let dd = delta_d_all_atoms(&fr, &every, area, omega, (w[0], w[1]), a.blocks).map_err(err)?;
            delta_d_all = Some(Est { value: dd.value * 1e-18, std_error: dd.std_error * 1e-18 });
            if a.window_reference == WindowReference::AllAtoms {
                // D_gb = δ·D_gb / δ: the product the DEM's D_eff takes, with the card's δ.
                let r = &reference.result;
                let k = omega * n as f64 / area / (a.slab_width_nm * 10.0);
                let scale = |e: crate::msd::Estimate| crate::msd::Estimate { value: k * e.value, std_error: k * e.std_error };
                let d = est(scale(r.d_inst_a2_ps));
                let s = Series {
                    species: "all".into(),
                    region: "gb_delta".into(),
                    dimensionality: 2,
                    d_inst_m2_s: d,
                    d_avg_m2_s: est(scale(r.d_avg_a2_ps)),
                    plateau_a2: r.plateau_a2,
                    delta_d_m3_s: Some(d.value * a.slab_width_nm * 1e-9),
                    d_vacancy_corrected_m2_s: None,
                    ci95_m2_s: ci(scale(r.d_inst_a2_ps)),
                };
                push("all_atoms_all", s, &r.curve);
            }
            for (sp, mask) in &masks {
                let spec = MsdSpec { atoms: mask.clone(), ..slab.clone() };
                let r = if mask.is_none() && a.window_reference == WindowReference::Slab {
                    reference.result.clone()
                } else {
                    diffusion(&fr, &spec, (w[0], w[1]), a.blocks).map_err(err)?
                };
                let d = est(r.d_inst_a2_ps);
                let s = Series {
                    species: sp.clone(),
                    region: "gb".into(),
                    dimensionality: 2,
                    d_inst_m2_s: d,
                    d_avg_m2_s: est(r.d_avg_a2_ps),
                    plateau_a2: r.plateau_a2,
                    delta_d_m3_s: Some(d.value * a.slab_width_nm * 1e-9),
                    d_vacancy_corrected_m2_s: None,
                    ci95_m2_s: ci(r.d_inst_a2_ps),
                };
                push(&format!("gb_{sp}"), s, &r.curve);
                if sp == "all" {
                    for &wd in &a.extra_slab_widths_nm {
                        let spec =
                            MsdSpec { region: Region::Slab { centers_z: zb.to_vec(), half_width: 5.0 * wd, box_z: lz }, ..spec.clone() };
                        let r = diffusion(&fr, &spec, (w[0], w[1]), a.blocks).map_err(err)?;
                        let d = est(r.d_inst_a2_ps);
                        let s = Series {
                            species: sp.clone(),
                            region: format!("gb@{wd}nm"),
                            dimensionality: 2,
                            d_inst_m2_s: d,
                            d_avg_m2_s: est(r.d_avg_a2_ps),
                            plateau_a2: r.plateau_a2,
                            delta_d_m3_s: Some(d.value * wd * 1e-9),
                            d_vacancy_corrected_m2_s: None,
                            ci95_m2_s: ci(r.d_inst_a2_ps),
                        };
                        push(&format!("gb@{wd}nm_{sp}"), s, &r.curve);
                    }
                }
                let spec = MsdSpec {
                    region: Region::OutsideSlab { centers_z: zb.to_vec(), half_width: a.interior_distance_a, box_z: lz },
                    components: [true; 3],
                    ..spec
                };
                let r = match diffusion(&fr, &spec, (w[0], w[1]), a.blocks) {
                    Ok(r) => r,
                    Err(crate::msd::MsdError::EmptySelection) => {
                        progress(&format!(
                            "{name} {t} K: no atoms farther than analysis.interior_distance_a = {} Å from the boundaries; no interior series",
                            a.interior_distance_a
                        ));
                        continue;
                    }
                    Err(e) => return Err(err(e)),
                };
                let s = Series {
                    species: sp.clone(),
                    region: "interior".into(),
                    dimensionality: 3,
                    d_inst_m2_s: est(r.d_inst_a2_ps),
                    d_avg_m2_s: est(r.d_avg_a2_ps),
                    plateau_a2: r.plateau_a2,
                    delta_d_m3_s: None,
                    d_vacancy_corrected_m2_s: None,
                    ci95_m2_s: ci(r.d_inst_a2_ps),
                };
                push(&format!("interior_{sp}"), s, &r.curve);
            }
        }
        Kind::Bulk => {
            let sites = n + cfg.bulk.vacancies;
            let cv = cfg.bulk.vacancies as f64 / sites as f64;
            vacancy_fraction = Some(cv);
            let block =
                MsdSpec { atoms: None, region: Region::All, components: [true; 3], drift: Drift::Global, origin_stride: stride, max_lag };
            let reference = pick(&block).map_err(err)?;
            w = [reference.choice.window_ps.0, reference.choice.window_ps.1];
            window_info = Some(info("bulk all", &reference));
            for (sp, mask) in &masks {
                let spec = MsdSpec { atoms: mask.clone(), ..block.clone() };
                let r =
                    if mask.is_none() { reference.result.clone() } else { diffusion(&fr, &spec, (w[0], w[1]), a.blocks).map_err(err)? };
                let d = est(r.d_inst_a2_ps);
                let corr = (cfg.bulk.correct_vacancy && cv > 0.0)
                    .then(|| crate::properties::vacancy_corrected(d.value, cv, cfg.bulk.e_f_ev, cfg.bulk.s_f_kb, t));
                let s = Series {
                    species: sp.clone(),
                    region: "bulk".into(),
                    dimensionality: 3,
                    d_inst_m2_s: d,
                    d_avg_m2_s: est(r.d_avg_a2_ps),
                    plateau_a2: r.plateau_a2,
                    delta_d_m3_s: None,
                    d_vacancy_corrected_m2_s: corr,
                    ci95_m2_s: ci(r.d_inst_a2_ps),
                };
                push(&format!("bulk_{sp}"), s, &r.curve);
            }
        }
    }
    for k in 0..curves[0].len() {
        table.push(curves.iter().map(|c| c[k]).collect());
    }
    let csv = out.join(format!("msd_{}_{:.0}K.csv", tag(name), t));
    table.write_csv(&csv)?;
    if let Some(wi) = &window_info {
        progress(&format!(
            "{name} {t} K: window [{:.2}, {:.2}] ps ({}, {}, by {}): local log slope {:.2}–{:.2}{}, MSD increment {:.2} Å²{}",
            w[0],
            w[1],
            wi.mode,
            wi.reference,
            match wi.criterion {
                crate::msd::Criterion::LogSlope => "log slope",
                crate::msd::Criterion::LinearGrowth => "linear growth",
            },
            wi.local_slope_range[0],
            wi.local_slope_range[1],
            wi.growth_range.map_or(String::new(), |g| format!(", local dMSD/dt {:.2}–{:.2} × the window's", g[0], g[1])),
            wi.msd_increment_a2,
            if wi.regime == Regime::Diffusive { "" } else { " — NOT the diffusive regime: D is an upper bound" }
        ));
    }
    for s in &series {
        progress(&format!(
            "{name} {t} K: {:>3} {:<8} D_inst = {:.3e} ± {:.1e} m²/s ({:.0} %), D_avg = {:.3e} m²/s",
            s.species,
            s.region,
            s.d_inst_m2_s.value,
            s.d_inst_m2_s.std_error,
            100.0 * s.d_inst_m2_s.std_error / s.d_inst_m2_s.value.abs(),
            s.d_avg_m2_s.value
        ));
    }
    Ok(RunResult {
        system: name.to_string(),
        t_k: t,
        atoms: n,
        frames: fr.n_frames(),
        production_ps: cfg.md.production_ps,
        window_ps: w,
        blocks: a.blocks,
        boundary_z_a: boundary_z,
        box_a: sys.bx.len,
        mean_temperature_k: f64::NAN,
        grain_sliding_a: sliding,
        vacancy_fraction,
        npt_mean_box_a: None,
        npt_box_samples: 0,
        series,
        window: window_info,
        delta_d_all_atoms_m3_s: delta_d_all,
        msd_csv: csv,
        wall_s: 0.0,
        md: cfg.md.clone(),
        analysis: cfg.analysis.clone(),
        bicrystal: boundary_z.is_some().then(|| cfg.bicrystal.clone()),
        bulk: boundary_z.is_none().then(|| cfg.bulk.clone()),
        engine: None,
    })
}

/// A series label as a CSV column token (docs/outputs.md): lower case, `@` as `_at_` and the
/// decimal point as `p` (`gb@0.25nm_Ni` → `gb_at_0p25nm_ni`), anything else outside
/// `[a-z0-9_]` as `_`.
fn column_token(label: &str) -> String {
    let mut s = String::new();
    for c in label.chars() {
        match c {
            '@' => s.push_str("_at_"),
            '.' => s.push('p'),
            c if c.is_ascii_alphanumeric() => s.push(c.to_ascii_lowercase()),
            _ => s.push('_'),
        }
    }
    while s.contains("__") {
        s = s.replace("__", "_");
    }
    s.trim_matches('_').to_string()
}
