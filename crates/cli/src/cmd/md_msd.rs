//! `sinter md msd`: grain-boundary diffusion from LAMMPS text dumps (ours or LAMMPS's), with the
//! same analysis as the diffusion study (crates/md/src/boundary_diffusion.rs).

use crate::output::Ctx;
use anyhow::{bail, Result};
use serde_json::json;
use sinterscale_core::io::Table;
use sinterscale_core::units::a2_ps_to_m2_s;
use sinterscale_md::boundary_diffusion::{analyse_boundary, BoundarySpec, GrainsBy, Window};
use sinterscale_md::dump::read_dumps;
use sinterscale_md::gb::planes_from_grains;
use sinterscale_md::msd::{local_log_slope, Criterion, Frames, Regime};
use std::path::PathBuf;

/// Grain-boundary diffusion from LAMMPS text dumps: D_gb, δ·D_gb and the diffusive window.
///
/// Reads `dump custom` text files (gzip too) with `id type` and `xu yu zu`, or `x y z` (or
/// `xs ys zs`) with `ix iy iz`; several files are joined in order (a repeated first frame is
/// kept once). The boundary is flat and normal to z: give its plane (one boundary) or both
/// planes of a periodic bicrystal, at the first frame, or give grain B's types and the two
/// planes are located at the first frame from the grains (midway between them). Atoms of the slab |z − z_gb| < δ/2 at each
/// time origin count, in-plane (d = 2), each referred to the drift of its grain (grains by the
/// planes, or by types with --grain-b-types), measured from the atoms farther than
/// --interior-distance-a from the planes. D comes from the lags where the MSD is linear
/// (--criterion: local slope of log MSD within --tolerance of 1, or a constant slope of the MSD
/// within --tolerance), with block standard errors and a 95 %
/// interval; δ·D also from all atoms over the boundary area. Series per `element` when the dump
/// has the column, else per --species.
///
/// Example: sinter md msd gb.dump.gz --timestep-fs 2 --plane-z 25.1,75.3 --json
///          sinter md msd seg1.dump seg2.dump --timestep-fs 1 --grain-b-types 3,4 --species Ni=1,3 --species Al=2,4
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// LAMMPS text dumps, in time order.
    #[arg(required = true)]
    pub dumps: Vec<PathBuf>,
    /// The MD time step of the run that wrote the dumps, fs (dumps store step numbers).
    #[arg(long)]
    pub timestep_fs: f64,
    /// Boundary plane(s) z at the first frame, Å: one, or two for a periodic bicrystal.
    /// Without it, --grain-b-types locates the two planes of a periodic bicrystal.
    #[arg(long, value_delimiter = ',')]
    pub plane_z: Vec<f64>,
    /// Slab width δ, nm (the same δ enters the DEM's D_eff).
    #[arg(long, default_value_t = 0.5)]
    pub slab_width_nm: f64,
    /// Atoms farther than this from every plane measure their grain's drift, Å.
    #[arg(long, default_value_t = 8.0)]
    pub interior_distance_a: f64,
    /// Types of grain B (comma-separated); without it, grains are split by the planes.
    /// Without --plane-z, the planes are located from these types at the first frame.
    #[arg(long, value_delimiter = ',')]
    pub grain_b_types: Option<Vec<u32>>,
    /// A species series NAME=TYPE[,TYPE...] (repeatable); default: by the dump's `element` column.
    #[arg(long)]
    pub species: Vec<String>,
    /// Lag window: `auto` (the diffusive regime) or `T0,T1` in ps.
    #[arg(long, default_value = "auto")]
    pub window: String,
    /// Allowed |d ln MSD/d ln t − 1| (log-slope) or |local dMSD/dt ÷ window slope − 1|
    /// (linear-growth) over the automatic window.
    #[arg(long, default_value_t = 0.1)]
    pub tolerance: f64,
    /// The automatic window's criterion: `log-slope` (the plateau counts against it; a factor 2
    /// of lags) or `linear-growth` (a constant slope of the MSD over a factor 4 of lags).
    #[arg(long, default_value = "log-slope", value_parser = ["log-slope", "linear-growth"])]
    pub criterion: String,
    /// Longest lag, ps (default: the run length over 1.5 blocks, so every block holds it).
    #[arg(long)]
    pub max_lag_ps: Option<f64>,
    /// A time origin every this many ps.
    #[arg(long, default_value_t = 1.0)]
    pub origin_every_ps: f64,
    /// Contiguous blocks for the standard errors.
    #[arg(long, default_value_t = 8)]
    pub blocks: usize,
    /// Write the slab's MSD and its local log slope to this CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

fn parse_species(list: &[String]) -> Result<Vec<(String, Vec<u32>)>> {
    list.iter()
        .map(|s| {
            let Some((name, types)) = s.split_once('=') else { bail!("--species `{s}`: expected NAME=TYPE[,TYPE...], e.g. Ni=1,3") };
            let t: Result<Vec<u32>, _> = types.split(',').map(|x| x.trim().parse::<u32>()).collect();
            match t {
                Ok(t) if !t.is_empty() && !name.is_empty() => Ok((name.to_string(), t)),
                _ => bail!("--species `{s}`: expected NAME=TYPE[,TYPE...] with positive integer types"),
            }
        })
        .collect()
}

