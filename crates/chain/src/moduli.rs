//! Stage 5, `moduli`: the pressure study (the paper's Fig. 7) with the calibrated card's
//! diffusivity, the viscous moduli over the hold and the last 150 K of heating (normalised to
//! the hold temperature), their collapse across pressures, and the die specimen's moduli table
//! fitted to the highest pressure ([`crate::moduli_study`]); then, by default, the same
//! pressures on the die path of a periodic cell ([`crate::moduli_rve`], docs/rve.md), whose
//! table is the material's and is what `macro` and `part` get (`[moduli] source`).

use crate::moduli_rve::{rve_study, ClosureRow, RveStudyOptions, TableSource};
use crate::moduli_study::{self, ModuliConfig};
use crate::pipeline::Stage;
use crate::{Env, FigureRef};
use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_continuum::dem_series::{Collapse, NeckCollapse};
use sinterscale_continuum::ModuliFit;
use sinterscale_core::io::Table;
use sinterscale_core::material::MaterialCard;
use sinterscale_core::plot::{Figure, Series, Style};
use sinterscale_dem::process::hot_press;
use sinterscale_dem::process::rve::RveSetup;
use std::path::{Path, PathBuf};

/// One pressure's run, with paths relative to the stage directory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModuliRun {
    pub pressure_pa: f64,
    pub samples: usize,
    pub csv: String,
    pub out_dir: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModuliOut {
    pub text: String,
    pub hold_temperature_k: f64,
    pub eta_ref_pa_s: f64,
    pub runs: Vec<ModuliRun>,
    pub collapse: Option<Collapse>,
    pub collapse_on_neck: Option<NeckCollapse>,
    pub fit_pressure_pa: f64,
    pub fit: ModuliFit,
    pub skorokhod_eta0_pa_s: f64,
    /// The moduli table handed to `macro` and `part`, relative to the stage directory: the
    /// RVE's (`rve/moduli-table-rve.csv`) or the die specimen's (`moduli-table.csv`).
    pub table: String,
    /// Where `table` comes from.
    pub source: TableSource,
    /// The die specimen's table (relative), whichever is handed on.
    pub die_table: String,
    /// The periodic cell's study (with `source = "rve"`).
    pub rve: Option<RveOut>,
    pub figures: Vec<FigureRef>,
}

/// The periodic cell's die-path study in the chain (the whole study is `rve/moduli-rve.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RveOut {
    pub particles: usize,
    pub seeds: Vec<u64>,
    pub runs: Vec<RveRunOut>,
    pub all_quasi_static: bool,
    pub eta_v_spread_median: Option<f64>,
    pub eta_s_spread_median: Option<f64>,
    /// The material point with the RVE table against each RVE die run (docs/rve.md).
    pub closure: Vec<ClosureRow>,
    pub wall_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RveRunOut {
    pub name: String,
    pub pressure_pa: f64,
    pub seed: u64,
    pub density_start: f64,
    pub density_end_of_hold: f64,
    pub quasi_static: bool,
    pub max_kinetic_to_elastic_in_windows: f64,
    pub max_unbalanced_in_windows: f64,
    /// Where the moduli were read up to (the hold's end, or the last quasi-static row).
    pub moduli_until_s: f64,
    /// The run's `rve.csv`, relative to the stage directory.
    pub csv: String,
}

pub struct Moduli;

impl Stage for Moduli {
    const NAME: &'static str = "moduli";
    type Env<'a> = Env<'a>;
    /// The calibrated material card.
    type Input<'a> = MaterialCard;
    type Output = ModuliOut;

    fn settings(env: &Env, card: &MaterialCard) -> Result<Value> {
        let c = env.case;
        let law = card.gb_diffusion.law();
        let rve = (c.moduli_source() == TableSource::Rve).then(|| c.moduli_rve());
        Ok(
            json!({"sinter": c.dem.text, "d0": law.d0_m2_s, "q": law.q_j_mol, "p": c.moduli_pressures(), "w": c.moduli_window_s(), "constants": crate::pipeline::dem_constants(card),
                  "rve": rve.map(|r| json!({"n": r.particles, "seeds": r.seeds, "mu": r.packing_friction}))}),
        )
    }

