//! The RVE's stages: the packing ([`pack`]), then per run the cold loading and the thermal cycle
//! along a stress path ([`cycle`]), with the rows of `rve.csv` and the run's summary.
//!
//! (Over 600 lines on purpose: the packing and the cycle share the cell's servo, the adaptive step
//! and the row writer; split, each would repeat them.)

use super::{RveRunSpec, RveSetup, StressPath};
use crate::engine::cell::{AxisControl, PeriodicCell};
use crate::engine::decomposed::Spread;
use crate::engine::world::{World, WorldParams};
use crate::laws::sintering::{SinterState, SinteringLaw};
use crate::process::hot_press::{mean_contact_radius, mean_neck};
use crate::process::outputs::{frame_sintering, FrameSet};
use crate::process::quasi_static::AdaptiveStep;
use glam::DVec3;
use serde::Serialize;
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::ranks::{Ranks, Single};
use sinterscale_core::InputError;
use std::path::PathBuf;
use std::time::Instant;

/// Columns of `rve.csv` (heating clock; x, y lateral, z axial; tension positive).
pub const COLUMNS: [&str; 31] = [
    "stage",
    "step",
    "time_s",
    "temperature_k",
    "pressure_pa",
    "lx_m",
    "ly_m",
    "lz_m",
    "relative_density",
    "neck_radius_over_r",
    "contact_radius_over_r",
    "sintering_contacts",
    "coordination",
    "contacts",
    "sigma_xx_pa",
    "sigma_yy_pa",
    "sigma_zz_pa",
    "sigma_sint_pa",
    "sigma_sint_xx_pa",
    "sigma_sint_yy_pa",
    "sigma_sint_zz_pa",
    "strain_rate_x_per_s",
    "strain_rate_y_per_s",
    "strain_rate_z_per_s",
    "thermal_strain",
    "kinetic_to_elastic_energy",
    "unbalanced_force_ratio",
    "mass_scale",
    "dt_s",
    "box_mass_kg",
    "sigma_target_error",
];

/// A packed periodic cell, ready for a path.
pub struct Packed {
    pub world: World<SinteringLaw>,
    pub seed: u64,
    /// Relative density, coordination and mean stress after the packing's relaxation.
    pub density: f64,
    pub coordination: f64,
    pub mean_stress_pa: f64,
    /// Whether the compression stopped at the chosen density (false: it jammed first).
    pub reached_target: bool,
    pub steps: u64,
    pub wall_s: f64,
}

impl Packed {
    /// A copy through the checkpoint format (bit for bit), with the law `law`.
    pub fn duplicate(&self, law: SinteringLaw) -> World<SinteringLaw> {
        let bytes = crate::engine::checkpoint::to_bytes(&self.world, &serde_json::Value::Null);
        crate::engine::checkpoint::from_bytes(&bytes, law).expect("own checkpoint").0
    }
}

/// The cycle's law: the setup's, with the tangential dashpot of the sintering contact on
/// (γ_t = the normal damping ratio; see [`crate::laws::SinterParams::tangential_damping_ratio`]).
pub fn rve_law(s: &RveSetup) -> SinteringLaw {
    let mut law = s.source.law.clone();
    law.params.tangential_damping_ratio = law.params.damping_ratio;
    law
}

/// The packing friction's law: the setup's sintering law, cold, with μ_pack between particles.
fn packing_law(s: &RveSetup) -> SinteringLaw {
    let mut law = s.source.law.clone();
    law.cold.set_friction(0, 0, s.rve.packing_friction);
    law
}

fn non_finite(w: &World<SinteringLaw>) -> bool {
    !(w.particles.pos.iter().all(|x| x.is_finite()) && w.cell.as_ref().is_some_and(|c| c.lengths.is_finite()))
}

fn unstable(s: &RveSetup, w: &World<SinteringLaw>, stage: &str) -> InputError {
    InputError::Invalid {
        file: s.source.press.config.clone(),
        key: "rve".into(),
        message: format!("the periodic cell became unstable at step {} of the {stage} (non-finite positions)", w.step),
    }
}

fn mean_stress(w: &World<SinteringLaw>) -> f64 {
    let c = w.cell.as_ref().expect("periodic");
    (c.stress[0][0] + c.stress[1][1] + c.stress[2][2]) / 3.0
}

