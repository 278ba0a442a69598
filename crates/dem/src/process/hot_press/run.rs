//! The hot-pressing run: the cold-pressed compact ([`press_stage`]), then the thermal cycle
//! ([`sinter_stage`]): mass scaling for the sintering step, the force-controlled punch on the
//! heating clock, thermal expansion of the radii and the die, the cold-step multiple below
//! T_start; the outputs observe the loop ([`super::rows`], [`crate::process::outputs`]).

use super::rows::{inner_of, measure_row, plot, CompactRows, CycleRows, SinterSummary, StageWall, Stop};
use super::SinterSetup;
use crate::engine::decomposed::{run_spread, Spread};
use crate::engine::measure::Measurements;
use crate::engine::walls::{Die, Punch, PunchControl, Schedule};
use crate::engine::world::World;
use crate::laws::sintering::SinteringLaw;
use crate::process::outputs::{due, frame_sintering, steps_to_next, Boundary, FrameSet, Observer, VtkFrames};
use crate::process::quasi_static::AdaptiveStep;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::ranks::{Ranks, Single};
use sinterscale_core::InputError;
use std::path::PathBuf;
use std::time::Instant;

/// Builds the world of a setup with the sintering law (particles at rest, no punch).
pub fn build_world(s: &SinterSetup) -> World<SinteringLaw> {
    let mut p = crate::engine::particles::Particles::new();
    for (x, r) in s.press.packing.centres.iter().zip(&s.press.packing.radii) {
        p.push(*x, *r, s.press.material.density, 0);
    }
    let mut die = Die::new(s.press.die_radius);
    die.material = 1;
    let mut w = World::new(p, die, s.law.clone(), s.press.params.clone());
    w.temperature = s.initial_temperature;
    w
}

fn unstable(s: &SinterSetup, w: &World<SinteringLaw>, key: &str) -> Option<InputError> {
    if w.particles.pos.iter().all(|x| x.is_finite()) && w.particles.kinetic_energy().is_finite() {
        return None;
    }
    Some(InputError::Invalid {
        file: s.press.config.clone(),
        key: key.into(),
        message: format!("the run became unstable at step {} (non-finite positions); use a smaller time step", w.step),
    })
}

/// The sintering stage's watchdog (issue 13): contact states lost between neighbour-list
/// updates (a contact's neck and springs forgotten: the particles moved more than the skin), or
/// a compact no longer quasi-static; either way the step is too large for the scaled masses.
/// The run stops before anything more is written; the last checkpoint stays.
fn not_quasi_static(s: &SinterSetup, w: &World<SinteringLaw>, checks: &super::rows::CycleChecks, t: f64) -> Option<InputError> {
    let cause = if w.lost_states > 0 {
        format!("{} contact states lost at t = {t:.0} s (particles moved more than the skin between neighbour-list updates)", w.lost_states)
    } else if checks.max_kinetic_to_elastic > super::MAX_KINETIC_TO_ELASTIC {
        format!(
            "kinetic / elastic energy {:.3} at t = {t:.0} s, above {}: the compact is not quasi-static",
            checks.max_kinetic_to_elastic,
            super::MAX_KINETIC_TO_ELASTIC
        )
    } else {
        return None;
    };
    Some(InputError::Invalid {
        file: s.press.config.clone(),
        key: "sinter.dt_s".into(),
        message: format!("{cause}; use a smaller time step ({} s now; 0.1 s is the default)", s.dt),
    })
}

/// Largest normal stiffness 2E* sqrt(R* u) over the touching contacts (walls included).
pub fn max_normal_stiffness(w: &World<SinteringLaw>) -> f64 {
    let p = &w.particles;
    let ep = w.law.cold.pair(0, 0).e_star;
    let ew = w.law.cold.pair(0, w.die.material).e_star;
    let mut k: f64 = 0.0;
    for (m, o) in w.contacts.out.iter().enumerate() {
        if o.h > 0.0 {
            let [i, j] = w.contacts.pairs[m];
            let (ri, rj) = (p.radius[i as usize], p.radius[j as usize]);
            k = k.max(2.0 * ep * (ri * rj / (ri + rj) * 2.0 * o.h).sqrt());
        }
    }
    let rc = w.die.radius;
    let zp = w.die.punch.as_ref().map(|q| q.z);
    for i in 0..p.len() {
        let (x, r) = (p.pos[i], p.radius[i]);
        let mut u: f64 = r - (x.z - w.die.bottom_z);
        u = u.max(r + (x.x * x.x + x.y * x.y).sqrt() - rc);
        if let Some(zp) = zp {
            u = u.max(r - (zp - x.z));
        }
        if u > 0.0 {
            k = k.max(2.0 * ew * (r * u).sqrt());
        }
    }
    k
}

/// The cold-pressed compact, ready for the cycle.
pub struct Pressed {
    pub world: World<SinteringLaw>,
    pub green: Measurements,
    pub stage_wall: StageWall,
    pub press_csv: PathBuf,
}

impl Pressed {
    /// A copy (through the checkpoint format, bit for bit).
    pub fn duplicate(&self, law: SinteringLaw) -> Pressed {
        let bytes = crate::engine::checkpoint::to_bytes(&self.world, &serde_json::Value::Null);
        let (world, _) = crate::engine::checkpoint::from_bytes(&bytes, law).expect("own checkpoint");
        Pressed { world, green: self.green, stage_wall: self.stage_wall, press_csv: self.press_csv.clone() }
    }
}

