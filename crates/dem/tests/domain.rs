//! The domain decomposition's pieces (engine/domain.rs) against the whole world, in one process:
//! a pressed column with tangential histories is cut into slabs. Each slab's world holds its
//! owned spheres, its ghosts, and the contact states among them, keyed by ids. It gives its owned
//! spheres the whole world's forces and torques, and its share of the punch force, to round-off.
//! A sphere that changes owner keeps its contact history: its states travel by id from the rank
//! that had it. Without the halo, the test fails (checked).

mod common;

use common::{add_servo, column};
use sinterscale_dem::engine::domain::{reach, Grid, KeyedState, Slabs};
use sinterscale_dem::{HertzMindlin, World};

/// A column of 300 spheres (a 60 µm die, about 50 µm tall: cut across its diameter) settled and
/// pressed towards 30 MPa: touching pairs with tangential history, the wall and the punch in
/// contact. The run is deterministic: every call gives the same world.
fn pressed() -> World<HertzMindlin> {
    let mut w = column(300, 30e-6, 0.3, 0.3, 14);
    w.run(15_000);
    add_servo(&mut w, 30e6);
    w.run(10_000);
    w
}

/// The pressed world (its states as the run left them, before any extra evaluation: an
/// evaluation caps sliding springs, so the slabs must start from the same states as the
/// reference), and the reference: the same world with its forces evaluated.
fn pressed_and_evaluated() -> (World<HertzMindlin>, World<HertzMindlin>) {
    let mut whole = pressed();
    whole.compute_forces();
    (pressed(), whole)
}

/// The largest force and torque differences between the owned spheres of `sub` and the same
/// spheres (by id) in `whole`, relative to the whole world's largest force and torque.
fn worst_difference(whole: &World<HertzMindlin>, sub: &World<HertzMindlin>, owned_ids: &[u32]) -> (f64, f64) {
    let index = |w: &World<HertzMindlin>, id: u32| w.particles.id.iter().position(|&x| x == id).expect("sphere present");
    let fmax = whole.particles.force.iter().map(|f| f.length()).fold(0.0, f64::max);
    let tmax = whole.particles.torque.iter().map(|t| t.length()).fold(0.0, f64::max);
    let (mut df, mut dt) = (0.0f64, 0.0f64);
    for &id in owned_ids {
        let (i, k) = (index(whole, id), index(sub, id));
        df = df.max((whole.particles.force[i] - sub.particles.force[k]).length() / fmax);
        dt = dt.max((whole.particles.torque[i] - sub.particles.torque[k]).length() / tmax);
    }
    (df, dt)
}

/// The z force of the punch on the spheres of `ids` in world `w`.
fn punch_on(w: &World<HertzMindlin>, ids: &[u32]) -> f64 {
    (0..w.particles.len()).filter(|&i| ids.contains(&w.particles.id[i])).map(|i| w.wall_out[i].punch.z).sum()
}

/// The same spheres numbered in the reverse order (within each cell of the list's grid the
/// rebuild keeps that order, so many touching pairs have their spheres the other way round):
/// the same forces. The states travel by ids and are mirrored where a pair's order changes
/// (`ContactState::mirrored`); before that, a tangential spring whose pair changed order at a
/// re-sort pushed the wrong way (141 such flips in the 130 rebuilds of this run).
#[test]
fn a_world_numbered_otherwise_gives_the_same_forces() {
    let (base, whole) = pressed_and_evaluated();
    let states = base.states_by_id();
    let reversed: Vec<usize> = (0..base.particles.len()).rev().collect();
    let mut other = base.sub_world(&reversed, &states);
    other.compute_forces();
    assert_eq!(other.lost_states, 0);
    let (df, dt) = worst_difference(&whole, &other, &whole.particles.id);
    assert!(df < 1e-12 && dt < 1e-12, "force {df:e}, torque {dt:e}");
    // the test can fail: the states not mirrored (given as if seen from the other sphere)
    let unmirrored: Vec<_> =
        states.iter().map(|k| KeyedState { ids: k.ids, state: sinterscale_dem::ContactState::mirrored(&k.state) }).collect();
    let mut wrong = base.sub_world(&reversed, &unmirrored);
    wrong.compute_forces();
    assert!(worst_difference(&whole, &wrong, &whole.particles.id).1 > 1e-3);
}

