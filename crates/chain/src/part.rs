//! Stage 7, `part`: the paper's laboratory specimen (a disc 120 mm in diameter) hot-pressed in a
//! rigid die by the finite-element model of `sinter part` with the moduli table of the moduli
//! stage, through the DEM's thermal cycle (heating and hold) at the table's pressure: the density
//! map and the final dimensions of the part. The same part is run once more without die friction:
//! that run is the material point (a uniform field), so the difference between the two is what
//! the die-wall friction does to the part.
//!
//! The specimen's height after cold pressing and its fill density are the chain's choice (the
//! paper names only the diameter): 20 mm high (a disc of aspect 1:6, as hot-pressed discs are),
//! filled at the DEM specimen's density at the start of heating under the same pressure.

use crate::macroscopic::MacroIn;
use crate::pipeline::Stage;
use crate::{Env, FigureRef};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_continuum::case::{ElasticityKind, MaterialSection, ModelKind};
use sinterscale_continuum::part::{self, PartCase, PartSummary};
use sinterscale_continuum::Interpolation;
use sinterscale_core::io::{atomic_write, Table};
use sinterscale_dem::process::hot_press;
use std::fmt::Write as _;
use std::path::Path;

/// The part's shape and mesh ([`crate::case::PartSection`] with its defaults applied).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PartSpec {
    pub radius_m: f64,
    pub height_m: f64,
    pub wall_friction: f64,
    pub elements_radial: usize,
    pub elements_axial: usize,
}

/// One run of the part (with or without friction).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PartRun {
    pub wall_friction: f64,
    /// The run's directory, relative to the stage directory.
    pub dir: String,
    pub mean_relative_density: f64,
    pub min_relative_density: f64,
    pub max_relative_density: f64,
    /// At the hold temperature (the end of the hold, the part still in the die).
    pub height_m: f64,
    pub outer_radius_m: f64,
    /// Where the densest and the least dense elements are: (ρ, r m, z m).
    pub densest: [f64; 3],
    pub least_dense: [f64; 3],
    pub elements: usize,
    pub steps: usize,
    pub wall_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PartOut {
    pub text: String,
    pub spec: PartSpec,
    pub pressure_pa: f64,
    pub hold_temperature_k: f64,
    pub initial_relative_density: f64,
    pub initial_height_m: f64,
    /// The DEM specimen's density at the end of the hold at the same pressure, overall (its
    /// wall layers included) and in its inner cylinder (`relative_density_inner_end_of_hold`).
    pub dem_final_relative_density: f64,
    #[serde(default)]
    pub dem_final_relative_density_inner: Option<f64>,
    /// The moduli table's source ("rve" or "die") and, for the RVE, its die run's density at the
    /// end of the hold at the same pressure (first seed).
    #[serde(default)]
    pub table_source: String,
    #[serde(default)]
    pub rve_final_relative_density: Option<f64>,
    pub with_friction: PartRun,
    pub frictionless: PartRun,
    /// Dimensions after cooling to room temperature (free linear thermal contraction, at the
    /// final density), m.
    pub room_temperature_height_m: f64,
    pub room_temperature_diameter_m: f64,
    pub figures: Vec<FigureRef>,
}

pub struct Part;

impl Stage for Part {
    const NAME: &'static str = "part";
    type Env<'a> = Env<'a>;
    type Input<'a> = MacroIn<'a>;
    type Output = PartOut;

    fn settings(env: &Env, input: &MacroIn) -> Result<Value> {
        Ok(json!({"moduli_stage": input.moduli_hash, "part": env.case.part_spec()}))
    }