/// Runs the whole process of one setup (not a sweep: see [`SinterSetup::runs`]).
pub fn run(s: &SinterSetup, progress: &mut dyn FnMut(&str)) -> Result<SinterSummary, InputError> {
    run_on(s, &Single, progress)
}

/// [`run`] with its steps spread over `ranks` by domain decomposition
/// ([`crate::engine::decomposed`]); every rank calls it alike. The cold pressing gathers the
/// whole world at every row; the thermal cycle keeps its decomposition across chunks
/// ([`Spread`]) and gathers where the world is read (rows, frames, checkpoints), so every rank
/// takes the same decisions (the mass scaling's cold steps, the adaptive step from checks summed
/// over the ranks); rank 0 alone writes the outputs.
pub fn run_on(s: &SinterSetup, ranks: &dyn Ranks, progress: &mut dyn FnMut(&str)) -> Result<SinterSummary, InputError> {
    let p = press_stage_on(s, ranks, progress)?;
    sinter_stage_on(s, p, ranks, progress)
}

/// Settling and cold pressing (at the initial temperature: Hertz–Mindlin), `press.csv` in OUT.
pub fn press_stage(s: &SinterSetup, progress: &mut dyn FnMut(&str)) -> Result<Pressed, InputError> {
    press_stage_on(s, &Single, progress)
}

/// [`press_stage`] spread over `ranks` (as [`run_on`]).
pub fn press_stage_on(s: &SinterSetup, ranks: &dyn Ranks, progress: &mut dyn FnMut(&str)) -> Result<Pressed, InputError> {
    let root = ranks.is_root();
    let dir = s.press.out_dir.clone();
    if root {
        std::fs::create_dir_all(&dir).map_err(|source| InputError::Write { path: dir.clone(), source })?;
    }
    let press_csv = dir.join("press.csv");
    let mut stage_wall = StageWall::default();
    let mut w = build_world(s);
    let n = w.particles.len();
    w.compute_forces();
    // --- cold pressing (Hertz–Mindlin: T < T_start) ---
    let ps = &s.press;
    let mut rows = CompactRows { table: Table::new(super::COLUMNS), every: ps.csv_every.max(1) };
    let run_steps = |w: &mut World<SinteringLaw>, steps: u64, rows: &mut CompactRows| -> Result<f64, InputError> {
        let t0 = Instant::now();
        let mut done = 0;
        while done < steps {
            let k = (steps - done).min(steps_to_next(w.step, [rows.interval()]));
            run_spread(w, k, ranks);
            done += k;
            if let Some(e) = unstable(s, w, "time.dt_s") {
                return Err(e);
            }
            let boundaries: &[Boundary] = if done == steps { &[Boundary::PhaseEnd] } else { &[] };
            rows.observe(&Stop { setup: s, world: w, time_s: w.time }, w.step, boundaries)?;
        }
        Ok(t0.elapsed().as_secs_f64())
    };
    let g_press = w.params.gravity;
    if let Some(g) = s.settle_gravity {
        w.params.gravity = DVec3::new(0.0, 0.0, -g);
    }
    stage_wall.settle_s = run_steps(&mut w, ps.settle_steps, &mut rows)?;
    w.params.gravity = g_press;
    let settled_top = (0..n).map(|i| w.particles.pos[i].z + w.particles.radius[i]).fold(0.0, f64::max);
    let mut control = ps.control.clone();
    shift_schedule(&mut control, w.time);
    w.die.punch = Some(Punch::new(settled_top + ps.gap, control));
    w.invalidate();
    w.compute_forces();
    progress(&format!("settled: bed top {settled_top:.4e} m; pressing {} steps at dt {:.3e} s", ps.press_steps, w.params.dt));
    stage_wall.press_s = run_steps(&mut w, ps.press_steps, &mut rows)?;
    if root {
        rows.table.write_csv(&press_csv)?;
    }
    let green = w.measure(Some(inner_of(s, &w)));
    if let Some(m) = crate::process::press::pressure_shortfall(ps.target_pressure, green.axial_stress_pa) {
        progress(&format!("warning: {m}"));
    }
    progress(&format!(
        "pressed: height {:.4e} m, ρ {:.4} (inner {:.4}), σ_z {:.3e} Pa in {:.1} s",
        green.height_m, green.relative_density, green.relative_density_inner, green.axial_stress_pa, stage_wall.press_s
    ));
    Ok(Pressed { world: w, green, stage_wall, press_csv })
}

/// The thermal cycle from a pressed compact (with `s.law`: the compact's law is replaced).
pub fn sinter_stage(s: &SinterSetup, pressed: Pressed, progress: &mut dyn FnMut(&str)) -> Result<SinterSummary, InputError> {
    sinter_stage_on(s, pressed, &Single, progress)
}

