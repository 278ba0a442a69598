//! The cold-pressing process of `sinter dem press`: a loose packing (generated or read), settled
//! under gravity, then pressed by a punch (servo to a pressure schedule, constant velocity, or a
//! force), with a CSV time series, VTK frames, a checkpoint and a JSON summary.
//!
//! Every length is in metres, every stress in pascals (the key names say so).

mod run;

pub use run::{build_world, resume, resume_on, run, run_on, PressSummary, Progress};

use super::config::{Control, Damping, DieConfig, DistributionSection, TableBasis, FORMAT_VERSION};
use crate::distribution::{Basis, SizeDistribution};
use crate::engine::measure::InnerCylinder;
use crate::engine::walls::{PunchControl, Schedule};
use crate::engine::world::WorldParams;
use crate::laws::{rayleigh_time, DampingModel, ElasticMaterial, HertzMindlin};
use crate::packing::{self, Packing};
use glam::DVec3;
use sinterscale_core::checkpoint::ConfigHash;
use sinterscale_core::config::Checker;
use sinterscale_core::io::Table;
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};

/// A validated, ready-to-run press problem.
#[derive(Debug, Clone)]
pub struct PressSetup {
    /// The config file it came from (for messages).
    pub config: PathBuf,
    /// SHA-256 of that file's content, carried by the run's checkpoints.
    pub config_hash: ConfigHash,
    pub title: String,
    pub material: ElasticMaterial,
    pub packing: Packing,
    pub packing_source: String,
    pub die_radius: f64,
    pub law: HertzMindlin,
    pub params: WorldParams,
    pub rayleigh_time: f64,
    /// Hertz contact time of the two smallest spheres at `hertz_velocity_m_s` (true masses).
    pub hertz_time: f64,
    pub settle_steps: u64,
    pub press_steps: u64,
    pub control: PunchControl,
    pub gap: f64,
    pub out_dir: PathBuf,
    pub csv_every: u64,
    pub vtk_every: u64,
    pub checkpoint_every: u64,
    pub inner: InnerCylinder,
    pub threads: Option<usize>,
    pub target_pressure: Option<f64>,
}

/// Reads and checks a press config; a generated packing is made here.
pub fn load(path: &Path) -> Result<PressSetup, InputError> {
    setup(&DieConfig::load(path)?, path)
}

/// Checks a die config for `sinter dem press`: cold pressing only, so a `[sinter]` section (the
/// hot-pressing cycle) is refused rather than ignored.
pub fn setup(cfg: &DieConfig, path: &Path) -> Result<PressSetup, InputError> {
    if cfg.sinter.is_some() {
        return Err(Checker::new(path).invalid(
            "sinter",
            "this config has a hot-pressing cycle: run it with `sinter dem sinter` (`sinter dem press` does cold pressing only)",
        ));
    }
    setup_cold(cfg, path)
}