#[test]
fn slab_worlds_give_their_spheres_the_forces_of_the_whole_world() {
    let (base, whole) = pressed_and_evaluated();
    let states = base.states_by_id();
    let with_history = states.iter().filter(|k| k.state.xi.length() > 0.0).count();
    assert!(with_history > 150, "the test needs tangential histories: {with_history}");
    let halo = reach(&whole);
    let punch_total: f64 = whole.wall_out.iter().map(|o| o.punch.z).sum();
    assert!(punch_total.abs() > 0.0, "the punch must touch the compact");
    for ranks in [2, 3] {
        let slabs = Slabs::even(&whole.particles.pos, ranks);
        let mut owned_count = 0;
        let mut punch_sum = 0.0;
        for r in 0..ranks {
            let (owned, ghosts) = slabs.members(r, &whole.particles.pos, &whole.particles.radius, halo);
            assert!(!ghosts.is_empty(), "rank {r} of {ranks} has ghosts");
            owned_count += owned.len();
            let mut take = owned.clone();
            take.extend(&ghosts);
            let mut sub = base.sub_world(&take, &states);
            sub.compute_forces();
            assert_eq!(sub.lost_states, 0, "every carried state found its pair");
            let ids: Vec<u32> = owned.iter().map(|&i| whole.particles.id[i]).collect();
            let (df, dt) = worst_difference(&whole, &sub, &ids);
            // the same pairs summed in another order: differences of a few ulps of the largest force
            assert!(df < 1e-12 && dt < 1e-12, "rank {r} of {ranks}: force {df:e}, torque {dt:e}");
            punch_sum += punch_on(&sub, &ids);
        }
        assert_eq!(owned_count, whole.particles.len(), "every sphere has one owner");
        assert!((punch_sum - punch_total).abs() <= 1e-12 * punch_total.abs(), "punch {punch_sum} against {punch_total}");
    }
    // the test can fail: without ghosts the spheres at the cut lose their partners
    let slabs = Slabs::even(&whole.particles.pos, 2);
    let (owned, _) = slabs.members(0, &whole.particles.pos, &whole.particles.radius, halo);
    let mut alone = base.sub_world(&owned, &states);
    alone.compute_forces();
    let ids: Vec<u32> = owned.iter().map(|&i| whole.particles.id[i]).collect();
    assert!(worst_difference(&whole, &alone, &ids).0 > 1e-3);
}

