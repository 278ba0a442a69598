//! What a sphere and a contact cost one thread per step: resumes checkpoints of `sinter dem press`
//! taken at different densities (a settling bed, a pressed compact), runs each for STEPS steps on
//! one thread, and prints the particle stage's time per sphere and the pair stage's time against
//! the listed and the touching pairs, with a least-squares fit of the pair stage over the states
//! (time per step = a × listed pairs + b × touching pairs). The decomposition's work model
//! (`engine::decomposed`, docs/mpi.md "Balance by modelled work") takes its constant from it.
//!
//!   cargo run --release -p sinterscale-dem --example stage_cost -- CONFIG.toml STEPS CHECKPOINT...

use sinterscale_dem::engine::checkpoint;
use sinterscale_dem::process::press;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        eprintln!("usage: stage_cost CONFIG.toml STEPS CHECKPOINT...");
        std::process::exit(2);
    }
    let setup = press::load(Path::new(&a[1]))?;
    let steps: u64 = a[2].parse()?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    // (listed pairs, touching pairs, pair stage s/step, particle stage s/step per sphere)
    let mut rows = Vec::new();
    for path in &a[3..] {
        let (mut w, _) = checkpoint::load(Path::new(path), setup.law.clone())?;
        pool.install(|| w.run(1));
        let t0 = w.times;
        let (mut listed, mut touching) = (0.0, 0.0);
        let slices = 10;
        for _ in 0..slices {
            pool.install(|| w.run(steps / slices));
            listed += w.contacts.len() as f64;
            touching += w.contacts.live.iter().map(|&l| f64::from(l)).sum::<f64>();
        }
        let (listed, touching) = (listed / slices as f64, touching / slices as f64);
        let n = w.particles.len() as f64;
        let run = (steps / slices * slices) as f64;
        let pairs = (w.times.pairs - t0.pairs).as_secs_f64() / run;
        let particles = (w.times.particles + w.times.integrate - t0.particles - t0.integrate).as_secs_f64() / run;
        println!(
            "{path}: {n} spheres, {listed:.0} listed pairs, {touching:.0} touching; pair stage {:.1} µs/step, particle stage {:.1} ns per sphere-step",
            pairs * 1e6,
            particles / n * 1e9
        );
        rows.push((listed, touching, pairs, particles / n));
    }
    // least squares of pairs = a listed + b touching (two unknowns, no intercept)
    let (mut sxx, mut sxy, mut syy, mut sxt, mut syt) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, t, _) in &rows {
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sxt += x * t;
        syt += y * t;
    }
    let det = sxx * syy - sxy * sxy;
    if rows.len() >= 2 && det.abs() > 0.0 {
        let pa = (sxt * syy - syt * sxy) / det;
        let pb = (syt * sxx - sxt * sxy) / det;
        let sphere = rows.iter().map(|r| r.3).sum::<f64>() / rows.len() as f64;
        println!(
            "fit: {:.2} ns per listed pair, {:.2} ns more per touching pair; particle stage {:.2} ns per sphere (mean)",
            pa * 1e9,
            pb * 1e9,
            sphere * 1e9
        );
        println!("a touching pair (listed + touching) costs {:.3} spheres", (pa + pb) / sphere);
    }
    Ok(())
}
