//! Times the neighbour-list build on the Cu benchmark's crystal (fcc, a = 3.615 Å, 20³ cells,
//! 32,000 atoms, cutoff 4.95 Å + skin 1.0 Å), each atom displaced by up to ±0.15 Å:
//!   RAYON_NUM_THREADS=1 cargo run --release -p sinterscale-md --example neighbor_build
//! Prints the pairs and the median and fastest of 15 builds. Compare two commits by building this
//! example at each and alternating the binaries: one run is at the mercy of the machine's load.
use sinterscale_md::lattice::{Lattice, LatticeKind};
use sinterscale_md::neighbor::NeighborList;

fn main() {
    let mut sys = Lattice::new(LatticeKind::Fcc, 3.615).build([20, 20, 20], &["Cu".into()], &[63.55]);
    let mut s = 12345u64;
    for x in sys.x.iter_mut().flat_map(|p| p.iter_mut()) {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *x += 0.3 * (((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5);
    }
    let mut nl = NeighborList::new(4.95, 1.0);
    nl.build(&mut sys).expect("a dense crystal builds");
    let mut ms: Vec<f64> = (0..15)
        .map(|_| {
            let t = std::time::Instant::now();
            nl.build(&mut sys).expect("a dense crystal builds");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    println!("{} pairs; build {:.2} ms median, {:.2} ms fastest of 15", nl.pairs(), ms[7], ms[0]);
}
