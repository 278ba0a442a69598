//! `sinter dem`: the discrete element model of the powder in a die.

use crate::output::Ctx;
use anyhow::{Context, Result};
use clap::Subcommand;
use sinterscale_dem::press;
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
                "dem press: {} particles, dt = {:.3e} s ({:.3} of the Rayleigh time), {} + {} steps, {} threads",
                setup.packing.len(),
                setup.params.dt,
                setup.params.dt / setup.rayleigh_time,
                setup.settle_steps,
                setup.press_steps,
                pool.current_num_threads()
            ));
            let s = pool.install(|| match &resume {
                Some(ck) => press::resume(&setup, ck, &mut |m: &str| ctx.progress(m)),
                None => press::run(&setup, &mut |m: &str| ctx.progress(m)),
            })?;
            let text = format!(
                "{}\n  particles {}, steps {} ({} settle + {} press), {} threads\n  wall {:.3} s, {:.4e} particle-steps/s\n  dt {:.3e} s = {:.3} Rayleigh time = {:.4} Hertz contact time, mass scale {}\n  settled bed top {:.5e} m, final punch height {:.5e} m\n  axial stress {:.5e} Pa, wall stress {:.5e} Pa (ratio {:.4}), bottom stress {:.5e} Pa\n  relative density {:.4} (inner cylinder {:.4}), coordination {:.3}, contacts {} (+{} with walls)\n  quasi-static: kinetic/elastic energy {:.3e}, unbalanced force ratio {:.3e}\n  outputs: {}\n",
                if s.title.is_empty() { "dem press" } else { &s.title },
                s.particles,
                s.steps,
                s.settle_steps,
                s.press_steps,
                s.threads,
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
    }
    Ok(())
}
