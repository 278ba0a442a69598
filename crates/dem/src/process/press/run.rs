//! The press run: settling, then pressing, each stepped in chunks between the outputs' stops
//! (the rows of `press.csv`, VTK frames, checkpoints), resumable bit for bit from a checkpoint.

use super::PressSetup;
use crate::engine::decomposed::run_spread;
use crate::engine::measure::{InnerCylinder, Measurements};
use crate::engine::walls::{Die, Punch, PunchControl};
use crate::engine::world::World;
use crate::laws::HertzMindlin;
use crate::process::outputs::{due, frame_cold, interval_or_none, steps_to_next, Boundary, FrameSet, Observer, VtkFrames};
use serde::{Deserialize, Serialize};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::ranks::{Ranks, Single};
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The result of a press run.
#[derive(Debug, Clone, Serialize)]
pub struct PressSummary {
    pub title: String,
    pub particles: usize,
    pub packing: String,
    pub steps: u64,
    pub settle_steps: u64,
    pub press_steps: u64,
    pub threads: usize,
    /// MPI ranks the steps were spread over (1: this process alone).
    pub ranks: usize,
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    pub dt_s: f64,
    pub rayleigh_time_s: f64,
    pub dt_over_rayleigh: f64,
    /// Hertz contact time of the two smallest spheres at time.hertz_velocity_m_s.
    pub hertz_time_s: f64,
    pub dt_over_hertz: f64,
    pub mass_scale: f64,
    pub settled_top_m: f64,
    pub punch_start_m: f64,
    pub final_punch_height_m: f64,
    pub relative_density: f64,
    pub relative_density_inner: f64,
    pub axial_stress_pa: f64,
    pub target_pressure_pa: Option<f64>,
    pub wall_stress_pa: f64,
    pub wall_stress_ratio: f64,
    pub bottom_stress_pa: f64,
    pub coordination: f64,
    pub contacts: usize,
    pub wall_contacts: usize,
    pub kinetic_to_elastic_energy: f64,
    pub unbalanced_force_ratio: f64,
    pub neighbour_rebuilds: u64,
    pub lost_contact_states: u64,
    /// What the run did not reach (e.g. the target pressure), also printed as it ends.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Rank 0's stage times (seconds): the process's own on one rank.
    pub stage_times: serde_json::Value,
    /// Every rank's stage times, in rank order, on several ranks (where the waits are).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage_times_by_rank: Vec<serde_json::Value>,
    pub out_dir: PathBuf,
    pub csv: PathBuf,
    pub pvd: PathBuf,
    pub checkpoint: PathBuf,
    pub final_state: Measurements,
}

const COLUMNS: [&str; 19] = [
    "step",
    "phase",
    "time_s",
    "punch_height_m",
    "punch_velocity_m_per_s",
    "punch_force_n",
    "axial_stress_pa",
    "bottom_stress_pa",
    "wall_stress_pa",
    "wall_friction_up_n",
    "relative_density",
    "relative_density_inner",
    "coordination",
    "contacts",
    "wall_contacts",
    "kinetic_energy_j",
    "elastic_energy_j",
    "unbalanced_force_ratio",
    "column_height_m",
];

fn row(m: &Measurements, phase: f64) -> Vec<f64> {
    vec![
        m.step as f64,
        phase,
        m.time_s,
        m.punch_z_m.unwrap_or(f64::NAN),
        m.punch_velocity_m_s.unwrap_or(f64::NAN),
        m.punch_force_n,
        m.axial_stress_pa,
        m.bottom_stress_pa,
        m.wall_stress_pa,
        m.wall_friction_up_n,
        m.relative_density,
        m.relative_density_inner,
        m.coordination,
        m.contacts as f64,
        m.wall_contacts as f64,
        m.kinetic_energy_j,
        m.elastic_energy_j,
        m.unbalanced_force_ratio,
        m.height_m,
    ]
}

/// Builds the world of a setup (particles at rest, no punch).
pub fn build_world(s: &PressSetup) -> World<HertzMindlin> {
    let mut p = crate::engine::particles::Particles::new();
    for (x, r) in s.packing.centres.iter().zip(&s.packing.radii) {
        p.push(*x, *r, s.material.density, 0);
    }
    let mut die = Die::new(s.die_radius);
    die.material = 1;
    World::new(p, die, s.law.clone(), s.params.clone())
}