#[test]
fn a_sphere_that_changes_owner_keeps_its_contact_history() {
    let (base, whole) = pressed_and_evaluated();
    let states = base.states_by_id();
    let halo = reach(&whole);
    let slabs = Slabs::even(&whole.particles.pos, 2);
    let cut = slabs.cuts[0];
    let along = |x: glam::DVec3| x.to_array()[slabs.axis];
    // a sphere of rank 0 near the cut, with tangential history on contacts with its own rank's spheres
    let pos = &base.particles.pos;
    let id = &base.particles.id;
    let mover = (0..whole.particles.len())
        .filter(|&i| along(pos[i]) < cut && cut - along(pos[i]) < 4e-6)
        .max_by_key(|&i| states.iter().filter(|k| k.ids.contains(&id[i]) && k.state.xi.length() > 0.0).count())
        .expect("a sphere below the cut");
    let mover_id = id[mover];
    let history: Vec<KeyedState<_>> = states.iter().filter(|k| k.ids.contains(&mover_id)).copied().collect();
    assert!(history.iter().filter(|k| k.state.xi.length() > 0.0).count() >= 2, "{history:?}");
    // before: each rank's world from the whole world's states; rank 1 sees the mover as a ghost
    let worlds: Vec<(Vec<usize>, World<HertzMindlin>)> = (0..2)
        .map(|r| {
            let (owned, ghosts) = slabs.members(r, pos, &base.particles.radius, halo);
            let mut take = owned.clone();
            take.extend(&ghosts);
            (owned, base.sub_world(&take, &states))
        })
        .collect();
    // the cut moves below the mover: rank 1 owns it now. Rank 1's states of the mover's pairs
    // with rank 0's spheres are not its own to trust; the mover's states come from rank 0.
    let moved = Slabs { axis: slabs.axis, cuts: vec![along(pos[mover]) - 1e-9], period: None };
    assert_eq!(moved.owner(pos[mover]), 1);
    let from_rank0 = worlds[0].1.states_by_id();
    let mut sent: Vec<KeyedState<_>> = from_rank0.iter().filter(|k| k.ids.contains(&mover_id)).copied().collect();
    // rank 1 keeps its states of the pairs that do not involve the mover, and takes the rest
    sent.extend(worlds[1].1.states_by_id().into_iter().filter(|k| !k.ids.contains(&mover_id)));
    sent.sort_unstable_by_key(|k| k.ids);
    sent.dedup_by_key(|k| k.ids);
    let (owned1, ghosts1) = moved.members(1, pos, &base.particles.radius, halo);
    assert!(owned1.contains(&mover));
    let mut take = owned1.clone();
    take.extend(&ghosts1);
    // rank 1's new world, its states from the ranks (not from the whole world)
    let mut rank1 = base.sub_world(&take, &sent);
    rank1.compute_forces();
    let (df, dt) = worst_difference(&whole, &rank1, &[mover_id]);
    assert!(df < 1e-12 && dt < 1e-12, "the mover's force {df:e}, torque {dt:e}");
    // its history arrived whole: after the evaluation, the same tangential springs as the whole
    // world's (to round-off: the pairs may be evaluated from the other sphere)
    let reference: Vec<KeyedState<_>> = whole.states_by_id().into_iter().filter(|k| k.ids.contains(&mover_id)).collect();
    let after: Vec<KeyedState<_>> = rank1.states_by_id().into_iter().filter(|k| k.ids.contains(&mover_id)).collect();
    assert_eq!(after.len(), history.len());
    assert_eq!(after.len(), reference.len());
    for (a, b) in after.iter().zip(&reference) {
        assert_eq!(a.ids, b.ids);
        assert!(
            (a.state.xi - b.state.xi).length() <= 1e-12 * b.state.xi.length(),
            "{:?}: {:?} against {:?}",
            a.ids,
            a.state.xi,
            b.state.xi
        );
    }
    // and without it (the mover's states dropped) its torque is wrong: the test can fail
    let bare: Vec<KeyedState<_>> = sent.iter().filter(|k| !k.ids.contains(&mover_id)).copied().collect();
    let mut forgetful = base.sub_world(&take, &bare);
    forgetful.compute_forces();
    assert!(worst_difference(&whole, &forgetful, &[mover_id]).1 > 1e-6);
}

/// `n` centres spread uniformly (a fixed LCG) in a cylinder of radius `rc` and height `h`, with
/// radii 3.6–4.4 µm.
fn disc(n: usize, rc: f64, h: f64) -> (Vec<glam::DVec3>, Vec<f64>) {
    let mut s = 99u64;
    let mut u = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut pos, mut rad) = (Vec::new(), Vec::new());
    while pos.len() < n {
        let (x, y) = ((2.0 * u() - 1.0) * rc, (2.0 * u() - 1.0) * rc);
        if x * x + y * y < rc * rc {
            pos.push(glam::DVec3::new(x, y, u() * h));
            rad.push(3.6e-6 + 0.8e-6 * u());
        }
    }
    (pos, rad)
}

