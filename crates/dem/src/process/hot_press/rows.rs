//! The hot press's time series: the 28 columns of `sinter.csv` (and of the pressing stage's
//! `press.csv`), one measured row of the world, the outputs that record them during cold
//! pressing ([`CompactRows`]) and the cycle ([`CycleRows`], which also keeps the quasi-static
//! checks of docs/model.md §2.5 over the rows, [`CycleChecks`]), the run's summary and its plots.

use super::SinterSetup;
use crate::engine::averaging::Tensor;
use crate::engine::measure::{InnerCylinder, Measurements};
use crate::engine::world::World;
use crate::laws::sintering::{SinterState, SinteringLaw};
use crate::process::outputs::{due, Boundary, Observer};
use serde::{Deserialize, Serialize};
use sinterscale_core::io::Table;
use sinterscale_core::plot::{Figure, Series as PlotSeries, Style};
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};

/// The CSV columns of `sinter.csv` (and of `press.csv` of the pressing stage).
pub const COLUMNS: [&str; 30] = [
    "stage",
    "step",
    "time_s",
    "temperature_k",
    "target_pressure_pa",
    "punch_stress_pa",
    "punch_height_m",
    "relative_density",
    "relative_density_inner",
    "shrinkage",
    "neck_radius_over_r",
    "sintering_contacts",
    "coordination",
    "contacts",
    "sigma_zz_pa",
    "sigma_rr_pa",
    "sigma_sint_pa",
    "sigma_zz_sint_pa",
    "strain_rate_z_boundary_per_s",
    "strain_rate_z_interval_per_s",
    "strain_rate_zz_affine_per_s",
    "strain_rate_rr_affine_per_s",
    "wall_stress_pa",
    "bottom_stress_pa",
    "kinetic_to_elastic_energy",
    "unbalanced_force_ratio",
    "mass_scale",
    "dt_s",
    "thermal_strain",
    "contact_radius_over_r",
];

/// One measured row (all the numbers of `COLUMNS`).
#[derive(Debug, Clone, Serialize)]
pub struct SinterRow {
    pub stage: u8,
    pub step: u64,
    pub time_s: f64,
    pub temperature_k: f64,
    pub target_pressure_pa: f64,
    pub measure: Measurements,
    pub shrinkage: f64,
    pub neck_radius_over_r: f64,
    pub sintering_contacts: usize,
    pub sigma: Tensor,
    pub sigma_sint: f64,
    pub sigma_zz_sint: f64,
    pub strain_rate_boundary: f64,
    pub strain_rate_interval: f64,
    pub strain_rate_affine: Option<Tensor>,
    /// ln(R_die/R_die,0): the linear thermal strain the DEM applied (its affine expansion).
    pub thermal_strain: f64,
    /// Mean sqrt(4R* u)/(2R*) over the touching particle pairs, cold or sintering: the neck
    /// radius from the total overlap, defined before any contact sinters.
    pub contact_radius_over_r: f64,
}

impl SinterRow {
    pub fn values(&self, mass_scale: f64, dt: f64) -> Vec<f64> {
        let m = &self.measure;
        let (azz, arr) = self.strain_rate_affine.map_or((f64::NAN, f64::NAN), |e| (e[2][2], 0.5 * (e[0][0] + e[1][1])));
        vec![
            self.stage as f64,
            self.step as f64,
            self.time_s,
            self.temperature_k,
            self.target_pressure_pa,
            m.axial_stress_pa,
            m.punch_z_m.unwrap_or(f64::NAN),
            m.relative_density,
            m.relative_density_inner,
            self.shrinkage,
            self.neck_radius_over_r,
            self.sintering_contacts as f64,
            m.coordination,
            m.contacts as f64,
            self.sigma[2][2],
            0.5 * (self.sigma[0][0] + self.sigma[1][1]),
            self.sigma_sint,
            self.sigma_zz_sint,
            self.strain_rate_boundary,
            self.strain_rate_interval,
            azz,
            arr,
            m.wall_stress_pa,
            m.bottom_stress_pa,
            m.kinetic_energy_j / m.elastic_energy_j,
            m.unbalanced_force_ratio,
            mass_scale,
            dt,
            self.thermal_strain,
            self.contact_radius_over_r,
        ]
    }
}

