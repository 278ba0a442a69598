//! `sinter dem`: the discrete element model of the powder in a die.

use crate::output::Ctx;
use anyhow::{Context, Result};
use clap::Subcommand;
use sinterscale_dem::process::config::DieConfig;
use sinterscale_dem::process::{calibrate, hot_press, press};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Cmd {
    #[command(verbatim_doc_comment)]
    /// Cold pressing in a die: pack (or read) the powder, settle it, press it with the punch.
    ///
    /// The TOML config (unknown keys are errors; every length in m, stress in Pa) gives the
    /// material card and overrides, the die radius, the particles (an `x y z r` file, or a count
    /// and a size distribution: mono, uniform, normal, log_normal, or a measured table), the
    /// contact (Hertz-Mindlin friction, restitution, damping), the time step (fixed, or a
    /// fraction of the Rayleigh time), mass scaling, gravity, skin, settling steps, and the punch
    /// (servo to a pressure or a schedule P(t), constant velocity, or a force). Writes
    /// OUT/press.csv (time series), OUT/particles.pvd with VTK frames, OUT/checkpoint.bin and
    /// OUT/summary.json. Progress goes to stderr.
    ///
    /// Built with `--features mpi`, `mpirun -np N sinter dem press …` spreads the steps over N
    /// ranks by domain decomposition (slabs along the die axis; rank 0 writes; docs/mpi.md).
    ///
    /// Example: sinter dem press examples/dem/press-paper-30mpa.toml --json
    ///          sinter dem press examples/dem/bench-liggghts.toml --threads 1
    ///          sinter dem press CONFIG.toml --resume dem-press/checkpoint.bin
    Press {
        /// The press config (TOML).
        config: PathBuf,
        /// Output directory (overrides output.dir).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (overrides time.threads; the result does not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// Run only this many settling steps (overrides settle.steps; for quick checks).
        #[arg(long)]
        settle_steps: Option<u64>,
        /// Run only this many pressing steps (overrides press.steps; for quick checks).
        #[arg(long)]
        press_steps: Option<u64>,
        /// Resume from a checkpoint of this config (e.g. OUT/checkpoint.bin, written at the end and
        /// every output.checkpoint_every steps); the result is bit for bit the uninterrupted run's.
        #[arg(long)]
        resume: Option<PathBuf>,
    },
    #[command(verbatim_doc_comment)]
    /// Hot pressing: cold pressing, then heating under pressure, hold, optional cooling/unloading,
    /// with the viscoelastic sintering contact above T_start (docs/model.md §2.3).
    ///
    /// The TOML config has the sections of `sinter dem press` (packing, contact, cold pressing)
    /// plus [sinter]: the thermal cycle (initial_temperature_k, heating_rate_k_min,
    /// hold_temperature_k, hold_min, cooling_rate_k_min, or temperature_schedule = [[t_s, T_K]]),
    /// the pressure (pressure_pa or pressure_schedule = [[t_s, P_pa]]; pressures_pa = [...] makes
    /// a sweep, one run per pressure into OUT/p-<MPa>MPa), d0b_m2_s and q_kj_mol (default: the
    /// card's gb_diffusion), t_start_k, dt_s with automatic mass scaling, outputs. Writes
    /// OUT/sinter.csv, OUT/press.csv, OUT/density.{png,svg}, OUT/stress.{png,svg}, VTK frames
    /// (OUT/particles.pvd, with neck radii), OUT/checkpoint.bin and OUT/summary.json.
    ///
    /// Example: sinter dem sinter examples/dem/sinter-paper-30mpa.toml --json
    ///          sinter dem sinter examples/dem/sinter-pressure-study.toml
    ///          sinter dem sinter CONFIG.toml --d0b 1.24e-5 --out run-d0-1.24e-5
    ///          sinter dem sinter CONFIG.toml --resume dem-sinter/checkpoint.bin
    Sinter {
        /// The sinter config (TOML).
        config: PathBuf,
        /// Output directory (overrides output.dir).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (overrides time.threads; the result does not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// Override D0b of the grain-boundary diffusivity, m²/s.
        #[arg(long)]
        d0b: Option<f64>,
        /// Override the packing seed (particles.seed) of a generated packing.
        #[arg(long)]
        seed: Option<u64>,
        /// Resume the thermal cycle from a checkpoint of this config written during the cycle
        /// (OUT/checkpoint.bin, every sinter.checkpoint_every_s); the result is bit for bit the
        /// uninterrupted run's, sinter.csv included.
        #[arg(long)]
        resume: Option<PathBuf>,
    },
    #[command(verbatim_doc_comment)]
    /// Fit D0b to a measured densification curve with the DEM in the loop (docs/model.md §2.7).
    ///
    /// The cold-pressed compact is made once; each trial D0b reruns the thermal cycle of the
    /// config. The cost is the sum of squared differences at the measured times of the
    /// densification from the first point (--fit densification, the default) or of the relative
    /// density (--fit density); ln D0b is bracketed downhill from the start and refined by golden
    /// section. Then --specimens − 1 more packings (seeds SEED + 1000 k) run at the optimum: the
    /// estimate is the ensemble of all specimens, and the 95 % interval holds both the residuals'
    /// part and the specimen-to-specimen spread (Student's t, K − 1 degrees of freedom).
    /// The curve: a CSV with `time_s,relative_density` (time from the start of heating), or a
    /// hot-press log `time_s,temperature_k,punch_displacement_m,force_n` converted with
    /// --die-diameter, --powder-mass, the card's theoretical density and --final-height (the
    /// specimen height at the last log row). Lines starting with # are comments. Writes
    /// OUT/calibration.json and OUT/calibration.{png,svg} (measured vs simulated). Built with
    /// the `mpi` feature, `mpirun -np N` spreads the specimens' pressings and the runs that do not
    /// wait on each other over the ranks, with the serial result bit for bit (docs/mpi.md).
    ///
    /// Example: sinter dem calibrate examples/dem/sinter-paper-30mpa.toml --measured examples/data/nial-synthetic-curve.csv --json
    Calibrate {
        /// The sinter config (TOML).
        config: PathBuf,
        /// The measured curve (CSV).
        #[arg(long)]
        measured: PathBuf,
        /// Output directory (default OUT of the config + "-calibration").
        #[arg(long)]
        out: Option<PathBuf>,
        /// Starting D0b, m²/s (default 1.24e-5, the paper's value before its fit).
        #[arg(long, default_value_t = 1.24e-5)]
        d0_start: f64,
        /// Search bracket for D0b, m²/s.
        #[arg(long, default_value_t = 1e-7)]
        d0_min: f64,
        #[arg(long, default_value_t = 1e-2)]
        d0_max: f64,
        /// Tolerance on ln D0b.
        #[arg(long, default_value_t = 0.01)]
        tol: f64,
        /// Specimens (packings) in the ensemble and the interval; 1: the residuals' interval only.
        #[arg(long, default_value_t = 6)]
        specimens: usize,
        /// What is fitted: `densification` (from the first point) or `density`.
        #[arg(long, value_enum, default_value = "densification")]
        fit: FitArg,
        /// Hot-press log: die diameter (m), powder mass (kg), final specimen height (m).
        #[arg(long)]
        die_diameter: Option<f64>,
        #[arg(long)]
        powder_mass: Option<f64>,
        #[arg(long)]
        final_height: Option<f64>,
        /// Override the packing seed of the simulated specimen.
        #[arg(long)]
        seed: Option<u64>,
        #[arg(long)]
        threads: Option<usize>,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum FitArg {
    Densification,
    Density,
}

impl From<FitArg> for calibrate::CurveFit {
    fn from(f: FitArg) -> Self {
        match f {
            FitArg::Densification => calibrate::CurveFit::Densification,
            FitArg::Density => calibrate::CurveFit::Density,
        }
    }
}

fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if let Some(t) = threads {
        anyhow::ensure!(t >= 1, "--threads {t}: expected at least 1");
    }
    rayon::ThreadPoolBuilder::new().num_threads(threads.unwrap_or(0)).build().context("starting the worker threads")
}

fn sinter_text(s: &hot_press::SinterSummary) -> String {
    let w = &s.stage_wall_s;
    let inner = |x: Option<f64>| x.map_or_else(|| "empty: the column is thinner than its margins".to_string(), |v| format!("{v:.4}"));
    format!(
        "{}\n  particles {}, threads {}{}, D0b {:.4e} m²/s, Q {:.1} kJ/mol\n  wall {:.2} s: settle {:.2}, press {:.2}, heating {:.2}, hold {:.2}, cooling {:.2}\n  cold pressing: {} steps at dt {:.3e} s (mass scale {}), green density {:.4} (inner {:.4})\n  cycle: {} steps at dt {:.3e} s, mass scale {:.3e} (k_max {:.3e} N/m), punch mass {:.3e} kg\n  relative density: start of hold {:.4} (inner {}), end of hold {:.4} (inner {}), final {:.4}\n  shrinkage {:.4}, neck a/r {:.4}, largest density drop in the hold {:.2e}\n  quasi-static: kinetic/elastic ≤ {:.3e}, unbalanced force ratio ≤ {:.3e}, pressure error in the hold ≤ {:.3e}\n{}  outputs: {}\n",
        if s.title.is_empty() { "dem sinter" } else { &s.title },
        s.particles,
        s.threads,
        if s.ranks > 1 { format!(" on each of {} ranks", s.ranks) } else { String::new() },
        s.d0b_m2_s,
        s.q_j_mol / 1e3,
        s.wall_s,
        w.settle_s,
        w.press_s,
        w.heating_s,
        w.hold_s,
        w.cooling_s,
        s.press_steps,
        s.press_dt_s,
        s.press_mass_scale,
        s.green_density,
        s.green_density_inner,
        s.sinter_steps,
        s.sinter_dt_s,
        s.sinter_mass_scale,
        s.stiffness_estimate_n_m,
        s.punch_mass_kg,
        s.relative_density_hold_start,
        inner(s.relative_density_inner_hold_start),
        s.relative_density_end_of_hold,
        inner(s.relative_density_inner_end_of_hold),
        s.relative_density_final,
        s.shrinkage_final,
        s.neck_radius_over_r_final,
        s.hold_max_density_drop,
        s.max_kinetic_to_elastic_energy,
        s.max_unbalanced_force_ratio,
        s.max_pressure_error_hold,
        match s.quasi_static_from_s {
            Some(t) => format!(
                "  adaptive step from t = {t:.0} s: substep ≥ {:.3e} s ({} changes); there kinetic/elastic ≤ {:.3e}, unbalanced ≤ {:.3e}\n",
                s.sinter_dt_min_s, s.step_changes, s.max_kinetic_to_elastic_energy_controlled, s.max_unbalanced_force_ratio_controlled
            ),
            None => String::new(),
        },
        s.out_dir.display()
    )
}

fn sinter_setup(config: &std::path::Path, seed: Option<u64>) -> Result<hot_press::SinterSetup> {
    let mut cfg: DieConfig = DieConfig::load(config)?;
    if let Some(s) = seed {
        cfg.particles.seed = s;
    }
    Ok(hot_press::setup(cfg, config)?)
}

pub fn run(cmd: Cmd, ctx: &Ctx) -> Result<()> {
    match cmd {
        Cmd::Press { config, out, threads, settle_steps, press_steps, resume } => {
            let mut setup = press::load(&config)?;
            if let Some(o) = out {
                setup.out_dir = o;
            }
            if let Some(s) = settle_steps {
                setup.settle_steps = s;
            }
            if let Some(s) = press_steps {
                setup.press_steps = s;
            }
            let threads = threads.or(setup.threads);
            if let Some(t) = threads {
                anyhow::ensure!(t >= 1, "--threads {t}: expected at least 1");
            }
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.unwrap_or(0)).build().context("starting the worker threads")?;
            ctx.progress(&format!(
                "dem press: {} particles, dt = {:.3e} s ({:.3} of the Rayleigh time), {} + {} steps, threads {}",
                setup.packing.len(),
                setup.params.dt,
                setup.params.dt / setup.rayleigh_time,
                setup.settle_steps,
                setup.press_steps,
                pool.current_num_threads()
            ));
            // under `mpirun -np N` the steps are spread over the ranks (domain decomposition)
            let ranks = sinterscale_core::ranks::current();
            // every rank measures the same whole world: rank 0 tells the progress
            let mut say = |m: &str| {
                if ranks.is_root() {
                    ctx.progress(m)
                }
            };
            let s = pool.install(|| match &resume {
                Some(ck) => press::resume_on(&setup, ck, ranks, &mut say),
                None => press::run_on(&setup, ranks, &mut say),
            })?;
            let text = format!(
                "{}\n  particles {}, steps {} ({} settle + {} press), threads {}{}\n  wall {:.3} s, {:.4e} particle-steps/s\n  dt {:.3e} s = {:.3} Rayleigh time = {:.4} Hertz contact time, mass scale {}\n  settled bed top {:.5e} m, final punch height {:.5e} m\n  axial stress {:.5e} Pa, wall stress {:.5e} Pa (ratio {:.4}), bottom stress {:.5e} Pa\n  relative density {:.4} (inner cylinder {:.4}), coordination {:.3}, contacts {} (+{} with walls)\n  quasi-static: kinetic/elastic energy {:.3e}, unbalanced force ratio {:.3e}\n  outputs: {}\n",
                if s.title.is_empty() { "dem press" } else { &s.title },
                s.particles,
                s.steps,
                s.settle_steps,
                s.press_steps,
                s.threads,
                if s.ranks > 1 { format!(" on each of {} ranks", s.ranks) } else { String::new() },
                s.wall_s,
                s.particle_steps_per_s,
                s.dt_s,
                s.dt_over_rayleigh,
                s.dt_over_hertz,
                s.mass_scale,
                s.settled_top_m,
                s.final_punch_height_m,
                s.axial_stress_pa,
                s.wall_stress_pa,
                s.wall_stress_ratio,
                s.bottom_stress_pa,
                s.relative_density,
                s.relative_density_inner,
                s.coordination,
                s.contacts,
                s.wall_contacts,
                s.kinetic_to_elastic_energy,
                s.unbalanced_force_ratio,
                s.out_dir.display()
            );
            ctx.report(&text, &serde_json::to_value(&s)?);
        }
        Cmd::Sinter { config, out, threads, d0b, seed, resume } => {
            let mut setup = sinter_setup(&config, seed)?;
            if let Some(o) = out {
                setup.press.out_dir = o;
            }
            if let Some(d) = d0b {
                anyhow::ensure!(d > 0.0 && d.is_finite(), "--d0b {d}: expected a positive number");
                setup.law.params.material.gb_diffusion.d0_m2_s = d;
            }
            let pool = pool(threads.or(setup.press.threads))?;
            // under `mpirun -np N` each run's steps are spread over the ranks (domain
            // decomposition); every rank measures the same whole world: rank 0 tells the progress
            let ranks = sinterscale_core::ranks::current();
            let mut say = |m: &str| {
                if ranks.is_root() {
                    ctx.progress(m)
                }
            };
            if let Some(ck) = resume {
                anyhow::ensure!(
                    setup.sweep.is_empty(),
                    "--resume: {} is a pressure sweep; resume one run of it with its own config (OUT/p-<MPa>MPa)",
                    config.display()
                );
                let s = pool.install(|| hot_press::resume_on(&setup, &ck, ranks, &mut say))?;
                ctx.report(&sinter_text(&s), &serde_json::to_value(&s)?);
                return Ok(());
            }
            let runs = setup.runs();
            let mut summaries = Vec::new();
            let mut text = String::new();
            for r in &runs {
                say(&format!(
                    "dem sinter: {} particles, threads {}, cycle {:.0} s, into {}",
                    r.press.packing.len(),
                    pool.current_num_threads(),
                    r.duration,
                    r.press.out_dir.display()
                ));
                let s = pool.install(|| hot_press::run_on(r, ranks, &mut say))?;
                text.push_str(&sinter_text(&s));
                summaries.push(s);
            }
            if summaries.len() == 1 {
                ctx.report(&text, &serde_json::to_value(&summaries[0])?);
            } else {
                let sweep = serde_json::json!({ "pressures_pa": setup.sweep, "runs": summaries });
                if ranks.is_root() {
                    sinterscale_core::io::write_json(&setup.press.out_dir.join("sweep.json"), &sweep)?;
                }
                ctx.report(&text, &sweep);
            }
        }
        Cmd::Calibrate {
            config,
            measured,
            out,
            d0_start,
            d0_min,
            d0_max,
            tol,
            specimens,
            fit,
            die_diameter,
            powder_mass,
            final_height,
            seed,
            threads,
        } => {
            let mut setup = sinter_setup(&config, seed)?;
            let mut die_cfg: DieConfig = DieConfig::load(&config)?;
            if let Some(s) = seed {
                die_cfg.particles.seed = s;
            }
            anyhow::ensure!(specimens >= 1, "--specimens {specimens}: expected at least 1");
            anyhow::ensure!(
                specimens == 1 || die_cfg.particles.file.is_none(),
                "{}: --specimens {specimens} needs generated packings (particles.count and distribution); this config reads particles.file: give --specimens 1",
                config.display()
            );
            let out = out.unwrap_or_else(|| PathBuf::from(format!("{}-calibration", setup.press.out_dir.display())));
            setup.press.out_dir = out.join("press");
            anyhow::ensure!(setup.sweep.is_empty(), "{}: calibrate takes a single run (no sinter.pressures_pa sweep)", config.display());
            let card = sinterscale_core::material::MaterialCard::load(&toml_card(&config)?)?;
            let curve = read_curve(&measured, die_diameter, powder_mass, final_height, card.properties.theoretical_density.si)?;
            // every setting is checked before the specimen is pressed
            calibrate::check_settings(std::slice::from_ref(&curve), d0_start, (d0_min, d0_max), tol).map_err(|m| {
                anyhow::anyhow!("{}: calibration settings (--d0-start, --d0-min, --d0-max, --tol): {m}", measured.display())
            })?;
            let pool = pool(threads.or(setup.press.threads))?;
            let t0 = std::time::Instant::now();
            let base_seed = die_cfg.particles.seed;
            let seeds: Vec<u64> = (0..specimens as u64).map(|k| base_seed.wrapping_add(1000 * k)).collect();
            // under `mpirun -np N` the specimens' pressings and the runs that do not wait on each
            // other are spread over the ranks (the result is the serial one); rank 0 writes
            let ranks = sinterscale_core::ranks::current();
            let all = pool
                .install(|| {
                    calibrate::press_spread(specimens, ranks, &setup.law, |j| {
                        let specimen = if j == 0 {
                            hot_press::press_stage(&setup, &mut |m: &str| ctx.progress(m))
                                .map(|pressed| calibrate::Specimen { seed: base_seed, pressed })
                        } else {
                            calibrate::press_specimen(&die_cfg, &config, seeds[j], &out, &mut |m: &str| ctx.progress(m))
                        };
                        specimen.map_err(|e| e.to_string())
                    })
                })
                .map_err(|m| anyhow::anyhow!("{}: pressing the calibration's specimens: {m}", config.display()))?;
            let (result, sims) = pool
                .install(|| {
                    calibrate::calibrate_d0b(
                        &setup,
                        &all,
                        &curve,
                        d0_start,
                        (d0_min, d0_max),
                        tol,
                        fit.into(),
                        &out,
                        ranks,
                        &mut |m: &str| ctx.progress(m),
                    )
                })
                .map_err(|m| anyhow::anyhow!("{}: calibration failed: {m}", measured.display()))?;
            if !ranks.is_root() {
                return Ok(());
            }
            // the fitted specimen's curve at the optimum of its own fit (the last run of it)
            let x_first = result.specimens.as_ref().map_or(result.d0_m2_s, |s| s.ln_d0_first_specimen.exp());
            let sim = sims.iter().rev().find(|l| l.0 == x_first).map(|l| l.1.clone()).unwrap_or_default();
            let mut fig =
                sinterscale_core::plot::Figure::new("calibration of D0b", "time from the start of heating [min]", "relative density");
            fig.add(sinterscale_core::plot::Series::new(
                "measured",
                curve.time_s.iter().zip(&curve.relative_density).map(|(t, y)| (t / 60.0, *y)).collect(),
                sinterscale_core::plot::Style::Points,
            ));
            fig.add(sinterscale_core::plot::Series::new(
                format!("DEM, D0b = {x_first:.4e} m²/s (specimen {base_seed}, its own fit)"),
                sim.time_s.iter().zip(&sim.relative_density).map(|(t, y)| (t / 60.0, *y)).collect(),
                sinterscale_core::plot::Style::Line,
            ));
            // the other specimens at that D0b: the spread the interval carries
            for (k, (_, c)) in sims.iter().rev().take(specimens - 1).rev().enumerate() {
                fig.add(sinterscale_core::plot::Series::new(
                    format!("specimen {}", seeds[k + 1]),
                    c.time_s.iter().zip(&c.relative_density).map(|(t, y)| (t / 60.0, *y)).collect(),
                    sinterscale_core::plot::Style::Line,
                ));
            }
            let (png, svg) = fig.save(&out.join("calibration"))?;
            // What a curve at the hold temperature fixes, whatever Q is paired with D0b.
            let t_hold = setup.temperature.points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let q = setup.law.params.material.gb_diffusion.q_j_mol;
            let d_hold = |d0: f64| sinterscale_core::arrhenius::Arrhenius::new(d0, q).eval(t_hold);
            let json = serde_json::json!({
                "d0b_m2_s": result.d0_m2_s,
                "d0b_ci95_m2_s": [result.d0_ci95_m2_s.0, result.d0_ci95_m2_s.1],
                "ln_d0b_standard_error": result.ln_d0_se,
                "fit": result.fit,
                "optimizer_tolerance_ln": result.tolerance_ln,
                "specimens": result.specimens,
                "hold_temperature_k": t_hold,
                "d_gb_at_hold_m2_s": d_hold(result.d0_m2_s),
                "d_gb_at_hold_ci95_m2_s": [d_hold(result.d0_ci95_m2_s.0), d_hold(result.d0_ci95_m2_s.1)],
                "q_j_mol": setup.law.params.material.gb_diffusion.q_j_mol,
                "rms_residual": result.rms_residual,
                "points": result.points,
                "dem_runs": result.runs,
                "wall_s": t0.elapsed().as_secs_f64(),
                "history_ln_d0_ssr": result.history,
                "measured": measured,
                "plot": [png, svg],
                "out_dir": out,
            });
            sinterscale_core::io::write_json(&out.join("calibration.json"), &json)?;
            let text = format!(
                "calibration of D0b against {} ({} specimens, fit: {:?})\n  D0b = {:.5e} m²/s, 95 % interval [{:.5e}, {:.5e}] m²/s (with Q = {:.0} kJ/mol: D_gb({:.0} K) = {:.4e} m²/s)\n  rms residual {:.3e} over {} points, {} DEM runs, wall {:.1} s\n  outputs: {}\n",
                measured.display(),
                specimens,
                result.fit,
                result.d0_m2_s,
                result.d0_ci95_m2_s.0,
                result.d0_ci95_m2_s.1,
                q / 1e3,
                t_hold,
                d_hold(result.d0_m2_s),
                result.rms_residual,
                result.points,
                result.runs,
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            ctx.report(&text, &json);
        }
    }
    Ok(())
}

/// The material card named in a config (for the theoretical density of a hot-press log).
fn toml_card(config: &std::path::Path) -> Result<String> {
    let cfg: DieConfig = DieConfig::load(config)?;
    Ok(cfg.material.card)
}

/// A measured curve: `time_s,relative_density`, or a hot-press log
/// `time_s,temperature_k,punch_displacement_m,force_n` (converted to relative density); every
/// point checked by the library's reader.
fn read_curve(
    path: &std::path::Path,
    die_diameter: Option<f64>,
    powder_mass: Option<f64>,
    final_height: Option<f64>,
    theoretical_density: f64,
) -> Result<calibrate::Curve> {
    let log = match (die_diameter, powder_mass, final_height) {
        (Some(d), Some(m), Some(h)) => {
            for (v, flag) in [(d, "--die-diameter"), (m, "--powder-mass"), (h, "--final-height")] {
                anyhow::ensure!(v > 0.0 && v.is_finite(), "{flag} {v}: expected a positive number");
            }
            Some(calibrate::HotPressLog {
                die_diameter_m: d,
                powder_mass_kg: m,
                final_height_m: h,
                theoretical_density_kg_m3: theoretical_density,
            })
        }
        // (a density curve needs none of them; a log is refused by the reader, naming all three)
        _ => None,
    };
    Ok(calibrate::read_measured(path, log.as_ref())?)
}
