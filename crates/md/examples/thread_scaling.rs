//! Where two threads lose against one: times the EAM force evaluation and the neighbour-list
//! build on the Cu benchmark's crystal (fcc, a = 3.615 Å, 20³ cells, 32,000 atoms, each displaced
//! by up to ±0.15 Å; `Cu_u3.eam`, cutoff 4.95 Å + skin 1.0 Å) on a pool of one thread and on a
//! pool of two, alternated in one process, so that a change of the machine's load hits both:
//!   SINTERSCALE_SHARED=../shared cargo run --release -p sinterscale-md --example thread_scaling
//! Prints, per repetition, the median of 9 evaluations (and of 5 builds) on each pool and their
//! ratio, and the time of 100 whole NVE steps of 5 fs from the same start on each pool (kicks,
//! drift, the rebuild test and the rebuilds the atoms' motion asks for included: what `sinter md
//! run` times), then the medians of the ratios.
use sinterscale_md::dynamics::{Ensemble, Md};
use sinterscale_md::eam::EamTables;
use sinterscale_md::force::{Eam, Workspace};
use sinterscale_md::lattice::{Lattice, LatticeKind};
use sinterscale_md::neighbor::NeighborList;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let shared = sinterscale_md::shared_dir();
    let pot = shared.join("potentials/Cu_u3.eam");
    let tables = match EamTables::read(&pot) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e} (set SINTERSCALE_SHARED to the shared directory)");
            std::process::exit(2);
        }
    };
    let eam = Eam::for_species(tables, &["Cu".into()]).expect("Cu is in the file");
    let mut sys = Lattice::new(LatticeKind::Fcc, 3.615).build([20, 20, 20], &["Cu".into()], &[63.55]);
    let mut s = 12345u64;
    for x in sys.x.iter_mut().flat_map(|p| p.iter_mut()) {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *x += 0.3 * (((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5);
    }
    let pools: Vec<rayon::ThreadPool> =
        [1, 2].iter().map(|&n| rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("a thread pool")).collect();
    let mut nl = NeighborList::new(eam.cutoff(), 1.0);
    nl.build(&mut sys).expect("a dense crystal builds");
    let mut ws = Workspace::default();
    // the whole steps start from one engine, cloned for each run
    let start = Md::new(sys.clone(), std::sync::Arc::new(eam.clone()), 1.0).expect("a dense crystal starts");
    let (mut force_ratio, mut build_ratio, mut step_ratio) = (Vec::new(), Vec::new(), Vec::new());
    for rep in 1..=5 {
        let mut ms = [[0.0f64; 3]; 2];
        for (k, pool) in pools.iter().enumerate() {
            pool.install(|| {
                let force: Vec<f64> = (0..9)
                    .map(|_| {
                        let t = std::time::Instant::now();
                        eam.compute(&mut sys, &mut nl, &mut ws, false);
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .collect();
                let build: Vec<f64> = (0..5)
                    .map(|_| {
                        let t = std::time::Instant::now();
                        nl.build(&mut sys).expect("a dense crystal builds");
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .collect();
                let mut md = start.clone();
                let t = std::time::Instant::now();
                md.run(&Ensemble::Nve, 0.005, 100, 50, |_| Ok(())).expect("the crystal stays stable");
                ms[k] = [median(force), median(build), t.elapsed().as_secs_f64() * 1e3];
            });
        }
        force_ratio.push(ms[0][0] / ms[1][0]);
        build_ratio.push(ms[0][1] / ms[1][1]);
        step_ratio.push(ms[0][2] / ms[1][2]);
        println!(
            "rep {rep}: force {:.2} ms on 1 thread, {:.2} ms on 2 (x{:.3}); list build {:.2} ms, {:.2} ms (x{:.3}); 100 steps {:.0} ms, {:.0} ms (x{:.3})",
            ms[0][0],
            ms[1][0],
            ms[0][0] / ms[1][0],
            ms[0][1],
            ms[1][1],
            ms[0][1] / ms[1][1],
            ms[0][2],
            ms[1][2],
            ms[0][2] / ms[1][2]
        );
    }
    println!(
        "medians of the ratios: force x{:.3}, list build x{:.3}, 100 steps x{:.3}",
        median(force_ratio),
        median(build_ratio),
        median(step_ratio)
    );
}
