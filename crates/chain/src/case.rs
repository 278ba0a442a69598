//! The chain's case: the case file (`[case]`, `[atomistic]`, `[dem]`, `[calibration]`,
//! `[moduli]`, every section optional, unknown keys rejected), checked before any stage runs,
//! and the inputs it names, resolved: the material card, the MD study, the DEM die config (parsed
//! once into its struct; each stage edits a copy), the measured curve.

pub use crate::moduli_rve::TableSource;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sinterscale_core::config::{parse_toml, Checker};
use sinterscale_core::io::atomic_write;
use sinterscale_core::material::MaterialCard;
use sinterscale_core::InputError;
use sinterscale_dem::process::config::{DieConfig, DistributionSection};
use sinterscale_dem::process::hot_press::{self, SinterSetup};
use sinterscale_dem::process::rve::{RveSection, StressPath};
use std::path::{Path, PathBuf};

/// The chain's case file. Every section is optional; missing values take the built-in case.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ChainConfig {
    #[serde(default)]
    pub case: CaseConfig,
    #[serde(default)]
    pub atomistic: AtomisticConfig,
    #[serde(default)]
    pub dem: DemConfig,
    #[serde(default)]
    pub calibration: CalibrationConfig,
    #[serde(default)]
    pub moduli: ModuliSection,
    #[serde(default)]
    pub part: PartSection,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseConfig {
    /// Case name, used in the report.
    #[serde(default = "default_name")]
    pub name: String,
    /// A built-in material (NiAl) or the path of a material card.
    #[serde(default = "default_material")]
    pub material: String,
    /// Seed of the synthetic measured curve's noise and packing.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

impl Default for CaseConfig {
    fn default() -> Self {
        CaseConfig { name: default_name(), material: default_material(), seed: default_seed() }
    }
}

fn default_name() -> String {
    "NiAl, Rojek et al.".into()
}
fn default_material() -> String {
    "NiAl".into()
}
fn default_seed() -> u64 {
    2016
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AtomisticConfig {
    /// A `sinter md diffusion` study (relative to the case file); default: the built-in one of
    /// the profile. `study = "none"` skips MD and uses the card's MD values.
    pub study: Option<String>,
    /// Largest relative standard error of Q for the MD fit to be used by the DEM (default 0.3).
    pub max_q_relative_error: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DemConfig {
    /// A `sinter dem sinter` config: the specimen and the cycle (relative to the case file);
    /// default: the built-in paper specimen (or the quick one).
    pub sinter: Option<PathBuf>,
    pub threads: Option<usize>,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// The measured curve (time_s,relative_density); default: a synthetic one (see the module doc).
    pub measured: Option<PathBuf>,
    /// Bracket of D0b, m²/s (default 1e-6 .. 1e-3 for Q = 213 kJ/mol, moved for the start law's Q so
    /// that D at the hold temperature spans the same range) and the tolerance on ln D0b (default 0.05).
    pub d0_min_m2_s: Option<f64>,
    pub d0_max_m2_s: Option<f64>,
    pub tolerance_ln: Option<f64>,
    /// Specimens (packings) in the calibration's ensemble and interval (default 4).
    pub specimens: Option<usize>,
    /// What is fitted: `densification` (from the first measured point, the default) or `density`.
    pub fit: Option<sinterscale_dem::process::calibrate::CurveFit>,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ModuliSection {
    /// Pressures of the moduli study, Pa (default 5, 15, 30 MPa).
    pub pressures_pa: Option<Vec<f64>>,
    /// Moving-window width, s (default 120).
    pub window_s: Option<f64>,
    /// Where the moduli table handed to `macro` and `part` comes from: `"rve"` (default: a
    /// periodic cell on the die path at the study's pressures, the material's moduli,
    /// docs/rve.md) or `"die"` (the die specimen's highest pressure, walls and friction
    /// included). The die specimen's pressure study runs either way (the paper's Fig. 7).
    pub source: Option<TableSource>,
    /// Spheres in the periodic cell (default 1000; 300 with --quick).
    pub rve_particles: Option<usize>,
    /// Packing seeds of the cell (default [1]); every pressure runs on each packing.
    pub rve_seeds: Option<Vec<u64>>,
}

/// The part stage's specimen (defaults: the paper's laboratory specimen, [`defaults`]).
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PartSection {
    /// Radius of the die (the part's radius), m (default 0.06: 120 mm in diameter).
    pub radius_m: Option<f64>,
    /// Height of the powder after cold pressing, m (default 0.02).
    pub height_m: Option<f64>,
    /// Coulomb friction on the die wall and the punches (default 0.3).
    pub wall_friction: Option<f64>,
    /// Elements along the radius and the height (default 30 x 10; 12 x 4 with --quick).
    pub elements_radial: Option<usize>,
    pub elements_axial: Option<usize>,
}

/// The defaults of the case file, in one place.
pub mod defaults {
    pub const MAX_Q_RELATIVE_ERROR: f64 = 0.3;
    pub const D0_MIN_M2_S: f64 = 1e-6;
    pub const D0_MAX_M2_S: f64 = 1e-3;
    /// The activation energy the default D0b bracket is for (the paper's, J/mol).
    pub const BRACKET_Q_J_MOL: f64 = 213e3;
    pub const TOLERANCE_LN: f64 = 0.05;
    pub const SPECIMENS: usize = 4;
    pub const PRESSURES_PA: [f64; 3] = [5e6, 15e6, 30e6];
    pub const WINDOW_S: f64 = 120.0;
    /// The moduli stage's periodic cell: 1000 spheres change η_v, η_s by a median 2–4 % against
    /// 4000 (docs/rve.md); 300 for the quick profile. μ_pack 0.3 as the RVE example (ρ ≈ 0.608).
    pub const RVE_PARTICLES: usize = 1000;
    pub const RVE_PARTICLES_QUICK: usize = 300;
    pub const RVE_PACKING_FRICTION: f64 = 0.3;
    pub const PART_RADIUS_M: f64 = 0.06;
    pub const PART_HEIGHT_M: f64 = 0.02;
    pub const PART_WALL_FRICTION: f64 = 0.3;
    pub const PART_ELEMENTS: (usize, usize) = (30, 10);
    pub const PART_ELEMENTS_QUICK: (usize, usize) = (12, 4);
}

const SINTER_PAPER: &str = include_str!("../../../examples/dem/sinter-paper-30mpa.toml");
const SINTER_QUICK: &str = include_str!("../../../examples/dem/sinter-quick.toml");
const MD_QUICK: &str = include_str!("../../../examples/md/gb-diffusion-tiny.toml");
const MD_DEFAULT: &str = include_str!("../../../examples/md/gb-diffusion-chain.toml");

/// The DEM specimen and cycle of a case: its text (what the reuse hash covers) and its config,
/// parsed once with the paths it names made absolute; each stage edits a copy of the struct.
#[derive(Debug, Clone)]
pub struct DemSpecimen {
    pub text: String,
    pub config: DieConfig,
    /// The file it came from, or the built-in example's path (for messages).
    pub source: PathBuf,
}

impl DemSpecimen {
    fn parse(text: String, source: PathBuf, base: &Path) -> Result<Self> {
        let mut config: DieConfig = parse_toml(&text, &source)?;
        // files named in the config stay relative to the config, wherever a stage records it
        let abs = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        if let Some(f) = config.particles.file.as_mut() {
            abs(f);
        }
        if let Some(DistributionSection::Table { file, .. }) = config.particles.distribution.as_mut() {
            abs(file);
        }
        Ok(DemSpecimen { text, config, source })
    }

    /// A copy of the config writing into `out_dir`, with the packing seed moved by `seed_offset`,
    /// recorded as `dir/name` (the record is the config the run is checked and run with).
    pub fn setup(&self, dir: &Path, name: &str, out_dir: &Path, seed_offset: u64) -> Result<SinterSetup> {
        self.setup_with(dir, name, out_dir, seed_offset, false, None)
    }

    /// [`Self::setup`] with the material from `card` (the chain's card, with the constants the
    /// atomistic stage gave, issue 15 item 5): written beside the record as `NAME-material.toml`
    /// and named in its `material.card`, relative (a card path is read from the config's directory). Values the config sets itself (`material.youngs_modulus_pa`…)
    /// still win.
    pub fn setup_card(
        &self,
        card: &MaterialCard,
        dir: &Path,
        name: &str,
        out_dir: &Path,
        seed_offset: u64,
        inner: bool,
    ) -> Result<SinterSetup> {
        self.setup_with(dir, name, out_dir, seed_offset, inner, Some(card))
    }

    /// [`Self::setup`] for a stage's many inner runs (calibration, moduli): unless the config
    /// sets `vtk_every_s`, VTK frames only at the start of heating, the start of the hold and the
    /// end (50 frames for each of 20 runs would be most of a run directory).
    pub fn setup_inner(&self, dir: &Path, name: &str, out_dir: &Path, seed_offset: u64) -> Result<SinterSetup> {
        self.setup_with(dir, name, out_dir, seed_offset, true, None)
    }

    fn setup_with(
        &self,
        dir: &Path,
        name: &str,
        out_dir: &Path,
        seed_offset: u64,
        inner: bool,
        card: Option<&MaterialCard>,
    ) -> Result<SinterSetup> {
        let mut cfg = self.config.clone();
        if inner {
            cfg.sinter.get_or_insert_with(Default::default).vtk_every_s.get_or_insert(0.0);
        }
        if let Some(card) = card {
            let stem = Path::new(name).file_stem().map_or("sinter".into(), |s| s.to_string_lossy().into_owned());
            let file = dir.join(format!("{stem}-material.toml"));
            card.write(&file)?;
            // named relative to the record, which lies beside it: the stage directory is renamed
            // from NN-stage.partial when the stage ends, and the record must still find its card
            cfg.material.card = format!("{stem}-material.toml");
        }
        cfg.output.dir = out_dir.to_path_buf();
        cfg.particles.seed += seed_offset;
        let record = dir.join(name);
        atomic_write(&record, toml::to_string(&cfg).context("writing the DEM config's record")?.as_bytes())?;
        Ok(hot_press::setup(cfg, &record)?)
    }

    /// The setup of the config as given (for what the schedules say: the hold, the stages).
    pub fn as_given(&self) -> Result<SinterSetup> {
        Ok(hot_press::setup(self.config.clone(), &self.source)?)
    }
}

/// A checked case with its inputs.
#[derive(Debug, Clone)]
pub struct Case {
    pub config: ChainConfig,
    /// The case file's text (or a note that the built-in case runs).
    pub config_text: String,
    pub config_file: Option<PathBuf>,
    pub quick: bool,
    pub card: MaterialCard,
    pub dem: DemSpecimen,
    /// The MD study's text (None: MD switched off).
    pub md_study: Option<String>,
    /// The measured curve (None: the calibration makes a synthetic one).
    pub measured: Option<PathBuf>,
    /// Every input file, for the provenance's hashes.
    pub input_files: Vec<PathBuf>,
}

impl Case {
    /// Reads and checks the case (None: the built-in NiAl case) and everything it names, before
    /// any stage runs; `measured` (the command line's) overrides `[calibration] measured`.
    pub fn load(path: Option<&Path>, quick: bool, measured: Option<PathBuf>) -> Result<Case> {
        let (config, config_text) = load_config(path)?;
        let base = path.and_then(Path::parent).unwrap_or(Path::new(".")).to_path_buf();
        let card = MaterialCard::load(&config.case.material)?;
        let mut input_files: Vec<PathBuf> = path.iter().map(|p| p.to_path_buf()).collect();
        let read = |p: &Path| -> Result<String> {
            std::fs::read_to_string(base.join(p)).with_context(|| format!("{}: cannot read", base.join(p).display()))
        };
        let dem = match &config.dem.sinter {
            Some(p) => {
                input_files.push(base.join(p));
                let file = base.join(p);
                DemSpecimen::parse(read(p)?, file.clone(), file.parent().unwrap_or(Path::new(".")))?
            }
            None => {
                let name = if quick { "sinter-quick.toml" } else { "sinter-paper-30mpa.toml" };
                let text = if quick { SINTER_QUICK } else { SINTER_PAPER };
                DemSpecimen::parse(text.to_string(), PathBuf::from(format!("examples/dem/{name} (built in)")), &base)?
            }
        };
        // checked now, not after the stages before it
        dem.as_given()?;
        let md_study = match config.atomistic.study.as_deref() {
            Some("none") => None,
            Some(p) => {
                input_files.push(base.join(p));
                Some(read(Path::new(p))?)
            }
            // The default profile's study gives a fit for the DEM in ~15 min on two cores (four
            // temperatures, 500 ps each); the quick one's (2 × 6 ps) cannot, and the stage says so.
            None => Some(if quick { MD_QUICK } else { MD_DEFAULT }.to_string()),
        };
        let measured = measured.or_else(|| config.calibration.measured.as_ref().map(|p| base.join(p)));
        if let Some(m) = &measured {
            // read and checked now (every point), not after the three stages before it
            sinterscale_core::densification::Curve::read_csv(m)?;
            input_files.push(m.clone());
        }
        if config.calibration.specimens.is_some_and(|k| k > 1) && dem.config.particles.file.is_some() {
            return Err(InputError::Invalid {
                file: path.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("(built-in case)")),
                key: "calibration.specimens".into(),
                message: format!("{} reads its packing from a file: one specimen only (give specimens = 1)", dem.source.display()),
            }
            .into());
        }
        Ok(Case { config, config_text, config_file: path.map(Path::to_path_buf), quick, card, dem, md_study, measured, input_files })
    }

    pub fn max_q_relative_error(&self) -> f64 {
        self.config.atomistic.max_q_relative_error.unwrap_or(defaults::MAX_Q_RELATIVE_ERROR)
    }

    /// The D0b bracket and the tolerance on ln D0b of the calibration.
    /// Specimens of the calibration: as given, else [`defaults::SPECIMENS`] for generated
    /// packings and 1 for a packing read from a file (there is no other packing to draw).
    pub fn calibration_specimens(&self) -> usize {
        let default = if self.dem.config.particles.file.is_some() { 1 } else { defaults::SPECIMENS };
        self.config.calibration.specimens.unwrap_or(default)
    }

    pub fn calibration_fit(&self) -> sinterscale_dem::process::calibrate::CurveFit {
        self.config.calibration.fit.unwrap_or_default()
    }

    /// The D0b bracket for a start law of activation energy `q_j_mol`, the DEM's hold at
    /// `t_hold_k`: as given, else the default bracket (meant for the paper's Q = 213 kJ/mol)
    /// moved so that the D at the hold temperature spans the same range, [2.2e-13, 2.2e-10]
    /// m²/s at 1673 K. An MD start with Q = 157 kJ/mol would otherwise need a D0b at the
    /// default bracket's lower edge to give the paper's D_gb(1673 K).
    pub fn calibration_bracket_for(&self, q_j_mol: f64, t_hold_k: f64) -> ((f64, f64), f64) {
        let ((lo, hi), tol) = self.calibration_bracket();
        let c = &self.config.calibration;
        let k = (q_j_mol - defaults::BRACKET_Q_J_MOL) / (sinterscale_core::constants::R_GAS_J_PER_MOL_K * t_hold_k);
        let scale = if k.is_finite() { k.exp() } else { 1.0 };
        let lo = if c.d0_min_m2_s.is_some() { lo } else { lo * scale };
        let hi = if c.d0_max_m2_s.is_some() { hi } else { hi * scale };
        ((lo, hi), tol)
    }

    pub fn calibration_bracket(&self) -> ((f64, f64), f64) {
        let c = &self.config.calibration;
        (
            (c.d0_min_m2_s.unwrap_or(defaults::D0_MIN_M2_S), c.d0_max_m2_s.unwrap_or(defaults::D0_MAX_M2_S)),
            c.tolerance_ln.unwrap_or(defaults::TOLERANCE_LN),
        )
    }

    pub fn moduli_pressures(&self) -> Vec<f64> {
        self.config.moduli.pressures_pa.clone().unwrap_or_else(|| defaults::PRESSURES_PA.to_vec())
    }

    pub fn moduli_window_s(&self) -> f64 {
        self.config.moduli.window_s.unwrap_or(defaults::WINDOW_S)
    }

    pub fn moduli_source(&self) -> TableSource {
        self.config.moduli.source.unwrap_or_default()
    }

    /// The periodic cell of the moduli stage: the die path at the study's pressures, the
    /// cell's size and seeds from `[moduli]`, the rest [`RveSection`]'s defaults.
    pub fn moduli_rve(&self) -> RveSection {
        let m = &self.config.moduli;
        let n = if self.quick { defaults::RVE_PARTICLES_QUICK } else { defaults::RVE_PARTICLES };
        RveSection {
            particles: m.rve_particles.unwrap_or(n),
            seeds: m.rve_seeds.clone().unwrap_or_else(|| vec![1]),
            packing_friction: defaults::RVE_PACKING_FRICTION,
            paths: vec![StressPath::Die],
            pressures_pa: self.moduli_pressures(),
            ..RveSection::default()
        }
    }

    /// The part stage's specimen with the defaults applied.
    pub fn part_spec(&self) -> crate::part::PartSpec {
        let p = &self.config.part;
        let (nr, nz) = if self.quick { defaults::PART_ELEMENTS_QUICK } else { defaults::PART_ELEMENTS };
        crate::part::PartSpec {
            radius_m: p.radius_m.unwrap_or(defaults::PART_RADIUS_M),
            height_m: p.height_m.unwrap_or(defaults::PART_HEIGHT_M),
            wall_friction: p.wall_friction.unwrap_or(defaults::PART_WALL_FRICTION),
            elements_radial: p.elements_radial.unwrap_or(nr),
            elements_axial: p.elements_axial.unwrap_or(nz),
        }
    }
}

fn load_config(path: Option<&Path>) -> Result<(ChainConfig, String)> {
    let Some(p) = path else {
        return Ok((ChainConfig::default(), String::from("# built-in default case\n")));
    };
    let text = std::fs::read_to_string(p).map_err(|source| InputError::Read { path: p.to_path_buf(), source })?;
    let cfg: ChainConfig = parse_toml(&text, p)?;
    let c = Checker::new(p);
    if let Some(x) = cfg.atomistic.max_q_relative_error {
        c.positive("atomistic.max_q_relative_error", x)?;
    }
    for (k, v) in [("calibration.d0_min_m2_s", cfg.calibration.d0_min_m2_s), ("calibration.d0_max_m2_s", cfg.calibration.d0_max_m2_s)] {
        if let Some(v) = v {
            c.positive(k, v)?;
        }
    }
    // the whole calibration setting, checked before any stage (a bracket with min > max used to
    // run three stages and then panic)
    let cal = &cfg.calibration;
    let (lo, hi) = (cal.d0_min_m2_s.unwrap_or(defaults::D0_MIN_M2_S), cal.d0_max_m2_s.unwrap_or(defaults::D0_MAX_M2_S));
    if lo >= hi {
        return Err(c
            .invalid(
                "calibration.d0_min_m2_s",
                format!("{lo:e} m²/s is not below calibration.d0_max_m2_s = {hi:e} m²/s: the bracket needs min < max"),
            )
            .into());
    }
    if let Some(t) = cal.tolerance_ln {
        let min = sinterscale_dem::process::calibrate::MIN_TOL_LN;
        if !(t >= min && t.is_finite()) {
            return Err(c
                .invalid("calibration.tolerance_ln", format!("{t}: expected a number >= {min:e} (a smaller one never ends)"))
                .into());
        }
    }
    if let Some(k) = cal.specimens {
        if k == 0 {
            return Err(c.invalid("calibration.specimens", "at least 1").into());
        }
    }
    if let Some(ps) = &cfg.moduli.pressures_pa {
        if ps.len() < 2 {
            return Err(c.invalid("moduli.pressures_pa", "the moduli study needs at least 2 pressures").into());
        }
        for (i, p) in ps.iter().enumerate() {
            c.positive(&format!("moduli.pressures_pa[{i}]"), *p)?;
            if ps[..i].contains(p) {
                return Err(c
                    .invalid(&format!("moduli.pressures_pa[{i}]"), format!("{p} Pa is listed twice (each pressure runs once)"))
                    .into());
            }
        }
    }
    if let Some(w) = cfg.moduli.window_s {
        c.positive("moduli.window_s", w)?;
    }
    if let Some(n) = cfg.moduli.rve_particles {
        c.range("moduli.rve_particles", n as f64, Some((100.0, true)), Some((1e6, true)))?;
    }
    if cfg.moduli.rve_seeds.as_ref().is_some_and(|s| s.is_empty()) {
        return Err(c.invalid("moduli.rve_seeds", "give at least one packing seed").into());
    }
    let part = &cfg.part;
    for (k, v) in [("part.radius_m", part.radius_m), ("part.height_m", part.height_m)] {
        if let Some(v) = v {
            c.positive(k, v)?;
        }
    }
    if let Some(mu) = part.wall_friction {
        if !(0.0..=2.0).contains(&mu) {
            return Err(c.invalid("part.wall_friction", format!("{mu}: expected a Coulomb coefficient in [0, 2]")).into());
        }
    }
    for (k, v) in [("part.elements_radial", part.elements_radial), ("part.elements_axial", part.elements_axial)] {
        if let Some(n) = v {
            if !(1..=2000).contains(&n) {
                return Err(c.invalid(k, format!("{n}: expected 1 to 2000 elements")).into());
            }
        }
    }
    Ok((cfg, text))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinterscale_core::material::{Quantity, SourceKind};
    use sinterscale_core::units::Dimension;

    /// The case and the DEM config it names are checked before any stage runs; a relative file
    /// in the DEM config is taken from the DEM config's directory, wherever a stage records it.
    #[test]
    fn inputs_are_checked_and_resolved_up_front() {
        let d = tempfile::tempdir().unwrap();
        let sub = d.path().join("specimen");
        std::fs::create_dir_all(&sub).unwrap();
        let quick = include_str!("../../../examples/dem/sinter-quick.toml");
        std::fs::write(sub.join("bad.toml"), quick.replace("[sinter]", "[sinter]\nholdd_min = 3")).unwrap();
        std::fs::write(d.path().join("case.toml"), "[dem]\nsinter = \"specimen/bad.toml\"\n").unwrap();
        let e = Case::load(Some(&d.path().join("case.toml")), true, None).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("holdd_min"), "{e}");
        // a packing file next to the DEM config
        let pack = "2e-5 0 1e-5 4e-6\n-2e-5 0 1e-5 4e-6\n";
        std::fs::write(sub.join("pack.txt"), pack).unwrap();
        let text =
            "format_version = 1\n[die]\nradius_m = 50e-6\n[particles]\nfile = \"pack.txt\"\n[press]\npressure_pa = 1e6\nsteps = 10\n";
        std::fs::write(sub.join("good.toml"), text).unwrap();
        std::fs::write(d.path().join("case.toml"), "[dem]\nsinter = \"specimen/good.toml\"\n").unwrap();
        let c = Case::load(Some(&d.path().join("case.toml")), true, None).unwrap();
        assert_eq!(c.dem.config.particles.file.as_deref(), Some(sub.join("pack.txt").as_path()));
        let s = c.dem.setup(d.path(), "record.toml", &d.path().join("out"), 0).unwrap();
        assert_eq!(s.press.packing.len(), 2);
        assert!(d.path().join("record.toml").exists());
        // with a card (the chain's, carrying what the MD gave): the DEM runs with its constants
        let mut card = c.card.clone();
        let q = |v: f64, unit: &str, dim| Quantity::new(v, unit, dim, SourceKind::Md, "test");
        card.properties.youngs_modulus = q(150.0, "GPa", Dimension::Pressure);
        card.properties.surface_energy = q(1.7, "J/m2", Dimension::ArealEnergy);
        card.properties.dihedral_angle = q(130.0, "deg", Dimension::Angle);
        card.properties.atomic_volume = q(12.0, "Å3", Dimension::Volume);
        let stage = d.path().join("03-stage.partial");
        std::fs::create_dir_all(&stage).unwrap();
        let s = c.dem.setup_card(&card, &stage, "record-card.toml", &d.path().join("out2"), 0, false).unwrap();
        let m = &s.law.params.material;
        assert_eq!((m.surface_energy, m.dihedral_angle), (1.7, 130f64.to_radians()));
        assert!((m.atomic_volume / 12.0e-30 - 1.0).abs() < 1e-15, "Ω {}", m.atomic_volume);
        assert_eq!(s.press.material.youngs_modulus, 150e9);
        // the stage directory is renamed when the stage ends: its record still finds its card
        std::fs::rename(&stage, d.path().join("03-stage")).unwrap();
        let again = hot_press::load(&d.path().join("03-stage/record-card.toml")).unwrap();
        assert_eq!(again.law.params.material.surface_energy, 1.7);
    }

    #[test]
    fn built_in_case_has_the_paper_defaults() {
        let c = Case::load(None, true, None).unwrap();
        assert_eq!(c.moduli_pressures(), vec![5e6, 15e6, 30e6]);
        assert_eq!(c.calibration_bracket(), ((1e-6, 1e-3), 0.05));
        // For another Q the bracket gives the same D at the hold temperature as the paper's Q
        // gives with [1e-6, 1e-3].
        assert_eq!(c.calibration_bracket_for(213e3, 1673.0), ((1e-6, 1e-3), 0.05));
        let d = |d0: f64, q: f64| sinterscale_core::arrhenius::Arrhenius::new(d0, q).eval(1673.0);
        let ((lo, hi), _) = c.calibration_bracket_for(157e3, 1673.0);
        assert!((d(lo, 157e3) / d(1e-6, 213e3) - 1.0).abs() < 1e-12 && (d(hi, 157e3) / d(1e-3, 213e3) - 1.0).abs() < 1e-12, "{lo} {hi}");
        assert!(lo < 1e-7, "{lo}");
        assert!(c.md_study.is_some() && c.measured.is_none());
        assert_eq!(c.dem.as_given().unwrap().hold_temperature(), 1673.0);
    }
}