/// The cold-pressing part of any die config (the `[sinter]` section is not looked at).
pub fn setup_cold(cfg: &DieConfig, path: &Path) -> Result<PressSetup, InputError> {
    let c = Checker::new(path);
    let base = path.parent().unwrap_or(Path::new("."));
    if cfg.format_version != FORMAT_VERSION {
        return Err(c.invalid("format_version", format!("{} is not supported; expected {FORMAT_VERSION}", cfg.format_version)));
    }
    let card = cfg.material.load_card(path).map_err(|e| c.invalid("material.card", e.to_string()))?;
    let m = &cfg.material;
    let material = ElasticMaterial {
        youngs_modulus: c.positive("material.youngs_modulus_pa", m.youngs_modulus_pa.unwrap_or(card.properties.youngs_modulus.si))?,
        poisson_ratio: c.range(
            "material.poisson_ratio",
            m.poisson_ratio.unwrap_or(card.properties.poisson_ratio.si),
            Some((-1.0, false)),
            Some((0.5, false)),
        )?,
        density: c.positive("material.density_kg_m3", m.density_kg_m3.unwrap_or(card.properties.theoretical_density.si))?,
    };
    let die_radius = c.positive("die.radius_m", cfg.die.radius_m)?;
    // contact
    let ct = &cfg.contact;
    let mu = c.non_negative("contact.friction", ct.friction)?;
    let e = c.range("contact.restitution", ct.restitution, Some((0.0, false)), Some((1.0, true)))?;
    let mu_w = c.non_negative("die.wall_friction", cfg.die.wall_friction.unwrap_or(mu))?;
    let damping = match ct.damping {
        Damping::Exact => DampingModel::ExactRestitution,
        Damping::Liggghts => DampingModel::Liggghts,
    };
    // material 0: particles, material 1: walls (same elasticity, own friction)
    let mut law = HertzMindlin::new(&[material, material], &[vec![mu, mu_w], vec![mu_w, mu_w]], &[vec![e, e], vec![e, e]], damping);
    law.limit_force = ct.limit_force;
    // packing
    let p = &cfg.particles;
    // Below 1e-3 the insertion column is over 250 times the default one (0.25) and the settling
    // time grows as its square root; such values are typos (a percent, an exponent).
    let fill = c.range("particles.insertion_solid_fraction", p.insertion_solid_fraction, Some((1e-3, true)), Some((0.5, true)))?;
    let (packing, packing_source) = match (&p.file, &p.distribution, p.count) {
        (Some(f), None, None) => {
            let f = sinterscale_core::config::resolve(base, f, None);
            let pk = packing::read_xyzr(&f)?;
            crate::engine::particles::check_count(pk.len()).map_err(|m| c.invalid("particles.file", m))?;
            (pk, f.display().to_string())
        }
        (None, Some(d), Some(n)) => {
            if n == 0 {
                return Err(c.range("particles.count", 0.0, Some((1.0, true)), None).unwrap_err());
            }
            crate::engine::particles::check_count(n).map_err(|m| c.invalid("particles.count", m))?;
            let dist = distribution(d, &c, base)?;
            let rmean = dist.sample_n(2000, p.seed ^ 0x5eed).iter().sum::<f64>() / 2000.0;
            let mean_v =
                dist.sample_n(2000, p.seed ^ 0x5eed).iter().map(|r| r.powi(3)).sum::<f64>() / 2000.0 * 4.0 / 3.0 * std::f64::consts::PI;
            let h = match p.insertion_height_m {
                Some(h) => c.positive("particles.insertion_height_m", h)?,
                None => n as f64 * mean_v / (fill * std::f64::consts::PI * (die_radius - rmean).powi(2)),
            };
            if !h.is_finite() {
                return Err(
                    c.invalid("particles", format!("the insertion height {h:e} m is not finite (check die.radius_m and the sizes)"))
                );
            }
            let pk = packing::random_loose(n, &dist, die_radius, h, p.seed).map_err(|m| c.invalid("particles", m))?;
            (pk, format!("random loose insertion of {n} spheres, seed {}, height {h:e} m", p.seed))
        }
        _ => {
            return Err(c.invalid("particles", "give either `file` (an `x y z r` packing) or `count` and `distribution` (generate one)"));
        }
    };
    let r_min = packing.radii.iter().copied().fold(f64::INFINITY, f64::min);
    let r_mean = packing.radii.iter().sum::<f64>() / packing.len() as f64;
    let rmax = packing.radii.iter().copied().fold(0.0, f64::max);
    if rmax >= die_radius {
        return Err(c.invalid("particles", format!("a sphere of radius {rmax:e} m does not fit in the die of radius {die_radius:e} m")));
    }
    for (k, (x, r)) in packing.centres.iter().zip(&packing.radii).enumerate() {
        if (x.x * x.x + x.y * x.y).sqrt() + r > die_radius * (1.0 + 1e-9) || x.z - r < -1e-12 {
            return Err(c.invalid(
                "particles",
                format!("particle {} (x = {:e}, {:e}, {:e} m, r = {r:e} m) lies outside the die", k + 1, x.x, x.y, x.z),
            ));
        }
    }
    // time
    let t = &cfg.time;
    let rt = rayleigh_time(r_min, &material);
    let mass_scale = c.positive("time.mass_scale", t.mass_scale)?;
    let rf = c.range("time.rayleigh_fraction", t.rayleigh_fraction, Some((0.0, false)), Some((1.0, true)))?;
    let vh = c.positive("time.hertz_velocity_m_s", t.hertz_velocity_m_s)?;
    let hs = c.range("time.hertz_steps", t.hertz_steps, Some((1.0, true)), None)?;
    let m_min = material.density * 4.0 / 3.0 * std::f64::consts::PI * r_min.powi(3);
    let e_star = material.youngs_modulus / (2.0 * (1.0 - material.poisson_ratio.powi(2)));
    let th = crate::laws::hertz_contact_time(0.5 * r_min, 0.5 * m_min, e_star, vh);
    let dt = match t.dt_s {
        Some(dt) => c.positive("time.dt_s", dt)?,
        None => (rf * rt).min(th / hs) * mass_scale.sqrt(),
    };
    let g = c.non_negative("time.gravity_m_s2", t.gravity_m_s2)?;
    let skin = c.positive("time.skin_m", t.skin_m.unwrap_or(0.4 * r_mean))?;
    if let Some(th) = t.threads {
        c.range("time.threads", th as f64, Some((1.0, true)), Some((1024.0, true)))?;
    }
    // press
    let pr = &cfg.press;
    let schedule = || -> Result<Schedule, InputError> {
        match (&pr.pressure_pa, &pr.schedule) {
            (Some(pa), None) => Ok(Schedule::constant(c.positive("press.pressure_pa", *pa)?)),
            (None, Some(s)) => Schedule::new(s.iter().map(|p| (p[0], p[1])).collect()).map_err(|m| c.invalid("press.schedule", m)),
            _ => Err(c.invalid("press", "give either `pressure_pa` or `schedule` = [[time_s, pressure_pa], ...]")),
        }
    };
    let area = std::f64::consts::PI * die_radius * die_radius;
    let (control, target) = match pr.control {
        Control::Servo => {
            let s = schedule()?;
            let last = s.points.last().map(|p| p.1);
            (
                PunchControl::Servo {
                    pressure: s,
                    kp: c.positive("press.kp", pr.kp)?,
                    v_max: c.positive("press.v_max_m_s", pr.v_max_m_s)?,
                },
                last,
            )
        }
        Control::Force => {
            let s = schedule()?;
            let last = s.points.last().map(|p| p.1);
            let force = Schedule { points: s.points.iter().map(|&(t, p)| (t, p * area)).collect() };
            let mass = c.positive(
                "press.punch_mass_kg",
                pr.punch_mass_kg.ok_or_else(|| c.invalid("press.punch_mass_kg", "required for control = \"force\""))?,
            )?;
            (PunchControl::Force { force, mass }, last)
        }
        Control::Velocity => {
            let v = pr.velocity_m_s.ok_or_else(|| c.invalid("press.velocity_m_s", "required for control = \"velocity\""))?;
            (PunchControl::Velocity { v: c.range("press.velocity_m_s", v, None, None)? }, None)
        }
    };
    let gap = c.non_negative("press.gap_m", pr.gap_m)?;
    let o = &cfg.output;
    let inner_f = c.range("output.inner_radius_fraction", o.inner_radius_fraction, Some((0.0, false)), Some((1.0, true)))?;
    let margin = c.non_negative("output.inner_margin_diameters", o.inner_margin_diameters)?;
    Ok(PressSetup {
        config: path.to_path_buf(),
        config_hash: ConfigHash::of_file(path),
        title: cfg.title.clone(),
        material,
        packing,
        packing_source,
        die_radius,
        law,
        params: WorldParams { dt, gravity: DVec3::new(0.0, 0.0, -g), skin, mass_scale },
        rayleigh_time: rt,
        hertz_time: th,
        settle_steps: cfg.settle.steps,
        press_steps: pr.steps,
        control,
        gap,
        out_dir: o.dir.clone(),
        csv_every: o.csv_every,
        vtk_every: o.vtk_every,
        checkpoint_every: o.checkpoint_every,
        inner: InnerCylinder { radius: inner_f * die_radius, margin: margin * 2.0 * r_mean },
        threads: t.threads,
        target_pressure: target,
    })
}

