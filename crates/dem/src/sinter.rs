//! The hot-pressing process of `sinter dem sinter` (MODEL.md §2.3–2.6; the paper's §5): a loose
//! packing, settled and cold-pressed in the die (the `[settle]`/`[press]` sections of
//! `sinter dem press`, at the initial temperature, where [`SinteringLaw`] is exactly
//! Hertz–Mindlin), then heated under pressure, held, and optionally cooled and unloaded, with
//! the viscoelastic sintering contact above T_start.
//!
//! Thermal schedule: piecewise-linear T(t) from the start of heating, either given as points or
//! made from `initial_temperature_k` → `heating_rate_k_min` → `hold_temperature_k` for `hold_min`
//! (→ `cooling_rate_k_min` to `final_temperature_k`). Pressure: piecewise-linear P(t) on the same
//! clock (default: the cold-pressing target held throughout), applied as a force on a rigid
//! punch (cold pressing uses the `[press]` control, a servo in the examples).
//! Default NiAl cycle: 30 MPa at 293 K, 20 K/min to 1673 K, 30 min hold (the paper's
//! experiment: hot pressing of NiAl at 1673 K and 30 MPa; the rate is a typical hot-press rate).
//!
//! Thermal expansion: radii r = r0 (1 + α (T − T_ref))/(1 + α (T_0 − T_ref)) set between run
//! chunks of `update_every_steps`; the die radius is scaled with them (the die is taken to expand
//! with the compact), so expansion alone changes neither the relative density nor, by the law's
//! kinematic approach rate, the sintering forces. The pair list is rebuilt when the radii have
//! grown by 5 % of the skin since the last build.
//!
//! Time step: the sintering stage runs at `dt_s` (default 0.1 s) with masses scaled so that
//! dt = `stability_fraction` × sqrt(m_min/k_max), k_max twice the largest normal contact stiffness
//! 2E* sqrt(R* u) of the pressed compact (the Maxwell update itself is unconditionally stable).
//! The factor and the quasi-static checks (kinetic/elastic energy, unbalanced force ratio,
//! punch pressure error in the hold) are reported.

use crate::averaging::Tensor;
use crate::measure::{InnerCylinder, Measurements};
use crate::press::{
    self, ContactSection, DieSection, MaterialSection, OutputSection, ParticlesSection, PressSection, PressSetup, SettleSection,
    TimeSection,
};
use crate::sintering::{SinterMaterial, SinterParams, SinterState, SinteringLaw};
use crate::vtk::{Array, Series};
use crate::walls::{Die, Punch, PunchControl, Schedule};
use crate::world::World;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use sinterscale_core::arrhenius::Arrhenius;
use sinterscale_core::config::{load_toml, Checker};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::MaterialCard;
use sinterscale_core::plot::{Figure, Series as PlotSeries, Style};
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinterConfig {
    pub format_version: u32,
    #[serde(default)]
    pub title: String,
    #[serde(default)]
    pub material: MaterialSection,
    pub die: DieSection,
    pub particles: ParticlesSection,
    #[serde(default)]
    pub contact: ContactSection,
    #[serde(default)]
    pub time: TimeSection,
    #[serde(default)]
    pub settle: SettleSection,
    pub press: PressSection,
    #[serde(default)]
    pub output: OutputSection,
    #[serde(default)]
    pub sinter: SinterSection,
}