/// Mean sqrt(4R* u)/(2R*) over the touching particle pairs (see [`SinterRow`]).
pub fn mean_contact_radius(w: &World<SinteringLaw>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (k, o) in w.contacts.out.iter().enumerate() {
        if o.h > 0.0 {
            let [i, j] = w.contacts.pairs[k];
            let (ri, rj) = (w.particles.radius[i as usize], w.particles.radius[j as usize]);
            let r_eff = ri * rj / (ri + rj);
            // h is half the overlap
            s += (4.0 * r_eff * 2.0 * o.h).sqrt() / (2.0 * r_eff);
            n += 1;
        }
    }
    if n > 0 {
        s / n as f64
    } else {
        0.0
    }
}

/// Mean neck radius a/(2R*) (= a/r for equal spheres) over the touching sintering contacts, and
/// their number.
pub fn mean_neck(w: &World<SinteringLaw>) -> (f64, usize) {
    let (mut s, mut n) = (0.0, 0usize);
    for (k, st) in w.contacts.state.iter().enumerate() {
        if st.sintering != 0.0 && w.contacts.out[k].h > 0.0 {
            let [i, j] = w.contacts.pairs[k];
            let (ri, rj) = (w.particles.radius[i as usize], w.particles.radius[j as usize]);
            s += st.neck / (2.0 * ri * rj / (ri + rj));
            n += 1;
        }
    }
    (if n > 0 { s / n as f64 } else { 0.0 }, n)
}

/// Inner measuring cylinder scaled with the die (thermal expansion).
pub(super) fn inner_of(s: &SinterSetup, w: &World<SinteringLaw>) -> InnerCylinder {
    let f = w.die.radius / s.press.die_radius;
    InnerCylinder { radius: s.press.inner.radius * f, margin: s.press.inner.margin * f }
}

/// Measures one row.
pub fn measure_row(s: &SinterSetup, w: &World<SinteringLaw>, stage: u8, time_s: f64, h0: f64, prev: Option<(f64, f64)>) -> SinterRow {
    let inner = inner_of(s, w);
    let m = w.measure(Some(inner));
    let (neck, ns) = mean_neck(w);
    let law = &w.law;
    let st = w.averaged_stress(|g, st: &SinterState| law.sintering_force(g, st));
    let h = w.column_height();
    let (zb, rc) = (w.die.bottom_z, inner.radius);
    let affine = w.affine_strain_rate(|x| x.x * x.x + x.y * x.y < rc * rc && x.z > zb + inner.margin && x.z < zb + h - inner.margin);
    let interval = match prev {
        Some((t, hp)) if time_s > t => (h / hp).ln() / (time_s - t),
        _ => 0.0,
    };
    SinterRow {
        stage,
        step: w.step,
        time_s,
        temperature_k: w.temperature,
        target_pressure_pa: if stage == 0 { s.press.target_pressure.unwrap_or(f64::NAN) } else { s.pressure.eval(time_s) },
        measure: m,
        shrinkage: 1.0 - h / h0,
        neck_radius_over_r: neck,
        sintering_contacts: ns,
        sigma: st.total,
        sigma_sint: st.sigma_sint,
        sigma_zz_sint: st.sintering[2][2],
        strain_rate_boundary: w.boundary_strain_rate()[2][2],
        strain_rate_interval: interval,
        strain_rate_affine: affine,
        thermal_strain: (w.die.radius / s.press.die_radius).ln(),
        contact_radius_over_r: mean_contact_radius(w),
    }
}

/// Wall time of each stage, s.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct StageWall {
    pub settle_s: f64,
    pub press_s: f64,
    pub heating_s: f64,
    pub hold_s: f64,
    pub cooling_s: f64,
}