/// [`sinter_stage`] spread over `ranks` (as [`run_on`]; every rank passes the same compact).
pub fn sinter_stage_on(
    s: &SinterSetup,
    pressed: Pressed,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<SinterSummary, InputError> {
    let Pressed { world: mut w, green, stage_wall, press_csv } = pressed;
    w.law = s.law.clone();
    let n = w.particles.len();
    let dir = s.press.out_dir.clone();
    // no interval: frames at the start of heating, the start of the hold and the end
    let vtk_steps = interval_steps(s, s.vtk_every_s);
    let mut frames = VtkFrames::new(FrameSet::new(&dir, w.time), vtk_steps, &[Boundary::HoldStart], frame_sintering);
    if ranks.is_root() {
        std::fs::create_dir_all(&dir).map_err(|source| InputError::Write { path: dir.clone(), source })?;
        frames.frame(&w)?;
    }
    // --- the sintering stage: mass scaling, servo on the heating clock ---
    // the stiffest springs: twice the largest normal one of the pressed compact, or the shear
    // spring 8 G* a of a full neck (a = r sin(Ψ/2)) between mean spheres
    let r_mean0 = w.particles.radius.iter().sum::<f64>() / n as f64;
    let k_shear = 8.0 * w.law.cold.pair(0, 0).g_star * w.law.params.neck_limit(r_mean0);
    let k_est = (2.0 * max_normal_stiffness(&w)).max(k_shear);
    let m_min = (0..n).map(|i| w.particles.mass[i]).fold(f64::INFINITY, f64::min) / w.params.mass_scale;
    let auto = (s.dt / s.stability_fraction).powi(2) * k_est / m_min;
    let factor = s.mass_scale.unwrap_or(auto.max(1.0));
    w.particles.scale_mass(factor / w.params.mass_scale);
    w.params.mass_scale = factor;
    w.params.dt = s.dt;
    w.params.gravity = DVec3::new(0.0, 0.0, -s.gravity);
    for v in w.particles.vel.iter_mut() {
        *v = DVec3::ZERO;
    }
    for o in w.particles.omega.iter_mut() {
        *o = DVec3::ZERO;
    }
    // The punch: a rigid body under F(t) = P(t) A (a servo's velocity would meet the huge
    // damping coefficients of the scaled masses). Its mass: at least the scaled mass of the
    // spheres it touches and large enough for the step against their contact stiffness.
    let ew = w.law.cold.pair(0, w.die.material).e_star;
    let zp = w.die.punch.as_ref().map_or(f64::INFINITY, |q| q.z);
    let (mut k_punch, mut m_touch) = (0.0, 0.0);
    for i in 0..n {
        let u = w.particles.radius[i] - (zp - w.particles.pos[i].z);
        if u > 0.0 {
            k_punch += 2.0 * ew * (w.particles.radius[i] * u).sqrt();
            m_touch += w.particles.mass[i];
        }
    }
    let punch_mass = s.punch_mass.unwrap_or(m_touch.max(k_punch * (s.dt / s.stability_fraction).powi(2)));
    let h_start = w.column_height();
    let t_clock0 = w.time;
    let area = w.die.area();
    let force = Schedule { points: s.pressure.points.iter().map(|&(t, p)| (t + t_clock0, p * area)).collect() };
    if let Some(pu) = w.die.punch.as_mut() {
        pu.control = PunchControl::Force { force, mass: punch_mass };
        pu.v = 0.0;
    }
    w.invalidate();
    w.compute_forces();
    progress(&format!(
        "sintering stage: dt {:.3e} s, mass scale {factor:.3e} (k_max {k_est:.3e} N/m), punch mass {punch_mass:.3e} kg",
        s.dt
    ));
    let (csv_steps, hold_steps) = cycle_steps(s);
    let row0 = measure_row(s, &w, 1, 0.0, h_start, None);
    let rows = CycleRows::new(&row0, csv_steps, h_start, hold_steps, factor, s.dt);
    let state = CycleState {
        sinter_done_steps: 0,
        heating_clock_origin_s: t_clock0,
        f_cur: 1.0,
        f_built: 1.0,
        cold_mode: false,
        skin_m: w.params.skin,
        r_max_m: w.particles.r_max(),
        mass_scale_factor: factor,
        stiffness_estimate_n_m: k_est,
        punch_mass_kg: punch_mass,
        h_start_m: h_start,
        prev: rows.prev(),
        checks: rows.checks,
        stage_wall,
        green,
        d0b_m2_s: s.law.params.material.gb_diffusion.d0_m2_s,
        q_j_mol: s.law.params.material.gb_diffusion.q_j_mol,
        adaptive: s.adaptive.map(|a| AdaptiveStep::new(s.dt, a.kinetic_to_elastic_max, a.unbalanced_force_max).with_kinetic_up(KINETIC_UP)),
        since_check: (0.0, 0),
        step_changes: 0,
    };
    cycle(s, w, state, rows, frames, press_csv, ranks, progress)
}

/// Where a thermal cycle stands: what the loop carries besides the world, stored with every
/// checkpoint of the cycle so that [`resume`] continues it bit for bit.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CycleState {
    sinter_done_steps: u64,
    heating_clock_origin_s: f64,
    /// The expansion factor of the current lengths, and the one the neighbour list was built at.
    f_cur: f64,
    f_built: f64,
    /// Stepping cold (m dt with masses × m²) before any contact can sinter.
    cold_mode: bool,
    skin_m: f64,
    r_max_m: f64,
    mass_scale_factor: f64,
    stiffness_estimate_n_m: f64,
    punch_mass_kg: f64,
    h_start_m: f64,
    /// The rows' state: the last row's (time, height) and the quasi-static checks so far.
    prev: (f64, f64),
    checks: super::rows::CycleChecks,
    stage_wall: StageWall,
    green: Measurements,
    /// The diffusivity the cycle runs with (it may come from `--d0b`).
    d0b_m2_s: f64,
    q_j_mol: f64,
    /// The adaptive step (None: off): each step of `dt_s` is 2^level substeps.
    adaptive: Option<AdaptiveStep>,
    /// Process time and substeps since its last check.
    since_check: (f64, u64),
    /// How often it changed the step.
    step_changes: u32,
}