/// `[sinter]`: the thermal cycle, the sintering law and the sintering stage's numerics.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SinterSection {
    /// Contacts become sintering contacts at T ≥ t_start_k (default 1073 K).
    pub t_start_k: Option<f64>,
    /// Temperature of cold pressing and of the start of heating (default 293 K).
    pub initial_temperature_k: Option<f64>,
    /// Ramp (default 20 K/min) to `hold_temperature_k` (default 1673 K), held `hold_min` (30).
    pub heating_rate_k_min: Option<f64>,
    pub hold_temperature_k: Option<f64>,
    pub hold_min: Option<f64>,
    /// Optional cooling at this rate to `final_temperature_k` (default the initial temperature).
    pub cooling_rate_k_min: Option<f64>,
    pub final_temperature_k: Option<f64>,
    /// Or the whole thermal schedule [[t_s, T_K], …] from the start of heating.
    pub temperature_schedule: Option<Vec<[f64; 2]>>,
    /// Punch pressure during the cycle (default: the press target), or a schedule [[t_s, P_pa], …]
    /// on the heating clock (unloading: let it go to ~0 at the end).
    pub pressure_pa: Option<f64>,
    pub pressure_schedule: Option<Vec<[f64; 2]>>,
    /// A sweep: one full run (cold pressing and cycle) per pressure, into `OUT/p-<MPa>MPa`.
    pub pressures_pa: Option<Vec<f64>>,
    /// Overrides of the card's grain-boundary diffusivity D0b (m²/s) and Q (kJ/mol).
    pub d0b_m2_s: Option<f64>,
    pub q_kj_mol: Option<f64>,
    /// Tangential viscosity factor η_t (default 0.01), normal damping ratio (0.5).
    pub eta_t: Option<f64>,
    pub damping_ratio: Option<f64>,
    /// Sintering-stage step (default 0.1 s) and the automatic mass scaling's fraction of
    /// sqrt(m/k) (default 0.2); `mass_scale` fixes the factor instead.
    pub dt_s: Option<f64>,
    pub stability_fraction: Option<f64>,
    pub mass_scale: Option<f64>,
    /// Step multiple below T_start (default 10; 1 turns it off).
    pub cold_step_multiple: Option<u64>,
    /// Mass of the force-controlled punch during the cycle (default: the scaled mass of the
    /// spheres it touches, at least k_punch (dt/stability_fraction)²).
    pub punch_mass_kg: Option<f64>,
    /// Gravity during the cycle (default 9.81 m/s²).
    pub gravity_m_s2: Option<f64>,
    /// Gravity while settling (default time.gravity_m_s2; it acts on the true masses, so with
    /// time.mass_scale = M the bed settles at g/M: give M × the wanted g to keep the settling short).
    pub settle_gravity_m_s2: Option<f64>,
    /// Thermal expansion on/off (default on, α from the card).
    pub thermal_expansion: Option<bool>,
    pub thermal_expansion_1_k: Option<f64>,
    /// Steps between temperature/radius updates (default 10).
    pub update_every_steps: Option<u64>,
    /// Output intervals on the heating clock (s): CSV (default 30), VTK (0: start of heating,
    /// start of the hold, end), checkpoints (0: at the end).
    pub csv_every_s: Option<f64>,
    pub vtk_every_s: Option<f64>,
    pub checkpoint_every_s: Option<f64>,
}

/// A validated sintering run.
#[derive(Debug, Clone)]
pub struct SinterSetup {
    pub press: PressSetup,
    pub law: SinteringLaw,
    pub initial_temperature: f64,
    pub temperature: Schedule,
    pub pressure: Schedule,
    /// Start and end of the hold on the heating clock (first and last time at the top temperature).
    pub hold: (f64, f64),
    pub duration: f64,
    pub dt: f64,
    pub stability_fraction: f64,
    pub mass_scale: Option<f64>,
    /// Below T_start (before the schedule first reaches it) the cycle steps by this multiple of
    /// dt, masses × its square (same stability, cold contacts only).
    pub cold_multiple: u64,
    pub punch_mass: Option<f64>,
    pub gravity: f64,
    pub settle_gravity: Option<f64>,
    pub alpha: f64,
    pub t_ref: f64,
    pub update_every: u64,
    pub csv_every_s: f64,
    pub vtk_every_s: f64,
    pub checkpoint_every_s: f64,
    /// Pressures of a sweep (empty: one run).
    pub sweep: Vec<f64>,
}

pub fn load(path: &Path) -> Result<SinterSetup, InputError> {
    let cfg: SinterConfig = load_toml(path)?;
    setup(cfg, path)
}

fn schedule_of(c: &Checker, key: &str, pts: &[[f64; 2]]) -> Result<Schedule, InputError> {
    Schedule::new(pts.iter().map(|p| (p[0], p[1])).collect()).map_err(|m| c.invalid(key, m))
}

