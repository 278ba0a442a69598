//! The hot-pressing process of `sinter dem sinter` (docs/model.md §2.3–2.6; the paper's §5): a loose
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
//! Thermal expansion: the factor f = (1 + α (T − T_ref))/(1 + α (T_0 − T_ref)) is applied between
//! run chunks of `update_every_steps` as an affine expansion of the whole assembly about the die
//! axis and the bottom plate ([`crate::World::expand`]): centres, radii, the die radius, the punch
//! height and the lengths the contact states hold (u_s, the neck) scale alike, so expansion alone
//! changes neither the relative density nor the neck radii (tests/thermal_expansion.rs; with the
//! radii scaled about fixed centres, as before, the growth went into the overlaps and a compact
//! that did not sinter densified by ~1 %). The applied strain ln f is the `thermal_strain` column,
//! which the moduli extraction subtracts. The pair list is rebuilt when the radii have grown by
//! 5 % of the skin since the last build.
//!
//! Time step: the sintering stage runs at `dt_s` (default 0.1 s) with masses scaled so that
//! dt = `stability_fraction` × sqrt(m_min/k_max), k_max twice the largest normal contact stiffness
//! 2E* sqrt(R* u) of the pressed compact (the Maxwell update itself is unconditionally stable).
//! The factor and the quasi-static checks (kinetic/elastic energy, unbalanced force ratio,
//! punch pressure error in the hold) are reported.

mod rows;
mod run;

pub use rows::{density_curve, mean_contact_radius, mean_neck, measure_row, SinterRow, SinterSummary, StageWall, COLUMNS};
pub use run::{
    build_world, max_normal_stiffness, press_stage, press_stage_on, resume, resume_on, run, run_on, sinter_stage, sinter_stage_on, Pressed,
};

use super::config::DieConfig;
use super::press::{self, PressSetup};
use crate::engine::walls::{PunchControl, Schedule};
use crate::laws::sintering::{SinterMaterial, SinterParams, SinteringLaw};
use sinterscale_core::arrhenius::Arrhenius;
use sinterscale_core::config::Checker;
use sinterscale_core::InputError;
use std::path::Path;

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
    /// The adaptive step (None: off): its setpoints for the kinetic-to-elastic and the
    /// unbalanced-force ratio, and the temperature from which it acts.
    pub adaptive: Option<AdaptiveSetpoints>,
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

/// The setpoints of the cycle's adaptive step ([`crate::process::quasi_static::AdaptiveStep`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSetpoints {
    pub kinetic_to_elastic_max: f64,
    pub unbalanced_force_max: f64,
    /// The step adapts once the cycle has reached this temperature (and T_start), K.
    pub from_k: f64,
}

/// The default setpoints: half of docs/model.md §2.5's limits (0.05, 0.01), as the periodic
/// cell's (the step follows window medians, so single rows may pass a setpoint).
pub const DEFAULT_KINETIC_TO_ELASTIC: f64 = 0.025;
pub const DEFAULT_UNBALANCED: f64 = 0.005;

/// The fewest steps a thermal cycle may take (a cycle of fewer steps cannot follow the heating
/// and the hold; the default 0.1 s gives 60,000 for the paper's cycle).
pub const MIN_CYCLE_STEPS: f64 = 1000.0;

/// The watchdog's limit on the kinetic over the elastic energy of the compact at a row of the
/// cycle: above it the run is dynamic, not quasi-static (docs/model.md §2.5; sound runs stay below
/// 0.05, the paper's specimen at dt_s = 3 s reached 29).
pub const MAX_KINETIC_TO_ELASTIC: f64 = 1.0;

pub fn load(path: &Path) -> Result<SinterSetup, InputError> {
    setup(DieConfig::load(path)?, path)
}

fn schedule_of(c: &Checker, key: &str, pts: &[[f64; 2]]) -> Result<Schedule, InputError> {
    Schedule::new(pts.iter().map(|p| (p[0], p[1])).collect()).map_err(|m| c.invalid(key, m))
}