pub(crate) fn distribution(d: &DistributionSection, c: &Checker, base: &Path) -> Result<SizeDistribution, InputError> {
    let key = "particles.distribution";
    let dist = match d {
        DistributionSection::Mono { radius_m } => SizeDistribution::Mono { radius: *radius_m },
        DistributionSection::Uniform { min_m, max_m } => SizeDistribution::Uniform { min: *min_m, max: *max_m },
        DistributionSection::Normal { mean_m, std_m, min_m, max_m } => SizeDistribution::Normal {
            mean: *mean_m,
            std: *std_m,
            min: min_m.unwrap_or((mean_m - 3.0 * std_m).max(0.1 * mean_m)),
            max: max_m.unwrap_or(mean_m + 3.0 * std_m),
        },
        DistributionSection::LogNormal { median_m, sigma_ln, min_m, max_m } => SizeDistribution::LogNormal {
            median: *median_m,
            sigma_ln: *sigma_ln,
            min: min_m.unwrap_or(median_m * (-3.0 * sigma_ln).exp()),
            max: max_m.unwrap_or(median_m * (3.0 * sigma_ln).exp()),
        },
        DistributionSection::Table { file, basis } => {
            let f = sinterscale_core::config::resolve(base, file, None);
            let text = std::fs::read_to_string(&f).map_err(|source| InputError::Read { path: f.clone(), source })?;
            let has_d =
                text.lines().find(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty()).is_some_and(|l| l.contains("diameter_m"));
            let (col, scale) = if has_d { ("diameter_m", 0.5) } else { ("radius_m", 1.0) };
            let t = Table::parse_csv(&text, &f, &[col, "cumulative_fraction"], &[])?;
            let r: Vec<f64> = t.column(col).unwrap().iter().map(|x| x * scale).collect();
            let q = t.column("cumulative_fraction").unwrap();
            SizeDistribution::Table {
                radius: r,
                cumulative: q,
                basis: match basis {
                    TableBasis::Number => Basis::Number,
                    TableBasis::Volume => Basis::Volume,
                },
            }
        }
    };
    dist.validate().map_err(|m| c.invalid(key, m))?;
    Ok(dist)
}

