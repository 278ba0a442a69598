//! The periodic cell spread over ranks (engine/decomposed.rs with a periodic world): slabs along
//! the box's longest edge, the first and last neighbours across the boundary, the cuts following
//! the box's strain, and the box's stress summed over the ranks every step. Ranks are threads of
//! this process (`sinterscale_core::ranks::Local`, the collectives MPI gives `sinter` under
//! mpirun), against the whole world run on one rank.

mod common;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sinterscale_core::ranks::{Local, Ranks};
use sinterscale_dem::engine::checkpoint;
use sinterscale_dem::engine::decomposed::Spread;
use sinterscale_dem::{HertzMindlin, World};

/// The periodic gas of tests/periodic.rs, stretched by 1.2 along x (the cut axis) and stirred: 400
/// spheres of 3–5 µm at random velocities of up to 5 m/s (true masses: the largest impact's
/// overlap is ~10 % of a radius, its contact time ~80 steps) in a box compressed by its
/// stress-controlled edges (σ = −2 MPa on x and y) and a strain rate on z. The spheres fly across
/// the cuts and the box's faces and collide.
fn gas(seed: u64) -> World<HertzMindlin> {
    let mut w = common::periodic_gas(seed, 1.2, -1e5, 1.0);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for v in w.particles.vel.iter_mut() {
        *v = 5.0 * DVec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) / 3f64.sqrt();
    }
    w
}

fn copy(w: &World<HertzMindlin>) -> World<HertzMindlin> {
    checkpoint::from_bytes(&checkpoint::to_bytes(w, &serde_json::Value::Null), w.law.clone()).unwrap().0
}

/// What the comparison reads of a world after a run, by sphere id.
struct Seen {
    pos: Vec<DVec3>,
    force: Vec<DVec3>,
    lengths: DVec3,
    stress: [[f64; 3]; 3],
    density: f64,
    /// Each chunk's wrapped x of every sphere (by id), to count the crossings of the box's face.
    xs: Vec<Vec<f64>>,
    lost: u64,
    migrations: u64,
}