/// Checks a die config for hot pressing: the cold-pressing part as [`press::setup`], then the
/// `[sinter]` section (absent: every default).
/// VTK frames over the thermal cycle when `vtk_every_s` is not given (one every 1/50 of it).
pub const DEFAULT_FRAMES: f64 = 50.0;

pub fn setup(cfg: DieConfig, path: &Path) -> Result<SinterSetup, InputError> {
    let c = Checker::new(path);
    let s = cfg.sinter.clone().unwrap_or_default();
    let card = cfg.material.load_card(path).map_err(|e| c.invalid("material.card", e.to_string()))?;
    let press = press::setup_cold(&cfg, path)?;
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
    let (hold0, hold1) = temperature.plateau_of_max();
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
    let dt = opt_pos("sinter.dt_s", s.dt_s, 0.1)?;
    // Issue 13: dt_s = 1e6 ran the whole cycle in one step and "finished" undensified.
    if duration / dt < MIN_CYCLE_STEPS {
        return Err(c.invalid(
            "sinter.dt_s",
            format!(
                "{dt} s makes {:.0} steps of the {duration} s cycle: expected at least {MIN_CYCLE_STEPS} (dt_s <= {:e} s; 0.1 s is the default)",
                (duration / dt).floor(),
                duration / MIN_CYCLE_STEPS
            ),
        ));
    }
    let update_every = s.update_every_steps.unwrap_or(10);
    if update_every == 0 {
        return Err(c.range("sinter.update_every_steps", 0.0, Some((1.0, true)), None).unwrap_err());
    }
    let adaptive = if s.adaptive_step.unwrap_or(true) {
        Some(AdaptiveSetpoints {
            kinetic_to_elastic_max: c.range(
                "sinter.kinetic_to_elastic_max",
                s.kinetic_to_elastic_max.unwrap_or(DEFAULT_KINETIC_TO_ELASTIC),
                Some((0.0, false)),
                Some((1.0, true)),
            )?,
            unbalanced_force_max: c.range(
                "sinter.unbalanced_force_max",
                s.unbalanced_force_max.unwrap_or(DEFAULT_UNBALANCED),
                Some((0.0, false)),
                Some((1.0, true)),
            )?,
            from_k: c.temperature("sinter.quasi_static_from_k", s.quasi_static_from_k.unwrap_or(params.t_start))?,
        })
    } else {
        for (key, given) in [
            ("sinter.kinetic_to_elastic_max", s.kinetic_to_elastic_max.is_some()),
            ("sinter.unbalanced_force_max", s.unbalanced_force_max.is_some()),
            ("sinter.quasi_static_from_k", s.quasi_static_from_k.is_some()),
        ] {
            if given {
                return Err(c.invalid(key, "has no effect with sinter.adaptive_step = false"));
            }
        }
        None
    };
    Ok(SinterSetup {
        law: SinteringLaw::new(press.law.clone(), params),
        press,
        initial_temperature: t0,
        temperature,
        pressure,
        hold: (hold0, hold1),
        duration,
        dt,
        stability_fraction: c.range(
            "sinter.stability_fraction",
            s.stability_fraction.unwrap_or(0.2),
            Some((0.0, false)),
            Some((1.0, true)),
        )?,
        mass_scale: s.mass_scale.map(|m| c.range("sinter.mass_scale", m, Some((1.0, true)), None)).transpose()?,
        adaptive,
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
        // unset: DEFAULT_FRAMES frames over the cycle (ParaView's time slider has something to
        // show; issue 20), plus the start of heating and the end
        vtk_every_s: c.non_negative("sinter.vtk_every_s", s.vtk_every_s.unwrap_or(duration / DEFAULT_FRAMES))?,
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

    /// The stage written in the row at heating-clock time t (a row closes the interval before
    /// it, so a row at the start of the hold still belongs to heating): 1 heating, 2 hold,
    /// 3 cooling.
    pub fn row_stage(&self, t: f64) -> u8 {
        self.stage(t - 1e-9 * self.dt)
    }

    /// The temperature of the hold, K.
    pub fn hold_temperature(&self) -> f64 {
        self.temperature.eval(self.hold.0)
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