pub fn run(a: Args, ctx: &Ctx) -> Result<()> {
    let positive = |v: f64| v > 0.0 && v.is_finite();
    if !positive(a.timestep_fs) {
        bail!("--timestep-fs {}: expected a positive time step in fs", a.timestep_fs);
    }
    if !(positive(a.slab_width_nm) && positive(a.origin_every_ps) && a.tolerance > 0.0 && a.tolerance < 1.0) {
        bail!("--slab-width-nm and --origin-every-ps must be positive, --tolerance in (0, 1)");
    }
    if a.blocks < 2 {
        bail!("--blocks {}: at least 2 blocks are needed for a standard error", a.blocks);
    }
    let window = if a.window == "auto" {
        let criterion = if a.criterion == "linear-growth" { Criterion::LinearGrowth } else { Criterion::LogSlope };
        Window::Auto { criterion, tolerance: a.tolerance }
    } else {
        let v: Vec<f64> = a.window.split(',').filter_map(|x| x.trim().parse().ok()).collect();
        match v.as_slice() {
            [t0, t1] if *t0 > 0.0 && t1 > t0 => Window::Fixed(*t0, *t1),
            _ => bail!("--window `{}`: expected `auto` or `T0,T1` in ps with 0 < T0 < T1", a.window),
        }
    };
    if a.plane_z.is_empty() && a.grain_b_types.is_none() {
        bail!("give the boundary planes (--plane-z Z[,Z2]) or grain B's types (--grain-b-types T[,T...]) to locate them");
    }
    let mut species = parse_species(&a.species)?;
    let t = read_dumps(&a.dumps)?;
    if t.n_frames() < 3 {
        bail!("{}: {} frames; an MSD needs many more", a.dumps[0].display(), t.n_frames());
    }
    let steps: Vec<u64> = t.timesteps.windows(2).map(|w| w[1] - w[0]).collect();
    if let Some(k) = steps.iter().position(|&s| s != steps[0]) {
        bail!(
            "the frames are not evenly spaced: timestep {} follows {} (every {} steps before); dump at a fixed interval",
            t.timesteps[k + 1],
            t.timesteps[k],
            steps[0]
        );
    }
    let dt_ps = steps[0] as f64 * a.timestep_fs * 1e-3;
    let nf = t.n_frames();
    let run_ps = (nf - 1) as f64 * dt_ps;
    let max_lag_ps = a.max_lag_ps.unwrap_or(run_ps / (1.5 * a.blocks as f64));
    if species.is_empty() {
        if let Some(el) = &t.elements {
            let mut names: Vec<String> = el.clone();
            names.sort();
            names.dedup();
            for name in names {
                let mut ts: Vec<u32> = (0..t.n_atoms()).filter(|&i| el[i] == name).map(|i| t.types[i]).collect();
                ts.sort_unstable();
                ts.dedup();
                // A type shared by two elements would mix them: the `element` column is per atom,
                // the mask per type; keep it only if the types separate the elements.
                if ts.iter().all(|ty| (0..t.n_atoms()).all(|i| t.types[i] != *ty || el[i] == name)) {
                    species.push((name, ts));
                }
            }
        }
    }
    let n_frames_mean = |d: usize| t.box_len.iter().map(|b| b[d]).sum::<f64>() / nf as f64;
    let (planes, planes_from) = match (&a.grain_b_types, a.plane_z.is_empty()) {
        (Some(b), true) => {
            // At the first frame, the box it was written in: a barostat may have moved the planes
            // since the structure the run started from.
            let z: Vec<f64> = t.positions[..t.n_atoms()].iter().map(|p| p[2]).collect();
            let is_b: Vec<bool> = t.types.iter().map(|ty| b.contains(ty)).collect();
            let planes = planes_from_grains(&z, &is_b, t.box_lo[0][2], t.box_len[0][2])
                .map_err(|e| anyhow::anyhow!("{}: --grain-b-types {b:?}: {e}", a.dumps[0].display()))?;
            (planes, "grain types")
        }
        _ => (a.plane_z.clone(), "given"),
    };
    let spec = BoundarySpec {
        planes_z_a: planes.clone(),
        box_z_a: n_frames_mean(2),
        area_a2: n_frames_mean(0) * n_frames_mean(1),
        slab_width_a: a.slab_width_nm * 10.0,
        interior_distance_a: a.interior_distance_a,
        grains: match &a.grain_b_types {
            Some(b) => GrainsBy::Types(b.clone()),
            None => GrainsBy::Planes,
        },
        window,
        max_lag_ps,
        origin_every_ps: a.origin_every_ps,
        blocks: a.blocks,
    };
    let fr = Frames { n_atoms: t.n_atoms(), positions: &t.positions, dt_ps };
    let r = analyse_boundary(&fr, &t.types, &species, &spec).map_err(|e| anyhow::anyhow!("{}: {e}", a.dumps[0].display()))?;
    if let Some(path) = &a.csv {
        let slope = local_log_slope(&r.curve);
        let mut tab = Table::new(["lag_ps", "msd_a2", "local_log_slope"]);
        // The first lags have no local slope (fewer than 3 lags in their neighbourhood): left out.
        for ((t, m), s) in r.curve.lag_ps.iter().zip(&r.curve.msd_a2).zip(&slope).filter(|(_, s)| s.is_finite()) {
            tab.push(vec![*t, *m, *s]);
        }
        tab.write_csv(path)?;
    }
    let m3 = |v: f64| v * 1e-18;
    let series: Vec<serde_json::Value> = r
        .series
        .iter()
        .map(|s| {
            json!({
                "species": s.label,
                "d_gb_m2_s": a2_ps_to_m2_s(s.d_a2_ps.value),
                "d_gb_std_error_m2_s": a2_ps_to_m2_s(s.d_a2_ps.std_error),
                "d_gb_ci95_m2_s": [a2_ps_to_m2_s(s.ci95_a2_ps.0), a2_ps_to_m2_s(s.ci95_a2_ps.1)],
                "plateau_a2": s.plateau_a2,
                "window_scan": s.window_scan.iter().map(|(w, e)| json!({"window_ps": [w.0, w.1], "d_gb_m2_s": a2_ps_to_m2_s(e.value), "d_gb_std_error_m2_s": a2_ps_to_m2_s(e.std_error)})).collect::<Vec<_>>(),
            })
        })
        .collect();
    let regime = match r.choice.regime {
        Regime::Diffusive => "diffusive",
        Regime::NotReached => "not_reached",
    };
    let summary = json!({
        "dumps": a.dumps,
        "atoms": r.atoms,
        "frames": r.frames,
        "frame_interval_ps": dt_ps,
        "run_ps": run_ps,
        "slab_atoms_first_origin": r.slab_atoms_first_origin,
        "planes_z_a": planes,
        "planes_from": planes_from,
        "window_ps": [r.choice.window_ps.0, r.choice.window_ps.1],
        "regime": regime,
        "criterion": r.choice.criterion,
        "tolerance": r.choice.tolerance,
        "local_slope_range": [r.choice.slope_range.0, r.choice.slope_range.1],
        "growth_range": [r.choice.growth_range.0, r.choice.growth_range.1],
        "msd_increment_over_window_a2": r.choice.increment_a2,
        "blocks": a.blocks,
        "series": series,
        "delta_d_gb_slab_m3_s": m3(r.delta_d_slab_a3_ps.value),
        "delta_d_gb_slab_std_error_m3_s": m3(r.delta_d_slab_a3_ps.std_error),
        "delta_d_gb_all_atoms_m3_s": m3(r.delta_d_all_a3_ps.value),
        "delta_d_gb_all_atoms_std_error_m3_s": m3(r.delta_d_all_a3_ps.std_error),
        "grain_sliding_a": r.grain_sliding_a,
    });
    let planes_text: Vec<String> = planes.iter().map(|z| format!("{z:.2}")).collect();
    let mut text = format!(
        "{} atoms, {} frames every {dt_ps} ps ({run_ps:.1} ps); planes z = {} Å ({planes_from}); {} atoms in the slab at the first origin\nwindow [{:.2}, {:.2}] ps: {regime} by {} (local log slope {:.2}–{:.2}, local dMSD/dt {:.2}–{:.2} × the window's, MSD increment {:.2} Å²)\n",
        r.atoms,
        r.frames,
        planes_text.join(", "),
        r.slab_atoms_first_origin,
        r.choice.window_ps.0,
        r.choice.window_ps.1,
        a.criterion,
        r.choice.slope_range.0,
        r.choice.slope_range.1,
        r.choice.growth_range.0,
        r.choice.growth_range.1,
        r.choice.increment_a2
    );
    for s in &r.series {
        text.push_str(&format!(
            "  {:<6} D_gb = {:.3e} ± {:.1e} m²/s (95 %: {:.3e} – {:.3e})\n",
            s.label,
            a2_ps_to_m2_s(s.d_a2_ps.value),
            a2_ps_to_m2_s(s.d_a2_ps.std_error),
            a2_ps_to_m2_s(s.ci95_a2_ps.0),
            a2_ps_to_m2_s(s.ci95_a2_ps.1)
        ));
    }
    text.push_str(&format!(
        "δ·D_gb = {:.3e} ± {:.1e} m³/s (slab), {:.3e} ± {:.1e} m³/s (all atoms over the boundary area)\ngrain sliding B − A: ({:.2}, {:.2}) Å\n",
        m3(r.delta_d_slab_a3_ps.value),
        m3(r.delta_d_slab_a3_ps.std_error),
        m3(r.delta_d_all_a3_ps.value),
        m3(r.delta_d_all_a3_ps.std_error),
        r.grain_sliding_a[0],
        r.grain_sliding_a[1]
    ));
    if r.choice.regime == Regime::NotReached {
        text.push_str("warning: the MSD did not reach its linear regime within the lags: D is an upper bound; run longer or hotter\n");
    }
    ctx.report(&text, &summary);
    Ok(())
}