/// `chunks` chunks of `steps` steps, with the whole world gathered after each (the RVE's rows),
/// on `size` thread ranks (1: the world's own `run`); every rank's view.
fn spread_run(w: &World<HertzMindlin>, size: usize, chunks: usize, steps: u64) -> Vec<Seen> {
    let team = Local::team(size);
    std::thread::scope(|s| {
        let hs: Vec<_> = team
            .iter()
            .map(|r| {
                s.spawn(move || {
                    let mut mine = copy(w);
                    let mut spread = Spread::new();
                    let (mut xs, mut migrations) = (Vec::new(), 0);
                    for _ in 0..chunks {
                        migrations += spread.run(&mut mine, steps, r as &dyn Ranks).migrations;
                        spread.sync(&mut mine, r as &dyn Ranks);
                        let l = mine.cell.as_ref().unwrap().lengths.x;
                        xs.push(by_id(&mine, |i| mine.particles.pos[i].x.rem_euclid(l)));
                    }
                    let c = mine.cell.clone().unwrap();
                    Seen {
                        pos: by_id(&mine, |i| mine.particles.pos[i]),
                        force: by_id(&mine, |i| mine.particles.force[i]),
                        lengths: c.lengths,
                        stress: c.stress,
                        density: mine.relative_density(),
                        xs,
                        lost: mine.lost_states,
                        migrations,
                    }
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

fn by_id<T>(w: &World<HertzMindlin>, f: impl Fn(usize) -> T) -> Vec<T> {
    let mut order: Vec<usize> = (0..w.particles.len()).collect();
    order.sort_by_key(|&i| w.particles.id[i]);
    order.into_iter().map(f).collect()
}

/// The largest position difference (m, minimum image in the box) and force difference (of the
/// largest force), and the box's relative length and stress differences (of its largest stress).
fn gaps(a: &Seen, b: &Seen) -> [f64; 4] {
    let fmax = a.force.iter().map(|f| f.length()).fold(0.0, f64::max);
    let l = a.lengths;
    let dx = a
        .pos
        .iter()
        .zip(&b.pos)
        .map(|(p, q)| sinterscale_dem::engine::cell::minimum_image(*p - *q, l, l.recip()).length())
        .fold(0.0, f64::max);
    let df = a.force.iter().zip(&b.force).map(|(p, q)| (*p - *q).length() / fmax).fold(0.0, f64::max);
    let dl = ((a.lengths - b.lengths) / a.lengths).abs().max_element();
    let smax = a.stress.iter().flatten().map(|s| s.abs()).fold(0.0, f64::max);
    let ds = a.stress.iter().flatten().zip(b.stress.iter().flatten()).map(|(p, q)| (p - q).abs() / smax).fold(0.0, f64::max);
    [dx, df, dl, ds]
}

/// After one step the forces and the box's stress on 2, 3 and 4 ranks (4: a grid of 2 × 2 bricks,
/// its halo wrapped across two faces) are the whole world's to
/// round-off (the sums run in another order); over a run of 3,000 steps in 30 chunks, with list
/// rebuilds, migrations, and spheres crossing the box's face along the cut axis (from the last
/// slab into the first and back), the spheres, the box's edges and its stress stay with the whole
/// world's within 100 times the drift of a one-ulp shift of one centre (the gas's collisions
/// amplify any round-off: the control says by how much), and no contact state is lost.
#[test]
fn a_periodic_cell_on_several_ranks_is_the_whole_worlds() {
    let base = gas(3);
    // one step from a state with contacts: forces and stress at round-off
    let mut warm = copy(&base);
    warm.run(1500);
    let touching = warm.contacts.out.iter().filter(|o| o.h > 0.0).count();
    println!("touching after 1500 steps: {touching}, rho {}", warm.relative_density());
    assert!(touching > 10, "contacts formed");
    let one = spread_run(&warm, 1, 1, 1).remove(0);
    let lengths = warm.cell.as_ref().unwrap().lengths;
    let grid = sinterscale_dem::engine::domain::Grid::even_periodic(&warm.particles.pos, lengths, 4);
    assert_eq!(grid.dims, vec![2, 2], "4 ranks of this box: {grid:?}");
    for size in [2usize, 3, 4] {
        for (rank, seen) in spread_run(&warm, size, 1, 1).iter().enumerate() {
            let g = gaps(&one, seen);
            println!(
                "{size} ranks, rank {rank}, 1 step: position {:.1e} m, force {:.1e}, box {:.1e}, stress {:.1e}",
                g[0], g[1], g[2], g[3]
            );
            assert!(g[0] < 1e-18 && g[1] < 1e-12 && g[2] < 1e-15 && g[3] < 1e-12, "{size} ranks, 1 step: {g:?}");
        }
    }
    // the long run and its control
    let (chunks, steps) = (50, 100);
    let whole = spread_run(&base, 1, chunks, steps).remove(0);
    let mut shifted = copy(&base);
    let x = &mut shifted.particles.pos[17].x;
    *x = f64::from_bits(x.to_bits() + 1);
    let control = gaps(&whole, &spread_run(&shifted, 1, chunks, steps).remove(0));
    println!(
        "one-ulp control, {} steps: position {:.1e} m, force {:.1e}, box {:.1e}, stress {:.1e}",
        chunks as u64 * steps,
        control[0],
        control[1],
        control[2],
        control[3]
    );
    assert!(control[1] > 0.0 && control[1] < 1e-3, "the control moves, and stays small over this run: {control:?}");
    let rho0 = base.relative_density();
    assert!(whole.density > rho0 + 0.02, "the gas was compressed: ρ {rho0} → {}", whole.density);
    for size in [2usize, 3, 4] {
        let seen = spread_run(&base, size, chunks, steps);
        for (rank, s) in seen.iter().enumerate() {
            let g = gaps(&whole, s);
            println!(
                "{size} ranks, rank {rank}: position {:.1e} m, force {:.1e}, box {:.1e}, stress {:.1e}; {} migrations",
                g[0], g[1], g[2], g[3], s.migrations
            );
            for k in 0..4 {
                assert!(g[k] <= 100.0 * control[k] + 1e-30, "{size} ranks, rank {rank}: {g:?} against the control's {control:?}");
            }
            assert_eq!(s.lost, 0, "{size} ranks: contact states lost");
            assert!(s.migrations > 10, "{size} ranks: spheres cross the cuts ({} migrations)", s.migrations);
            // crossings of the face x = 0 (x = L): a wrapped x that jumps by over half the box
            let l = s.lengths.x;
            let crossings: usize = s.xs.windows(2).map(|w| w[0].iter().zip(&w[1]).filter(|(a, b)| (*a - *b).abs() > 0.5 * l).count()).sum();
            assert!(crossings > 3, "{size} ranks: spheres cross the box's face along the cut axis ({crossings})");
            assert_eq!(s.xs, seen[0].xs, "{size} ranks: every rank gathers the same world");
        }
    }
}