pub fn setup(cfg: SinterConfig, path: &Path) -> Result<SinterSetup, InputError> {
    let c = Checker::new(path);
    let s = cfg.sinter.clone();
    let card = MaterialCard::load(&cfg.material.card).map_err(|e| c.invalid("material.card", e.to_string()))?;
    let pc = press::PressConfig {
        format_version: cfg.format_version,
        title: cfg.title,
        material: cfg.material,
        die: cfg.die,
        particles: cfg.particles,
        contact: cfg.contact,
        time: cfg.time,
        settle: cfg.settle,
        press: cfg.press,
        output: cfg.output,
    };
    let press = press::setup(pc, path)?;
    let pr = &card.properties;
    let law_d = card.gb_diffusion.law();
    let d0 = c.positive("sinter.d0b_m2_s", s.d0b_m2_s.unwrap_or(law_d.d0_m2_s))?;
    let q = match s.q_kj_mol {
        Some(q) => c.positive("sinter.q_kj_mol", q)? * 1e3,
        None => law_d.q_j_mol,
    };
    let mut params = SinterParams::new(SinterMaterial {
        gb_diffusion: Arrhenius::new(d0, q),
        gb_width: pr.gb_width.si,
        atomic_volume: pr.atomic_volume.si,
        surface_energy: pr.surface_energy.si,
        dihedral_angle: pr.dihedral_angle.si,
    });
    if let Some(t) = s.t_start_k {
        params.t_start = c.temperature("sinter.t_start_k", t)?;
    }
    if let Some(e) = s.eta_t {
        params.eta_t = c.non_negative("sinter.eta_t", e)?;
    }
    if let Some(d) = s.damping_ratio {
        params.damping_ratio = c.non_negative("sinter.damping_ratio", d)?;
    }
    let t0 = c.temperature("sinter.initial_temperature_k", s.initial_temperature_k.unwrap_or(293.0))?;
    let temperature = match &s.temperature_schedule {
        Some(pts) => {
            if s.heating_rate_k_min.is_some() || s.hold_temperature_k.is_some() || s.hold_min.is_some() || s.cooling_rate_k_min.is_some() {
                return Err(c.invalid(
                    "sinter.temperature_schedule",
                    "give either the schedule or the ramp keys (heating_rate_k_min, …), not both",
                ));
            }
            let sc = schedule_of(&c, "sinter.temperature_schedule", pts)?;
            for (k, p) in sc.points.iter().enumerate() {
                c.temperature(&format!("sinter.temperature_schedule[{k}]"), p.1)?;
            }
            sc
        }
        None => {
            let rate = c.positive("sinter.heating_rate_k_min", s.heating_rate_k_min.unwrap_or(20.0))? / 60.0;
            let th = c.temperature("sinter.hold_temperature_k", s.hold_temperature_k.unwrap_or(1673.0))?;
            if th < t0 {
                return Err(c.invalid("sinter.hold_temperature_k", format!("{th} K is below the initial temperature {t0} K")));
            }
            let hold = c.non_negative("sinter.hold_min", s.hold_min.unwrap_or(30.0))? * 60.0;
            let t1 = (th - t0) / rate;
            let mut pts = vec![(0.0, t0), (t1, th), (t1 + hold, th)];
            if let Some(cr) = s.cooling_rate_k_min {
                let cr = c.positive("sinter.cooling_rate_k_min", cr)? / 60.0;
                let tf = c.temperature("sinter.final_temperature_k", s.final_temperature_k.unwrap_or(t0))?;
                pts.push((t1 + hold + (th - tf).max(0.0) / cr, tf));
            }
            Schedule::new(pts).map_err(|m| c.invalid("sinter", m))?
        }
    };
    if (temperature.eval(0.0) - t0).abs() > 1e-9 {
        return Err(c.invalid(
            "sinter.temperature_schedule",
            format!("starts at {} K, not at the initial temperature {t0} K", temperature.eval(0.0)),
        ));
    }
    let tmax = temperature.points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let hold0 = temperature.points.iter().find(|p| p.1 == tmax).map_or(0.0, |p| p.0);
    let hold1 = temperature.points.iter().rev().find(|p| p.1 == tmax).map_or(0.0, |p| p.0);
    let press_target = press.target_pressure.unwrap_or(0.0);
    let pressure = match (&s.pressure_pa, &s.pressure_schedule) {
        (Some(_), Some(_)) => return Err(c.invalid("sinter.pressure_schedule", "give either pressure_pa or pressure_schedule")),
        (Some(p), None) => Schedule::constant(c.non_negative("sinter.pressure_pa", *p)?),
        (None, Some(pts)) => {
            let sc = schedule_of(&c, "sinter.pressure_schedule", pts)?;
            for (k, p) in sc.points.iter().enumerate() {
                c.non_negative(&format!("sinter.pressure_schedule[{k}]"), p.1)?;
            }
            sc
        }
        (None, None) => Schedule::constant(c.positive("press.pressure_pa", press_target)?),
    };
    let duration = temperature.points.last().unwrap().0.max(pressure.points.last().unwrap().0);
    let sweep = match &s.pressures_pa {
        Some(v) => {
            if v.is_empty() {
                return Err(c.invalid("sinter.pressures_pa", "an empty sweep"));
            }
            if s.pressure_schedule.is_some() || s.pressure_pa.is_some() {
                return Err(c.invalid("sinter.pressures_pa", "a sweep sets the pressure of each run; drop pressure_pa/pressure_schedule"));
            }
            for (k, p) in v.iter().enumerate() {
                c.positive(&format!("sinter.pressures_pa[{k}]"), *p)?;
            }
            v.clone()
        }
        None => Vec::new(),
    };
    let alpha = if s.thermal_expansion.unwrap_or(true) {
        c.non_negative("sinter.thermal_expansion_1_k", s.thermal_expansion_1_k.unwrap_or(pr.thermal_expansion.si))?
    } else {
        0.0
    };
    let opt_pos = |k: &str, v: Option<f64>, d: f64| -> Result<f64, InputError> { c.positive(k, v.unwrap_or(d)) };
    let update_every = s.update_every_steps.unwrap_or(10);
    if update_every == 0 {
        return Err(c.range("sinter.update_every_steps", 0.0, Some((1.0, true)), None).unwrap_err());
    }
    Ok(SinterSetup {
        law: SinteringLaw::new(press.law.clone(), params),
        press,
        initial_temperature: t0,
        temperature,
        pressure,
        hold: (hold0, hold1),
        duration,
        dt: opt_pos("sinter.dt_s", s.dt_s, 0.1)?,
        stability_fraction: c.range(
            "sinter.stability_fraction",
            s.stability_fraction.unwrap_or(0.2),
            Some((0.0, false)),
            Some((1.0, true)),
        )?,
        mass_scale: s.mass_scale.map(|m| c.range("sinter.mass_scale", m, Some((1.0, true)), None)).transpose()?,
        cold_multiple: match s.cold_step_multiple.unwrap_or(10) {
            0 => return Err(c.range("sinter.cold_step_multiple", 0.0, Some((1.0, true)), None).unwrap_err()),
            m => m,
        },
        punch_mass: s.punch_mass_kg.map(|v| c.positive("sinter.punch_mass_kg", v)).transpose()?,
        gravity: c.non_negative("sinter.gravity_m_s2", s.gravity_m_s2.unwrap_or(9.81))?,
        settle_gravity: s.settle_gravity_m_s2.map(|g| c.non_negative("sinter.settle_gravity_m_s2", g)).transpose()?,
        alpha,
        t_ref: pr.reference_temperature.si,
        update_every,
        csv_every_s: opt_pos("sinter.csv_every_s", s.csv_every_s, 30.0)?,
        vtk_every_s: c.non_negative("sinter.vtk_every_s", s.vtk_every_s.unwrap_or(0.0))?,
        checkpoint_every_s: c.non_negative("sinter.checkpoint_every_s", s.checkpoint_every_s.unwrap_or(0.0))?,
        sweep,
    })
}