fn one() -> usize {
    1
}

/// The result of one sintering run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SinterSummary {
    pub title: String,
    pub particles: usize,
    pub wall_s: f64,
    pub stage_wall_s: StageWall,
    pub threads: usize,
    /// MPI ranks the steps were spread over (1: this process alone).
    #[serde(default = "one")]
    pub ranks: usize,
    pub d0b_m2_s: f64,
    pub q_j_mol: f64,
    pub t_start_k: f64,
    pub press_dt_s: f64,
    pub press_mass_scale: f64,
    pub press_steps: u64,
    pub green_density: f64,
    pub green_density_inner: f64,
    pub sinter_dt_s: f64,
    /// The automatic (or given) mass-scaling factor of the sintering stage.
    pub sinter_mass_scale: f64,
    /// k_max used for it, N/m.
    pub stiffness_estimate_n_m: f64,
    /// Mass of the force-controlled punch in the cycle, kg.
    pub punch_mass_kg: f64,
    pub sinter_steps: u64,
    pub hold_start_s: f64,
    pub hold_end_s: f64,
    pub relative_density_hold_start: f64,
    /// In the inner cylinder; None when it is empty (a column that has shrunk below its two
    /// margins, e.g. the paper's disc, two diameters thick, at the density of a fast D).
    pub relative_density_inner_hold_start: Option<f64>,
    pub relative_density_end_of_hold: f64,
    pub relative_density_inner_end_of_hold: Option<f64>,
    pub relative_density_final: f64,
    pub shrinkage_final: f64,
    pub neck_radius_over_r_final: f64,
    /// Largest decrease of ρ between consecutive rows during the hold (0: monotonic).
    pub hold_max_density_drop: f64,
    /// Quasi-static checks over the sintering stage (docs/model.md §2.5): maxima over the rows.
    pub max_kinetic_to_elastic_energy: f64,
    pub max_unbalanced_force_ratio: f64,
    pub max_pressure_error_hold: f64,
    /// The same maxima over the rows where the adaptive step acts (from `quasi_static_from_s`
    /// on the heating clock; 0 with the step off), the smallest substep it took and how often
    /// it changed the step.
    #[serde(default)]
    pub max_kinetic_to_elastic_energy_controlled: f64,
    #[serde(default)]
    pub max_unbalanced_force_ratio_controlled: f64,
    #[serde(default)]
    pub quasi_static_from_s: Option<f64>,
    #[serde(default)]
    pub sinter_dt_min_s: f64,
    #[serde(default)]
    pub step_changes: u32,
    pub lost_contact_states: u64,
    /// The relative density at the end of the cycle in rings of the column (ring mid radius m,
    /// ρ) over its whole height, and in slices (mid height above the bottom m, ρ) over the whole
    /// section, bins about two mean diameters wide (`density-profile-radial.csv`,
    /// `density-profile-axial.csv`; docs/dem.md).
    #[serde(default)]
    pub density_profile_radial: Vec<[f64; 2]>,
    #[serde(default)]
    pub density_profile_axial: Vec<[f64; 2]>,
    /// The same over the bulk: the column less `wall_layer_m` (one mean diameter) at the die
    /// wall, the bottom and the punch, where a continuum can be compared (a packing against a
    /// flat wall is looser within a diameter of it); heights above the bottom. Empty when the
    /// bulk is under two diameters across (`density-profile-*-bulk.csv`).
    #[serde(default)]
    pub density_profile_radial_bulk: Vec<[f64; 2]>,
    #[serde(default)]
    pub density_profile_axial_bulk: Vec<[f64; 2]>,
    #[serde(default)]
    pub wall_layer_m: f64,
    /// What the run did not reach (the cold pressing's target pressure), also printed.
    #[serde(default)]
    pub warnings: Vec<String>,
    pub out_dir: PathBuf,
    pub csv: PathBuf,
    pub press_csv: PathBuf,
    pub plots: Vec<PathBuf>,
    pub pvd: PathBuf,
    pub checkpoint: PathBuf,
    /// ρ(t) on the heating clock (the `sinter.csv` rows).
    #[serde(skip)]
    pub curve: sinterscale_core::densification::Curve,
}