/// Packs `s.rve.particles` spheres of the powder's sizes in a periodic cube (seed `seed`): random
/// insertion at solid fraction 0.3, isotropic compression with μ_pack to ρ0 or to jamming, then
/// relaxation under the isotropic stress `jam_pressure_pa`. At the die config's cold-pressing step
/// and mass scale.
pub fn pack(s: &RveSetup, seed: u64, progress: &mut dyn FnMut(&str)) -> Result<Packed, InputError> {
    let t0 = Instant::now();
    let n = s.rve.particles;
    let rho_in = 0.3;
    let mean_v = s.sizes.sample_n(4000, seed ^ 0x5eed).iter().map(|r| r.powi(3)).sum::<f64>() / 4000.0 * 4.0 / 3.0 * std::f64::consts::PI;
    let edge = (n as f64 * mean_v / rho_in).cbrt();
    let pk = crate::packing::random_periodic(n, &s.sizes, edge, seed).map_err(|message| InputError::Invalid {
        file: s.source.press.config.clone(),
        key: "rve.particles".into(),
        message,
    })?;
    let mut p = crate::engine::particles::Particles::new();
    for (x, r) in pk.centres.iter().zip(&pk.radii) {
        p.push(*x, *r, s.source.press.material.density, 0);
    }
    // the packing needs a structure, not a history: masses ×100 over the die's cold pressing
    // (step ×10), compression in 4000 steps
    let press = &s.source.press.params;
    let params = WorldParams { dt: 10.0 * press.dt, gravity: DVec3::ZERO, skin: press.skin, mass_scale: 100.0 * press.mass_scale };
    let dt = params.dt;
    let mut w = World::periodic(p, PeriodicCell::new(DVec3::splat(edge)), packing_law(s), params);
    w.temperature = s.source.initial_temperature;
    w.compute_forces();
    // 1. frictionless compression at a strain rate to ρ0 (a gas below the frictionless jamming
    //    density 0.64), in 4000 steps
    let rho0 = s.rve.initial_density;
    let strain = (rho0 / w.relative_density()).ln() / 3.0;
    let rate = -strain / (4000.0 * dt);
    w.law.cold.set_friction(0, 0, 0.0);
    if let Some(c) = w.cell.as_mut() {
        c.control = [AxisControl::StrainRate(rate); 3];
    }
    let mut reached = false;
    let mut steps = 0u64;
    while steps < 20_000 {
        let chunk = (((rho0 / w.relative_density()).ln() / (-3.0 * rate * dt)).ceil() as u64).clamp(1, 100);
        w.run(chunk);
        steps += chunk;
        if non_finite(&w) {
            return Err(unstable(s, &w, "packing"));
        }
        if w.relative_density() >= rho0 * (1.0 - 1e-6) {
            reached = true;
            break;
        }
        // jammed before ρ0 (ρ0 above the frictionless jamming density)
        let (z, _, _) = w.coordination();
        if -mean_stress(&w) > s.rve.jam_pressure_pa && z > 4.0 {
            break;
        }
    }
    // 2. with the packing friction, on at a quarter of the rate until the contact network carries
    //    jam_pressure_pa (coordination above 4): ρ0 or a little above (friction arrests the
    //    rearrangements early)
    w.law.cold.set_friction(0, 0, s.rve.packing_friction);
    if let Some(c) = w.cell.as_mut() {
        c.control = [AxisControl::StrainRate(0.25 * rate); 3];
    }
    let mut jammed = false;
    for _ in 0..200 {
        w.run(100);
        steps += 100;
        if non_finite(&w) {
            return Err(unstable(s, &w, "packing"));
        }
        let (z, _, _) = w.coordination();
        if -mean_stress(&w) > s.rve.jam_pressure_pa && z > 4.0 {
            jammed = true;
            break;
        }
    }
    if !jammed {
        return Err(InputError::Invalid {
            file: s.source.press.config.clone(),
            key: "rve.initial_density".into(),
            message: format!(
                "the packing did not jam (ρ {:.4}, mean stress {:.3e} Pa after {steps} steps)",
                w.relative_density(),
                mean_stress(&w)
            ),
        });
    }
    // relax under the isotropic stress −jam_pressure_pa until the kinetic energy has gone and
    // the mean stress holds it: a compression checked every 100 steps overshoots by up to tens
    // of MPa on Hertz contacts this stiff, and a transient stress at a density below the
    // packing's jamming density falls apart at constant volume (measured: coordination 1);
    // under a stress the box finds the statically jammed density instead
    let p_jam = s.rve.jam_pressure_pa;
    let f = s.source.stability_fraction;
    if let Some(c) = w.cell.as_mut() {
        c.control = [AxisControl::Stress(-p_jam); 3];
        c.velocity = DVec3::ZERO;
    }
    // the box mass from the jammed network, kept (a mass from the contacts of a box that has
    // just lost them would be near zero and the box would run away); the relaxation is done when
    // the density has stopped moving (|Δρ| < 1e-4 over 500 steps) with the mean stress at the
    // target and a load-bearing network (z > 4). The kinetic energy of the rattlers does not
    // go (measured KE/elastic 0.1–0.15 at rest), so it is not the criterion; the cycle starts
    // from rest.
    let mut relaxed = false;
    let (k_max, _) = stiffness(&w);
    set_box_mass(&mut w, k_max, dt, f);
    let mut rho_hist = Vec::new();
    for k in 0..200 {
        w.run(100);
        steps += 100;
        if non_finite(&w) {
            return Err(unstable(s, &w, "packing"));
        }
        rho_hist.push(w.relative_density());
        let (z, _, _) = w.coordination();
        let still = k >= 9 && (rho_hist[k] - rho_hist[k - 5]).abs() < 1e-4;
        if still && (mean_stress(&w) + p_jam).abs() < 0.05 * p_jam && z > 4.0 {
            relaxed = true;
            break;
        }
    }
    if !relaxed {
        return Err(InputError::Invalid {
            file: s.source.press.config.clone(),
            key: "rve.jam_pressure_pa".into(),
            message: format!(
                "the packing did not come to rest under {p_jam:.3e} Pa (ρ {:.4}, mean stress {:.3e} Pa after {steps} steps)",
                w.relative_density(),
                mean_stress(&w)
            ),
        });
    }
    if let Some(c) = w.cell.as_mut() {
        c.velocity = DVec3::ZERO;
    }
    for v in w.particles.vel.iter_mut().chain(w.particles.omega.iter_mut()) {
        *v = DVec3::ZERO;
    }
    if non_finite(&w) {
        return Err(unstable(s, &w, "packing"));
    }
    let (z, _, _) = w.coordination();
    let out = Packed {
        density: w.relative_density(),
        coordination: z,
        mean_stress_pa: mean_stress(&w),
        reached_target: reached,
        steps,
        wall_s: t0.elapsed().as_secs_f64(),
        seed,
        world: w,
    };
    progress(&format!(
        "packed {n} spheres (seed {seed}): ρ {:.4}{}, coordination {:.2}, mean stress {:.3e} Pa, {steps} steps in {:.1} s",
        out.density,
        if reached { "" } else { " (jammed before ρ0)" },
        out.coordination,
        out.mean_stress_pa,
        out.wall_s
    ));
    Ok(out)
}