/// Every pair of spheres closer than r_i + r_j + `skin` (the pairs a list may hold) has its
/// second sphere held by the first one's owner (the halo is complete across edges and corners
/// too); `dist` is the centres' distance (minimum image in a periodic box).
fn halo_complete(grid: &Grid, pos: &[glam::DVec3], rad: &[f64], skin: f64, dist: impl Fn(glam::DVec3, glam::DVec3) -> f64) -> usize {
    let r_max = rad.iter().copied().fold(0.0, f64::max);
    let mut checked = 0;
    for i in 0..pos.len() {
        let d = grid.owner(pos[i]);
        for j in 0..pos.len() {
            if i != j && dist(pos[i], pos[j]) < rad[i] + rad[j] + skin {
                assert!(grid.holds(d, r_max + skin, pos[j], rad[j]), "sphere {j} is not held by {d}, the owner of its neighbour {i}");
                checked += 1;
            }
        }
    }
    checked
}

/// The processor grid of a flat compact (the LIGGGHTS benchmark's die: 100 µm radius, 30 µm of
/// powder): 2 ranks are the two slabs across its diameter that `Slabs` cuts (so a 2-rank run is
/// unchanged), 4 ranks 2 × 2 bricks (less face between the pieces than 4 slabs: 2 against 3 of
/// its 200 × 30 µm sections), 8 ranks 4 × 2, a tall column of 4 ranks stays 4 slabs; every rank
/// owns a quarter (an eighth) of the spheres to 2, and the halo holds every listable pair, those
/// across an edge or a corner of a brick included.
#[test]
fn the_grid_cuts_a_flat_compact_into_bricks_with_a_complete_halo() {
    let (pos, rad) = disc(2000, 100e-6, 30e-6);
    let two = Grid::even(&pos, 2);
    assert_eq!(two.dims, vec![2]);
    assert_eq!(two.levels[0][0], Slabs::even(&pos, 2));
    for (ranks, dims) in [(4, vec![2, 2]), (8, vec![4, 2])] {
        let g = Grid::even(&pos, ranks);
        assert_eq!(g.dims, dims, "{ranks} ranks");
        assert!(g.levels.iter().flatten().all(|s| s.axis != 2), "the thin axis is not cut: {g:?}");
        let mut owned = vec![0usize; ranks];
        for x in &pos {
            owned[g.owner(*x)] += 1;
        }
        assert!(owned.iter().all(|&c| c.abs_diff(pos.len() / ranks) <= 2), "{ranks} ranks own {owned:?}");
        let pairs = halo_complete(&g, &pos, &rad, 1.6e-6, |a, b| (a - b).length());
        assert!(pairs > 1000, "{pairs} pairs checked");
        // the ghosts of a brick include spheres across its corner (owned by the diagonal brick)
        if ranks == 4 {
            let (_, ghosts) = g.members(0, &pos, &rad, rad.iter().copied().fold(0.0, f64::max) + 1.6e-6);
            assert!(ghosts.iter().any(|&j| g.owner(pos[j]) == 3), "no corner ghost");
        }
    }
    let (tall, _) = disc(2000, 20e-6, 200e-6);
    assert_eq!(Grid::even(&tall, 4).dims, vec![4]);
}

