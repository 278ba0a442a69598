//! The study's TOML schema (unknown keys rejected), its defaults and the checks that run before
//! any work: every error names the file and the key.

use super::kind_of;
use crate::gb::B2_SPECIES;
use crate::MdError;
use serde::{Deserialize, Serialize};
use sinterscale_core::arrhenius;
use sinterscale_core::config::{load_toml, Checker};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Potential file: relative to the config, or a name under `$SINTERSCALE_SHARED/potentials`.
    #[serde(default = "d_potential")]
    pub potential: PathBuf,
    /// Output directory, relative to the config file.
    pub output: PathBuf,
    /// `[100-110]`-style boundaries and/or `bulk`.
    pub systems: Vec<String>,
    #[serde(default = "d_temps")]
    pub temperatures_k: Vec<f64>,
    #[serde(default)]
    pub md: MdConfig,
    #[serde(default)]
    pub bicrystal: BicrystalConfig,
    #[serde(default)]
    pub bulk: BulkConfig,
    #[serde(default)]
    pub analysis: AnalysisConfig,
    #[serde(default)]
    pub card: CardConfig,
    /// Also compute C_ij → E, ν and γ_s of (100)/(110) at 0 K (seconds), and Ψ from γ_gb, γ_s.
    #[serde(default = "d_true")]
    pub static_properties: bool,
}