/// Process time between two quasi-static checks of the adaptive step, s.
const CHECK_EVERY_S: f64 = 5.0;

/// Seconds over which the uniaxial path releases its lateral stress (and free sintering its
/// packing pressure).
pub const UNIAXIAL_RELEASE_S: f64 = 120.0;
/// The mean neck radius a/r at which the uniaxial path starts to release its lateral stress
/// (the default of `rve.uniaxial_release_neck`). Measured, 1000 spheres, the paper's cycle:
/// released at a/r 0.3 the cells at 15 and 30 MPa failed within ~500 s (they dilated, ρ 0.6155 →
/// 0.387 at 15 MPa, and spread until the box was under twice the pair cutoff); released at 0.45,
/// the 15 MPa cell runs to the end of the hold, quasi-static (ρ 0.7427), and the 30 MPa one fails
/// ~540 s after its release (ρ 0.70 → 0.64); at 0.55 both fail within ~30 s of theirs.
pub const UNIAXIAL_RELEASE_NECK: f64 = 0.45;

/// The axes' controls of a path at pressure `p` at heating-clock time `t` (the die's lateral
/// axes: strain rate 0).
///
/// A packing whose contacts have no strength cannot carry a uniaxial stress without lateral
/// confinement: it collapses (measured: a cold-pressed cell released at T_start flattened to a
/// tenth of its height within 110 s at 5 MPa — a sintering contact holds tension only while its
/// viscous approach u_s exceeds the stretch, and young necks have little). So the uniaxial path is
/// pressed hydrostatically until the mean neck reaches [`UNIAXIAL_RELEASE_NECK`] (at
/// `t_release`), then releases its lateral stress linearly over [`UNIAXIAL_RELEASE_S`], as a
/// sinter-forging is loaded once the compact holds together. Free sintering likewise: an
/// unloaded packing is marginal (its contacts open at the slightest rebound and a box at zero
/// stress with no contacts coasts), so it keeps its packing pressure `p_jam` until the contacts
/// sinter at `t_sinter` and releases it to σ = 0 over the same interval.
fn controls(path: StressPath, p: f64, p_jam: f64, t: f64, t_sinter: f64, t_release: f64) -> [AxisControl; 3] {
    use AxisControl::{StrainRate, Stress};
    let release = |from: f64, t0: f64| from * (1.0 - ((t - t0) / UNIAXIAL_RELEASE_S).clamp(0.0, 1.0));
    match path {
        StressPath::Free => [Stress(release(-p_jam, t_sinter)); 3],
        StressPath::Hydrostatic => [Stress(-p); 3],
        StressPath::Die => [StrainRate(0.0), StrainRate(0.0), Stress(-p)],
        StressPath::Uniaxial => {
            let lateral = release(-p, t_release);
            [Stress(lateral), Stress(lateral), Stress(-p)]
        }
    }
}

/// Largest normal stiffness 2E* sqrt(R* u) of the touching pairs, and the box's geometric factors
/// G_a = Σ (d_a n_a)²/L_a² (the box stiffness along a is at most k G_a).
fn stiffness(w: &World<SinteringLaw>) -> (f64, DVec3) {
    stiffness_of(w, &[stiffness_parts(w, &|_| true)])
}

/// [`stiffness`]'s parts over the pairs `pair` (the largest k, and Σ (d_a n_a)²).
fn stiffness_parts(w: &World<SinteringLaw>, pair: &dyn Fn(usize) -> bool) -> Vec<f64> {
    let e = w.law.cold.pair(0, 0).e_star;
    let (mut k, mut g) = (0.0f64, DVec3::ZERO);
    for (m, o) in w.contacts.out.iter().enumerate() {
        if o.h > 0.0 && pair(m) {
            let geo = w.pair_geometry(m);
            k = k.max(2.0 * e * (geo.r_eff * geo.overlap).sqrt());
            let d = geo.normal * (geo.r_i + geo.r_j - geo.overlap);
            g += (d * geo.normal) * (d * geo.normal);
        }
    }
    vec![k, g.x, g.y, g.z]
}

/// [`stiffness`] from the parts of every rank (in rank order).
fn stiffness_of(w: &World<SinteringLaw>, parts: &[Vec<f64>]) -> (f64, DVec3) {
    let l = w.cell.as_ref().expect("periodic").lengths;
    let (mut k, mut g) = (0.0f64, DVec3::ZERO);
    for p in parts {
        k = k.max(p[0]);
        g += DVec3::new(p[1], p[2], p[3]);
    }
    (k, g / (l * l))
}

/// The box masses for the step dt from the box's geometric factors `g`: the box mode at most as
/// fast as the stiffest contact's, M_a = (dt/f)² k G_a.
fn box_mass(g: DVec3, k: f64, dt: f64, f: f64) -> DVec3 {
    (g * k * (dt / f).powi(2)).max(DVec3::splat(f64::MIN_POSITIVE))
}

