//! The die process's TOML config, one schema for cold pressing (`sinter dem press`) and hot
//! pressing (`sinter dem sinter`): the specimen (material, die, particles), the contact, the time
//! step, settling, cold pressing and the outputs, and an optional `[sinter]` section with the
//! thermal cycle. Unknown keys are errors naming the file, line and key; the checks of values
//! are in [`super::press::setup`] and [`super::hot_press::setup`].
//!
//! Every length is in metres, every stress in pascals (the key names say so).

use serde::{Deserialize, Serialize};
use sinterscale_core::config::load_toml;
use sinterscale_core::material::MaterialCard;
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};

pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DieConfig {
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
    /// The hot-pressing cycle after cold pressing (`sinter dem sinter`); absent for `sinter dem
    /// press`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sinter: Option<SinterSection>,
}

impl MaterialSection {
    /// The card: a built-in name, else a file relative to the config's directory (where a config
    /// written into a run directory keeps its card beside it), else as given (relative to the
    /// working directory, as before).
    pub fn load_card(&self, config: &Path) -> Result<MaterialCard, InputError> {
        if let Some(c) = MaterialCard::builtin(&self.card) {
            return Ok(c);
        }
        let p = Path::new(&self.card);
        if p.is_relative() {
            if let Some(beside) = config.parent().map(|d| d.join(p)).filter(|q| q.exists()) {
                return MaterialCard::from_file(&beside);
            }
        }
        MaterialCard::load(&self.card)
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// A built-in card name or a card file (relative to this config's directory, or to the
    /// working directory).
    #[serde(default = "default_card")]
    pub card: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub youngs_modulus_pa: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub poisson_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f64>,
}
fn default_card() -> String {
    "NiAl".into()
}
impl Default for MaterialSection {
    fn default() -> Self {
        MaterialSection { card: default_card(), youngs_modulus_pa: None, poisson_ratio: None, density_kg_m3: None }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DieSection {
    pub radius_m: f64,
    /// Wall friction (default: the particle friction).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_friction: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesSection {
    /// An `x y z r` file (relative paths from the config's directory); or generate:
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub count: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distribution: Option<DistributionSection>,
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Height of the insertion region; default from `insertion_solid_fraction`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub insertion_height_m: Option<f64>,
    #[serde(default = "default_fill")]
    pub insertion_solid_fraction: f64,
}
fn default_seed() -> u64 {
    1
}
fn default_fill() -> f64 {
    0.25
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum DistributionSection {
    Mono {
        radius_m: f64,
    },
    Uniform {
        min_m: f64,
        max_m: f64,
    },
    Normal {
        mean_m: f64,
        std_m: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        min_m: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        max_m: Option<f64>,
    },
    LogNormal {
        median_m: f64,
        sigma_ln: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        min_m: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        max_m: Option<f64>,
    },
    /// A CSV table with columns `radius_m` (or `diameter_m`) and `cumulative_fraction`.
    Table {
        file: PathBuf,
        basis: TableBasis,
    },
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TableBasis {
    Number,
    Volume,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    #[serde(default = "default_mu")]
    pub friction: f64,
    #[serde(default = "default_e")]
    pub restitution: f64,
    #[serde(default)]
    pub damping: Damping,
    #[serde(default)]
    pub limit_force: bool,
}
fn default_mu() -> f64 {
    0.3
}
fn default_e() -> f64 {
    0.5
}
impl Default for ContactSection {
    fn default() -> Self {
        ContactSection { friction: default_mu(), restitution: default_e(), damping: Damping::default(), limit_force: false }
    }
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    #[default]
    Exact,
    Liggghts,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSection {
    /// Fixed time step; default the smaller of `rayleigh_fraction` × the Rayleigh time of the
    /// smallest sphere and the Hertz contact time of the two smallest spheres colliding at
    /// `hertz_velocity_m_s` / `hertz_steps` (both × √mass_scale).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f64>,
    #[serde(default = "default_rf")]
    pub rayleigh_fraction: f64,
    #[serde(default = "one")]
    pub hertz_velocity_m_s: f64,
    #[serde(default = "default_hertz_steps")]
    pub hertz_steps: f64,
    #[serde(default = "one")]
    pub mass_scale: f64,
    #[serde(default = "default_g")]
    pub gravity_m_s2: f64,
    /// Verlet skin; default 0.2 × the mean diameter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skin_m: Option<f64>,
    /// Worker threads (default: rayon's, i.e. all cores).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
}
fn default_rf() -> f64 {
    0.15
}
fn default_hertz_steps() -> f64 {
    30.0
}
fn one() -> f64 {
    1.0
}
fn default_g() -> f64 {
    9.81
}
impl Default for TimeSection {
    fn default() -> Self {
        TimeSection {
            dt_s: None,
            rayleigh_fraction: default_rf(),
            hertz_velocity_m_s: 1.0,
            hertz_steps: default_hertz_steps(),
            mass_scale: 1.0,
            gravity_m_s2: default_g(),
            skin_m: None,
            threads: None,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SettleSection {
    #[serde(default)]
    pub steps: u64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PressSection {
    pub steps: u64,
    #[serde(default)]
    pub control: Control,
    /// Servo or force target as a constant pressure …
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_pa: Option<f64>,
    /// … or a piecewise-linear schedule [[time_s, pressure_pa], …] (time from the start of pressing).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Vec<[f64; 2]>>,
    #[serde(default = "default_kp")]
    pub kp: f64,
    #[serde(default = "default_vmax")]
    pub v_max_m_s: f64,
    /// Velocity control: punch velocity (negative: down).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<f64>,
    /// Force control: punch mass.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub punch_mass_kg: Option<f64>,
    /// Gap between the punch and the highest particle when it is placed.
    #[serde(default = "default_gap")]
    pub gap_m: f64,
}
fn default_kp() -> f64 {
    3.0
}
fn default_vmax() -> f64 {
    0.5
}
fn default_gap() -> f64 {
    0.2e-6
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    #[default]
    Servo,
    Velocity,
    Force,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Output directory (relative: from the current directory).
    #[serde(default = "default_out")]
    pub dir: PathBuf,
    #[serde(default = "default_csv_every")]
    pub csv_every: u64,
    /// VTK frame interval in steps (0: only the settled and the final state).
    #[serde(default)]
    pub vtk_every: u64,
    /// Checkpoint interval in steps (0: only at the end).
    #[serde(default)]
    pub checkpoint_every: u64,
    /// Inner measuring cylinder radius as a fraction of the die radius.
    #[serde(default = "default_inner")]
    pub inner_radius_fraction: f64,
    /// Axial margin of the inner cylinder, in mean particle diameters.
    #[serde(default = "default_margin")]
    pub inner_margin_diameters: f64,
}
fn default_out() -> PathBuf {
    PathBuf::from("dem-press")
}
fn default_csv_every() -> u64 {
    1000
}
fn default_inner() -> f64 {
    0.5
}
fn default_margin() -> f64 {
    1.0
}
impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            dir: default_out(),
            csv_every: default_csv_every(),
            vtk_every: 0,
            checkpoint_every: 0,
            inner_radius_fraction: default_inner(),
            inner_margin_diameters: default_margin(),
        }
    }
}

impl DieConfig {
    /// Reads a die-process config (syntax and unknown keys; the values are checked by the setups).
    pub fn load(path: &Path) -> Result<DieConfig, InputError> {
        load_toml(path)
    }
}

/// `[sinter]`: the thermal cycle, the sintering law and the sintering stage's numerics.
#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SinterSection {
    /// Contacts become sintering contacts at T ≥ t_start_k (default 1073 K).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_start_k: Option<f64>,
    /// Temperature of cold pressing and of the start of heating (default 293 K).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_temperature_k: Option<f64>,
    /// Ramp (default 20 K/min) to `hold_temperature_k` (default 1673 K), held `hold_min` (30).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heating_rate_k_min: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold_temperature_k: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold_min: Option<f64>,
    /// Optional cooling at this rate to `final_temperature_k` (default the initial temperature).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cooling_rate_k_min: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_temperature_k: Option<f64>,
    /// Or the whole thermal schedule [[t_s, T_K], …] from the start of heating.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature_schedule: Option<Vec<[f64; 2]>>,
    /// Punch pressure during the cycle (default: the press target), or a schedule [[t_s, P_pa], …]
    /// on the heating clock (unloading: let it go to ~0 at the end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_pa: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_schedule: Option<Vec<[f64; 2]>>,
    /// A sweep: one full run (cold pressing and cycle) per pressure, into `OUT/p-<MPa>MPa`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressures_pa: Option<Vec<f64>>,
    /// Overrides of the card's grain-boundary diffusivity D0b (m²/s) and Q (kJ/mol).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d0b_m2_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_kj_mol: Option<f64>,
    /// Tangential viscosity factor η_t (default 0.01), normal damping ratio (0.5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta_t: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping_ratio: Option<f64>,
    /// Sintering-stage step (default 0.1 s) and the automatic mass scaling's fraction of
    /// sqrt(m/k) (default 0.2); `mass_scale` fixes the factor instead.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stability_fraction: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_scale: Option<f64>,
    /// The adaptive step of the sintering stage (default on; docs/dem.md "Quasi-static step"):
    /// each step Δt of `dt_s` is taken as 2^k substeps with the masses / 4^k, k chosen from the
    /// kinetic-to-elastic energy and unbalanced-force ratios against these setpoints (default
    /// 0.025 and 0.005, half of docs/model.md §2.5's limits), from `quasi_static_from_k` on
    /// (default T_start).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adaptive_step: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kinetic_to_elastic_max: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unbalanced_force_max: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quasi_static_from_k: Option<f64>,
    /// Step multiple below T_start (default 10; 1 turns it off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cold_step_multiple: Option<u64>,
    /// Mass of the force-controlled punch during the cycle (default: the scaled mass of the
    /// spheres it touches, at least k_punch (dt/stability_fraction)²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub punch_mass_kg: Option<f64>,
    /// Gravity during the cycle (default 9.81 m/s²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gravity_m_s2: Option<f64>,
    /// Gravity while settling (default time.gravity_m_s2; it acts on the true masses, so with
    /// time.mass_scale = M the bed settles at g/M: give M × the wanted g to keep the settling short).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settle_gravity_m_s2: Option<f64>,
    /// Thermal expansion on/off (default on, α from the card).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thermal_expansion: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thermal_expansion_1_k: Option<f64>,
    /// Steps between temperature/radius updates (default 10).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub update_every_steps: Option<u64>,
    /// Output intervals on the heating clock (s): CSV (default 30), VTK (default: 50 frames over
    /// the cycle; 0: only the start of heating, the start of the hold and the end), checkpoints
    /// (0: at the end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub csv_every_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vtk_every_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_every_s: Option<f64>,
}