fn d_true() -> bool {
    true
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdConfig {
    #[serde(default = "d_dt")]
    pub dt_fs: f64,
    #[serde(default = "d_eq")]
    pub equilibration_ps: f64,
    #[serde(default = "d_prod")]
    pub production_ps: f64,
    /// Interval of the recorded positions, ps.
    #[serde(default = "d_sample")]
    pub sample_every_ps: f64,
    #[serde(default = "d_tdamp")]
    pub tdamp_ps: f64,
    #[serde(default = "d_pdamp")]
    pub pdamp_ps: f64,
    #[serde(default = "d_seed")]
    pub seed: u64,
    #[serde(default = "d_skin")]
    pub skin_a: f64,
    /// Checkpoints per stage (progress lines at the same points).
    #[serde(default = "d_ckpts")]
    pub checkpoints: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BicrystalConfig {
    #[serde(default = "d_thick")]
    pub grain_thickness_a: f64,
    #[serde(default = "d_minlen")]
    pub min_length_a: f64,
    #[serde(default = "d_maxlen")]
    pub max_length_a: f64,
    #[serde(default = "d_strain")]
    pub strain_tolerance: f64,
    #[serde(default = "d_mind")]
    pub min_distance_a: f64,
    /// Grid of rigid translations of grain B (over one lattice period of grain B).
    #[serde(default = "d_grid")]
    pub translation_grid: [usize; 2],
    /// Force evaluations per grid point (FIRE at fixed box).
    #[serde(default = "d_scan_iter")]
    pub scan_max_iter: usize,
    /// Vacancies put at random (seeded) on sites within δ/2 of the boundaries after relaxation.
    #[serde(default)]
    pub gb_vacancies: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BulkConfig {
    #[serde(default = "d_cells")]
    pub cells: [usize; 3],
    #[serde(default = "d_vac")]
    pub vacancies: usize,
    /// Sublattice of the vacancies (`Ni` or `Al`); default Ni (the dominant thermal vacancy).
    #[serde(default = "d_vac_species")]
    pub vacancy_species: String,
    /// Report D·c_v^eq/c_v^MD as well, with c_v^eq = exp(S_f/k) exp(−E_f/kT).
    #[serde(default)]
    pub correct_vacancy: bool,
    /// Default: E_f(V_Ni) = 1.7542 eV of this potential against fcc Ni (LAMMPS reference §3).
    #[serde(default = "d_ef")]
    pub e_f_ev: f64,
    #[serde(default)]
    pub s_f_kb: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalysisConfig {
    /// Boundary slab width δ, nm.
    #[serde(default = "d_delta")]
    pub slab_width_nm: f64,
    /// Atoms farther than this from both boundaries are grain interior (and measure the drift), Å.
    #[serde(default = "d_interior")]
    pub interior_distance_a: f64,
    /// A fixed window of lags [start, end] in ps. Default: the diffusive window, chosen per run
    /// on the boundary slab's (or bulk's) MSD of all atoms by the local-slope criterion
    /// ([`crate::msd::diffusive_window`]) over lags up to `max_lag_ps`.
    #[serde(default)]
    pub window_ps: Option<[f64; 2]>,
    /// Longest lag of the automatic window, ps; default production_ps / (1.5 blocks), so that
    /// every block holds it with origins to spare.
    #[serde(default)]
    pub max_lag_ps: Option<f64>,
    /// How the automatic window is recognised (and a fixed one assessed): `log_slope` (the
    /// default: d ln MSD/d ln t within `slope_tolerance` of 1 over a factor 2 of lags, which
    /// counts the vibrational plateau against it) or `linear_growth` (the local dMSD/dt within
    /// `slope_tolerance` of the window's slope over a factor 4 of lags; [`crate::msd::Criterion`]).
    #[serde(default)]
    pub window_criterion: crate::msd::Criterion,
    /// The series the automatic window is chosen on: `slab` (the default: the boundary slab's
    /// atoms at each origin) or `all_atoms` (the in-plane MSD of all atoms, whose sum over the
    /// boundary area is δ·D_gb; it needs `linear_growth`, the interiors' plateau keeping its log
    /// slope below 1). With `all_atoms` each boundary run also reports D_gb = δ·D_gb(all atoms)/δ
    /// with δ = `slab_width_nm` (region `gb_delta`), and that series is the one the card and the
    /// chain's DEM take: atoms leave a thin slab as the boundary moves, so the slab's D keeps
    /// falling with the lag while the all-atom sum grows linearly (docs/diffusion.md).
    #[serde(default)]
    pub window_reference: WindowReference,
    /// The criterion's tolerance: |d ln MSD/d ln t − 1| or |local slope ÷ window slope − 1|.
    #[serde(default = "d_slope_tol")]
    pub slope_tolerance: f64,
    #[serde(default = "d_blocks")]
    pub blocks: usize,
    #[serde(default = "d_origin")]
    pub origin_every_ps: f64,
    /// Further slab widths (nm) analysed from the same frames as extra `gb@δnm` series (all
    /// atoms): how D_gb depends on the slab width.
    #[serde(default)]
    pub extra_slab_widths_nm: Vec<f64>,
    /// Drift removal of the bicrystal: `own_grain` (the default: every atom to the drift of its
    /// own grain, measured from the grain's interior), `grains` (boundary atoms to the mean),
    /// `global` (one centre of mass) or `none`.
    #[serde(default)]
    pub drift: DriftMode,
}

fn d_slope_tol() -> f64 {
    0.1
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowReference {
    #[default]
    Slab,
    AllAtoms,
}

impl AnalysisConfig {
    /// The boundary series (species `all`) whose fit the card and the DEM take.
    pub fn dem_region(&self) -> &'static str {
        match self.window_reference {
            WindowReference::Slab => "gb",
            WindowReference::AllAtoms => "gb_delta",
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriftMode {
    /// Per grain; boundary atoms referred to the mean of the two grains' drifts (leaves half
    /// the relative sliding in the boundary atoms that ride on one grain: an upper bound).
    Grains,
    /// Per grain; every atom, boundary atoms included, referred to the drift of the grain it
    /// was built in (removes the sliding that boundary atoms riding on one grain carry). The
    /// default: with sliding grains it is the one that leaves no rigid motion in the slab.
    #[default]
    OwnGrain,
    Global,
    None,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardConfig {
    /// The card to update: a built-in name or a path relative to the config.
    #[serde(default = "d_card")]
    pub base: String,
    /// Also replace the DEM's `gb_diffusion` by this study's boundary fit (mean over boundaries).
    #[serde(default)]
    pub use_for_dem: bool,
}

fn d_potential() -> PathBuf {
    "Mishin-Ni-Al-2009.eam.alloy".into()
}
fn d_temps() -> Vec<f64> {
    arrhenius::PAPER_TEMPERATURES_K.to_vec()
}
fn d_dt() -> f64 {
    2.0
}
fn d_eq() -> f64 {
    20.0
}
fn d_prod() -> f64 {
    100.0
}
fn d_sample() -> f64 {
    0.1
}
fn d_tdamp() -> f64 {
    0.1
}
fn d_pdamp() -> f64 {
    1.0
}
fn d_seed() -> u64 {
    12345
}
fn d_skin() -> f64 {
    1.0
}
fn d_ckpts() -> usize {
    20
}
fn d_thick() -> f64 {
    30.0
}
fn d_minlen() -> f64 {
    15.0
}
fn d_maxlen() -> f64 {
    45.0
}
fn d_strain() -> f64 {
    0.01
}
fn d_mind() -> f64 {
    1.8
}
fn d_grid() -> [usize; 2] {
    [3, 3]
}
fn d_scan_iter() -> usize {
    400
}
fn d_cells() -> [usize; 3] {
    [6, 6, 6]
}
fn d_vac() -> usize {
    4
}
fn d_vac_species() -> String {
    "Ni".into()
}
fn d_ef() -> f64 {
    1.7542
}
fn d_delta() -> f64 {
    0.5
}
fn d_interior() -> f64 {
    8.0
}
fn d_blocks() -> usize {
    5
}
fn d_origin() -> f64 {
    0.5
}
fn d_card() -> String {
    "NiAl".into()
}

macro_rules! default_from_serde {
    ($t:ty) => {
        impl Default for $t {
            fn default() -> Self {
                toml::from_str("").expect("defaults")
            }
        }
    };
}
default_from_serde!(MdConfig);
default_from_serde!(BicrystalConfig);
default_from_serde!(BulkConfig);
default_from_serde!(AnalysisConfig);
default_from_serde!(CardConfig);

/// Reads and checks a study config; errors name the file and key.
pub fn load(file: &Path) -> Result<StudyConfig, MdError> {
    let cfg: StudyConfig = load_toml(file)?;
    check(&cfg, file)?;
    Ok(cfg)
}

pub(super) fn check(cfg: &StudyConfig, file: &Path) -> Result<(), MdError> {
    let c = Checker::new(file);
    if cfg.systems.is_empty() {
        return Err(c.invalid("systems", "list at least one boundary like \"[100-110]\" or \"bulk\"").into());
    }
    for (k, s) in cfg.systems.iter().enumerate() {
        kind_of(s).map_err(|e| c.invalid(&format!("systems[{k}]"), format!("{e}; or \"bulk\"")))?;
    }
    if cfg.temperatures_k.is_empty() {
        return Err(c.invalid("temperatures_k", "give at least one temperature").into());
    }
    for (k, &t) in cfg.temperatures_k.iter().enumerate() {
        c.temperature(&format!("temperatures_k[{k}]"), t)?;
    }
    let m = &cfg.md;
    for (key, v) in [
        ("md.dt_fs", m.dt_fs),
        ("md.equilibration_ps", m.equilibration_ps),
        ("md.production_ps", m.production_ps),
        ("md.sample_every_ps", m.sample_every_ps),
        ("md.tdamp_ps", m.tdamp_ps),
        ("md.pdamp_ps", m.pdamp_ps),
        ("md.skin_a", m.skin_a),
        ("bicrystal.grain_thickness_a", cfg.bicrystal.grain_thickness_a),
        ("bicrystal.min_length_a", cfg.bicrystal.min_length_a),
        ("bicrystal.max_length_a", cfg.bicrystal.max_length_a),
        ("bicrystal.strain_tolerance", cfg.bicrystal.strain_tolerance),
        ("analysis.slab_width_nm", cfg.analysis.slab_width_nm),
        ("analysis.interior_distance_a", cfg.analysis.interior_distance_a),
        ("analysis.origin_every_ps", cfg.analysis.origin_every_ps),
        ("bulk.e_f_ev", cfg.bulk.e_f_ev),
    ] {
        c.positive(key, v)?;
    }
    for (k, &w) in cfg.analysis.extra_slab_widths_nm.iter().enumerate() {
        c.positive(&format!("analysis.extra_slab_widths_nm[{k}]"), w)?;
    }
    c.non_negative("bicrystal.min_distance_a", cfg.bicrystal.min_distance_a)?;
    if m.checkpoints == 0 {
        return Err(c.invalid("md.checkpoints", "at least 1").into());
    }
    let sample = (m.sample_every_ps * 1000.0 / m.dt_fs).round();
    if sample < 1.0 || (sample * m.dt_fs / 1000.0 - m.sample_every_ps).abs() > 1e-9 * m.sample_every_ps.max(1.0) {
        return Err(c.invalid("md.sample_every_ps", format!("must be a whole number of time steps of {} fs", m.dt_fs)).into());
    }
    if cfg.bicrystal.translation_grid.contains(&0) {
        return Err(c.invalid("bicrystal.translation_grid", "at least 1 point along x and y").into());
    }
    if cfg.bulk.cells.contains(&0) {
        return Err(c.invalid("bulk.cells", "every count must be at least 1").into());
    }
    // The largest systems the settings allow, before anything is built: a B2 cell of the bulk
    // (a ≈ 2.87 Å), and a bicrystal of max_length_a² × 2 grains (0.0845 atoms/Å³), with a
    // neighbour radius of ~7.3 Å (cutoff + skin of the NiAl potentials).
    let bulk_atoms = cfg.bulk.cells.iter().map(|&k| k as f64).product::<f64>() * 2.0;
    let bulk_volume = cfg.bulk.cells.iter().map(|&k| k as f64 * 2.87).product::<f64>();
    let bc = &cfg.bicrystal;
    let gb_volume = bc.max_length_a * bc.max_length_a * 2.0 * bc.grain_thickness_a;
    for (key, atoms, volume) in [("bulk.cells", bulk_atoms, bulk_volume), ("bicrystal.max_length_a", 0.0845 * gb_volume, gb_volume)] {
        crate::memory::check_memory(atoms.min(1e18) as usize, volume, 7.3).map_err(|m| c.invalid(key, m))?;
    }
    if !B2_SPECIES.contains(&cfg.bulk.vacancy_species.as_str()) {
        return Err(c.invalid("bulk.vacancy_species", "expected \"Ni\" or \"Al\"").into());
    }
    if cfg.analysis.blocks < 2 {
        return Err(c.invalid("analysis.blocks", "block averaging needs at least 2 blocks").into());
    }
    if cfg.analysis.window_reference == WindowReference::AllAtoms && cfg.analysis.window_criterion != crate::msd::Criterion::LinearGrowth {
        return Err(c
            .invalid(
                "analysis.window_reference",
                "\"all_atoms\" needs analysis.window_criterion = \"linear_growth\" (the interiors' plateau keeps the all-atom MSD's log slope below 1)",
            )
            .into());
    }
    let block = m.production_ps / cfg.analysis.blocks as f64;
    if let Some(w) = cfg.analysis.window_ps {
        if !(w[0] > 0.0 && w[1] > w[0]) {
            return Err(c.invalid("analysis.window_ps", "expected [start, end] with 0 < start < end").into());
        }
        if w[1] > block {
            return Err(c
                .invalid(
                    "analysis.window_ps",
                    format!("the window end {} ps exceeds one block ({} ps = production_ps / blocks)", w[1], block),
                )
                .into());
        }
    }
    if let Some(l) = cfg.analysis.max_lag_ps {
        c.positive("analysis.max_lag_ps", l)?;
        if cfg.analysis.window_ps.is_some() {
            return Err(c
                .invalid("analysis.max_lag_ps", "give either window_ps (a fixed window) or max_lag_ps (the automatic one), not both")
                .into());
        }
        if l > block {
            return Err(c.invalid("analysis.max_lag_ps", format!("{l} ps exceeds one block ({block} ps = production_ps / blocks)")).into());
        }
    }
    let t = cfg.analysis.slope_tolerance;
    if !(t > 0.0 && t < 1.0) {
        return Err(c.invalid("analysis.slope_tolerance", format!("{t}: expected a number in (0, 1)")).into());
    }
    let min_frames = if cfg.analysis.window_ps.is_some() { 2.0 } else { 8.0 };
    if max_lag_ps(cfg) < min_frames * m.sample_every_ps {
        return Err(c
            .invalid("md.production_ps", format!("too short for the blocks: the MSD lags would hold fewer than {min_frames} frames"))
            .into());
    }
    Ok(())
}

/// The longest lag analysed: the fixed window's end, or the automatic window's limit.
pub(super) fn max_lag_ps(cfg: &StudyConfig) -> f64 {
    match (cfg.analysis.window_ps, cfg.analysis.max_lag_ps) {
        (Some(w), _) => w[1],
        (None, Some(l)) => l,
        (None, None) => cfg.md.production_ps / (1.5 * cfg.analysis.blocks as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn err_of(dir: &Path, text: &str) -> String {
        let p = write(dir, "bad.toml", text);
        load(&p).unwrap_err().to_string()
    }

    #[test]
    fn config_rejects_bad_input_naming_file_and_key() {
        let d = tempfile::tempdir().unwrap();
        let ok = "output = \"o\"\nsystems = [\"[100-110]\", \"bulk\"]\n";
        load(&write(d.path(), "ok.toml", ok)).unwrap();
        let e = err_of(d.path(), &format!("{ok}temprature = 3\n"));
        assert!(e.contains("bad.toml") && e.contains("unknown key") && e.contains("temprature"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[md]\nproduction = 3\n"));
        assert!(e.contains("unknown key") && e.contains("production"), "{e}");
        let e = err_of(d.path(), &format!("{ok}temperatures_k = [1573, -5]\n"));
        assert!(e.contains("bad.toml") && e.contains("temperatures_k[1]") && e.contains("-5"), "{e}");
        let e = err_of(d.path(), "output = \"o\"\nsystems = [\"[100-112x]\"]\n");
        assert!(e.contains("bad.toml") && e.contains("systems[0]") && e.contains("bulk"), "{e}");
        let e = err_of(d.path(), "output = \"o\"\nsystems = [\"grain\"]\n");
        assert!(e.contains("systems[0]"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[md]\ndt_fs = 2.0\nsample_every_ps = 0.003\n"));
        assert!(e.contains("md.sample_every_ps"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[analysis]\nwindow_ps = [1.0, 50.0]\n"));
        assert!(e.contains("analysis.window_ps") && e.contains("block"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[bulk]\nvacancy_species = \"Fe\"\n"));
        assert!(e.contains("bulk.vacancy_species"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[md]\nequilibration_ps = -1\n"));
        assert!(e.contains("md.equilibration_ps"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[analysis]\nwindow_reference = \"all_atoms\"\n"));
        assert!(e.contains("analysis.window_reference") && e.contains("linear_growth"), "{e}");
        let e = err_of(d.path(), &format!("{ok}[analysis]\nwindow_criterion = \"linear\"\n"));
        assert!(e.contains("window_criterion") && e.contains("linear_growth"), "{e}");
        load(&write(
            d.path(),
            "lin.toml",
            &format!("{ok}[analysis]\nwindow_criterion = \"linear_growth\"\nwindow_reference = \"all_atoms\"\n"),
        ))
        .unwrap();
    }

    /// The shipped study examples parse and pass the checks.
    #[test]
    fn shipped_examples_load() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/md");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.file_name().unwrap().to_string_lossy().starts_with("gb-diffusion") {
                load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                n += 1;
            }
        }
        assert!(n >= 2);
    }
}