fn set_box_mass(w: &mut World<SinteringLaw>, k: f64, dt: f64, f: f64) {
    let m = box_mass(stiffness(w).1, k, dt, f);
    if let Some(c) = w.cell.as_mut() {
        c.mass = m;
    }
}

/// The kinetic-to-elastic energy ratio and the unbalanced-force ratio of a periodic cell:
/// mean |net force| over the mean, over the touching pairs, of the larger of the pair's force
/// and its sintering force F_s. (Against the net contact force alone, as the die's measure, a
/// freely sintering contact whose elastic force balances F_s would count as unloaded, and any
/// imbalance as large.)
pub fn quasi_static_ratios(w: &World<SinteringLaw>) -> (f64, f64) {
    quasi_static_of(w.particles.len(), &[quasi_static_parts(w, &|_| true, &|_| true)])
}

/// [`quasi_static_ratios`]'s sums over the spheres `sphere` and the pairs `pair`: kinetic and
/// elastic energy, Σ |F_net|, Σ max(|F|, F_s) and the count of the touching pairs.
fn quasi_static_parts(w: &World<SinteringLaw>, sphere: &dyn Fn(usize) -> bool, pair: &dyn Fn(usize) -> bool) -> Vec<f64> {
    let q = w.quasi_static_sums(sphere, pair);
    let law = &w.law;
    let (mut sum, mut nc) = (0.0, 0usize);
    for (k, o) in w.contacts.out.iter().enumerate() {
        if o.h > 0.0 && pair(k) {
            let g = w.pair_geometry(k);
            sum += o.f.length().max(law.sintering_force(&g, &w.contacts.state[k]));
            nc += 1;
        }
    }
    vec![q.kinetic, q.elastic, q.net_force, sum, nc as f64]
}

/// [`quasi_static_ratios`] of `n` spheres from the parts of every rank (in rank order).
fn quasi_static_of(n: usize, parts: &[Vec<f64>]) -> (f64, f64) {
    let mut t = [0.0f64; 5];
    for p in parts {
        for (a, b) in t.iter_mut().zip(p) {
            *a += b;
        }
    }
    let [kinetic, elastic, net, sum, nc] = t;
    let net = net / n.max(1) as f64;
    let mean_contact = sum / nc.max(1.0);
    (kinetic / elastic, if mean_contact > 0.0 { net / mean_contact } else { f64::NAN })
}

/// The mean neck a/r over the sintering contacts from the parts of every rank ([`mean_neck`]'s
/// sums over each rank's pairs).
fn mean_neck_spread(w: &World<SinteringLaw>, spread: &Spread<SinteringLaw>, ranks: &dyn Ranks) -> f64 {
    let parts = spread.partials(w, ranks, |w, _, pair| {
        let (mut s, mut n) = (0.0, 0.0);
        for (k, st) in w.contacts.state.iter().enumerate() {
            if st.sintering != 0.0 && w.contacts.out[k].h > 0.0 && pair(k) {
                let [i, j] = w.contacts.pairs[k];
                let (ri, rj) = (w.particles.radius[i as usize], w.particles.radius[j as usize]);
                s += st.neck / (2.0 * ri * rj / (ri + rj));
                n += 1.0;
            }
        }
        vec![s, n]
    });
    let (s, n) = parts.iter().fold((0.0, 0.0), |a, p| (a.0 + p[0], a.1 + p[1]));
    if n > 0.0 {
        s / n
    } else {
        0.0
    }
}

/// One row of `rve.csv`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RveRow {
    pub stage: u8,
    pub step: u64,
    pub time_s: f64,
    pub temperature_k: f64,
    pub pressure_pa: f64,
    pub lengths_m: [f64; 3],
    pub relative_density: f64,
    pub neck_radius_over_r: f64,
    pub contact_radius_over_r: f64,
    pub sintering_contacts: usize,
    pub coordination: f64,
    pub contacts: usize,
    /// σ_xx, σ_yy, σ_zz (Love–Weber, all contacts), Pa.
    pub sigma_pa: [f64; 3],
    /// Mean of the sintering part (positive) and its diagonal.
    pub sigma_sint_pa: f64,
    pub sigma_sint_diag_pa: [f64; 3],
    /// The box's strain rates D_a, 1/s.
    pub strain_rate_1_s: [f64; 3],
    pub thermal_strain: f64,
    pub kinetic_to_elastic: f64,
    pub unbalanced: f64,
    pub mass_scale: f64,
    pub dt_s: f64,
    pub box_mass_kg: f64,
    /// Largest |σ_aa − target| over the stress-controlled axes, over max(P, σ_sint).
    pub target_error: f64,
}

impl RveRow {
    pub fn values(&self) -> Vec<f64> {
        vec![
            self.stage as f64,
            self.step as f64,
            self.time_s,
            self.temperature_k,
            self.pressure_pa,
            self.lengths_m[0],
            self.lengths_m[1],
            self.lengths_m[2],
            self.relative_density,
            self.neck_radius_over_r,
            self.contact_radius_over_r,
            self.sintering_contacts as f64,
            self.coordination,
            self.contacts as f64,
            self.sigma_pa[0],
            self.sigma_pa[1],
            self.sigma_pa[2],
            self.sigma_sint_pa,
            self.sigma_sint_diag_pa[0],
            self.sigma_sint_diag_pa[1],
            self.sigma_sint_diag_pa[2],
            self.strain_rate_1_s[0],
            self.strain_rate_1_s[1],
            self.strain_rate_1_s[2],
            self.thermal_strain,
            self.kinetic_to_elastic,
            self.unbalanced,
            self.mass_scale,
            self.dt_s,
            self.box_mass_kg,
            self.target_error,
        ]
    }
}