/// Density and punch stress vs time (min), PNG and SVG.
pub(super) fn plot(t: &Table, dir: &Path, title: &str) -> Result<Vec<PathBuf>, InputError> {
    let col = |n: &str| t.column(n).unwrap_or_default();
    let (time, rho, rin, sig, tgt) =
        (col("time_s"), col("relative_density"), col("relative_density_inner"), col("punch_stress_pa"), col("target_pressure_pa"));
    let pts = |y: &[f64], s: f64| time.iter().zip(y).map(|(t, y)| (t / 60.0, y * s)).collect::<Vec<_>>();
    let mut f = Figure::new(format!("{title}: relative density"), "time from the start of heating [min]", "relative density");
    f.add(PlotSeries::new("whole column", pts(&rho, 1.0), Style::Line));
    f.add(PlotSeries::new("inner cylinder", pts(&rin, 1.0), Style::Dashed));
    let (a, b) = f.save(&dir.join("density"))?;
    let mut g = Figure::new(format!("{title}: punch stress"), "time from the start of heating [min]", "stress [MPa]");
    g.add(PlotSeries::new("punch stress", pts(&sig, 1e-6), Style::Line));
    g.add(PlotSeries::new("target", pts(&tgt, 1e-6), Style::Dashed));
    let (c, d) = g.save(&dir.join("stress"))?;
    Ok(vec![a, b, c, d])
}

/// Relative density vs heating-clock time of a finished run's table rows (for calibration).
pub fn density_curve(t: &Table) -> sinterscale_core::densification::Curve {
    sinterscale_core::densification::Curve {
        time_s: t.column("time_s").unwrap_or_default(),
        relative_density: t.column("relative_density").unwrap_or_default(),
    }
}

/// What the hot-pressing loop shows its row outputs at a stop: the setup, the world, and the
/// time of the row (the world's clock while cold pressing, the heating clock in the cycle).
pub struct Stop<'a> {
    pub setup: &'a SinterSetup,
    pub world: &'a World<SinteringLaw>,
    pub time_s: f64,
}

/// The rows of the pressing stage's `press.csv` (stage 0): every `every` steps of the world and
/// at the end of each phase.
pub struct CompactRows {
    pub table: Table,
    pub every: u64,
}

impl Observer<Stop<'_>> for CompactRows {
    fn interval(&self) -> u64 {
        self.every
    }
    fn observe(&mut self, at: &Stop, count: u64, boundaries: &[Boundary]) -> Result<(), InputError> {
        if due(count, self.every) || boundaries.contains(&Boundary::PhaseEnd) {
            let w = at.world;
            self.table.push(measure_row(at.setup, w, 0, at.time_s, 1.0, None).values(w.params.mass_scale, w.params.dt));
        }
        Ok(())
    }
}

/// The quasi-static checks over the cycle's rows (docs/model.md §2.5) and the states at the start and
/// the end of the hold.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct CycleChecks {
    pub max_kinetic_to_elastic: f64,
    pub max_unbalanced_force: f64,
    /// The same over the rows where the adaptive step acts (from `CycleRows::control_from_s`).
    #[serde(default)]
    pub max_kinetic_to_elastic_controlled: f64,
    #[serde(default)]
    pub max_unbalanced_force_controlled: f64,
    /// Largest |σ_punch/P − 1| in the hold.
    pub max_pressure_error_hold: f64,
    /// Largest decrease of ρ between consecutive rows of the hold.
    pub max_density_drop_hold: f64,
    last_hold_density: Option<f64>,
    pub at_hold_start: Option<Measurements>,
    pub at_hold_end: Option<Measurements>,
}

