//! The DEM step spread over ranks by domain decomposition (engine/decomposed.rs), with ranks that
//! are threads of this process (`sinterscale_core::ranks::Local`, the collectives MPI gives
//! `sinter` under mpirun): the ghosts' exchange and the migrations at the rebuilds against the
//! whole world run on one rank.

mod common;

use common::{add_servo, column};
use sinterscale_core::ranks::{Local, Ranks};
use sinterscale_dem::engine::checkpoint;
use sinterscale_dem::engine::decomposed::{grid_for, run_spread, Spread, SpreadStats};
use sinterscale_dem::{HertzMindlin, World};

/// The 300-sphere column of tests/domain.rs, settled and pressed towards 30 MPa for 10,000 steps.
fn pressed() -> World<HertzMindlin> {
    let mut w = column(300, 30e-6, 0.3, 0.3, 14);
    w.run(15_000);
    add_servo(&mut w, 30e6);
    w.run(10_000);
    w
}

/// An exact copy of a world (through its checkpoint bytes: a resumed run is the uninterrupted one,
/// bit for bit, tests/config.rs).
fn copy(w: &World<HertzMindlin>) -> World<HertzMindlin> {
    let bytes = checkpoint::to_bytes(w, &serde_json::Value::Null);
    checkpoint::from_bytes(&bytes, w.law.clone()).unwrap().0
}