fn measure_row(w: &World<SinteringLaw>, stage: u8, time_s: f64, p: f64, thermal_strain: f64, ctrl: &[AxisControl; 3]) -> RveRow {
    let m = w.measure(None);
    let (neck, ns) = mean_neck(w);
    let law = &w.law;
    let st = w.averaged_stress(|g, st: &SinterState| law.sintering_force(g, st));
    let c = w.cell.as_ref().expect("periodic");
    let scale = p.max(st.sigma_sint.abs()).max(1.0);
    let mut err: f64 = 0.0;
    for (a, ctl) in ctrl.iter().enumerate() {
        if let AxisControl::Stress(t) = ctl {
            err = err.max((st.total[a][a] - t).abs() / scale);
        }
    }
    let d = c.strain_rate();
    let (ke, ub) = quasi_static_ratios(w);
    RveRow {
        stage,
        step: w.step,
        time_s,
        temperature_k: w.temperature,
        pressure_pa: p,
        lengths_m: c.lengths.to_array(),
        relative_density: m.relative_density,
        neck_radius_over_r: neck,
        contact_radius_over_r: mean_contact_radius(w),
        sintering_contacts: ns,
        coordination: m.coordination,
        contacts: m.contacts,
        sigma_pa: [st.total[0][0], st.total[1][1], st.total[2][2]],
        sigma_sint_pa: st.sigma_sint,
        sigma_sint_diag_pa: [st.sintering[0][0], st.sintering[1][1], st.sintering[2][2]],
        strain_rate_1_s: d.to_array(),
        thermal_strain,
        kinetic_to_elastic: ke,
        unbalanced: ub,
        mass_scale: w.params.mass_scale,
        dt_s: w.params.dt,
        box_mass_kg: c.mass.max_element(),
        target_error: err,
    }
}

/// What one RVE run gives.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct RveSummary {
    pub name: String,
    pub path: StressPath,
    pub pressure_pa: f64,
    pub seed: u64,
    pub particles: usize,
    /// Packing, after cold loading, at the start and the end of the hold.
    pub packing_density: f64,
    pub density_cold_loaded: f64,
    pub density_hold_start: f64,
    pub density_end_of_hold: f64,
    pub neck_radius_over_r_final: f64,
    pub cycle_steps: u64,
    /// Quasi-static checks over the rows where the adaptive step acts (T ≥ control_from_k).
    pub max_kinetic_to_elastic_energy: f64,
    pub max_unbalanced_force_ratio: f64,
    /// Largest servo error of the stress-controlled axes over the rows of the hold.
    pub max_stress_error_hold: f64,
    /// Step range and deepest level of the adaptive mass scaling, mass-scale range.
    pub dt_max_s: f64,
    pub dt_min_s: f64,
    pub mass_scale_min: f64,
    pub mass_scale_max: f64,
    pub step_changes: u32,
    pub wall_s: f64,
    pub cold_load_wall_s: f64,
    pub cycle_wall_s: f64,
    pub csv: PathBuf,
    pub lost_contact_states: u64,
    /// Uniaxial path: when the lateral stress began to be released (heating clock), s.
    pub lateral_release_s: Option<f64>,
    /// Uniaxial path: when the run ended before the cycle's end because the cell had flattened
    /// to twice the pair cutoff on an axis (the compact failed under σ_z with no lateral support:
    /// it dilates and spreads, see [`UNIAXIAL_RELEASE_NECK`]), and why. The densities "at the
    /// hold" are then those at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended_early_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended_early: Option<String>,
    /// The ranks the run was spread over (1: one process).
    #[serde(default = "one_rank")]
    pub ranks: usize,
    /// Seconds in each stage of the steps (rank 0's, on several ranks): pairs, particles,
    /// neighbour lists, the box's servo, the ranks' messages.
    #[serde(default)]
    pub stage_times: serde_json::Value,
}

fn one_rank() -> usize {
    1
}

/// Cold loading and the cycle of one run from a packed cell (consumed), into `out_dir/rve.csv`
/// and `summary.json`.
pub fn cycle(
    s: &RveSetup,
    w: World<SinteringLaw>,
    spec: RveRunSpec,
    packing_density: f64,
    out_dir: &std::path::Path,
    progress: &mut dyn FnMut(&str),
) -> Result<RveSummary, InputError> {
    cycle_on(s, w, spec, packing_density, out_dir, &Single, progress)
}