impl SinterSetup {
    /// The single runs of this setup: itself, or one per pressure of the sweep (cold pressing and
    /// the cycle at that pressure, output into `OUT/p-<MPa>MPa`).
    pub fn runs(&self) -> Vec<SinterSetup> {
        if self.sweep.is_empty() {
            return vec![self.clone()];
        }
        self.sweep
            .iter()
            .map(|&p| {
                let mut s = self.clone();
                s.sweep.clear();
                s.with_pressure(p);
                s.press.out_dir = self.press.out_dir.join(format!("p-{}MPa", p / 1e6));
                s
            })
            .collect()
    }

    /// Cold pressing to `p` and the cycle at constant `p`.
    pub fn with_pressure(&mut self, p: f64) {
        self.pressure = Schedule::constant(p);
        self.press.target_pressure = Some(p);
        match &mut self.press.control {
            PunchControl::Servo { pressure, .. } => *pressure = Schedule::constant(p),
            PunchControl::Force { force, .. } => *force = Schedule::constant(p * std::f64::consts::PI * self.press.die_radius.powi(2)),
            PunchControl::Velocity { .. } => {}
        }
    }

    /// The stage of heating-clock time t: 1 heating, 2 hold, 3 cooling.
    pub fn stage(&self, t: f64) -> u8 {
        if t < self.hold.0 {
            1
        } else if t <= self.hold.1 + 1e-9 {
            2
        } else {
            3
        }
    }
}