/// Process time between two checks of the adaptive step, s (as the periodic cell's).
const CHECK_EVERY_S: f64 = 5.0;
/// The kinetic energy's share of its setpoint under which the step may double: under DOWN/4
/// (0.2), so that the ×4 of a doubled step stays under the share that halves it (with 0.4: 24
/// changes over the 5 MPa cycle of the paper's specimen, one every ~30 s; measured in docs/dem.md).
const KINETIC_UP: f64 = 0.15;

/// The cycle's row interval and the steps at the start and the end of the hold.
/// The warnings of a cycle whose relative density went past 1, the whole column's
/// (`relative_density`) and the inner measuring cylinder's (`relative_density_inner`, which the
/// wall's looser layer does not dilute, so it gets there first), each from the rows and the final
/// value at `end_s` (`last`: whole, inner): the spheres' overlap lenses then count twice in the
/// solid volume, and the two-sphere law has no final stage of sintering, so a curve past full
/// density is outside the model.
fn past_full_density(t: &Table, end_s: f64, last: [f64; 2]) -> Vec<String> {
    let time = t.column("time_s").unwrap_or_default();
    let mut out = Vec::new();
    for ((column, what), last) in
        [("relative_density", "the relative density"), ("relative_density_inner", "the inner cylinder's relative density")]
            .into_iter()
            .zip(last)
    {
        let rho = t.column(column).unwrap_or_default();
        let mut rows = time.iter().copied().zip(rho.iter().copied()).chain([(end_s, last)]);
        let Some((t1, _)) = rows.clone().find(|&(_, r)| r > 1.0) else { continue };
        let max = rows.by_ref().map(|(_, r)| r).filter(|r| r.is_finite()).fold(f64::MIN, f64::max);
        out.push(format!(
            "{what} went past 1 at t = {t1:.0} s (at most {max:.4}): past full density the spheres' overlaps count \
             twice and the two-sphere sintering law has no final stage, so that part of the curve is outside the model \
             (a slower D_gb, a lower temperature or a shorter hold keeps the run below it)"
        ));
    }
    out
}

fn cycle_steps(s: &SinterSetup) -> (u64, (u64, u64)) {
    (interval_steps(s, s.csv_every_s), ((s.hold.0 / s.dt).round() as u64, (s.hold.1 / s.dt).round() as u64))
}

/// The end state's radial and axial density profiles ([`crate::engine::measure::DensityMap`],
/// bins of about two mean diameters, at least 2) as CSV beside `sinter.csv`: over the whole
/// column (`density-profile-{radial,axial}.csv`) and over its bulk, the column less one mean
/// diameter at the die wall, the bottom and the punch (`density-profile-{radial,axial}-bulk.csv`;
/// left out when the bulk would be under two diameters across). Heights are above the bottom.
#[derive(Debug, Default)]
struct Profiles {
    radial: Vec<[f64; 2]>,
    axial: Vec<[f64; 2]>,
    radial_bulk: Vec<[f64; 2]>,
    axial_bulk: Vec<[f64; 2]>,
    wall_layer_m: f64,
}

/// The profiles of `w`, written into `dir` when given (rank 0's).
fn write_profiles(w: &World<SinteringLaw>, dir: Option<&std::path::Path>) -> Result<Profiles, InputError> {
    let n = w.particles.len().max(1);
    let d_mean = 2.0 * w.particles.radius.iter().sum::<f64>() / n as f64;
    let bins = |l: f64| ((l / (2.0 * d_mean)).round() as usize).max(2);
    let (radius, height) = (w.die.radius, w.column_height());
    let write = |suffix: &str, margin: f64| -> Result<[Vec<[f64; 2]>; 2], InputError> {
        let map = w.density_map_within(margin, bins(radius - margin), bins(height - 2.0 * margin));
        let mut out = [Vec::new(), Vec::new()];
        for (slot, (name, col, prof)) in out.iter_mut().zip([("radial", "r_m", map.radial()), ("axial", "z_m", map.axial())]) {
            let shift = if name == "axial" { margin } else { 0.0 };
            let mut t = Table::new([col, "relative_density"]);
            for &(x, rho) in &prof {
                t.push(vec![x + shift, rho]);
                slot.push([x + shift, rho]);
            }
            if let Some(dir) = dir {
                t.write_csv(&dir.join(format!("density-profile-{name}{suffix}.csv")))?;
            }
        }
        Ok(out)
    };
    let [radial, axial] = write("", 0.0)?;
    let mut p = Profiles { radial, axial, ..Profiles::default() };
    if radius > 3.0 * d_mean && height > 4.0 * d_mean {
        let [rb, ab] = write("-bulk", d_mean)?;
        (p.radial_bulk, p.axial_bulk, p.wall_layer_m) = (rb, ab, d_mean);
    }
    Ok(p)
}