    fn run(env: &Env, card: &MaterialCard, dir: &Path) -> Result<ModuliOut> {
        let case = env.case;
        let mut s = case.dem.setup_card(card, dir, "sinter.toml", &dir.join("runs"), 0, true)?;
        s.law.params.material.gb_diffusion = card.gb_diffusion.law();
        s.sweep = case.moduli_pressures();
        // The end of heating (from 150 K below the hold) joins the hold, normalised to the hold
        // temperature, so that the pressures' density ranges overlap.
        let t_hold = s.hold_temperature();
        let mc = ModuliConfig {
            format_version: 1,
            sinter: PathBuf::from("sinter.toml"),
            reuse: true,
            window_s: case.moduli_window_s(),
            min_temperature_k: Some(t_hold - 150.0),
            fit_pressure_pa: None,
            output: PathBuf::from("."),
            rve: None,
            parallel_runs: None,
        };
        let v = env.pool.install(|| moduli_study::study(&s, &mc, dir, env.say))?;
        // The pressure study's densification curves.
        let mut f = Figure::new("Relative density, pressure study (DEM)", "time from the start of heating [min]", "relative density");
        for (k, r) in v.runs.iter().enumerate() {
            if let Some(od) = &r.out_dir {
                let t = Table::read_csv(&od.join("sinter.csv"), &["time_s", "relative_density"], &hot_press::COLUMNS)?;
                let pts =
                    t.column("time_s").unwrap().iter().zip(t.column("relative_density").unwrap()).map(|(a, b)| (a / 60.0, b)).collect();
                f.add(Series::new(format!("{:.0} MPa", r.pressure_pa / 1e6), pts, Style::Line).color(k));
            }
        }
        f.save(&dir.join("pressure-study"))?;
        // Paths relative to the stage directory (it is renamed when the stage completes).
        let rel = |p: &Path| p.strip_prefix(dir).unwrap_or(p).display().to_string();
        let final_dir = dir.with_file_name(dir.file_name().unwrap_or_default().to_string_lossy().trim_end_matches(".partial"));
        let mut text = v.text.clone();
        let mut figures = vec![
            FigureRef::new("Evolution of the relative density for different pressures (the paper's Fig. 7)", "pressure-study.png"),
            FigureRef::new("Bulk viscous modulus vs relative density, pressures and Skorokhod (normalised by η_ref)", "eta_v.png"),
            FigureRef::new("Shear viscous modulus vs relative density, pressures and Skorokhod (normalised by η_ref)", "eta_s.png"),
        ];
        // The periodic cell: the same material, contact law, sizes and cycle, with the calibrated
        // diffusivity, on the die path at the study's pressures.
        let (mut table, mut rve) = (rel(&v.table), None);
        if case.moduli_source() == TableSource::Rve {
            let record = dir.join("sinter.toml");
            let mut setup = RveSetup::load(&record, case.moduli_rve(), &record, dir.join("rve"))?;
            setup.source.law.params.material.gb_diffusion = card.gb_diffusion.law();
            let opts = RveStudyOptions {
                window_s: case.moduli_window_s(),
                min_temperature_k: Some(t_hold - 150.0),
                reuse: true,
                parallel_runs: 2,
                decompose: false,
            };
            let r = env.pool.install(|| rve_study(&setup, &opts, &dir.join("rve"), env.say))?;
            let Some(tp) = &r.table else {
                anyhow::bail!(
                    "the periodic cell's die runs gave fewer than 3 density bins of moduli (failed: {:?}); \
                     give [moduli] source = \"die\" to use the die specimen's table",
                    r.failed_runs.iter().map(|f| format!("{}: {}", f.name, f.error)).collect::<Vec<_>>()
                );
            };
            table = rel(tp);
            text.push_str(&r.text);
            figures.push(FigureRef::new(
                "Bulk viscous modulus vs relative density: periodic cell (RVE, die path), die specimen, Skorokhod (normalised by η_ref)",
                "rve/eta_v-rve.png",
            ));
            figures.push(FigureRef::new(
                "Shear viscous modulus vs relative density: periodic cell (RVE, die path), die specimen, Skorokhod (normalised by η_ref)",
                "rve/eta_s-rve.png",
            ));
            rve = Some(RveOut {
                particles: setup.rve.particles,
                seeds: setup.rve.seeds.clone(),
                runs: r
                    .runs
                    .iter()
                    .map(|x| RveRunOut {
                        name: x.name.clone(),
                        pressure_pa: x.pressure_pa,
                        seed: x.seed,
                        density_start: x.density_start,
                        density_end_of_hold: x.density_end_of_hold,
                        quasi_static: x.quasi_static,
                        max_kinetic_to_elastic_in_windows: x.max_kinetic_to_elastic_in_windows,
                        max_unbalanced_in_windows: x.max_unbalanced_in_windows,
                        moduli_until_s: x.moduli_until_s,
                        csv: format!("rve/{}/rve.csv", x.name),
                    })
                    .collect(),
                all_quasi_static: r.all_quasi_static,
                eta_v_spread_median: r.die_eta_v_spread_median,
                eta_s_spread_median: r.die_eta_s_spread_median,
                closure: r.closure.clone(),
                wall_s: r.wall_s,
            });
        }
        Ok(ModuliOut {
            text: text.replace(&dir.display().to_string(), &final_dir.display().to_string()),
            hold_temperature_k: v.hold_temperature_k,
            eta_ref_pa_s: v.eta_ref_pa_s,
            runs: v
                .runs
                .iter()
                .map(|r| ModuliRun {
                    pressure_pa: r.pressure_pa,
                    samples: r.samples,
                    csv: rel(&r.csv),
                    out_dir: r.out_dir.as_deref().map(rel),
                })
                .collect(),
            collapse: v.collapse,
            collapse_on_neck: v.collapse_on_neck,
            fit_pressure_pa: v.fit_pressure_pa,
            fit: v.fit,
            skorokhod_eta0_pa_s: v.skorokhod_eta0_pa_s,
            table,
            source: case.moduli_source(),
            die_table: rel(&v.table),
            rve,
            figures,
        })
    }
}
