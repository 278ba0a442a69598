//! The representative volume element (RVE) process (issue 16): a dense random packing of the
//! powder in a periodic box ([`crate::engine::cell`]), loaded along a stress path through the
//! thermal cycle of a die config, so that the averaged stress and strain rate are the material's
//! and not a walled specimen's.
//!
//! 1. **Packing** ([`pack`]): the powder's size distribution inserted at random in a periodic
//!    cube at solid fraction 0.3 (seeded), compressed isotropically at a strain rate with the
//!    packing friction μ_pack until the relative density reaches the chosen starting density ρ0
//!    or the packing jams (its mean stress passes `jam_pressure_pa`), then relaxed under the
//!    isotropic stress `jam_pressure_pa` until its density stops moving (a relaxation at
//!    constant volume kept the overshoot of the compression, up to 10 MPa, or fell apart below
//!    the jamming density, coordination 1). The jammed density rises as μ_pack falls (measured,
//!    400 spheres, 10 % sd, seeds 3–5, at 0.5 MPa: 0.605 ± 0.001 with z 4.1–4.3 at μ_pack 0.3,
//!    0.616–0.619 with z 5.0–5.1 at 0.1), so the packing's density is reported, not assumed.
//! 2. **Cold loading** ([`cycle`]): the contact friction of the config, the path's stress applied
//!    at the initial temperature (Hertz–Mindlin), as the die's cold pressing.
//! 3. **The cycle**: the thermal schedule of the die config on the heating clock, each axis of
//!    the box controlled by the path ([`StressPath`]): free sintering (σ = 0), hydrostatic
//!    (σ = −P I), die (ε̇_x = ε̇_y = 0 apart from the thermal expansion, σ_z = −P) or uniaxial
//!    (σ_x = σ_y = 0, σ_z = −P). Thermal expansion scales the box with the particles
//!    ([`crate::World::expand`]); its strain ln q is recorded (`thermal_strain`), for the
//!    extraction to subtract. Contact law, T_start, the cold step multiple and the thermal
//!    expansion are those of the die process.
//!
//! Mass scaling adapts ([`crate::process::quasi_static`]): the step starts at `dt_max_s` with
//! masses (dt/f)² k_max/m_min; from `control_from_k` on (default T_start: the whole sintering
//! stage) it is halved (masses /4) whenever the median over a window of checks of the
//! kinetic-to-elastic energy ratio or of the unbalanced-force ratio passes 0.8 of its setpoint
//! (0.025, 0.005 by default: half of issue 15's limits 0.05 and 0.01, so that single rows stay
//! under the limits too), and doubled back when both stay below 0.4 of it; every row records
//! the step and the factor.

mod run;

pub use run::{cycle, cycle_on, pack, Packed, RveRow, RveSummary, COLUMNS, UNIAXIAL_RELEASE_NECK, UNIAXIAL_RELEASE_S};

use super::hot_press::SinterSetup;
use crate::distribution::SizeDistribution;
use serde::{Deserialize, Serialize};
use sinterscale_core::config::Checker;
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};

/// A stress path of the box (axes x, y lateral, z axial).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum StressPath {
    /// σ = 0 on every axis.
    Free,
    /// σ = −P on every axis.
    Hydrostatic,
    /// ε̇_x = ε̇_y = 0 (besides the thermal expansion), σ_z = −P.
    Die,
    /// σ_x = σ_y = 0, σ_z = −P.
    Uniaxial,
}

impl StressPath {
    pub fn name(&self) -> &'static str {
        match self {
            StressPath::Free => "free",
            StressPath::Hydrostatic => "hydrostatic",
            StressPath::Die => "die",
            StressPath::Uniaxial => "uniaxial",
        }
    }
    /// Whether the path has a pressure (all but free sintering).
    pub fn pressed(&self) -> bool {
        !matches!(self, StressPath::Free)
    }
}