/// The CSV columns of `sinter.csv` (and of `press.csv` of the pressing stage).
pub const COLUMNS: [&str; 28] = [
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
    "strain_rate_z_boundary_1_s",
    "strain_rate_z_interval_1_s",
    "strain_rate_zz_affine_1_s",
    "strain_rate_rr_affine_1_s",
    "wall_stress_pa",
    "bottom_stress_pa",
    "kinetic_to_elastic_energy",
    "unbalanced_force_ratio",
    "mass_scale",
    "dt_s",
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
}

impl SinterRow {
    fn values(&self, mass_scale: f64, dt: f64) -> Vec<f64> {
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
        ]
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
fn inner_of(s: &SinterSetup, w: &World<SinteringLaw>) -> InnerCylinder {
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
    }
}

/// Builds the world of a setup with the sintering law (particles at rest, no punch).
pub fn build_world(s: &SinterSetup) -> World<SinteringLaw> {
    let mut p = crate::particles::Particles::new();
    for (x, r) in s.press.packing.centres.iter().zip(&s.press.packing.radii) {
        p.push(*x, *r, s.press.material.density, 0);
    }
    let mut die = Die::new(s.press.die_radius);
    die.material = 1;
    let mut w = World::new(p, die, s.law.clone(), s.press.params.clone());
    w.temperature = s.initial_temperature;
    w
}

/// Writes a VTK frame with the mean neck radius a/r of each particle's sintering contacts.
pub fn write_frame(series: &mut Series, w: &World<SinteringLaw>) -> Result<PathBuf, InputError> {
    let p = &w.particles;
    let n = p.len();
    let (mut sum, mut cnt) = (vec![0.0; n], vec![0u32; n]);
    for (k, st) in w.contacts.state.iter().enumerate() {
        if st.sintering != 0.0 && w.contacts.out[k].h > 0.0 {
            let [i, j] = w.contacts.pairs[k];
            let (i, j) = (i as usize, j as usize);
            let r = 2.0 * p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
            for q in [i, j] {
                sum[q] += st.neck / r;
                cnt[q] += 1;
            }
        }
    }
    let neck: Vec<f64> = sum.iter().zip(&cnt).map(|(s, &c)| if c > 0 { s / c as f64 } else { 0.0 }).collect();
    let xyz: Vec<f64> = p.pos.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    let (_, _, per) = w.coordination();
    let arrays = [
        Array::F64 { name: "radius", components: 1, values: p.radius.clone() },
        Array::F64 { name: "velocity", components: 3, values: p.vel.iter().flat_map(|v| [v.x, v.y, v.z]).collect() },
        Array::F64 { name: "force", components: 3, values: p.force.iter().flat_map(|v| [v.x, v.y, v.z]).collect() },
        Array::I32 { name: "coordination", components: 1, values: per.iter().map(|&c| c as i32).collect() },
        Array::F64 { name: "neck_radius_over_r", components: 1, values: neck },
        Array::I32 { name: "sintering_contacts", components: 1, values: cnt.iter().map(|&c| c as i32).collect() },
        Array::I32 { name: "id", components: 1, values: p.id.iter().map(|&c| c as i32).collect() },
    ];
    series.write(w.time, &xyz, &arrays)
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

/// The result of one sintering run.
#[derive(Debug, Clone, Serialize)]
pub struct SinterSummary {
    pub title: String,
    pub particles: usize,
    pub wall_s: f64,
    pub stage_wall_s: StageWall,
    pub threads: usize,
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
    pub relative_density_inner_hold_start: f64,
    pub relative_density_end_of_hold: f64,
    pub relative_density_inner_end_of_hold: f64,
    pub relative_density_final: f64,
    pub shrinkage_final: f64,
    pub neck_radius_over_r_final: f64,
    /// Largest decrease of ρ between consecutive rows during the hold (0: monotonic).
    pub hold_max_density_drop: f64,
    /// Quasi-static checks over the sintering stage (MODEL.md §2.5): maxima over the rows.
    pub max_kinetic_to_elastic_energy: f64,
    pub max_unbalanced_force_ratio: f64,
    pub max_pressure_error_hold: f64,
    pub lost_contact_states: u64,
    pub out_dir: PathBuf,
    pub csv: PathBuf,
    pub press_csv: PathBuf,
    pub plots: Vec<PathBuf>,
    pub pvd: PathBuf,
    pub checkpoint: PathBuf,
    /// ρ(t) on the heating clock (the `sinter.csv` rows).
    #[serde(skip)]
    pub curve: crate::calibrate::Curve,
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
        let bytes = crate::checkpoint::to_bytes(&self.world, &serde_json::Value::Null);
        let (world, _) = crate::checkpoint::from_bytes(&bytes, law).expect("own checkpoint");
        Pressed { world, green: self.green, stage_wall: self.stage_wall, press_csv: self.press_csv.clone() }
    }
}

