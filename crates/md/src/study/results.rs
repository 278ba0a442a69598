//! What the study's runs produce: D estimates per species and region ([`Series`]), one finished
//! run ([`RunResult`], its `result.json`), and the relaxed bicrystal kept between runs
//! ([`GbInfo`]).

use super::config::{AnalysisConfig, MdConfig};
use crate::gb::ScanPoint;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// An estimate in m²/s.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Est {
    pub value: f64,
    pub std_error: f64,
}

/// D of one species in one region at one temperature.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Series {
    pub species: String,
    /// `gb` (boundary slab), `interior` (grain interiors) or `bulk`.
    pub region: String,
    pub dimensionality: usize,
    pub d_inst_m2_s: Est,
    pub d_avg_m2_s: Est,
    pub plateau_a2: f64,
    /// δ·D_inst for the boundary slab, m³/s.
    pub delta_d_m3_s: Option<f64>,
    /// Bulk: D_inst · c_v^eq / c_v^MD, m²/s.
    pub d_vacancy_corrected_m2_s: Option<f64>,
    /// 95 % interval of D_inst (Student's t with blocks − 1 degrees of freedom), m²/s.
    #[serde(default)]
    pub ci95_m2_s: Option<[f64; 2]>,
}

/// How a run's window of lags was chosen and what the MSD does over it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WindowInfo {
    /// `auto` (the diffusive window of the reference series) or `fixed` (`analysis.window_ps`).
    pub mode: String,
    /// The series the window was chosen (auto) or assessed (fixed) on: `gb all` or `bulk all`.
    pub reference: String,
    pub regime: crate::msd::Regime,
    /// The criterion the window was chosen or assessed by (`analysis.window_criterion`).
    #[serde(default)]
    pub criterion: crate::msd::Criterion,
    /// Smallest and largest local slope d ln MSD/d ln t over the window.
    pub local_slope_range: [f64; 2],
    /// Smallest and largest local dMSD/dt over the window relative to the window's slope
    /// (null in results written before 2026-12-24).
    #[serde(default)]
    pub growth_range: Option<[f64; 2]>,
    /// MSD increase over the window, Å² (one atomic jump is ~6 Å²).
    pub msd_increment_a2: f64,
    /// D_inst of the reference series over the window's two geometric halves: (window [ps], D [m²/s]).
    pub window_scan: Vec<([f64; 2], Est)>,
}

/// One finished run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    pub system: String,
    pub t_k: f64,
    pub atoms: usize,
    pub frames: usize,
    pub production_ps: f64,
    pub window_ps: [f64; 2],
    pub blocks: usize,
    pub boundary_z_a: Option<[f64; 2]>,
    pub box_a: [f64; 3],
    pub mean_temperature_k: f64,
    /// Grain-B minus grain-A in-plane displacement over the production (sliding), Å.
    pub grain_sliding_a: Option<[f64; 2]>,
    pub vacancy_fraction: Option<f64>,
    /// Mean box lengths over the second half of the NPT equilibration (Å) and the number of
    /// samples (every 10 steps; kept across a restart in the run's samples.json).
    #[serde(default)]
    pub npt_mean_box_a: Option<[f64; 3]>,
    #[serde(default)]
    pub npt_box_samples: usize,
    pub series: Vec<Series>,
    /// How the window of lags was chosen, its regime and how D moves within it.
    #[serde(default)]
    pub window: Option<WindowInfo>,
    /// δ·D_gb from the in-plane MSD of all atoms over both boundaries' area, m³/s.
    #[serde(default)]
    pub delta_d_all_atoms_m3_s: Option<Est>,
    pub msd_csv: PathBuf,
    pub wall_s: f64,
    /// The settings the run was made and analysed with (a changed `[analysis]` re-analyses the
    /// stored frames; a changed `[md]` is refused).
    pub md: MdConfig,
    pub analysis: AnalysisConfig,
    /// The cell's settings (`[bicrystal]` for a boundary, `[bulk]` for the bulk block): a
    /// finished run made with others is refused, not reused (absent in results of before
    /// 2026-12-24, which are taken as they are).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bicrystal: Option<super::config::BicrystalConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk: Option<super::config::BulkConfig>,
    /// The engine that ran the MD when not sinterscale's own (`lammps (CMD)`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<String>,
}

/// The relaxed bicrystal kept between runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GbInfo {
    pub boundary: String,
    pub a0_a: f64,
    pub e_coh_ev: f64,
    pub gamma_gb_j_m2: f64,
    pub shift_a: [f64; 2],
    pub area_a2: f64,
    pub atoms: usize,
    pub removed: usize,
    pub counts_ni_al: [usize; 2],
    pub gb_vacancies: usize,
    pub max_strain: f64,
    pub box_a: [f64; 3],
    pub boundary_z_a: [f64; 2],
    pub grain_of_id: Vec<u8>,
    pub orientation_a: [[i64; 3]; 3],
    pub orientation_b: [[i64; 3]; 3],
    pub scan: Vec<ScanRow>,
    /// The `[bicrystal]` settings it was made with (a cached structure made with others is
    /// refused, not reused; absent in caches of before 2026-12-24).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub made_with: Option<super::config::BicrystalConfig>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScanRow {
    pub shift_a: [f64; 2],
    pub atoms: usize,
    pub gamma_j_m2: f64,
}

impl From<&ScanPoint> for ScanRow {
    fn from(p: &ScanPoint) -> Self {
        ScanRow { shift_a: p.shift_a, atoms: p.atoms, gamma_j_m2: p.gamma_j_m2 }
    }
}
