//! Step rate on a dense state: resumes a checkpoint of `sinter dem press` (e.g. the end of the
//! LIGGGHTS benchmark) and runs N steps with 1 and with 2 threads, printing particle-steps/s and
//! whether the two runs agree bit for bit.
//!
//!   cargo run --release -p sinterscale-dem --example dense_rate -- CONFIG.toml CHECKPOINT [STEPS]

use sinterscale_dem::{checkpoint, press};
use std::path::Path;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: dense_rate CONFIG.toml CHECKPOINT [STEPS]");
        std::process::exit(2);
    }
    let setup = press::load(Path::new(&a[1]))?;
    let steps: u64 = a.get(3).map(|s| s.parse()).transpose()?.unwrap_or(10_000);
    let mut finals = Vec::new();
    for threads in [1usize, 2] {
        let (mut w, _) = checkpoint::load(Path::new(&a[2]), setup.law.clone())?;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        let t0 = Instant::now();
        pool.install(|| w.run(steps));
        let s = t0.elapsed().as_secs_f64();
        let n = w.particles.len();
        println!(
            "{threads} thread(s): {steps} steps of {n} particles in {s:.3} s = {:.4e} particle-steps/s; pairs {}, stages {}",
            n as f64 * steps as f64 / s,
            w.contacts.len(),
            w.times.as_json()
        );
        finals.push(checkpoint::to_bytes(&w, &serde_json::Value::Null));
    }
    println!("1 and 2 threads bit-for-bit identical: {}", finals[0] == finals[1]);
    Ok(())
}