/// Runs settling and pressing, writing outputs into `s.out_dir`; `progress` gets a line now and
/// then. The caller chooses the thread pool (the run is the same for any number of threads).
pub fn run(s: &PressSetup, progress: &mut dyn FnMut(&str)) -> Result<PressSummary, InputError> {
    run_from(s, None, &Single, progress)
}

/// [`run`] with its steps spread over `ranks` by domain decomposition
/// ([`crate::engine::decomposed`]); every rank calls it with the same setup. Rank 0 writes the
/// outputs; the others write nothing. One rank: [`run`], bit for bit.
pub fn run_on(s: &PressSetup, ranks: &dyn Ranks, progress: &mut dyn FnMut(&str)) -> Result<PressSummary, InputError> {
    run_from(s, None, ranks, progress)
}

/// Where a run stands, stored with each checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// 0: settling, 1: pressing.
    pub phase: u8,
    /// Steps done in that phase.
    pub done: u64,
    /// Not known while settling (NaN, stored as JSON null: a settling checkpoint resumes).
    #[serde(with = "sinterscale_core::io::nan_as_null")]
    pub settled_top_m: f64,
    #[serde(with = "sinterscale_core::io::nan_as_null")]
    pub punch_start_m: f64,
    pub wall_s: f64,
}

/// Resumes the run of `s` from a checkpoint written by it (`OUT/checkpoint.bin`): the result is
/// bit for bit the one of the uninterrupted run. The earlier rows of `OUT/press.csv` are kept.
pub fn resume(s: &PressSetup, checkpoint: &Path, progress: &mut dyn FnMut(&str)) -> Result<PressSummary, InputError> {
    resume_on(s, checkpoint, &Single, progress)
}

/// [`resume`] spread over `ranks` (as [`run_on`]); the checkpoint, one file written by rank 0,
/// resumes on any number of ranks.
pub fn resume_on(s: &PressSetup, checkpoint: &Path, ranks: &dyn Ranks, progress: &mut dyn FnMut(&str)) -> Result<PressSummary, InputError> {
    let (w, extra, made_with) = crate::engine::checkpoint::load_with_config(checkpoint, s.law.clone())?;
    let bad = |m: &str| InputError::File { file: checkpoint.to_path_buf(), message: m.to_string() };
    sinterscale_core::checkpoint::Checkpoint::new("dem", 0, made_with, Vec::new())
        .check_config(&s.config_hash)
        .map_err(|m| bad(&format!("{m}: resume it with the config it was made with")))?;
    let pr: Progress = serde_json::from_value(extra).map_err(|_| bad("no run progress stored (not written by `sinter dem press`)"))?;
    if w.particles.len() != s.packing.len() {
        return Err(bad(&format!("has {} particles, the config {}", w.particles.len(), s.packing.len())));
    }
    run_from(s, Some((w, pr)), ranks, progress)
}

/// The rows of `press.csv`: every `csv_every` steps of the world and at the end of each phase.
struct PressRows {
    table: Table,
    every: u64,
    inner: InnerCylinder,
    phase: f64,
}

impl Observer<World<HertzMindlin>> for PressRows {
    fn interval(&self) -> u64 {
        self.every
    }
    fn observe(&mut self, w: &World<HertzMindlin>, count: u64, boundaries: &[Boundary]) -> Result<(), InputError> {
        if due(count, self.every) || boundaries.contains(&Boundary::PhaseEnd) {
            self.table.push(row(&w.measure(Some(self.inner)), self.phase));
        }
        Ok(())
    }
}

/// The outputs of a press run and where its checkpoints go.
struct PressOutputs {
    rows: PressRows,
    frames: VtkFrames<World<HertzMindlin>>,
    csv: PathBuf,
    checkpoint: PathBuf,
    checkpoint_every: u64,
}