    fn run(env: &Env, input: &MacroIn, dir: &Path) -> Result<PartOut> {
        let (moduli, moduli_dir) = (input.moduli, &input.dir);
        let table = moduli_dir.join(&moduli.table);
        let table = std::fs::canonicalize(&table).with_context(|| format!("{}: the moduli table is missing", table.display()))?;
        let spec = env.case.part_spec();
        let cycle = env.case.dem.as_given()?;
        let (t_hold, hold_end) = (cycle.hold_temperature(), cycle.hold.1);
        // the run the table was fitted to: its density at the start of heating fills the die
        let p = moduli.fit_pressure_pa;
        let run = moduli
            .runs
            .iter()
            .find(|r| r.pressure_pa == p)
            .and_then(|r| r.out_dir.as_ref())
            .with_context(|| format!("the moduli stage has no run at its fit pressure {p} Pa"))?;
        let t = Table::read_csv(&moduli_dir.join(run).join("sinter.csv"), &["time_s", "relative_density"], &hot_press::COLUMNS)?;
        let (ts, rho) = (t.column("time_s").unwrap(), t.column("relative_density").unwrap());
        let rho0 = rho[0];
        let dem_final = ts.iter().zip(rho).filter(|(t, _)| **t <= hold_end + 1e-6).map(|(_, r)| r).next_back().unwrap_or(rho0);
        let dem_inner = std::fs::read_to_string(moduli_dir.join(run).join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|j| j["relative_density_inner_end_of_hold"].as_f64())
            .filter(|x| x.is_finite());
        let source = moduli.source.name();
        let rve_final = moduli.rve.as_ref().and_then(|r| {
            r.runs.iter().find(|x| x.pressure_pa == p && x.seed == r.seeds[0]).map(|x| (x.density_start, x.density_end_of_hold))
        });
        // the DEM's thermal cycle up to the end of the hold (the part stays in the die)
        let mut schedule: Vec<[f64; 2]> = cycle.temperature.knots().iter().filter(|(t, _)| *t < hold_end).map(|&(t, y)| [t, y]).collect();
        schedule.push([hold_end, cycle.temperature.eval(hold_end)]);
        let alpha = env.case.card.properties.thermal_expansion.si;
        let material = MaterialSection {
            model: ModelKind::Table,
            eta0_pa_s: None,
            surface_energy_j_m2: None,
            particle_radius_m: None,
            table: Some(table),
            interpolation: Some(Interpolation::Fit),
            initial_neck_radius_over_r: None,
            temperature_scaling: None,
            reference_temperature_k: None,
            activation_energy_kj_mol: None,
            elasticity: Some(ElasticityKind::Rigid),
            youngs_modulus_pa: None,
            poisson_ratio: None,
            // a die case has no thermal strain: the rigid die holds the part's section (docs/part.md);
            // the free contraction on cooling out of the die is applied to the dimensions below
            thermal_expansion_per_k: None,
        };
        let material = toml::to_string(&material).context("writing the part's material section")?;
        let mut runs = Vec::new();
        for (name, mu) in [("with-friction", spec.wall_friction), ("frictionless", 0.0)] {
            let mut text = format!(
                "# The chain's part stage: the laboratory specimen hot-pressed with the moduli table (crates/chain/src/part.rs).\n\
                 [material]\n{material}\n[geometry]\nshape = \"cylinder\"\nradius_m = {:?}\nheight_m = {:?}\n\n\
                 [process]\nkind = \"die\"\npressure_pa = {p:?}\ntemperature_schedule = [",
                spec.radius_m, spec.height_m
            );
            for (i, [a, b]) in schedule.iter().enumerate() {
                let _ = write!(text, "{}[{a:?}, {b:?}]", if i > 0 { ", " } else { "" });
            }
            let _ = write!(
                text,
                "]\nend_time_s = {hold_end:?}\ninitial_relative_density = {rho0:?}\nwall_friction = {mu:?}\n\n\
                 [mesh]\nelements_radial = {}\nelements_axial = {}\n\n[output]\nframes = 20\n",
                spec.elements_radial, spec.elements_axial
            );
            let record = dir.join(format!("{name}.toml"));
            atomic_write(&record, text.as_bytes())?;
            let case = PartCase::load(&record)?;
            (env.say)(&format!("part: {name} (μ = {mu}), {} elements", case.mesh.quads.len()));
            let result = part::run(&case).map_err(|e| anyhow::anyhow!("{}: {e}", record.display()))?;
            let out = dir.join(name);
            part::write_outputs(&case, &result, &out)?;
            runs.push(part_run(&result.summary, mu, name));
        }
        let (fr, nf) = (runs.remove(0), runs.remove(0));
        let cool = (-alpha * (t_hold - 293.15)).exp();
        let mut text = format!(
            "part: the laboratory specimen, {:.0} mm in diameter and {:.0} mm high after cold pressing (ρ0 = {rho0:.4}), hot-pressed at \
             {:.0} MPa through the DEM's cycle to the end of the {:.0} K hold ({:.0} min), moduli table of the moduli stage ({source}), \
             {}×{} elements:\n",
            2e3 * spec.radius_m,
            1e3 * spec.height_m,
            p / 1e6,
            t_hold,
            hold_end / 60.0,
            spec.elements_radial,
            spec.elements_axial
        );
        let _ = writeln!(
            text,
            "  die-wall friction μ = {}: mean ρ {:.4} (min {:.4} at r = {:.1} mm, z = {:.1} mm; max {:.4} at r = {:.1} mm, z = {:.1} mm); \
             height {:.2} mm at {:.0} K, {:.2} mm at room temperature; diameter {:.2} mm at room temperature",
            spec.wall_friction,
            fr.mean_relative_density,
            fr.least_dense[0],
            1e3 * fr.least_dense[1],
            1e3 * fr.least_dense[2],
            fr.densest[0],
            1e3 * fr.densest[1],
            1e3 * fr.densest[2],
            1e3 * fr.height_m,
            t_hold,
            1e3 * fr.height_m * cool,
            2e3 * fr.outer_radius_m * cool
        );
        let _ = write!(
            text,
            "  frictionless (the material point): ρ {:.4} (field spread {:.1e}); the DEM specimen at {:.0} MPa ends at {dem_final:.4} overall",
            nf.mean_relative_density,
            nf.max_relative_density - nf.min_relative_density,
            p / 1e6
        );
        if let Some(x) = dem_inner {
            let _ = write!(text, ", {x:.4} in its inner cylinder (its layers against the cold walls are looser, docs/dem.md)");
        }
        if let Some((a, b)) = rve_final {
            let _ = write!(text, "; the periodic cell's die run from ρ {a:.4} ends at {b:.4}");
        }
        text.push('\n');
        Ok(PartOut {
            text,
            spec,
            pressure_pa: p,
            hold_temperature_k: t_hold,
            initial_relative_density: rho0,
            initial_height_m: spec.height_m,
            dem_final_relative_density: dem_final,
            dem_final_relative_density_inner: dem_inner,
            table_source: source.to_string(),
            rve_final_relative_density: rve_final.map(|x| x.1),
            room_temperature_height_m: fr.height_m * cool,
            room_temperature_diameter_m: 2.0 * fr.outer_radius_m * cool,
            with_friction: fr,
            frictionless: nf,
            figures: vec![
                FigureRef::new(
                    "Relative density of the part's section with die-wall friction (axis on the left)",
                    "with-friction/density-map.png",
                ),
                FigureRef::new("The part's mean density and height against time", "with-friction/history.png"),
            ],
        })
    }
}

fn part_run(s: &PartSummary, mu: f64, dir: &str) -> PartRun {
    PartRun {
        wall_friction: mu,
        dir: dir.to_string(),
        mean_relative_density: s.mean_relative_density,
        min_relative_density: s.min_relative_density,
        max_relative_density: s.max_relative_density,
        height_m: s.height_m,
        outer_radius_m: s.outer_radius_m,
        densest: [s.densest.relative_density, s.densest.r_m, s.densest.z_m],
        least_dense: [s.least_dense.relative_density, s.least_dense.r_m, s.least_dense.z_m],
        elements: s.elements,
        steps: s.steps,
        wall_s: s.wall_s,
    }
}