/// [`cycle`] with the cell's steps spread over `ranks` by domain decomposition
/// (engine/decomposed.rs; every rank calls it with the same packed cell). Every change to the
/// cell between chunks is made on every rank's world alike, the whole cell is gathered for the
/// rows, the quasi-static checks and the box masses, and rank 0 writes. One rank: [`cycle`], bit
/// for bit; more: the same run to round-off at first (the sums run in other orders).
pub fn cycle_on(
    s: &RveSetup,
    mut w: World<SinteringLaw>,
    spec: RveRunSpec,
    packing_density: f64,
    out_dir: &std::path::Path,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<RveSummary, InputError> {
    let t_run = Instant::now();
    let root = ranks.is_root();
    if root {
        std::fs::create_dir_all(out_dir).map_err(|source| InputError::Write { path: out_dir.to_path_buf(), source })?;
    }
    let mut spread = Spread::new();
    let src = &s.source;
    w.law = rve_law(s);
    let n = w.particles.len();
    let p = spec.pressure_pa;
    let t_cross = src.temperature.first_time_at(src.law.params.t_start).unwrap_or(f64::INFINITY);
    let p_jam = s.rve.jam_pressure_pa;
    let mut ctrl = controls(spec.path, p, p_jam, 0.0, t_cross, f64::INFINITY);
    let mut t_release = f64::INFINITY;
    let f = src.stability_fraction;
    // --- the cycle's numerics (below: the cold steps) ---
    w.temperature = src.initial_temperature;
    w.dtemperature_dt = 0.0;
    let r_mean0 = w.particles.radius.iter().sum::<f64>() / n as f64;
    let k_shear = 8.0 * w.law.cold.pair(0, 0).g_star * w.law.params.neck_limit(r_mean0);
    // the stiffest normal contact at the path's pressure: u grows as P^(2/3) from the packing's
    let (k_pack, _) = stiffness(&w);
    let p_pack = mean_stress(&w).abs().max(1.0);
    let k_press = k_pack * (p.max(p_pack) / p_pack).powf(1.0 / 3.0);
    // k_est only grows: the necks stiffen the contacts as they grow (2E*√(R*u) = E* a), and a
    // mass scale of a softer network lets the stiffest contacts and the box mode go unstable
    // (measured before this was tracked: hydrostatic 30 MPa at ρ 0.90, KE/elastic 9)
    let k_est = std::cell::Cell::new((2.0 * k_press).max(k_shear));
    let m_min = w.particles.mass.iter().copied().fold(f64::INFINITY, f64::min) / w.params.mass_scale;
    let mut step = AdaptiveStep::new(s.rve.dt_max_s, s.rve.kinetic_to_elastic_max, s.rve.unbalanced_force_max);
    // the multiplier q scales the masses and the step by √q together: the step stays the same
    // fraction of the stiffest contact's period (stability unchanged) and only the inertia of the
    // flow changes, which is what the halving check asks about (a smaller mass at the same step
    // is a less stable integration, measured: KE/elastic 4 at q = 0.5)
    let sqrt_q = s.rve.mass_scale_multiplier.sqrt();
    let factor_of = |dt: f64| ((dt * sqrt_q / f).powi(2) * k_est.get() / m_min).max(1.0);
    // the box's stiffness from every rank's pairs, without a gather
    let stiffness_now = |w: &World<SinteringLaw>, spread: &Spread<SinteringLaw>| {
        stiffness_of(w, &spread.partials(w, ranks, |w, _, pair| stiffness_parts(w, pair)))
    };
    // the box masses from the whole cell's contacts, to every rank
    let set_step = |w: &mut World<SinteringLaw>, spread: &mut Spread<SinteringLaw>, dt: f64, cold_m: u64| {
        let dt_eff = dt * sqrt_q * cold_m as f64;
        let factor = factor_of(dt) * (cold_m * cold_m) as f64;
        let mass = box_mass(stiffness_now(w, spread).1, k_est.get(), dt_eff, f);
        spread.each(w, |w| {
            w.particles.scale_mass(factor / w.params.mass_scale);
            w.params.mass_scale = factor;
            w.params.dt = dt_eff;
            if let Some(c) = w.cell.as_mut() {
                c.mass = mass;
            }
        });
    };
    let set_box = |w: &mut World<SinteringLaw>, spread: &mut Spread<SinteringLaw>| {
        let mass = box_mass(stiffness_now(w, spread).1, k_est.get(), w.params.dt, f);
        spread.each(w, |w| {
            if let Some(c) = w.cell.as_mut() {
                c.mass = mass;
            }
        });
    };
    let m_cold = src.cold_multiple;
    let mut cold_mode = m_cold > 1 && t_cross > 0.0;
    set_step(&mut w, &mut spread, step.dt(), if cold_mode { m_cold } else { 1 });
    for v in w.particles.vel.iter_mut().chain(w.particles.omega.iter_mut()) {
        *v = DVec3::ZERO;
    }
    // --- cold loading at the initial temperature (Hertz–Mindlin): the path's stress ramped over
    // 100 steps and held 200, at the cycle's first step ---
    let sigma0 = w.cell.as_ref().expect("periodic").stress;
    for k in 0..300u64 {
        let ramp = ((k + 1) as f64 / 100.0).min(1.0);
        let control: [AxisControl; 3] = std::array::from_fn(|a| match ctrl[a] {
            AxisControl::Stress(t) => AxisControl::Stress(sigma0[a][a] + (t - sigma0[a][a]) * ramp),
            r => r,
        });
        spread.each(&mut w, |w| w.cell.as_mut().expect("periodic").control = control);
        spread.run(&mut w, 1, ranks);
        if k % 50 == 49 {
            set_box(&mut w, &mut spread);
        }
    }
    spread.sync(&mut w, ranks);
    if non_finite(&w) {
        return Err(unstable(s, &w, "cold loading"));
    }
    let cold_wall = t_run.elapsed().as_secs_f64();
    let density_cold = w.relative_density();
    progress(&format!("{}: cold-loaded to ρ {density_cold:.4} in {cold_wall:.1} s", spec.name()));
    // --- the cycle, from rest ---
    spread.each(&mut w, |w| {
        if let Some(c) = w.cell.as_mut() {
            c.control = ctrl;
            c.velocity = DVec3::ZERO;
        }
        for v in w.particles.vel.iter_mut().chain(w.particles.omega.iter_mut()) {
            *v = DVec3::ZERO;
        }
    });
    let alpha = src.alpha;
    let expansion = |t: f64| (1.0 + alpha * (t - src.t_ref)) / (1.0 + alpha * (src.initial_temperature - src.t_ref));
    let (mut f_cur, mut f_built) = (1.0f64, 1.0f64);
    let skin = w.params.skin;
    let r_max = w.particles.r_max();
    let duration = src.temperature.points.last().map_or(0.0, |p| p.0);
    let (hold0, hold1) = src.hold;
    let control_from = s.rve.control_from_k.unwrap_or(src.law.params.t_start);
    let csv_dt = s.rve.csv_every_s;
    // VTK frames at the start of the cycle and at its end (particles, the periodic cell's edges,
    // the necks; docs/outputs.md)
    let mut frames = FrameSet::new(out_dir, w.time);
    if root {
        frame_sintering(&mut frames, &w)?;
    }
    let mut table = Table::new(COLUMNS);
    let row0 = measure_row(&w, 1, 0.0, p, 0.0, &ctrl);
    table.push(row0.values());
    let (mut t, mut next_row, mut steps) = (0.0f64, csv_dt, 0u64);
    let (mut max_ke, mut max_ub, mut max_err) = (0.0f64, 0.0f64, 0.0f64);
    let (mut dt_min, mut ms_min, mut ms_max) = (f64::INFINITY, f64::INFINITY, 0.0f64);
    let (mut changes, mut since_check, mut since_check_s) = (0u32, 0u64, 0.0f64);
    let (mut rho_hold0, mut rho_hold1) = (f64::NAN, f64::NAN);
    let mut ended: Option<(f64, String)> = None;
    let mut last_print = Instant::now();
    let mut thermal = 0.0f64;
    let eps = 1e-9;
    while t < duration - eps {
        // the chunk: update_every steps, cut at the next row, the hold's ends and T_start
        let dt = w.params.dt;
        let mut t_next = (t + src.update_every as f64 * dt).min(next_row).min(duration);
        for b in [hold0, hold1, if cold_mode { t_cross } else { f64::INFINITY }] {
            if b > t + eps {
                t_next = t_next.min(b);
            }
        }
        let k = (((t_next - t) / dt).round() as u64).max(1);
        ctrl = controls(spec.path, p, p_jam, t, t_cross, t_release);
        spread.each(&mut w, |w| {
            if let Some(c) = w.cell.as_mut() {
                c.control = ctrl;
            }
        });
        if !w.cell.as_ref().is_some_and(|c| c.fits(1.02 * c.list_reach)) {
            let message = format!(
                "the periodic box of the {} run shrank to {} µm at t = {t:.0} s, under twice the pair cutoff {:.1} µm on an axis",
                spec.name(),
                w.cell.as_ref().map_or(String::new(), |c| format!(
                    "{:.1} × {:.1} × {:.1}",
                    c.lengths.x * 1e6,
                    c.lengths.y * 1e6,
                    c.lengths.z * 1e6
                )),
                w.cell.as_ref().map_or(0.0, |c| 2e6 * c.list_reach)
            );
            // a uniaxial cell that flattens is a compact that failed under its load (it dilates
            // and spreads; measured with release at a/r 0.3, 1000 spheres: 15 MPa at t = 4082 s,
            // 30 MPa at 3586 s): the path's physics, not a fault, so the run ends here with its
            // rows; on the other paths a box this small means too few particles
            if spec.path == StressPath::Uniaxial {
                progress(&format!("  {message}: the uniaxial run ends here (the compact failed under its load)"));
                spread.sync(&mut w, ranks);
                let row = measure_row(&w, if t < hold0 - eps { 1 } else { 2 }, t, p, thermal, &ctrl);
                if t > next_row - csv_dt + eps {
                    table.push(row.values());
                }
                ended = Some((t, message));
                break;
            }
            return Err(InputError::Invalid {
                file: src.press.config.clone(),
                key: "rve.particles".into(),
                message: format!("{message}: use more particles"),
            });
        }
        let tm = t + 0.5 * k as f64 * dt;
        let temp = src.temperature.eval(tm);
        let h = 1e-3 * dt;
        let rate = (src.temperature.eval(tm + h) - src.temperature.eval(tm - h)) / (2.0 * h);
        spread.each(&mut w, |w| (w.temperature, w.dtemperature_dt) = (temp, rate));
        let f_new = expansion(temp);
        if f_new != f_cur {
            let q = f_new / f_cur;
            thermal += q.ln();
            f_cur = f_new;
            let rebuild = (f_cur - f_built).abs() * r_max > 0.05 * skin;
            spread.each(&mut w, |w| {
                w.expand(q);
                if rebuild {
                    w.invalidate();
                }
            });
            if rebuild {
                f_built = f_cur;
            }
        }
        spread.run(&mut w, k, ranks);
        steps += k;
        since_check += k;
        t += k as f64 * dt;
        if (t - next_row).abs() < 0.5 * dt {
            t = next_row; // no drift of the clock against the rows
        }
        if non_finite(&w) {
            return Err(unstable(s, &w, "cycle"));
        }
        let sintering = !cold_mode;
        // leaving the cold steps at T_start
        if cold_mode && t >= t_cross - eps {
            cold_mode = false;
            set_step(&mut w, &mut spread, step.dt(), 1);
        }
        // the quasi-static checks and the adaptive step, every CHECK_EVERY_S of the sintering
        // stage (and at least 20 steps): the window of a decision is then a fixed stretch of
        // the process, whatever the step
        since_check_s += k as f64 * dt;
        if sintering && temp >= control_from && since_check >= 20 && since_check_s >= CHECK_EVERY_S {
            since_check = 0;
            since_check_s = 0.0;
            // summed over the ranks, without a gather
            let (ke, ub) = quasi_static_of(n, &spread.partials(&w, ranks, quasi_static_parts));
            if spec.path == StressPath::Uniaxial
                && t_release.is_infinite()
                && mean_neck_spread(&w, &spread, ranks) >= s.rve.uniaxial_release_neck
            {
                t_release = t;
                progress(&format!(
                    "  {}: t = {t:.0} s, a/r ≥ {}: the lateral stress is released",
                    spec.name(),
                    s.rve.uniaxial_release_neck
                ));
            }
            let (k_now, _) = stiffness_now(&w, &spread);
            let stiffer = k_now > k_est.get();
            if stiffer {
                k_est.set(1.25 * k_now);
            }
            if let Some(q) = step.check(ke, ub) {
                set_step(&mut w, &mut spread, step.dt(), 1);
                changes += 1;
                progress(&format!("  t = {t:.0} s: step {} s (×{q}; KE/elastic {ke:.2e}, unbalanced {ub:.2e})", step.dt()));
            } else if stiffer {
                set_step(&mut w, &mut spread, step.dt(), 1);
            } else {
                // the box's stiffness grows with its contacts (G_a) at a fixed k
                set_box(&mut w, &mut spread);
            }
        }
        let stage = if t < hold0 - eps {
            1
        } else if t <= hold1 + eps {
            2
        } else {
            3
        };
        let at_boundary = (t - hold0).abs() < eps || (t - hold1).abs() < eps;
        if t >= next_row - eps || at_boundary || t >= duration - eps {
            spread.sync(&mut w, ranks);
            let row = measure_row(&w, stage, t, p, thermal, &ctrl);
            if !cold_mode && temp >= control_from {
                max_ke = max_ke.max(row.kinetic_to_elastic);
                max_ub = max_ub.max(row.unbalanced);
                dt_min = dt_min.min(w.params.dt);
                ms_min = ms_min.min(w.params.mass_scale);
                ms_max = ms_max.max(w.params.mass_scale);
            }
            if stage == 2 {
                max_err = max_err.max(row.target_error);
            }
            if (t - hold0).abs() < eps {
                rho_hold0 = row.relative_density;
            }
            if (t - hold1).abs() < eps {
                rho_hold1 = row.relative_density;
            }
            table.push(row.values());
            if t >= next_row - eps {
                next_row += csv_dt;
            }
        }
        sinterscale_core::progress::advance(&spec.name(), t, duration, "s");
        if last_print.elapsed().as_secs_f64() > 5.0 {
            last_print = Instant::now();
            progress(&format!("  {}: t = {t:.0} s of {duration:.0} s, T = {temp:.0} K, ρ {:.4}", spec.name(), w.relative_density()));
        }
    }
    sinterscale_core::progress::finish(&spec.name());
    spread.sync(&mut w, ranks);
    let csv = out_dir.join("rve.csv");
    if root {
        frame_sintering(&mut frames, &w)?;
        table.write_csv(&csv)?;
    }
    let (neck, _) = mean_neck(&w);
    if ended.is_some() {
        let rho = w.relative_density();
        if rho_hold0.is_nan() {
            rho_hold0 = rho;
        }
        rho_hold1 = rho;
    }
    let summary = RveSummary {
        name: spec.name(),
        path: spec.path,
        pressure_pa: p,
        seed: spec.seed,
        particles: n,
        packing_density,
        density_cold_loaded: density_cold,
        density_hold_start: rho_hold0,
        density_end_of_hold: rho_hold1,
        neck_radius_over_r_final: neck,
        cycle_steps: steps,
        max_kinetic_to_elastic_energy: max_ke,
        max_unbalanced_force_ratio: max_ub,
        max_stress_error_hold: max_err,
        dt_max_s: s.rve.dt_max_s,
        dt_min_s: dt_min,
        mass_scale_min: ms_min,
        mass_scale_max: ms_max,
        step_changes: changes,
        wall_s: t_run.elapsed().as_secs_f64(),
        cold_load_wall_s: cold_wall,
        cycle_wall_s: t_run.elapsed().as_secs_f64() - cold_wall,
        csv,
        lost_contact_states: w.lost_states,
        lateral_release_s: t_release.is_finite().then_some(t_release),
        ended_early_s: ended.as_ref().map(|e| e.0),
        ended_early: ended.map(|e| e.1),
        ranks: ranks.size(),
        stage_times: w.times.as_json(),
    };
    if root {
        write_json(&out_dir.join("summary.json"), &summary)?;
    }
    progress(&format!(
        "{}: ρ {:.4} → {:.4} (hold start) → {:.4} (end of hold); KE/elastic ≤ {:.3}, unbalanced ≤ {:.4}, servo error ≤ {:.3}; {} steps in {:.1} s",
        summary.name,
        density_cold,
        rho_hold0,
        rho_hold1,
        max_ke,
        max_ub,
        max_err,
        steps,
        summary.wall_s
    ));
    Ok(summary)
}