/// `[rve]` of a moduli study: the periodic cell, its packing and the paths (unknown keys are
/// errors). Lengths in m, stresses in Pa.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RveSection {
    /// Particles in the cell (default 1000).
    #[serde(default = "default_particles")]
    pub particles: usize,
    /// Packing seeds (default [1]): one packing per seed, every path run on each.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Starting relative density ρ0 of the packing, in [0.5, 0.66] (default 0.60).
    #[serde(default = "default_density")]
    pub initial_density: f64,
    /// Friction while the packing is compressed (default 0.1: jams near 0.617; 0.3 near 0.605).
    #[serde(default = "default_packing_friction")]
    pub packing_friction: f64,
    /// Mean stress magnitude at which the compression stops as jammed (default 0.5 MPa).
    #[serde(default = "default_jam")]
    pub jam_pressure_pa: f64,
    /// Stress paths (default all four).
    #[serde(default = "default_paths")]
    pub paths: Vec<StressPath>,
    /// Pressures P of the pressed paths (default [5e6, 15e6, 30e6]).
    #[serde(default = "default_pressures")]
    pub pressures_pa: Vec<f64>,
    /// Largest step of the cycle (default 0.4 s); the adaptive mass scaling works down from it.
    #[serde(default = "default_dt_max")]
    pub dt_max_s: f64,
    /// The adaptive step's setpoints for the kinetic-to-elastic energy ratio and the
    /// unbalanced-force ratio (default 0.025 and 0.005). The step follows window medians, so a
    /// row can pass them; half of issue 15's acceptance limits (0.05, 0.01) keeps every row of
    /// the moduli windows under those (measured, 1000 spheres, die path at 30 MPa, the paper's
    /// cycle, rows from 1523 K to the end of the hold: largest 0.024 and 0.0055; with the
    /// setpoints at the limits themselves 0.060 and 0.013).
    #[serde(default = "default_ke")]
    pub kinetic_to_elastic_max: f64,
    #[serde(default = "default_unbalanced")]
    pub unbalanced_force_max: f64,
    /// The adaptive step acts from this temperature on (default: T_start, the whole sintering
    /// stage); below it the step stays at `dt_max_s` (the halving check covers it).
    pub control_from_k: Option<f64>,
    /// Multiplies every mass-scale factor by q and the step by √q (default 1; 0.5 for the
    /// halving check): the integration's stability is unchanged, only the inertia differs.
    #[serde(default = "one")]
    pub mass_scale_multiplier: f64,
    /// CSV interval on the heating clock (default 30 s).
    #[serde(default = "default_csv")]
    pub csv_every_s: f64,
    /// The uniaxial path is pressed hydrostatically until the mean neck a/r reaches this, then
    /// its lateral stress is released (default 0.3; see `run::controls`).
    #[serde(default = "default_release_neck")]
    pub uniaxial_release_neck: f64,
}

fn default_particles() -> usize {
    1000
}
fn default_seeds() -> Vec<u64> {
    vec![1]
}
fn default_density() -> f64 {
    0.60
}
fn default_packing_friction() -> f64 {
    0.1
}
fn default_jam() -> f64 {
    0.5e6
}
fn default_release_neck() -> f64 {
    run::UNIAXIAL_RELEASE_NECK
}
fn default_paths() -> Vec<StressPath> {
    vec![StressPath::Free, StressPath::Hydrostatic, StressPath::Die, StressPath::Uniaxial]
}
fn default_pressures() -> Vec<f64> {
    vec![5e6, 15e6, 30e6]
}
fn default_dt_max() -> f64 {
    0.4
}
fn default_ke() -> f64 {
    0.025
}
fn default_unbalanced() -> f64 {
    0.005
}
fn one() -> f64 {
    1.0
}
fn default_csv() -> f64 {
    30.0
}

impl Default for RveSection {
    fn default() -> Self {
        toml::from_str("").expect("defaults")
    }
}

/// A validated RVE study: the die config's material, contact law and cycle ([`SinterSetup`]),
/// the powder's sizes, and the cell's settings.
#[derive(Debug, Clone)]
pub struct RveSetup {
    pub source: SinterSetup,
    /// The powder's radii distribution (from the die config's particles).
    pub sizes: SizeDistribution,
    pub rve: RveSection,
    /// Output directory of the study (one subdirectory per run).
    pub out_dir: PathBuf,
}

/// One run of the study: a path at a pressure on one packing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RveRunSpec {
    pub path: StressPath,
    /// P, Pa (0 for free sintering).
    pub pressure_pa: f64,
    pub seed: u64,
}

impl RveRunSpec {
    /// The run's directory name, e.g. `die-15MPa-s1`.
    pub fn name(&self) -> String {
        if self.path.pressed() {
            format!("{}-{}MPa-s{}", self.path.name(), self.pressure_pa / 1e6, self.seed)
        } else {
            format!("free-s{}", self.seed)
        }
    }
}