/// Runs the whole process of one setup (not a sweep: see [`SinterSetup::runs`]).
pub fn run(s: &SinterSetup, progress: &mut dyn FnMut(&str)) -> Result<SinterSummary, InputError> {
    let p = press_stage(s, progress)?;
    sinter_stage(s, p, progress)
}

/// Settling and cold pressing (at the initial temperature: Hertz–Mindlin), `press.csv` in OUT.
pub fn press_stage(s: &SinterSetup, progress: &mut dyn FnMut(&str)) -> Result<Pressed, InputError> {
    let dir = s.press.out_dir.clone();
    std::fs::create_dir_all(&dir).map_err(|source| InputError::Write { path: dir.clone(), source })?;
    let mut press_table = Table::new(COLUMNS);
    let press_csv = dir.join("press.csv");
    let mut stage_wall = StageWall::default();
    let mut w = build_world(s);
    let n = w.particles.len();
    w.compute_forces();
    // --- cold pressing (Hertz–Mindlin: T < T_start) ---
    let ps = &s.press;
    let every = ps.csv_every.max(1);
    let run_steps = |w: &mut World<SinteringLaw>, steps: u64, table: &mut Table, h0: f64| -> Result<f64, InputError> {
        let t0 = Instant::now();
        let mut done = 0;
        while done < steps {
            let k = (steps - done).min(every - w.step % every);
            w.run(k);
            done += k;
            if let Some(e) = unstable(s, w, "time.dt_s") {
                return Err(e);
            }
            if w.step.is_multiple_of(every) || done == steps {
                table.push(measure_row(s, w, 0, w.time, h0, None).values(w.params.mass_scale, w.params.dt));
            }
        }
        Ok(t0.elapsed().as_secs_f64())
    };
    let g_press = w.params.gravity;
    if let Some(g) = s.settle_gravity {
        w.params.gravity = DVec3::new(0.0, 0.0, -g);
    }
    stage_wall.settle_s = run_steps(&mut w, ps.settle_steps, &mut press_table, 1.0)?;
    w.params.gravity = g_press;
    let settled_top = (0..n).map(|i| w.particles.pos[i].z + w.particles.radius[i]).fold(0.0, f64::max);
    let mut control = ps.control.clone();
    shift_schedule(&mut control, w.time);
    w.die.punch = Some(Punch::new(settled_top + ps.gap, control));
    w.invalidate();
    w.compute_forces();
    progress(&format!("settled: bed top {settled_top:.4e} m; pressing {} steps at dt {:.3e} s", ps.press_steps, w.params.dt));
    stage_wall.press_s = run_steps(&mut w, ps.press_steps, &mut press_table, 1.0)?;
    press_table.write_csv(&press_csv)?;
    let green = w.measure(Some(inner_of(s, &w)));
    progress(&format!(
        "pressed: height {:.4e} m, ρ {:.4} (inner {:.4}), σ_z {:.3e} Pa in {:.1} s",
        green.height_m, green.relative_density, green.relative_density_inner, green.axial_stress_pa, stage_wall.press_s
    ));
    Ok(Pressed { world: w, green, stage_wall, press_csv })
}

