//! What a sphere and a touching pair cost one thread per step, for the decomposition's work model
//! (`engine::decomposed`, docs/mpi.md "Cuts by modelled work"): resumes checkpoints of
//! `sinter dem press` taken at different densities (spheres still falling, a settling bed, a
//! pressed compact), runs each for STEPS steps on one thread, REPS times in turn, and fits the
//! median time per step of the pair and particle stages over the states by least squares,
//! time = a × spheres + b × touching pairs (what the model can know: between chunks the whole
//! world keeps only the pairs with a state). Prints b / a, the work of a touching pair in
//! spheres.
//!
//!   cargo run --release -p sinterscale-dem --example stage_cost -- CONFIG.toml STEPS REPS CHECKPOINT...

use sinterscale_dem::engine::checkpoint;
use sinterscale_dem::process::press;
use std::path::Path;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 5 {
        eprintln!("usage: stage_cost CONFIG.toml STEPS REPS CHECKPOINT...");
        std::process::exit(2);
    }
    let setup = press::load(Path::new(&a[1]))?;
    let steps: u64 = a[2].parse()?;
    let reps: usize = a[3].parse()?;
    let paths = &a[4..];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    // per state: spheres, mean touching pairs, mean listed pairs, times per step
    let mut rows: Vec<(f64, f64, f64, Vec<f64>)> = paths.iter().map(|_| (0.0, 0.0, 0.0, Vec::new())).collect();
    for _ in 0..reps {
        for (path, row) in paths.iter().zip(rows.iter_mut()) {
            let (mut w, _) = checkpoint::load(Path::new(path), setup.law.clone())?;
            pool.install(|| w.run(1));
            let t0 = w.times;
            let slices = 10;
            let (mut listed, mut touching) = (0.0, 0.0);
            for _ in 0..slices {
                pool.install(|| w.run(steps / slices));
                listed += w.contacts.len() as f64 / slices as f64;
                touching += w.contacts.live.iter().map(|&l| f64::from(l)).sum::<f64>() / slices as f64;
            }
            let t = w.times;
            let busy = (t.pairs + t.particles + t.integrate - t0.pairs - t0.particles - t0.integrate).as_secs_f64();
            (row.0, row.1, row.2) = (w.particles.len() as f64, touching, listed);
            row.3.push(busy / (steps / slices * slices) as f64);
        }
    }
    let (mut snn, mut snt, mut stt, mut sny, mut sty) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (path, (n, touching, listed, times)) in paths.iter().zip(&rows) {
        let y = median(times.clone());
        println!("{path}: {n} spheres, {touching:.0} touching pairs, {listed:.0} listed; pair and particle stages {:.1} µs per step (median of {reps})", y * 1e6);
        snn += n * n;
        snt += n * touching;
        stt += touching * touching;
        sny += n * y;
        sty += touching * y;
    }
    let det = snn * stt - snt * snt;
    if det.abs() > 0.0 {
        let sphere = (sny * stt - sty * snt) / det;
        let pair = (sty * snn - sny * snt) / det;
        println!(
            "fit: {:.2} ns per sphere, {:.2} ns per touching pair: a touching pair is {:.3} spheres",
            sphere * 1e9,
            pair * 1e9,
            pair / sphere
        );
    }
    Ok(())
}