/// A copy of `w` on each rank (the same input read by every rank) advanced by `chunks` calls of `steps` steps each on `size` thread ranks; every rank's
/// world afterwards, and rank 0's statistics of each call. `keep`: one decomposition kept from
/// chunk to chunk ([`Spread`], the whole world gathered after each, as a hot pressing runs), else
/// a new one at each ([`run_spread`], as a cold pressing runs).
fn spread(w: &World<HertzMindlin>, size: usize, chunks: usize, steps: u64, keep: bool) -> (Vec<World<HertzMindlin>>, Vec<SpreadStats>) {
    let team = Local::team(size);
    let out: Vec<(World<HertzMindlin>, Vec<SpreadStats>)> = std::thread::scope(|s| {
        let hs: Vec<_> = team
            .iter()
            .map(|r| {
                s.spawn(move || {
                    let (mut mine, mut kept) = (copy(w), Spread::new());
                    let r = r as &dyn Ranks;
                    let stats = (0..chunks)
                        .map(|_| {
                            if !keep {
                                return run_spread(&mut mine, steps, r);
                            }
                            let st = kept.run(&mut mine, steps, r);
                            kept.sync(&mut mine, r);
                            st
                        })
                        .collect();
                    (mine, stats)
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let stats = out[0].1.clone();
    (out.into_iter().map(|e| e.0).collect(), stats)
}

fn by_id(w: &World<HertzMindlin>, id: u32) -> usize {
    w.particles.id.iter().position(|&x| x == id).expect("sphere present")
}

fn settled_evaluated() -> World<HertzMindlin> {
    let mut w = column(300, 30e-6, 0.3, 0.3, 14);
    w.run(5000);
    w.compute_forces();
    w
}

fn largest(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, f64::max)
}

/// The largest distance between the same sphere in two worlds, and the largest force difference
/// relative to the largest force of `a`.
fn differences(a: &World<HertzMindlin>, b: &World<HertzMindlin>) -> (f64, f64) {
    let fmax = largest(a.particles.force.iter().map(|f| f.length()));
    let (mut dx, mut df) = (0.0f64, 0.0f64);
    for i in 0..a.particles.len() {
        let k = by_id(b, a.particles.id[i]);
        dx = dx.max((a.particles.pos[i] - b.particles.pos[k]).length());
        df = df.max((a.particles.force[i] - b.particles.force[k]).length() / fmax);
    }
    (dx, df)
}

/// Every rank holds the same whole world after a spread run.
fn all_alike(worlds: &[World<HertzMindlin>]) -> bool {
    worlds.iter().all(|w| {
        w.particles == worlds[0].particles
            && w.states_by_id() == worlds[0].states_by_id()
            && w.die.punch.as_ref().map(|p| (p.z, p.force)) == worlds[0].die.punch.as_ref().map(|p| (p.z, p.force))
    })
}

/// On 2, 3 and 4 ranks (slabs, and 2 × 2 bricks; of 3 slabs the first and the last do not touch,
/// and their messages go to the touching slab only) the pressed column's step is the whole
/// world's: after one step the forces
/// agree to round-off (the pair sums run in another order: measured 2e-15 of the largest force),
/// after 1,000 steps to 1e-8 (measured 1.3e-10), and the punch (servo-controlled from the force
/// summed over the ranks) stands where the whole world's does. A granular assembly amplifies
/// round-off: the control, a one-ulp shift of one centre on one rank, grows to 2e-10 over the
/// same 1,000 steps; the layouts' differences must stay within 100 times it (they are of its size:
/// a layout is a perturbation at round-off). The test prints both.
#[test]
fn the_ghosts_give_every_rank_the_whole_worlds_step() {
    let base = pressed();
    let control = {
        let (mut serial, mut shifted) = (copy(&base), copy(&base));
        let x = &mut shifted.particles.pos[17].x;
        *x = f64::from_bits(x.to_bits() + 1);
        serial.run(1000);
        shifted.run(1000);
        let (dx, df) = differences(&serial, &shifted);
        println!("one-ulp control, 1000 steps: force {df:.2e} of the largest, position {dx:.2e} m");
        assert!(df > 0.0, "the control moves");
        df
    };
    for (steps, tol) in [(1u64, 1e-12), (1000, 1e-8)] {
        let mut serial = copy(&base);
        serial.run(steps);
        for size in [2, 3, 4] {
            let (worlds, stats) = spread(&base, size, 1, steps, false);
            assert!(all_alike(&worlds), "{size} ranks hold different worlds");
            let w = &worlds[0];
            assert_eq!(w.particles.len(), serial.particles.len());
            assert_eq!((w.step, w.time), (serial.step, serial.time));
            let (dx, df) = differences(&serial, w);
            println!("{size} ranks, {steps} steps: force {df:.2e} of the largest, position {dx:.2e} m");
            assert!(df < tol && dx < tol * 4e-6, "{size} ranks, {steps} steps: force {df:e}, position {dx:e} m");
            if steps == 1000 {
                assert!(df < 100.0 * control, "{size} ranks: {df:e} against the one-ulp control's {control:e}");
            }
            let (p, q) = (serial.die.punch.as_ref().unwrap(), w.die.punch.as_ref().unwrap());
            assert!(((p.force - q.force) / p.force).abs() < tol && (p.z - q.z).abs() < tol * 4e-6, "punch {:?} against {:?}", q, p);
            assert_eq!(stats[0].lost_states, 0);
            assert!(stats[0].ghosts > 30, "a slab of this column has ghosts: {}", stats[0].ghosts);
            // 2 slabs and 2 × 2 bricks all touch (one all-to-all a step); of 3 slabs the
            // lowest touches the middle one only, so the messages go to the touching slabs
            // alone (and the heads by an all-gather)
            assert_eq!(stats[0].neighbours, if size == 3 { 1 } else { size - 1 }, "{size} ranks: rank 0's neighbours");
            assert_eq!(stats[0].migrations_among, 0, "{size} ranks: no rebuild in this pressed column");
        }
    }
}

/// Spheres that cross a cut during a run carry their contact histories: on 4 ranks of the
/// settling column, spheres migrate at the rebuilds, and afterwards every contact state, those
/// of the pairs whose spheres changed owner included, equals the whole world's to 1e-9 of the
/// largest spring. The check can fail: the same run with the crossing pairs' springs reset ends
/// with springs far from the whole world's.
#[test]
fn spheres_crossing_a_cut_keep_their_contact_history() {
    let steps = 1000;
    let size = 4;
    let start = settled_evaluated();
    // the engine's grid (this column's 4 ranks: 2 × 2 bricks)
    let cuts = grid_for(&start, size);
    assert_eq!(cuts.dims, vec![2, 2]);
    let mut serial = copy(&start);
    serial.run(steps);
    let (worlds, stats) = spread(&start, size, 1, steps, false);
    let w = &worlds[0];
    assert!(stats[0].migrations >= 5 && stats[0].rebuilds >= 5, "{stats:?}");
    assert_eq!(stats[0].lost_states, 0);
    let owner = |v: &World<HertzMindlin>, id: u32| cuts.owner(v.particles.pos[by_id(v, id)]);
    let (mine, whole) = (w.states_by_id(), serial.states_by_id());
    assert_eq!(mine.iter().map(|k| k.ids).collect::<Vec<_>>(), whole.iter().map(|k| k.ids).collect::<Vec<_>>());
    let before: Vec<[u32; 2]> = start.states_by_id().iter().map(|k| k.ids).collect();
    // pairs in contact throughout whose spheres changed owner
    let crossed: Vec<[u32; 2]> =
        mine.iter().map(|k| k.ids).filter(|ids| before.contains(ids) && ids.iter().any(|&id| owner(&start, id) != owner(w, id))).collect();
    assert!(!crossed.is_empty(), "no pair in contact crossed a cut");
    let smax = largest(whole.iter().map(|k| k.state.xi.length()));
    let ds = largest(mine.iter().zip(&whole).map(|(a, b)| (a.state.xi - b.state.xi).length())) / smax;
    assert!(ds < 1e-9, "springs differ by {ds:e} of the largest");
    // the control: the crossing pairs' springs lost at the start
    let mut forgetful = copy(&start);
    let states: Vec<_> = forgetful.states_by_id().into_iter().filter(|k| !crossed.contains(&k.ids)).collect();
    let all: Vec<usize> = (0..forgetful.particles.len()).collect();
    forgetful = forgetful.sub_world(&all, &states);
    forgetful.run(steps);
    let lost = forgetful.states_by_id();
    let worst = largest(crossed.iter().map(|ids| {
        let a = whole.iter().find(|k| k.ids == *ids).unwrap().state.xi;
        lost.iter().find(|k| k.ids == *ids).map_or(a.length(), |k| (k.state.xi - a).length())
    })) / smax;
    assert!(worst > 1e-3, "the control should lose the history: {worst:e}");
}

/// Of 3 slabs of the settling column the first touches the middle one only, and so its spheres
/// and contact states migrate to the middle slab alone at every rebuild (not to every rank): the
/// thread ranks' transport checks that nothing goes to or comes from the slab it does not touch,
/// and the run ends with the whole world's contacts and springs (to 1e-9 of the largest).
#[test]
fn migrations_go_to_the_touching_slabs_only() {
    let (steps, size) = (1000, 3);
    let start = settled_evaluated();
    assert_eq!(grid_for(&start, size).dims, vec![3], "3 slabs");
    let mut serial = copy(&start);
    serial.run(steps);
    let (worlds, stats) = spread(&start, size, 1, steps, false);
    let s = stats[0];
    println!("3 slabs, {steps} steps: {s:?}");
    assert_eq!(s.neighbours, 1, "the lowest slab touches the middle one only");
    assert!(s.migrations >= 5 && s.rebuilds >= 5, "{s:?}");
    assert_eq!(s.migrations_among, s.rebuilds, "every rebuild's migration to the touching slabs only: {s:?}");
    assert_eq!(s.lost_states, 0);
    let (mine, whole) = (worlds[0].states_by_id(), serial.states_by_id());
    assert_eq!(mine.iter().map(|k| k.ids).collect::<Vec<_>>(), whole.iter().map(|k| k.ids).collect::<Vec<_>>());
    let smax = largest(whole.iter().map(|k| k.state.xi.length()));
    let ds = largest(mine.iter().zip(&whole).map(|(a, b)| (a.state.xi - b.state.xi).length())) / smax;
    assert!(ds < 1e-9, "springs differ by {ds:e} of the largest");
}

/// While the column settles on 5 thread ranks in chunks of 500 steps (as a hot pressing runs,
/// the whole world gathered after each), the work drains to the lower slabs and the cuts are placed
/// again; then spheres go to slabs beyond the ones their slab touched, and that migration goes to
/// every rank (the touching slabs alone would lose them: the thread ranks' transport checks that
/// nothing goes to another). Every sphere and contact state arrives, and the column settles as on
/// one rank.
#[test]
fn a_migration_beyond_the_touching_slabs_goes_to_every_rank() {
    let (size, chunks, steps) = (5, 10, 500);
    let start = column(300, 30e-6, 0.3, 0.3, 14);
    assert_eq!(grid_for(&start, size).dims, vec![size], "slabs");
    let mut serial = copy(&start);
    serial.run(chunks as u64 * steps);
    let (worlds, stats) = spread(&start, size, chunks, steps, true);
    assert!(all_alike(&worlds), "ranks hold different worlds");
    let sum = |f: fn(&SpreadStats) -> u64| stats.iter().map(f).sum::<u64>();
    let (among, to_all, lost) = (sum(|s| s.migrations_among), sum(|s| s.migrations_to_all), sum(|s| s.lost_states));
    let w = &worlds[0];
    let height = |v: &World<HertzMindlin>| v.particles.pos.iter().map(|x| x.z).sum::<f64>() / v.particles.len() as f64;
    println!(
        "5 slabs: {among} migrations to the touching slabs, {to_all} to every rank; mean height {:.4e} m, one rank {:.4e} m",
        height(w),
        height(&serial)
    );
    let ids = |v: &World<HertzMindlin>| {
        let mut i = v.particles.id.clone();
        i.sort_unstable();
        i
    };
    assert_eq!(ids(w).len(), ids(&serial).len(), "every sphere arrives");
    assert_eq!(ids(w), ids(&serial), "every sphere arrives");
    assert_eq!(lost, 0);
    assert_eq!(w.states_by_id().len(), serial.states_by_id().len());
    assert!(to_all >= 1 && among >= 1, "both transports: {among} and {to_all}");
    // the layout's round-off grows in the collisions, but the settled column stands as one rank's
    // (measured 1e-5 apart; a lost sphere or state would show in the counts above)
    assert!((height(w) / height(&serial) - 1.0).abs() < 1e-3);
}

/// The LIGGGHTS cold-pressing benchmark (1,900 spheres, 40,000 settling and 60,000 servo steps to
/// 30 MPa; examples/dem/bench-liggghts.toml) on 2 thread ranks through `press::run_on`, as
/// `mpirun -np 2 sinter dem press` runs it: within three seed-to-seed standard deviations of one
/// rank's run, no contact state lost. The runs part at round-off (the pair sums run in another
/// order) and the settling's chaos grows that, so a layout is another member of the ensemble. The
/// scatter: 800 spheres of examples/mpi/press.toml over 5 seeds give σ 0.85 % in the punch height,
/// 0.52 % in ρ and 0.06 in the coordination (tests/mpi_cli.rs of the command line); scaled by
/// √(800/1900), 3σ is 1.6 %, 1.0 % and 0.12. Measured: punch 29.325 µm on 1 rank, 29.180 on 2,
/// 29.125 on 3 (LIGGGHTS 29.229); ρ 0.5358, 0.5385, 0.5395; coordination 4.295, 4.308, 4.295
/// (the cuts by modelled work; by counts 29.236 and 29.080 µm).
#[test]
fn two_ranks_press_the_liggghts_benchmark_as_one_does() {
    use sinterscale_dem::process::press;
    let Some(particles) = sinterscale_core::test_support::shared_file("reference/dem-liggghts/particles.txt") else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("examples/dem/bench-liggghts.toml")).unwrap();
    let text: String = text
        .lines()
        .map(|l| if l.starts_with("file = ") { format!("file = {:?}", particles.display().to_string()) } else { l.to_string() })
        .collect::<Vec<_>>()
        .join("\n");
    let cfg = dir.path().join("bench.toml");
    std::fs::write(&cfg, text).unwrap();
    let setup = |out: &str| {
        let mut s = press::load(&cfg).unwrap();
        s.out_dir = dir.path().join(out);
        s
    };
    let one_thread = || rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let serial = one_thread().install(|| press::run(&setup("one"), &mut |_| {})).unwrap();
    let team = Local::team(2);
    let spread: Vec<press::PressSummary> = std::thread::scope(|sc| {
        let hs: Vec<_> = team
            .iter()
            .map(|r| {
                let s = setup("two");
                sc.spawn(move || one_thread().install(|| press::run_on(&s, r, &mut |_| {})).unwrap())
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let two = &spread[0];
    eprintln!(
        "1 rank: punch {:e} m, rho {}, Z {}; 2 ranks: punch {:e} m, rho {}, Z {}",
        serial.final_punch_height_m,
        serial.relative_density,
        serial.coordination,
        two.final_punch_height_m,
        two.relative_density,
        two.coordination
    );
    assert_eq!((two.ranks, serial.ranks), (2, 1));
    assert_eq!(spread[1].final_punch_height_m, two.final_punch_height_m, "both ranks end with the same world");
    let rel = |a: f64, b: f64| ((a - b) / a).abs();
    assert!(rel(serial.final_punch_height_m, two.final_punch_height_m) < 0.016);
    assert!(rel(serial.relative_density, two.relative_density) < 0.010);
    assert!((serial.coordination - two.coordination).abs() < 0.12);
    assert_eq!(two.lost_contact_states, 0);
    // every rank's stage times, in rank order, on several ranks only; both ranks report the same
    let (a, b) = (&two.stage_times_by_rank, &spread[1].stage_times_by_rank);
    assert!(serial.stage_times_by_rank.is_empty());
    assert_eq!((a.len(), a), (2, b));
    for t in a {
        let secs = |k: &str| t[k].as_f64().unwrap_or(f64::NAN);
        assert!(secs("pairs_s") > 0.0 && secs("exchange_s") > 0.0 && secs("exchange_s") < two.wall_s, "{t}");
    }
    assert_eq!(a[0], two.stage_times, "rank 0's are the summary's own");
    // rank 0 wrote the outputs, as one rank does
    for f in ["press.csv", "checkpoint.bin", "summary.json"] {
        assert!(dir.path().join("two").join(f).exists(), "{f}");
    }
}

/// A sphere whose motion goes non-finite (an unstable run) is kept by its owner, not lost at a
/// migration: the gathered world has every sphere, and the non-finite one, for the process's
/// check to refuse the run.
#[test]
fn a_non_finite_sphere_is_not_lost() {
    let mut base = settled_evaluated();
    let i = by_id(&base, 7);
    base.particles.pos[i] = glam::DVec3::NAN;
    // the settling column rebuilds every ~70 steps: migrations happen
    let (worlds, stats) = spread(&base, 2, 1, 500, false);
    assert!(stats[0].rebuilds >= 3, "{stats:?}");
    let w = &worlds[0];
    assert_eq!(w.particles.len(), 300);
    assert!(w.particles.pos.iter().any(|x| !x.is_finite()));
}

/// One rank is the serial engine, bit for bit.
#[test]
fn one_rank_is_the_serial_engine() {
    let base = pressed();
    let mut serial = copy(&base);
    serial.run(500);
    let (worlds, _) = spread(&base, 1, 1, 500, false);
    assert_eq!(worlds[0].particles, serial.particles);
    assert_eq!(worlds[0].states_by_id(), serial.states_by_id());
}