impl RveSetup {
    /// The setup of `[rve]` (from the study file `file`) on the die config `die_config`: its
    /// material, contact, particle sizes (a `distribution`, or the radii of a packing file, drawn
    /// from at random) and `[sinter]` cycle.
    pub fn load(die_config: &Path, rve: RveSection, file: &Path, out_dir: PathBuf) -> Result<Self, InputError> {
        let cfg = crate::process::config::DieConfig::load(die_config)?;
        let source = crate::process::hot_press::setup(cfg.clone(), die_config)?;
        let c = Checker::new(die_config);
        let base = die_config.parent().unwrap_or(Path::new("."));
        let sizes = match &cfg.particles.distribution {
            Some(d) => crate::process::press::distribution(d, &c, base)?,
            None => {
                // a packing file: its radii as a table of the cumulative number fraction
                let mut r = source.press.packing.radii.clone();
                r.sort_by(f64::total_cmp);
                r.dedup();
                if r.len() < 2 {
                    SizeDistribution::Mono { radius: r[0] }
                } else {
                    let cumulative = (0..r.len()).map(|k| k as f64 / (r.len() - 1) as f64).collect();
                    SizeDistribution::Table { radius: r, cumulative, basis: crate::distribution::Basis::Number }
                }
            }
        };
        Self::new(source, sizes, rve, file, out_dir)
    }

    /// Checks `[rve]` (keys named `rve.*` in `file`) against the die config's setup `source` and
    /// its particle sizes.
    pub fn new(source: SinterSetup, sizes: SizeDistribution, rve: RveSection, file: &Path, out_dir: PathBuf) -> Result<Self, InputError> {
        let c = Checker::new(file);
        if rve.particles < 100 {
            return Err(c.range("rve.particles", rve.particles as f64, Some((100.0, true)), None).unwrap_err());
        }
        crate::engine::particles::check_count(rve.particles).map_err(|m| c.invalid("rve.particles", m))?;
        if rve.seeds.is_empty() {
            return Err(c.invalid("rve.seeds", "give at least one packing seed"));
        }
        c.range("rve.initial_density", rve.initial_density, Some((0.5, true)), Some((0.66, true)))?;
        c.non_negative("rve.packing_friction", rve.packing_friction)?;
        c.positive("rve.jam_pressure_pa", rve.jam_pressure_pa)?;
        c.range("rve.uniaxial_release_neck", rve.uniaxial_release_neck, Some((0.0, false)), Some((1.0, false)))?;
        if rve.paths.is_empty() {
            return Err(c.invalid("rve.paths", "give at least one of \"free\", \"hydrostatic\", \"die\", \"uniaxial\""));
        }
        if rve.paths.iter().any(|p| p.pressed()) && rve.pressures_pa.is_empty() {
            return Err(c.invalid("rve.pressures_pa", "the pressed paths need at least one pressure"));
        }
        for (k, p) in rve.pressures_pa.iter().enumerate() {
            c.positive(&format!("rve.pressures_pa[{k}]"), *p)?;
        }
        c.positive("rve.dt_max_s", rve.dt_max_s)?;
        if let Some(t) = rve.control_from_k {
            c.temperature("rve.control_from_k", t)?;
        }
        c.range("rve.kinetic_to_elastic_max", rve.kinetic_to_elastic_max, Some((0.0, false)), Some((1.0, true)))?;
        c.range("rve.unbalanced_force_max", rve.unbalanced_force_max, Some((0.0, false)), Some((1.0, true)))?;
        c.range("rve.mass_scale_multiplier", rve.mass_scale_multiplier, Some((0.0, false)), Some((1e6, true)))?;
        c.positive("rve.csv_every_s", rve.csv_every_s)?;
        Ok(RveSetup { source, sizes, rve, out_dir })
    }

    /// Every run of the study, seed by seed: free sintering once, then each pressed path at each
    /// pressure.
    pub fn runs(&self) -> Vec<RveRunSpec> {
        let mut v = Vec::new();
        for &seed in &self.rve.seeds {
            for &path in &self.rve.paths {
                if path.pressed() {
                    for &p in &self.rve.pressures_pa {
                        v.push(RveRunSpec { path, pressure_pa: p, seed });
                    }
                } else {
                    v.push(RveRunSpec { path, pressure_pa: 0.0, seed });
                }
            }
        }
        v
    }
}