/// An output interval of the cycle in steps (u64::MAX for 0: none), rounded up to a multiple of
/// the cold step (`cold_step_multiple` steps): a stop inside a cold step left the loop out of
/// its cold mode, and the mass-scale switches that followed shook the compact (default VTK
/// interval 118.8 s on the quick specimen: kinetic/elastic 7.6 at 990 s; 120 s: 0.036).
fn interval_steps(s: &SinterSetup, seconds: f64) -> u64 {
    if seconds <= 0.0 {
        return u64::MAX;
    }
    let m = s.cold_multiple.max(1);
    ((seconds / s.dt).round() as u64).max(1).div_ceil(m) * m
}

/// Resumes the thermal cycle of `s` from a checkpoint its run wrote during the cycle
/// (`OUT/checkpoint.bin`, every `sinter.checkpoint_every_s`): the rows of `OUT/sinter.csv` up to
/// the checkpoint are kept, and the result is bit for bit the uninterrupted run's.
pub fn resume(s: &SinterSetup, checkpoint: &std::path::Path, progress: &mut dyn FnMut(&str)) -> Result<SinterSummary, InputError> {
    resume_on(s, checkpoint, &Single, progress)
}

/// [`resume`] spread over `ranks` (as [`run_on`]): the checkpoint, one file of the whole world
/// written by rank 0, resumes on any number of ranks.
pub fn resume_on(
    s: &SinterSetup,
    checkpoint: &std::path::Path,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<SinterSummary, InputError> {
    let (mut w, extra, made_with) = crate::engine::checkpoint::load_with_config(checkpoint, s.law.clone())?;
    let bad = |m: String| InputError::File { file: checkpoint.to_path_buf(), message: m };
    sinterscale_core::checkpoint::Checkpoint::new("dem", 0, made_with, Vec::new())
        .check_config(&s.press.config_hash)
        .map_err(|m| bad(format!("{m}: resume it with the config it was made with")))?;
    let state: CycleState = match extra.get("cycle") {
        None => return Err(bad("holds no thermal-cycle state (not written during `sinter dem sinter`'s cycle)".into())),
        Some(v) => serde_json::from_value(v.clone()).map_err(|e| {
            bad(format!("its thermal-cycle state does not read ({e}): written by another version of sinterscale; run the cycle again"))
        })?,
    };
    // the diffusivity may come from the command line (--d0b), which the config's hash does not see
    let law = s.law.params.material.gb_diffusion;
    if (state.d0b_m2_s, state.q_j_mol) != (law.d0_m2_s, law.q_j_mol) {
        return Err(bad(format!(
            "made with D0b = {:e} m²/s, Q = {} J/mol; this run has D0b = {:e} m²/s, Q = {} J/mol",
            state.d0b_m2_s, state.q_j_mol, law.d0_m2_s, law.q_j_mol
        )));
    }
    if w.particles.len() != s.press.packing.len() {
        return Err(bad(format!("has {} particles, the config {}", w.particles.len(), s.press.packing.len())));
    }
    w.law = s.law.clone();
    let dir = s.press.out_dir.clone();
    let (csv_steps, hold_steps) = cycle_steps(s);
    let t_done = state.sinter_done_steps as f64 * s.dt;
    let old = Table::read_csv(&dir.join("sinter.csv"), &["time_s"], &super::COLUMNS)?;
    let mut table = Table::new(super::COLUMNS);
    let it = old.column_index("time_s").expect("required");
    for r in &old.rows {
        if r.len() == table.columns.len() && r[it] <= t_done * (1.0 + 1e-12) {
            table.push(r.clone());
        }
    }
    if table.columns != old.columns {
        return Err(bad(format!("{}: not the columns this version writes", dir.join("sinter.csv").display())));
    }
    let rows = CycleRows::resumed(table, csv_steps, state.h_start_m, hold_steps, state.prev, state.checks);
    let vtk_steps = interval_steps(s, s.vtk_every_s);
    let series = FrameSet::new(&dir, state.heating_clock_origin_s);
    let mut frames = VtkFrames::new(series, vtk_steps, &[Boundary::HoldStart], frame_sintering);
    frames.series.adopt_existing(w.time);
    progress(&format!("resuming the cycle at t = {t_done:.0} s of {:.0} s", s.duration));
    cycle(s, w, state, rows, frames, dir.join("press.csv"), ranks, progress)
}

/// The thermal cycle's loop from `state` to the end, and the summary.
#[allow(clippy::too_many_arguments)]
fn cycle(
    s: &SinterSetup,
    mut w: World<SinteringLaw>,
    state: CycleState,
    mut rows: CycleRows,
    mut frames: VtkFrames<World<SinteringLaw>>,
    press_csv: PathBuf,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<SinterSummary, InputError> {
    let root = ranks.is_root();
    let CycleState {
        heating_clock_origin_s: t_clock0,
        mut f_cur,
        mut f_built,
        mut cold_mode,
        skin_m: skin,
        r_max_m: r_max,
        mass_scale_factor: factor,
        stiffness_estimate_n_m: k_est,
        punch_mass_kg: punch_mass,
        h_start_m: h_start,
        mut stage_wall,
        green,
        mut adaptive,
        mut since_check,
        mut step_changes,
        ..
    } = state.clone();
    let start = state;
    let n = w.particles.len();
    let dir = s.press.out_dir.clone();
    let csv = dir.join("sinter.csv");
    let ckpt = dir.join("checkpoint.bin");
    let nsteps = (s.duration / s.dt).ceil() as u64;
    let ck_steps = interval_steps(s, s.checkpoint_every_s);
    let (_, (hold_step, hold_end_step)) = cycle_steps(s);
    let expansion = |t: f64| (1.0 + s.alpha * (t - s.t_ref)) / (1.0 + s.alpha * (s.initial_temperature - s.t_ref));
    let mut last_print = Instant::now();
    let mut done = start.sinter_done_steps;
    // the checkpoint's extra: where the cycle stands; the fields the loop does not change are
    // the starting state's
    #[allow(clippy::too_many_arguments)]
    let at = |done: u64,
              f_cur: f64,
              f_built: f64,
              cold_mode: bool,
              rows: &CycleRows,
              stage_wall: StageWall,
              adaptive: &Option<AdaptiveStep>,
              since_check: (f64, u64),
              step_changes: u32| {
        let st = CycleState {
            sinter_done_steps: done,
            f_cur,
            f_built,
            cold_mode,
            prev: rows.prev(),
            checks: rows.checks,
            stage_wall,
            adaptive: adaptive.clone(),
            since_check,
            step_changes,
            ..start.clone()
        };
        serde_json::json!({"sinter_done_steps": done, "heating_clock_origin_s": t_clock0, "cycle": st})
    };
    // the first time the schedule reaches T_start
    let t_cross = s.temperature.first_time_at(s.law.params.t_start).unwrap_or(f64::INFINITY);
    // where the adaptive step starts to act: past T_start and its setpoints' temperature
    let t_control = s
        .adaptive
        .map_or(f64::INFINITY, |a| t_cross.max(s.temperature.first_time_at(a.from_k.max(s.law.params.t_start)).unwrap_or(f64::INFINITY)));
    rows.control_from_s = t_control;
    // the steps spread over the ranks (one rank: the world itself); every change to the world
    // between chunks goes through `spread.each`, and the whole world is gathered when read
    let mut spread = Spread::new();
    while done < nsteps {
        let t = done as f64 * s.dt;
        let mut k = (nsteps - done).min(s.update_every).min(steps_to_next(done, [rows.interval(), frames.interval(), ck_steps]));
        if done < hold_step {
            k = k.min(hold_step - done);
        }
        if done < hold_end_step {
            k = k.min(hold_end_step - done);
        }
        // before any contact can sinter: steps of m dt with masses × m² (cold Hertz only)
        let m = s.cold_multiple;
        let cold = m > 1 && done.is_multiple_of(m) && (done + m * s.update_every) as f64 * s.dt <= t_cross;
        if cold {
            k = (m * s.update_every).min(k - k % m);
        }
        let cold = cold && k > 0;
        if k == 0 {
            k = 1;
        }
        if cold != cold_mode {
            let q = if cold { (m * m) as f64 } else { 1.0 / (m * m) as f64 };
            spread.each(&mut w, |w| {
                w.particles.scale_mass(q);
                w.params.mass_scale *= q;
                w.params.dt = if cold { m as f64 * s.dt } else { s.dt };
                if let Some(PunchControl::Force { mass, .. }) = w.die.punch.as_mut().map(|p| &mut p.control) {
                    *mass *= q;
                }
            });
            cold_mode = cold;
        }
        // temperature at the middle of the chunk, its rate, and the radii for it
        let tm = t + 0.5 * k as f64 * s.dt;
        let temp = s.temperature.eval(tm);
        let h = 1e-3 * s.dt.max(1e-9);
        let rate = (s.temperature.eval(tm + h) - s.temperature.eval(tm - h)) / (2.0 * h);
        spread.each(&mut w, |w| (w.temperature, w.dtemperature_dt) = (temp, rate));
        let f_new = expansion(temp);
        if f_new != f_cur {
            let q = f_new / f_cur;
            let rebuild = (f_new - f_built).abs() * r_max > 0.05 * skin;
            spread.each(&mut w, |w| {
                w.expand(q);
                // the pressure stays P(t): the force follows the (expanded) die area
                if let Some(PunchControl::Force { force, .. }) = w.die.punch.as_mut().map(|p| &mut p.control) {
                    for pt in &mut force.points {
                        pt.1 *= q * q;
                    }
                }
                if rebuild {
                    w.invalidate();
                }
            });
            f_cur = f_new;
            if rebuild {
                f_built = f_cur;
            }
        }
        let stage = s.stage(t + 0.5 * k as f64 * s.dt);
        let t0 = Instant::now();
        // the adaptive step's substeps (never in the cold steps: it acts from T_start on)
        let sub = if cold { 1 } else { adaptive.as_ref().map_or(1, |a| 1u64 << a.level) };
        spread.run(&mut w, if cold { k / m } else { k * sub }, ranks);
        let el = t0.elapsed().as_secs_f64();
        match stage {
            1 => stage_wall.heating_s += el,
            2 => stage_wall.hold_s += el,
            _ => stage_wall.cooling_s += el,
        }
        done += k;
        if let Some(e) = unstable(s, &w, "sinter.dt_s") {
            return Err(e);
        }
        let tn = done as f64 * s.dt;
        // the quasi-static checks of the adaptive step, every CHECK_EVERY_S of the process (and
        // at least 20 substeps) once the cycle is past T_start and the setpoints' temperature
        if let Some(a) = adaptive.as_mut() {
            if !cold && tn > t_control {
                since_check.0 += k as f64 * s.dt;
                since_check.1 += k * sub;
                if since_check.0 >= CHECK_EVERY_S * (1.0 - 1e-9) && since_check.1 >= 20 {
                    since_check = (0.0, 0);
                    let (kinetic, elastic, ub) = spread.quasi_static(&w, ranks);
                    let ke = kinetic / elastic;
                    if let Some(q) = a.check(ke, ub) {
                        // Δt × q with the masses × q²: the step stays the same fraction of the
                        // stiffest contact's period; only the flow's inertia changes (∝ Δt²)
                        let q2 = q * q;
                        spread.each(&mut w, |w| {
                            w.particles.scale_mass(q2);
                            w.params.mass_scale *= q2;
                            w.params.dt *= q;
                            if let Some(PunchControl::Force { mass, .. }) = w.die.punch.as_mut().map(|p| &mut p.control) {
                                *mass *= q2;
                            }
                        });
                        step_changes += 1;
                        progress(&format!("t = {tn:.0} s: substep {:.3e} s (×{q}; kinetic/elastic {ke:.2e}, unbalanced {ub:.2e})", a.dt()));
                    }
                }
            }
        }
        let mut boundaries = Vec::new();
        if done == hold_step {
            boundaries.push(Boundary::HoldStart);
        }
        if done == hold_end_step {
            boundaries.push(Boundary::HoldEnd);
        }
        if done == nsteps {
            boundaries.push(Boundary::PhaseEnd);
        }
        // the whole world where it is read: rows, frames, checkpoints (the same steps on every rank)
        if !boundaries.is_empty() || due(done, rows.interval()) || due(done, frames.interval()) || due(done, ck_steps) {
            spread.sync(&mut w, ranks);
        }
        rows.observe(&Stop { setup: s, world: &w, time_s: tn }, done, &boundaries)?;
        if let Some(e) = not_quasi_static(s, &w, &rows.checks, tn) {
            return Err(e);
        }
        if root {
            frames.observe(&w, done, &boundaries)?;
        }
        if root && due(done, ck_steps) {
            // the rows first (see press::run): a resume cuts them back to its checkpoint
            rows.table.write_csv(&csv)?;
            let extra = at(done, f_cur, f_built, cold_mode, &rows, stage_wall, &adaptive, since_check, step_changes);
            crate::engine::checkpoint::save(&ckpt, &w, &extra, s.press.config_hash)?;
        }
        sinterscale_core::progress::advance("thermal cycle", tn, s.duration, "s");
        if last_print.elapsed().as_secs_f64() > 2.0 {
            last_print = Instant::now();
            progress(&format!(
                "t = {tn:.0} s of {:.0} s, T = {temp:.0} K, ρ {:.4}, σ_z {:.3e} Pa",
                s.duration,
                w.relative_density(),
                w.die.punch.as_ref().map_or(0.0, |p| p.force) / w.die.area()
            ));
        }
    }
    sinterscale_core::progress::finish("thermal cycle");
    spread.sync(&mut w, ranks);
    let last = measure_row(s, &w, s.stage(s.duration), s.duration, h_start, None);
    let mut plots = Vec::new();
    if root {
        frames.finish(&w, done)?;
        rows.table.write_csv(&csv)?;
        let extra = at(done, f_cur, f_built, cold_mode, &rows, stage_wall, &adaptive, since_check, step_changes);
        crate::engine::checkpoint::save(&ckpt, &w, &extra, s.press.config_hash)?;
        plots = plot(&rows.table, &dir, &s.press.title)?;
    }
    let profiles = write_profiles(&w, root.then_some(dir.as_path()))?;
    let checks = rows.checks;
    let hold = checks.at_hold_start.unwrap_or(last.measure);
    let hold_end = checks.at_hold_end.unwrap_or(last.measure);
    let wall = stage_wall.settle_s + stage_wall.press_s + stage_wall.heating_s + stage_wall.hold_s + stage_wall.cooling_s;
    let mut warnings: Vec<String> =
        crate::process::press::pressure_shortfall(s.press.target_pressure, green.axial_stress_pa).into_iter().collect();
    for m in past_full_density(&rows.table, s.duration, [last.measure.relative_density, last.measure.relative_density_inner]) {
        progress(&format!("warning: {m}"));
        warnings.push(m);
    }
    let pm = s.law.params.material.gb_diffusion;
    let summary = SinterSummary {
        title: s.press.title.clone(),
        particles: n,
        wall_s: wall,
        stage_wall_s: stage_wall,
        threads: rayon::current_num_threads(),
        ranks: ranks.size(),
        d0b_m2_s: pm.d0_m2_s,
        q_j_mol: pm.q_j_mol,
        t_start_k: s.law.params.t_start,
        press_dt_s: s.press.params.dt,
        press_mass_scale: s.press.params.mass_scale,
        press_steps: s.press.settle_steps + s.press.press_steps,
        green_density: green.relative_density,
        green_density_inner: green.relative_density_inner,
        sinter_dt_s: s.dt,
        sinter_mass_scale: factor,
        stiffness_estimate_n_m: k_est,
        punch_mass_kg: punch_mass,
        sinter_steps: nsteps,
        hold_start_s: s.hold.0,
        hold_end_s: s.hold.1,
        relative_density_hold_start: hold.relative_density,
        relative_density_inner_hold_start: Some(hold.relative_density_inner).filter(|x| x.is_finite()),
        relative_density_end_of_hold: hold_end.relative_density,
        relative_density_inner_end_of_hold: Some(hold_end.relative_density_inner).filter(|x| x.is_finite()),
        relative_density_final: last.measure.relative_density,
        shrinkage_final: last.shrinkage,
        neck_radius_over_r_final: last.neck_radius_over_r,
        hold_max_density_drop: checks.max_density_drop_hold,
        max_kinetic_to_elastic_energy: checks.max_kinetic_to_elastic,
        max_unbalanced_force_ratio: checks.max_unbalanced_force,
        max_pressure_error_hold: checks.max_pressure_error_hold,
        max_kinetic_to_elastic_energy_controlled: checks.max_kinetic_to_elastic_controlled,
        max_unbalanced_force_ratio_controlled: checks.max_unbalanced_force_controlled,
        quasi_static_from_s: t_control.is_finite().then_some(t_control),
        sinter_dt_min_s: adaptive.as_ref().map_or(s.dt, |a| a.dt_max / (1u64 << a.deepest) as f64),
        step_changes,
        lost_contact_states: w.lost_states,
        density_profile_radial: profiles.radial,
        density_profile_axial: profiles.axial,
        density_profile_radial_bulk: profiles.radial_bulk,
        density_profile_axial_bulk: profiles.axial_bulk,
        wall_layer_m: profiles.wall_layer_m,
        warnings,
        out_dir: dir.clone(),
        csv,
        press_csv,
        plots,
        pvd: dir.join("particles.pvd"),
        checkpoint: ckpt,
        curve: super::density_curve(&rows.table),
    };
    if root {
        write_json(&dir.join("summary.json"), &summary)?;
    }
    Ok(summary)
}

fn shift_schedule(c: &mut PunchControl, t0: f64) {
    match c {
        PunchControl::Servo { pressure: s, .. } | PunchControl::Force { force: s, .. } => {
            for p in &mut s.points {
                p.0 += t0;
            }
        }
        PunchControl::Velocity { .. } => {}
    }
}

#[cfg(test)]
mod tests {
    use super::past_full_density;
    use sinterscale_core::io::Table;

    /// Rows every 60 s of the whole column's ρ and the inner cylinder's.
    fn rows(rho: &[f64], inner: &[f64]) -> Table {
        let mut t = Table::new(["time_s", "relative_density", "relative_density_inner"]);
        assert_eq!(rho.len(), inner.len());
        for (k, (&r, &ri)) in rho.iter().zip(inner).enumerate() {
            t.push(vec![60.0 * k as f64, r, ri]);
        }
        t
    }

    /// The warning names the first row past 1 and the largest ρ, the final state included; a
    /// cycle that stays below 1 (even at 0.9999) gets none; the inner cylinder gets its own.
    #[test]
    fn past_full_density_names_when_and_how_far() {
        let below = [0.6, 0.9, 0.9999];
        assert!(past_full_density(&rows(&below, &below), 200.0, [0.9999; 2]).is_empty());
        let w = past_full_density(&rows(&[0.6, 0.99, 1.002, 1.004, 0.999], &[0.6, 0.9, 0.95, 0.97, 0.98]), 300.0, [1.001, 0.99]);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].starts_with("the relative density") && w[0].contains("at t = 120 s") && w[0].contains("at most 1.0040"), "{w:?}");
        // only the final state past 1: its time is the cycle's end
        let w = past_full_density(&rows(&[0.6, 0.99], &[0.6, 0.99]), 300.0, [1.003, 0.99]);
        assert!(w.len() == 1 && w[0].contains("at t = 300 s") && w[0].contains("at most 1.0030"), "{w:?}");
        // the inner cylinder past 1 while the whole column is not (its looser wall layer)
        let w = past_full_density(&rows(&[0.6, 0.97, 0.98], &[0.65, 1.01, 1.06]), 300.0, [0.99, 1.02]);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("the inner cylinder's relative density") && w[0].contains("at t = 60 s") && w[0].contains("at most 1.0600"),
            "{w:?}"
        );
        // both: two warnings, the column's first
        let w = past_full_density(&rows(&[0.6, 1.001], &[1.002, 1.01]), 120.0, [1.0, 1.0]);
        assert!(w.len() == 2 && w[0].contains("at t = 60 s") && w[1].contains("at t = 0 s"), "{w:?}");
    }
}