/// The tolerance on the punch stress at the end of cold pressing against its target.
pub const PRESSURE_TOLERANCE: f64 = 0.1;

/// A warning when cold pressing ends more than [`PRESSURE_TOLERANCE`] away from its target
/// (issue 13: 5 MPa ended at 0.81 MPa and nothing was said).
pub fn pressure_shortfall(target_pa: Option<f64>, achieved_pa: f64) -> Option<String> {
    let p = target_pa?;
    if p > 0.0 && (achieved_pa / p - 1.0).abs() <= PRESSURE_TOLERANCE {
        return None;
    }
    Some(format!(
        "cold pressing ended at {:.3} MPa, {:.0} % away from its target {:.3} MPa: give press.steps more steps (or a larger press.kp / press.v_max_m_s)",
        achieved_pa / 1e6,
        100.0 * (achieved_pa / p - 1.0).abs(),
        p / 1e6
    ))
}

#[cfg(test)]
mod tests {
    /// Issue 13's case (5 MPa ending at 0.81 MPa) warns, with both pressures; within 10 % it
    /// does not; no target (a velocity or force punch) says nothing.
    #[test]
    fn a_missed_target_pressure_is_said() {
        let w = super::pressure_shortfall(Some(5e6), 0.81e6).unwrap();
        assert!(w.contains("0.810 MPa") && w.contains("5.000 MPa") && w.contains("press.steps"), "{w}");
        assert!(super::pressure_shortfall(Some(30e6), 28e6).is_none());
        assert!(super::pressure_shortfall(Some(30e6), 34e6).is_some());
        assert!(super::pressure_shortfall(None, 0.0).is_none());
    }
}