/// A periodic box of 100 × 100 × 20 µm on 4 ranks is 2 × 2 bricks across the long edges; the halo
/// holds every listable pair by the minimum image (across the box's faces, edges and corners),
/// and after the box strains (every centre and edge scaled) each centre keeps its owner.
#[test]
fn the_periodic_grid_wraps_its_halo_and_follows_the_strain() {
    let l = glam::DVec3::new(100e-6, 100e-6, 20e-6);
    let (disc_pos, rad) = disc(1500, 1.0, 1.0);
    // uniform in the box: the disc's points mapped onto [0, l)
    let pos: Vec<glam::DVec3> =
        disc_pos.iter().map(|p| glam::DVec3::new((p.x + 1.0) / 2.0 * l.x, (p.y + 1.0) / 2.0 * l.y, p.z * l.z)).collect();
    let mut g = Grid::even_periodic(&pos, l, 4);
    assert_eq!(g.dims, vec![2, 2]);
    let image = |a: glam::DVec3, b: glam::DVec3| {
        let d = a - b;
        (d - l * (d / l).round()).length()
    };
    let pairs = halo_complete(&g, &pos, &rad, 1.6e-6, image);
    assert!(pairs > 1000, "{pairs} pairs checked");
    let owners: Vec<usize> = pos.iter().map(|&x| g.owner(x)).collect();
    let s = glam::DVec3::new(0.97, 1.02, 1.0);
    g.fit_box(l * s);
    assert!(pos.iter().zip(&owners).all(|(&x, &o)| g.owner(x * s) == o), "a strained centre changed owner");
}

/// Cuts by modelled work: a column of 3,000 centres evenly spread over its height, those of the
/// lower half weighing 3 (a settled bed: its contacts) and the upper 1 (spheres still falling),
/// is cut on 2 ranks where the weight below equals the weight above: at a third of the height
/// (below it 1,000 centres of 3, above it 500 of 3 and 1,500 of 1), to one centre's spacing;
/// the count cut is at half the height. Unit weights give the count
/// grid exactly. On 4 ranks of a flat compact (2 × 2 bricks, nested cuts) with one side heavier,
/// every rank's work is its quarter to within two heavy spheres (one per level).
#[test]
fn cuts_by_work_give_every_rank_its_share_of_the_work() {
    let n = 3000;
    let pos: Vec<glam::DVec3> = (0..n).map(|i| glam::DVec3::new(1e-7 * (i % 7) as f64, 0.0, (i as f64 + 0.5) / n as f64)).collect();
    let work: Vec<f64> = pos.iter().map(|x| if x.z < 0.5 { 3.0 } else { 1.0 }).collect();
    let g = Grid::by_work(&pos, &work, 2);
    assert_eq!(g.dims, vec![2]);
    assert_eq!(g.levels[0][0].axis, 2);
    let cut = g.levels[0][0].cuts[0];
    assert!((cut - 1.0 / 3.0).abs() <= 1.0 / n as f64, "cut at {cut}, expected 1/3");
    assert!((Grid::even(&pos, 2).levels[0][0].cuts[0] - 0.5).abs() <= 1.0 / n as f64);
    assert_eq!(Grid::by_work(&pos, &vec![1.0; n], 2), Grid::even(&pos, 2));

    let (disc_pos, _) = disc(2000, 100e-6, 30e-6);
    let work: Vec<f64> = disc_pos.iter().map(|x| if x.x + 0.3 * x.y > 20e-6 { 5.0 } else { 1.0 }).collect();
    let g = Grid::by_work(&disc_pos, &work, 4);
    assert_eq!(g.dims, vec![2, 2]);
    assert_eq!(Grid::by_work(&disc_pos, &vec![1.0; disc_pos.len()], 4), Grid::even(&disc_pos, 4));
    let mut per_rank = [0.0; 4];
    for (x, &u) in disc_pos.iter().zip(&work) {
        per_rank[g.owner(*x)] += u;
    }
    let share = work.iter().sum::<f64>() / 4.0;
    assert!(per_rank.iter().all(|&u| (u - share).abs() <= 2.0 * 5.0), "work per rank {per_rank:?}, share {share}");
    // the count grid leaves them unbalanced (the check can fail)
    let even = Grid::even(&disc_pos, 4);
    let mut counted = [0.0; 4];
    for (x, &u) in disc_pos.iter().zip(&work) {
        counted[even.owner(*x)] += u;
    }
    assert!(counted.iter().any(|&u| (u - share).abs() > 0.1 * share), "count grid's work {counted:?}");
}