/// Steps one phase (settling or pressing) to its end in chunks between the outputs' stops; the
/// wall clock counts the stepping only.
fn phase_run(
    s: &PressSetup,
    w: &mut World<HertzMindlin>,
    steps: u64,
    pr: &mut Progress,
    out: &mut PressOutputs,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<(), InputError> {
    let n = w.particles.len();
    let root = ranks.is_root();
    let mut last_print = Instant::now();
    let phase = pr.phase as f64;
    out.rows.phase = phase;
    while pr.done < steps {
        let k = (steps - pr.done).min(steps_to_next(w.step, [out.rows.interval(), out.frames.interval(), out.checkpoint_every]));
        let t0 = Instant::now();
        run_spread(w, k, ranks);
        pr.wall_s += t0.elapsed().as_secs_f64();
        pr.done += k;
        if !w.particles.pos.iter().all(|x| x.is_finite()) || !w.particles.kinetic_energy().is_finite() {
            return Err(InputError::Invalid {
                file: s.config.clone(),
                key: "time.dt_s".into(),
                message: format!("the run became unstable at step {} (non-finite positions); use a smaller time step", w.step),
            });
        }
        let boundaries: &[Boundary] = if pr.done == steps { &[Boundary::PhaseEnd] } else { &[] };
        out.rows.observe(w, w.step, boundaries)?;
        if root {
            out.frames.observe(w, w.step, &[])?;
        }
        if root && due(w.step, out.checkpoint_every) {
            // the rows first: a run killed between the two writes resumes from the previous
            // checkpoint and cuts the rows back to it; the other order lost the rows since then
            out.rows.table.write_csv(&out.csv)?;
            crate::engine::checkpoint::save(&out.checkpoint, w, &serde_json::to_value(*pr).expect("plain data"), s.config_hash)?;
        }
        sinterscale_core::progress::advance(if phase == 0.0 { "settling" } else { "pressing" }, pr.done as f64, steps as f64, "steps");
        if last_print.elapsed().as_secs_f64() > 2.0 {
            last_print = Instant::now();
            let m = w.measure(None);
            progress(&format!(
                "{} step {} / {}: height {:.4e} m, axial stress {:.4e} Pa, ρ_rel {:.4}, {:.2e} particle-steps/s",
                if phase == 0.0 { "settle" } else { "press" },
                pr.done,
                steps,
                m.height_m,
                m.axial_stress_pa,
                m.relative_density,
                (n as f64) * w.step as f64 / pr.wall_s
            ));
        }
    }
    sinterscale_core::progress::finish(if phase == 0.0 { "settling" } else { "pressing" });
    Ok(())
}

fn run_from(
    s: &PressSetup,
    resumed: Option<(World<HertzMindlin>, Progress)>,
    ranks: &dyn Ranks,
    progress: &mut dyn FnMut(&str),
) -> Result<PressSummary, InputError> {
    let dir = &s.out_dir;
    // rank 0 writes; every rank holds the whole world between the spread chunks and measures it
    let root = ranks.is_root();
    if root {
        std::fs::create_dir_all(dir).map_err(|source| InputError::Write { path: dir.clone(), source })?;
    }
    let csv = dir.join("press.csv");
    let ckpt = dir.join("checkpoint.bin");
    let mut out = PressOutputs {
        rows: PressRows { table: Table::new(COLUMNS), every: interval_or_none(s.csv_every), inner: s.inner, phase: 0.0 },
        frames: VtkFrames::new(FrameSet::new(dir, 0.0), interval_or_none(s.vtk_every), &[Boundary::Settled], frame_cold),
        csv: csv.clone(),
        checkpoint: ckpt.clone(),
        checkpoint_every: interval_or_none(s.checkpoint_every),
    };
    let (mut w, mut pr) = match resumed {
        Some((w, pr)) => {
            // keep the rows and frames written before the checkpoint
            if csv.exists() {
                // rows on the output grid (and the end of settling), as an uninterrupted run writes
                let every = s.csv_every.max(1) as f64;
                for r in read_series(&csv)? {
                    if r[0] <= w.step as f64 && (r[0] % every == 0.0 || r[0] == s.settle_steps as f64) {
                        out.rows.table.push(r);
                    }
                }
            }
            out.frames.series.adopt_existing(w.time);
            (w, pr)
        }
        None => {
            let mut w = build_world(s);
            w.compute_forces();
            out.rows.table.push(row(&w.measure(Some(s.inner)), 0.0));
            if root {
                out.frames.frame(&w)?;
            }
            (w, Progress { phase: 0, done: 0, settled_top_m: f64::NAN, punch_start_m: f64::NAN, wall_s: 0.0 })
        }
    };
    let n = w.particles.len();
    if pr.phase == 0 {
        phase_run(s, &mut w, s.settle_steps, &mut pr, &mut out, ranks, progress)?;
        let settled_top = (0..n).map(|i| w.particles.pos[i].z + w.particles.radius[i]).fold(0.0, f64::max);
        progress(&format!("settled: top of the bed at {settled_top:.5e} m after {} steps", s.settle_steps));
        if root {
            out.frames.at_boundary(&w, Boundary::Settled)?;
        }
        let punch_start = settled_top + s.gap;
        w.die.punch = Some(Punch::new(punch_start, s.control.clone()));
        // time of the schedule counts from the start of pressing
        let t_press = w.time;
        if let Some(pu) = w.die.punch.as_mut() {
            shift_schedule(&mut pu.control, t_press);
        }
        w.invalidate();
        w.compute_forces();
        pr = Progress { phase: 1, done: 0, settled_top_m: settled_top, punch_start_m: punch_start, wall_s: pr.wall_s };
    }
    phase_run(s, &mut w, s.press_steps, &mut pr, &mut out, ranks, progress)?;
    let (settled_top, punch_start, wall) = (pr.settled_top_m, pr.punch_start_m, pr.wall_s);
    let m = w.measure(Some(s.inner));
    if root {
        out.frames.finish(&w, w.step)?;
        out.rows.table.write_csv(&csv)?;
        crate::engine::checkpoint::save(&ckpt, &w, &serde_json::to_value(pr).expect("plain data"), s.config_hash)?;
    }
    let steps = s.settle_steps + s.press_steps;
    let warnings: Vec<String> = super::pressure_shortfall(s.target_pressure, m.axial_stress_pa).into_iter().collect();
    for w in &warnings {
        progress(&format!("warning: {w}"));
    }
    let summary = PressSummary {
        title: s.title.clone(),
        particles: n,
        packing: s.packing_source.clone(),
        steps,
        settle_steps: s.settle_steps,
        press_steps: s.press_steps,
        threads: rayon::current_num_threads(),
        ranks: ranks.size(),
        wall_s: wall,
        particle_steps_per_s: n as f64 * steps as f64 / wall.max(1e-12),
        dt_s: s.params.dt,
        rayleigh_time_s: s.rayleigh_time,
        dt_over_rayleigh: s.params.dt / s.rayleigh_time,
        hertz_time_s: s.hertz_time,
        dt_over_hertz: s.params.dt / s.hertz_time,
        mass_scale: s.params.mass_scale,
        settled_top_m: settled_top,
        punch_start_m: punch_start,
        final_punch_height_m: m.height_m,
        relative_density: m.relative_density,
        relative_density_inner: m.relative_density_inner,
        axial_stress_pa: m.axial_stress_pa,
        target_pressure_pa: s.target_pressure,
        wall_stress_pa: m.wall_stress_pa,
        wall_stress_ratio: m.wall_stress_pa / m.axial_stress_pa,
        bottom_stress_pa: m.bottom_stress_pa,
        coordination: m.coordination,
        contacts: m.contacts,
        wall_contacts: m.wall_contacts,
        kinetic_to_elastic_energy: m.kinetic_energy_j / m.elastic_energy_j,
        unbalanced_force_ratio: m.unbalanced_force_ratio,
        neighbour_rebuilds: w.rebuilds,
        lost_contact_states: w.lost_states,
        warnings,
        stage_times: w.times.as_json(),
        stage_times_by_rank: w.times.by_rank(ranks),
        out_dir: dir.clone(),
        csv,
        pvd: dir.join("particles.pvd"),
        checkpoint: ckpt,
        final_state: m,
    };
    if root {
        write_json(&dir.join("summary.json"), &summary)?;
    }
    Ok(summary)
}

/// Rows of a `press.csv` written by this module (an empty cell is NaN: no punch while settling;
/// the phase is a name, core::io::CATEGORIES).
fn read_series(path: &Path) -> Result<Vec<Vec<f64>>, InputError> {
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Read { path: path.to_path_buf(), source })?;
    if text.lines().filter(|l| !l.trim().is_empty()).count() == 1 && text.trim() == COLUMNS.join(",") {
        return Ok(Vec::new());
    }
    let t = Table::parse_csv(&text, path, &[], &COLUMNS)?;
    if t.columns != COLUMNS {
        return Err(InputError::Table {
            file: path.to_path_buf(),
            line: 1,
            message: format!("expected the columns {}", COLUMNS.join(",")),
        });
    }
    Ok(t.rows)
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
