//! Stage 6, `macro`: the continuum die model (`sinter macro`'s material point) with the moduli
//! table of the moduli stage, over each pressure's hold, against the DEM curves (closure across
//! scales). The continuum case is built as a struct; its record is written beside the results.

use crate::moduli::ModuliOut;
use crate::pipeline::Stage;
use crate::{Env, FigureRef};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_continuum::case::{
    Case as ContinuumCase, CaseFile, ElasticityKind, MaterialSection, ModelKind, OutputSection, PathKind, PathSection, SolverSection,
};
use sinterscale_continuum::Interpolation;
use sinterscale_core::densification::Curve;
use sinterscale_core::io::{atomic_write, Table};
use sinterscale_core::plot::{Figure, Series, Style};
use sinterscale_dem::process::hot_press;
use sinterscale_dem::process::rve::COLUMNS as RVE_COLUMNS;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The moduli stage's output and where it lies.
pub struct MacroIn<'a> {
    pub moduli: &'a ModuliOut,
    pub dir: PathBuf,
    /// The moduli stage's inputs hash: the macro stage depends on everything it depended on.
    pub moduli_hash: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MacroRow {
    pub pressure_pa: f64,
    pub initial_relative_density: f64,
    pub continuum_final: f64,
    pub dem_final: f64,
    pub max_abs_difference: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MacroOut {
    pub text: String,
    pub pressures: Vec<MacroRow>,
    pub figures: Vec<FigureRef>,
}

pub struct Macro;

impl Stage for Macro {
    const NAME: &'static str = "macro";
    type Env<'a> = Env<'a>;
    type Input<'a> = MacroIn<'a>;
    type Output = MacroOut;

    fn settings(_env: &Env, input: &MacroIn) -> Result<Value> {
        Ok(json!({"moduli_stage": input.moduli_hash}))
    }

    fn run(env: &Env, input: &MacroIn, dir: &Path) -> Result<MacroOut> {
        let (moduli, moduli_dir) = (input.moduli, &input.dir);
        let table = moduli_dir.join(&moduli.table);
        let table = std::fs::canonicalize(&table).with_context(|| format!("{}: the moduli table is missing", table.display()))?;
        // the hold from the thermal schedule (the same for every pressure of the sweep)
        let cycle = env.case.dem.as_given()?;
        let t_hold_title = cycle.hold_temperature();
        let mut f = Figure::new(
            format!("Macroscopic prediction (continuum, DEM moduli table) vs DEM, hold at {t_hold_title:.0} K"),
            "time in the hold [min]",
            "relative density",
        );
        let mut rows = Vec::new();
        // the runs the table was measured on: the periodic cell's die runs (the first seed), or
        // the die specimen's pressure study
        // (an RVE run is compared up to where it stayed quasi-static, as its moduli were read)
        type Reference<'c> = (f64, PathBuf, &'c [&'c str], f64);
        let (mut text, refs, who): (String, Vec<Reference>, &str) = match &moduli.rve {
            Some(rve) => (
                String::from(
                    "macro: continuum die model with the periodic cell's moduli table, against its die runs over each hold \
                     (up to where a run stayed quasi-static):\n",
                ),
                rve.runs
                    .iter()
                    .filter(|r| r.seed == rve.seeds[0])
                    .map(|r| (r.pressure_pa, moduli_dir.join(&r.csv), &RVE_COLUMNS[..], r.moduli_until_s))
                    .collect(),
                "RVE",
            ),
            None => (
                String::from("macro: continuum die model with the moduli table of the highest pressure, over each hold:\n"),
                moduli
                    .runs
                    .iter()
                    .filter_map(|r| {
                        Some((
                            r.pressure_pa,
                            moduli_dir.join(r.out_dir.as_ref()?).join("sinter.csv"),
                            &hot_press::COLUMNS[..],
                            f64::INFINITY,
                        ))
                    })
                    .collect(),
                "DEM",
            ),
        };
        for (k, (p, csv, columns, until)) in refs.into_iter().enumerate() {
            let t = Table::read_csv(&csv, &["time_s", "temperature_k", "relative_density", "stage"], columns)?;
            let (ts, temps, rho) = (t.column("time_s").unwrap(), t.column("temperature_k").unwrap(), t.column("relative_density").unwrap());
            let hold: Vec<usize> = (0..ts.len()).filter(|&i| cycle.row_stage(ts[i]) == 2 && ts[i] <= until + 1e-9).collect();
            let (Some(&i0), Some(&i1)) = (hold.first(), hold.last()) else { continue };
            if i1 == i0 {
                let _ = writeln!(text, "  {:>5.1} MPa: the {who} run left the quasi-static state before the hold; not compared", p / 1e6);
                continue;
            }
            let (t0, t_hold, rho0, dur) = (ts[i0], temps[i0], rho[i0], ts[i1] - ts[i0]);
            let case = CaseFile {
                material: MaterialSection {
                    model: ModelKind::Table,
                    eta0_pa_s: None,
                    surface_energy_j_m2: None,
                    particle_radius_m: None,
                    table: Some(table.clone()),
                    interpolation: Some(Interpolation::Fit),
                    initial_neck_radius_over_r: None,
                    temperature_scaling: None,
                    reference_temperature_k: None,
                    activation_energy_kj_mol: None,
                    elasticity: Some(ElasticityKind::Rigid),
                    youngs_modulus_pa: None,
                    poisson_ratio: None,
                    thermal_expansion_per_k: Some(env.case.card.properties.thermal_expansion.si),
                },
                path: PathSection {
                    kind: PathKind::Die,
                    pressure_pa: Some(p),
                    pressure_schedule: None,
                    initial_relative_density: rho0,
                    end_time_s: dur,
                    temperature_k: Some(t_hold),
                    temperature_schedule: None,
                    axial_control: None,
                    axial_strain_rate_per_s: None,
                    axial_strain_rate_schedule: None,
                },
                solver: SolverSection { time_step_s: Some((dur / 400.0).max(1e-3)), theta: None },
                output: OutputSection::default(),
            };
            let record = dir.join(format!("die-{}MPa.toml", p / 1e6));
            atomic_write(&record, toml::to_string(&case).context("writing the continuum case's record")?.as_bytes())?;
            let c = ContinuumCase::from_file(case, &record)?;
            let rec = c.run().map_err(|e| anyhow::anyhow!("{}: {e}", record.display()))?;
            let cont = Curve {
                time_s: rec.iter().map(|x| x.time_s).collect(),
                relative_density: rec.iter().map(|x| x.relative_density).collect(),
            };
            let dev = hold.iter().map(|&i| (cont.at(ts[i] - t0) - rho[i]).abs()).fold(0.0, f64::max);
            let end = cont.at(dur);
            text.push_str(&format!(
                "  {:>5.1} MPa: ρ {:.4} → continuum {:.4}, {who} {:.4}; largest |Δρ| over {:.0} min of the hold {:.4}\n",
                p / 1e6,
                rho0,
                end,
                rho[i1],
                dur / 60.0,
                dev
            ));
            rows.push(MacroRow {
                pressure_pa: p,
                initial_relative_density: rho0,
                continuum_final: end,
                dem_final: rho[i1],
                max_abs_difference: dev,
            });
            f.add(
                Series::new(
                    format!("{who} {:.0} MPa", p / 1e6),
                    hold.iter().map(|&i| ((ts[i] - t0) / 60.0, rho[i])).collect(),
                    Style::Points,
                )
                .color(k),
            );
            f.add(
                Series::new(
                    format!("continuum {:.0} MPa", p / 1e6),
                    cont.time_s.iter().zip(&cont.relative_density).map(|(a, b)| (a / 60.0, *b)).collect(),
                    Style::Line,
                )
                .color(k),
            );
        }
        f.save(&dir.join("macro"))?;
        Ok(MacroOut {
            text,
            pressures: rows,
            figures: vec![FigureRef::new(
                if moduli.rve.is_some() {
                    "Macroscopic prediction with the periodic cell's moduli table vs its die runs"
                } else {
                    "Macroscopic prediction with the DEM moduli table vs the DEM runs"
                },
                "macro.png",
            )],
        })
    }
}