/// The rows of `sinter.csv`: every `every` steps of the cycle, at the start and the end of the
/// hold and at the end; each row's interval strain rate is over the time since the previous row.
pub struct CycleRows {
    pub table: Table,
    pub every: u64,
    /// Column height at the start of heating (the shrinkage's reference).
    pub h_start: f64,
    /// Time and column height of the last row.
    prev: (f64, f64),
    /// The cycle's steps at the start and the end of the hold.
    hold_steps: (u64, u64),
    pub checks: CycleChecks,
    /// Heating-clock time from which the adaptive step acts (infinite: never); the rows from it
    /// on have their own maxima in the checks.
    pub control_from_s: f64,
}

impl CycleRows {
    /// The rows of a cycle starting with `first` (the state at the start of heating) at the
    /// sintering stage's mass scale and step.
    pub fn new(first: &SinterRow, every: u64, h_start: f64, hold_steps: (u64, u64), mass_scale: f64, dt: f64) -> Self {
        let mut table = Table::new(COLUMNS);
        table.push(first.values(mass_scale, dt));
        let checks = CycleChecks { at_hold_start: (hold_steps.0 == 0).then_some(first.measure), ..Default::default() };
        CycleRows { table, every, h_start, prev: (0.0, h_start), hold_steps, checks, control_from_s: f64::INFINITY }
    }

    /// The rows of a resumed cycle: the earlier rows, the last row's (time, height) and the checks.
    pub fn resumed(table: Table, every: u64, h_start: f64, hold_steps: (u64, u64), prev: (f64, f64), checks: CycleChecks) -> Self {
        CycleRows { table, every, h_start, prev, hold_steps, checks, control_from_s: f64::INFINITY }
    }

    /// The last row's time and column height.
    pub fn prev(&self) -> (f64, f64) {
        self.prev
    }
}

impl Observer<Stop<'_>> for CycleRows {
    fn interval(&self) -> u64 {
        self.every
    }
    fn observe(&mut self, at: &Stop, count: u64, boundaries: &[Boundary]) -> Result<(), InputError> {
        if !due(count, self.every) && boundaries.is_empty() {
            return Ok(());
        }
        let (s, w, tn) = (at.setup, at.world, at.time_s);
        let row = measure_row(s, w, s.row_stage(tn), tn, self.h_start, Some(self.prev));
        self.prev = (tn, w.column_height());
        let m = &row.measure;
        let c = &mut self.checks;
        c.max_kinetic_to_elastic = c.max_kinetic_to_elastic.max(m.kinetic_energy_j / m.elastic_energy_j);
        c.max_unbalanced_force = c.max_unbalanced_force.max(m.unbalanced_force_ratio);
        if tn >= self.control_from_s {
            c.max_kinetic_to_elastic_controlled = c.max_kinetic_to_elastic_controlled.max(m.kinetic_energy_j / m.elastic_energy_j);
            c.max_unbalanced_force_controlled = c.max_unbalanced_force_controlled.max(m.unbalanced_force_ratio);
        }
        if count >= self.hold_steps.0 && count <= self.hold_steps.1 {
            let target = s.pressure.eval(tn);
            if target > 0.0 {
                c.max_pressure_error_hold = c.max_pressure_error_hold.max((m.axial_stress_pa / target - 1.0).abs());
            }
            if let Some(r) = c.last_hold_density {
                c.max_density_drop_hold = c.max_density_drop_hold.max(r - m.relative_density);
            }
            c.last_hold_density = Some(m.relative_density);
        }
        if boundaries.contains(&Boundary::HoldStart) {
            c.at_hold_start = Some(*m);
        }
        if boundaries.contains(&Boundary::HoldEnd) {
            c.at_hold_end = Some(*m);
        }
        // the step and mass scale in use (cold steps: m Δt with masses × m²; adaptive substeps)
        self.table.push(row.values(w.params.mass_scale, w.params.dt));
        Ok(())
    }
}