/// The thermal cycle from a pressed compact (with `s.law`: the compact's law is replaced).
pub fn sinter_stage(s: &SinterSetup, pressed: Pressed, progress: &mut dyn FnMut(&str)) -> Result<SinterSummary, InputError> {
    let Pressed { world: mut w, green, mut stage_wall, press_csv } = pressed;
    w.law = s.law.clone();
    let n = w.particles.len();
    let dir = s.press.out_dir.clone();
    std::fs::create_dir_all(&dir).map_err(|source| InputError::Write { path: dir.clone(), source })?;
    let mut series = Series::new(&dir, "particles");
    let mut table = Table::new(COLUMNS);
    let csv = dir.join("sinter.csv");
    let ckpt = dir.join("checkpoint.bin");
    write_frame(&mut series, &w)?;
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
    let nsteps = (s.duration / s.dt).ceil() as u64;
    let csv_steps = ((s.csv_every_s / s.dt).round() as u64).max(1);
    let vtk_steps = if s.vtk_every_s > 0.0 { ((s.vtk_every_s / s.dt).round() as u64).max(1) } else { u64::MAX };
    let ck_steps = if s.checkpoint_every_s > 0.0 { ((s.checkpoint_every_s / s.dt).round() as u64).max(1) } else { u64::MAX };
    let hold_step = (s.hold.0 / s.dt).round() as u64;
    let hold_end_step = (s.hold.1 / s.dt).round() as u64;
    let expansion = |t: f64| (1.0 + s.alpha * (t - s.t_ref)) / (1.0 + s.alpha * (s.initial_temperature - s.t_ref));
    let mut f_cur = 1.0;
    let mut f_built = 1.0;
    let skin = w.params.skin;
    let r_max = w.particles.r_max();
    let row0 = measure_row(s, &w, 1, 0.0, h_start, None);
    table.push(row0.values(factor, s.dt));
    let mut prev = (0.0, h_start);
    let mut at_hold: Option<Measurements> = if hold_step == 0 { Some(row0.measure) } else { None };
    let mut at_hold_end: Option<Measurements> = None;
    let (mut max_ke, mut max_ub, mut max_perr, mut max_drop) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut last_hold_rho: Option<f64> = None;
    let mut last_print = Instant::now();
    let mut done = 0u64;
    // the first time the schedule reaches T_start
    let t_cross = first_time_at(&s.temperature, s.law.params.t_start).unwrap_or(f64::INFINITY);
    let mut cold_mode = false;
    while done < nsteps {
        let t = done as f64 * s.dt;
        let next_out = |every: u64| if every == u64::MAX { u64::MAX } else { every - done % every };
        let mut k = (nsteps - done).min(s.update_every).min(next_out(csv_steps)).min(next_out(vtk_steps)).min(next_out(ck_steps));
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
            w.particles.scale_mass(q);
            w.params.mass_scale *= q;
            w.params.dt = if cold { m as f64 * s.dt } else { s.dt };
            if let Some(PunchControl::Force { mass, .. }) = w.die.punch.as_mut().map(|p| &mut p.control) {
                *mass *= q;
            }
            cold_mode = cold;
        }
        // temperature at the middle of the chunk, its rate, and the radii for it
        let tm = t + 0.5 * k as f64 * s.dt;
        let temp = s.temperature.eval(tm);
        let h = 1e-3 * s.dt.max(1e-9);
        w.temperature = temp;
        w.dtemperature_dt = (s.temperature.eval(tm + h) - s.temperature.eval(tm - h)) / (2.0 * h);
        let f_new = expansion(temp);
        if f_new != f_cur {
            let q = f_new / f_cur;
            for r in w.particles.radius.iter_mut() {
                *r *= q;
            }
            w.die.radius *= q;
            // the pressure stays P(t): the force follows the (expanded) die area
            if let Some(PunchControl::Force { force, .. }) = w.die.punch.as_mut().map(|p| &mut p.control) {
                for pt in &mut force.points {
                    pt.1 *= q * q;
                }
            }
            f_cur = f_new;
            if (f_cur - f_built).abs() * r_max > 0.05 * skin {
                w.invalidate();
                f_built = f_cur;
            }
        }
        let stage = s.stage(t + 0.5 * k as f64 * s.dt);
        let t0 = Instant::now();
        w.run(if cold { k / m } else { k });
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
        let at_h = done == hold_step || done == hold_end_step;
        if done.is_multiple_of(csv_steps) || done == nsteps || at_h {
            let row = measure_row(s, &w, s.stage(tn - 1e-9 * s.dt), tn, h_start, Some(prev));
            prev = (tn, w.column_height());
            let m = &row.measure;
            max_ke = max_ke.max(m.kinetic_energy_j / m.elastic_energy_j);
            max_ub = max_ub.max(m.unbalanced_force_ratio);
            if done >= hold_step && done <= hold_end_step {
                let target = s.pressure.eval(tn);
                if target > 0.0 {
                    max_perr = max_perr.max((m.axial_stress_pa / target - 1.0).abs());
                }
                if let Some(r) = last_hold_rho {
                    max_drop = max_drop.max(r - m.relative_density);
                }
                last_hold_rho = Some(m.relative_density);
            }
            if done == hold_step {
                at_hold = Some(*m);
                if s.vtk_every_s == 0.0 {
                    write_frame(&mut series, &w)?;
                }
            }
            if done == hold_end_step {
                at_hold_end = Some(*m);
            }
            table.push(row.values(factor, s.dt));
        }
        if done.is_multiple_of(vtk_steps) {
            write_frame(&mut series, &w)?;
        }
        if done.is_multiple_of(ck_steps) {
            crate::checkpoint::save(&ckpt, &w, &serde_json::json!({"sinter_done_steps": done, "heating_clock_origin_s": t_clock0}))?;
            table.write_csv(&csv)?;
        }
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
    let last = measure_row(s, &w, s.stage(s.duration), s.duration, h_start, None);
    if s.vtk_every_s == 0.0 || !done.is_multiple_of(vtk_steps) {
        write_frame(&mut series, &w)?;
    }
    table.write_csv(&csv)?;
    crate::checkpoint::save(&ckpt, &w, &serde_json::json!({"sinter_done_steps": done, "heating_clock_origin_s": t_clock0}))?;
    let plots = plot(&table, &dir, &s.press.title)?;
    let hold = at_hold.unwrap_or(last.measure);
    let hold_end = at_hold_end.unwrap_or(last.measure);
    let wall = stage_wall.settle_s + stage_wall.press_s + stage_wall.heating_s + stage_wall.hold_s + stage_wall.cooling_s;
    let pm = s.law.params.material.gb_diffusion;
    let summary = SinterSummary {
        title: s.press.title.clone(),
        particles: n,
        wall_s: wall,
        stage_wall_s: stage_wall,
        threads: rayon::current_num_threads(),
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
        relative_density_inner_hold_start: hold.relative_density_inner,
        relative_density_end_of_hold: hold_end.relative_density,
        relative_density_inner_end_of_hold: hold_end.relative_density_inner,
        relative_density_final: last.measure.relative_density,
        shrinkage_final: last.shrinkage,
        neck_radius_over_r_final: last.neck_radius_over_r,
        hold_max_density_drop: max_drop,
        max_kinetic_to_elastic_energy: max_ke,
        max_unbalanced_force_ratio: max_ub,
        max_pressure_error_hold: max_perr,
        lost_contact_states: w.lost_states,
        out_dir: dir.clone(),
        csv,
        press_csv,
        plots,
        pvd: dir.join("particles.pvd"),
        checkpoint: ckpt,
        curve: density_curve(&table),
    };
    write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// The first time a piecewise-linear schedule reaches `y` (None if never).
pub fn first_time_at(sc: &Schedule, y: f64) -> Option<f64> {
    let p = &sc.points;
    if p[0].1 >= y {
        return Some(p[0].0.min(0.0));
    }
    for k in 1..p.len() {
        let ((t0, y0), (t1, y1)) = (p[k - 1], p[k]);
        if y1 >= y {
            return Some(if y1 > y0 { t0 + (y - y0) / (y1 - y0) * (t1 - t0) } else { t1 });
        }
    }
    None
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

/// Density and punch stress vs time (min), PNG and SVG.
fn plot(t: &Table, dir: &Path, title: &str) -> Result<Vec<PathBuf>, InputError> {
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
pub fn density_curve(t: &Table) -> crate::calibrate::Curve {
    crate::calibrate::Curve {
        time_s: t.column("time_s").unwrap_or_default(),
        relative_density: t.column("relative_density").unwrap_or_default(),
    }
}

/// Calibration of D0b with the DEM in the loop: the specimen is cold-pressed once (`pressed`) and
/// the cycle repeated for every evaluated D0b, into `out/run-NN`. Returns the fit and every
/// simulated curve with its D0b, in evaluation order. The caller picks the thread pool.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_d0b(
    s: &SinterSetup,
    pressed: &Pressed,
    measured: &crate::calibrate::Curve,
    d0_start: f64,
    bracket: (f64, f64),
    tol_ln: f64,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<(crate::calibrate::Calibration, Vec<(f64, crate::calibrate::Curve)>), String> {
    let mut sims: Vec<(f64, crate::calibrate::Curve)> = Vec::new();
    let fit = crate::calibrate::calibrate_d0(std::slice::from_ref(measured), d0_start, bracket, tol_ln, |d0| {
        let mut run = s.clone();
        run.law.params.material.gb_diffusion.d0_m2_s = d0;
        run.press.out_dir = out.join(format!("run-{:02}", sims.len()));
        let sum = sinter_stage(&run, pressed.duplicate(run.law.clone()), &mut |_m: &str| {}).map_err(|e| e.to_string())?;
        progress(&format!("calibration: run {}, D0b = {d0:.4e} m²/s, final ρ {:.4}", sims.len() + 1, sum.relative_density_final));
        sims.push((d0, sum.curve.clone()));
        Ok(vec![sum.curve])
    })?;
    Ok((fit, sims))
}
