//! A world's steps, a die's or a periodic cell's, spread over ranks by spatial domain
//! decomposition (issue 19; the plan is in docs/mpi.md, "Domain decomposition").
//!
//! [`run_spread`] advances a whole world, which every rank holds (the same input read by every
//! rank), by `nsteps` steps:
//!
//! 1. each rank takes its slab's spheres and their ghosts ([`Grid::members`]) and the contact
//!    states among them, and lists its pairs;
//! 2. each step, as `World::run` steps (the first half-kick and drift of every local sphere at
//!    the start; a ghost's force is its owner's, so it moves as its owner moves it): the punch
//!    moves with the force of the last step; at a rebuild, spheres and contact states migrate to
//!    their new owners and ghosts ([`KeyedState`]: by ids, from the rank that owns the lower id)
//!    and each rank sorts and lists its pairs (but those of two ghosts); the pair stage, and the
//!    particle stage with the second half-kick and the next step's first half-kick and drift;
//!    then one message to each neighbour (forward communication): the ghosts' new positions,
//!    velocities and angular velocities, the rank's share of the punch force (summed over the
//!    ranks in rank order), and whether one of its spheres drifted far enough for a rebuild
//!    (only owners watch: a ghost's reference position is NaN);
//! 3. a periodic cell (the RVE's box) is cut along its longest edge (and others: [`Grid`]), the first and last slabs
//!    neighbours across the box's face ([`Grid::even_periodic`]); each rank world holds the whole
//!    box, and moves it alike from the stress summed over the ranks in the forward message (each
//!    pair's virial counted by the rank that owns its lower id); the cuts scale with the box's
//!    strain, and the box's strain asks every rank for a rebuild at the same step (the list's
//!    reach is the largest over the ranks);
//! 4. at the end, every rank gathers every rank's owned spheres and the contact states and pair
//!    results of the pairs each owns, into the whole world again (sorted by id).
//!
//! So a process that measures and writes between calls (rows, frames, checkpoints) works on a
//! whole world, as on one rank, and a checkpoint is one file that resumes on any rank count.
//! The whole world's memory is on every rank: this suits machines of a few ranks; the plan for
//! many (distributed I/O, no replicated world) is in docs/mpi.md.
//!
//! A pair across a cut is evaluated on both ranks, each from its own numbering: its two copies of
//! the state agree to round-off, and the owner of the lower id is the one kept at a migration.
//! One rank runs the world's own `run`: the results are those of the serial engine, bit for bit.
//! On more ranks the sums run in another order, so the results agree to round-off at first, and
//! a granular assembly's chaos grows such differences over a long run (tests/decomposed.rs
//! states the bounds of the pressing benchmark).

use crate::engine::domain::{Grid, KeyedState};
use crate::engine::measure::QuasiStaticSums;
use crate::engine::walls::N_WALLS;
use crate::engine::world::{WallOut, World};
use crate::laws::{ContactLaw, ContactState, PairOut};
use crate::Particles;
use glam::DVec3;
use sinterscale_core::ranks::Ranks;
use std::time::Instant;

/// What a spread run did (the same on every rank, but `ghosts`, which is this rank's).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SpreadStats {
    /// Rebuilds of the rank worlds during the steps (all ranks rebuild together; not the one
    /// that starts a call: the slabs' first lists, or a later chunk's migration).
    pub rebuilds: u64,
    /// Spheres that changed owner at the rebuilds, over all ranks.
    pub migrations: u64,
    /// Carried contact states that found no pair, over all ranks (an alarm: stays 0).
    pub lost_states: u64,
    /// This rank's ghosts at the last rebuild.
    pub ghosts: usize,
    /// The other ranks this rank's forward messages go to or come from at the last rebuild (the
    /// bricks that touch its own); when every rank's is all the others, one all-to-all carries
    /// each step's messages.
    pub neighbours: usize,
    /// Migrations of spheres and states (at the rebuilds, and at a later chunk's start) that went
    /// to the touching bricks only, not to every rank (all ranks alike).
    pub migrations_among: u64,
    /// Migrations that went to every rank where not every brick touches every other: a sphere
    /// or state went beyond the touching bricks, as after the cuts moved (all ranks alike).
    pub migrations_to_all: u64,
}

/// Advances the whole world `w` (the same on every rank) by `nsteps` steps spread over `ranks`;
/// afterwards every rank holds the same whole world again. One rank: `w.run(nsteps)`. Every rank
/// must call it with the same world and `nsteps`.
pub fn run_spread<L: ContactLaw + Clone>(w: &mut World<L>, nsteps: u64, ranks: &dyn Ranks) -> SpreadStats {
    let mut spread = Spread::new();
    let stats = spread.run(w, nsteps, ranks);
    spread.sync(w, ranks);
    stats
}

/// A decomposition kept from one chunk of steps to the next, for a process that steps in short
/// chunks (the hot pressing's thermal cycle: 10 steps between its updates of the temperature and
/// the expansion) and needs the whole world only now and then (its rows, frames, checkpoints and
/// checks). [`run_spread`] takes the slabs and gathers the whole world at every call; a
/// `Spread` takes them once and gathers on request ([`Spread::sync`]).
///
/// Between [`Spread::run`] and [`Spread::sync`] the whole world's spheres and contacts are stale;
/// its clock, die and punch (so a die's relative density and punch force), its periodic box, its
/// rebuild and lost-state counts are current. A change to the world between chunks must go through [`Spread::each`],
/// which makes it on the whole world and on this rank's alike (elementwise changes: masses, the
/// step, the temperature, the expansion, a rebuild asked for). At every sync the cuts are placed
/// again when a rank holds over 5 % more modelled work than the mean ([`work_model`]: the
/// compact shrinks along the cut axis, or its contacts grow on one side), and the spheres
/// migrate at the next chunk. One rank: the whole world runs
/// itself, and `each`, `run` and `sync` are `World`'s own, bit for bit.
pub struct Spread<L: ContactLaw> {
    rank: Option<RankWorld<L>>,
    /// The whole world holds the rank worlds' state (no chunk run since the last sync).
    synced: bool,
    /// Cuts placed again at the last sync, for the next chunk.
    recut: Option<Grid>,
}

impl<L: ContactLaw + Clone> Default for Spread<L> {
    fn default() -> Self {
        Self::new()
    }
}

impl<L: ContactLaw + Clone> Spread<L> {
    pub fn new() -> Self {
        Spread { rank: None, synced: true, recut: None }
    }

    /// Makes the change `op` on the whole world and on this rank's world alike.
    pub fn each(&mut self, w: &mut World<L>, mut op: impl FnMut(&mut World<L>)) {
        op(w);
        if let Some(r) = self.rank.as_mut() {
            op(&mut r.w);
        }
    }

    /// Advances by `nsteps` steps over `ranks` (every rank calls it alike). A sphere gone
    /// non-finite syncs the whole world at once, so that the caller's check finds it there.
    pub fn run(&mut self, w: &mut World<L>, nsteps: u64, ranks: &dyn Ranks) -> SpreadStats {
        if ranks.size() <= 1 || nsteps == 0 {
            let (r0, l0) = (w.rebuilds, w.lost_states);
            w.run(nsteps);
            return SpreadStats {
                rebuilds: w.rebuilds - r0,
                migrations: 0,
                lost_states: w.lost_states - l0,
                ghosts: 0,
                neighbours: 0,
                migrations_among: 0,
                migrations_to_all: 0,
            };
        }
        // the migrations' transports are counted from before a later chunk's start (which may
        // migrate), the rebuilds from after it
        let (mut rank, (a0, f0)) = match self.rank.take() {
            None => {
                if !w.flags().0 {
                    // forces at the start, as `run` computes them (every rank alike)
                    w.compute_forces();
                }
                (RankWorld::take(w, ranks), (0, 0))
            }
            Some(mut r) => {
                let before = (r.migrated_among, r.migrated_to_all);
                r.restart(self.recut.take(), ranks);
                (r, before)
            }
        };
        let (r0, m0, l0) = (rank.rebuilds, rank.migrations, rank.w.lost_states);
        for s in 0..nsteps {
            rank.step(ranks, s + 1 < nsteps);
        }
        // the chunk's counts over the ranks and whether a sphere went non-finite, in one
        // collective (a hot pressing meets here every 10 steps)
        let p = &rank.w.particles;
        let bad = (0..p.len()).any(|i| rank.owned[i] && !(p.pos[i].is_finite() && p.vel[i].is_finite()));
        let ends = ranks.gather_all(&[(rank.migrations - m0) as f64, (rank.w.lost_states - l0) as f64, f64::from(u8::from(bad))]);
        let over_ranks = |k: usize| ends.iter().map(|m| m[k]).sum::<f64>();
        let stats = SpreadStats {
            rebuilds: rank.rebuilds - r0,
            migrations: over_ranks(0) as u64,
            lost_states: over_ranks(1) as u64,
            ghosts: rank.owned.iter().filter(|&&o| !o).count(),
            neighbours: (0..ranks.size()).filter(|&d| rank.touches(d)).count(),
            migrations_among: rank.migrated_among - a0,
            migrations_to_all: rank.migrated_to_all - f0,
        };
        w.rebuilds += stats.rebuilds;
        w.lost_states += stats.lost_states;
        (w.die, w.time, w.step) = (rank.w.die.clone(), rank.w.time, rank.w.step);
        w.cell.clone_from(&rank.w.cell);
        self.rank = Some(rank);
        self.synced = false;
        if over_ranks(2) > 0.0 {
            self.sync(w, ranks);
        }
        stats
    }

    /// The quasi-static indicators of [`World::measure`] (kinetic energy, elastic energy, the
    /// unbalanced force ratio) without gathering (collective): each rank sums its spheres and
    /// the pairs whose lower id it owns, and the sums add up in rank order. One rank, or a whole
    /// world in sync: `w.measure`'s, bit for bit.
    pub fn quasi_static(&self, w: &World<L>, ranks: &dyn Ranks) -> (f64, f64, f64) {
        let mut q = QuasiStaticSums::default();
        for m in self.partials(w, ranks, |w, sphere, pair| w.quasi_static_sums(sphere, pair).to_words()) {
            q.add_words(&m);
        }
        q.indicators(w.particles.len())
    }

    /// Every rank's partial results of `f` (collective), in rank order: `f(world, sphere, pair)`
    /// on this rank's world, where `sphere(i)` says whether its sphere i is owned here and
    /// `pair(k)` whether the lower id of its pair k is (so that each sphere and each pair of the
    /// whole world is counted on one rank). For sums and extrema the caller combines without a
    /// gather of the world. One rank, or a whole world in sync: `f` on the whole world with every
    /// sphere and pair counted, alone.
    pub fn partials(
        &self,
        w: &World<L>,
        ranks: &dyn Ranks,
        f: impl Fn(&World<L>, &dyn Fn(usize) -> bool, &dyn Fn(usize) -> bool) -> Vec<f64>,
    ) -> Vec<Vec<f64>> {
        let Some(r) = self.rank.as_ref().filter(|_| !self.synced) else {
            return vec![f(w, &|_| true, &|_| true)];
        };
        let mine = f(&r.w, &|i| r.owned[i], &|k| r.counted[k]);
        ranks.gather_all(&mine)
    }

    /// Gathers the whole world on every rank (collective), as after `World::run`.
    pub fn sync(&mut self, w: &mut World<L>, ranks: &dyn Ranks) {
        if self.synced {
            return;
        }
        self.synced = true;
        let Some(r) = self.rank.as_mut() else { return };
        r.gather_into(w, ranks);
        let work = work_model(w);
        let by_rank: Vec<f64> = {
            let s = &r.grid;
            let mut c = vec![0.0; s.ranks()];
            w.particles.pos.iter().zip(&work).for_each(|(x, &u)| c[s.owner(*x)] += u);
            c
        };
        let mean = work.iter().sum::<f64>() / by_rank.len() as f64;
        if by_rank.iter().any(|&c| c > 1.05 * mean) {
            self.recut = Some(grid_by_work(w, &work, ranks.size()));
        }
    }
}

/// What a touching pair costs a step, in units of one sphere's: the pair and particle stages
/// per step on one thread, fitted over six states of the LIGGGHTS benchmark from the insertion to
/// the pressed compact as 39 ns per sphere and 25–27 ns per touching pair (0.64 and 0.69 in two
/// invocations of `cargo run --release -p sinterscale-dem --example stage_cost`; docs/mpi.md,
/// "Cuts by modelled work"). The listed pairs that do not touch are not seen (the whole world
/// between chunks keeps only the pairs with a state or a result); a dense bed has more of them,
/// so the fit charges them to its touching pairs.
const CONTACT_WORK: f64 = 0.65;

/// Each sphere's modelled work per step ([`CONTACT_WORK`]): its particle stage, 1, and half of
/// each touching pair's (the pair is evaluated once for both). A fixed model, not measured
/// times: the cuts, and so the round-off of a run, depend on the world alone, not on the load
/// of the machine (a measured balance would gain 0.3–2 % here; docs/mpi.md).
fn work_model<L: ContactLaw>(w: &World<L>) -> Vec<f64> {
    let mut work = vec![1.0; w.particles.len()];
    for (&[a, b], &live) in w.contacts.pairs.iter().zip(&w.contacts.live) {
        if live != 0 {
            work[a as usize] += 0.5 * CONTACT_WORK;
            work[b as usize] += 0.5 * CONTACT_WORK;
        }
    }
    work
}

/// The processor grid of a world ([`Grid`]): cut along its longest span (a die) or the box's
/// longest edge (a periodic world), and along a second and third axis where that leaves less
/// surface between the pieces, at the quantiles of the centres weighted by their modelled work
/// ([`work_model`]), so that a settled bottom and a falling top, or a dense core and a loose
/// rim, get as much work per rank.
pub fn grid_for<L: ContactLaw>(w: &World<L>, ranks: usize) -> Grid {
    grid_by_work(w, &work_model(w), ranks)
}

/// [`grid_for`] with the spheres' modelled work already at hand.
fn grid_by_work<L: ContactLaw>(w: &World<L>, work: &[f64], ranks: usize) -> Grid {
    match w.cell.as_ref() {
        Some(c) => Grid::by_work_periodic(&w.particles.pos, work, c.lengths, ranks),
        None => Grid::by_work(&w.particles.pos, work, ranks),
    }
}

/// One rank's share: its world (owned spheres and ghosts), and who is whose.
struct RankWorld<L: ContactLaw> {
    w: World<L>,
    grid: Grid,
    /// A sphere of radius r is a ghost of the slabs within `reach + r` of its centre: r_max + the
    /// law's gap + the skin (every owned sphere it can be listed with until the next rebuild).
    reach: f64,
    /// By local index: owned here (else a ghost).
    owned: Vec<bool>,
    /// `send[r]`: local indices of the owned spheres rank r holds as ghosts, by increasing id.
    send: Vec<Vec<u32>>,
    /// `recv[r]`: local indices of the ghosts rank r owns, by increasing id.
    recv: Vec<Vec<u32>>,
    /// By pair: the lower id's sphere is owned here, so the pair's quantities (its virial, its
    /// share of a sum) are this rank's to count (each pair counted on one rank).
    counted: Vec<bool>,
    /// The pairs not counted here (cross pairs whose lower id is a ghost), increasing.
    uncounted: Vec<u32>,
    rebuilds: u64,
    migrations: u64,
    /// Migrations to the touching bricks only, and to every rank while not every brick touches
    /// every other ([`SpreadStats`]).
    migrated_among: u64,
    migrated_to_all: u64,
    /// A rebuild is due at the next step: an owner's sphere drifted beyond the list's trigger (any
    /// rank's, from the last forward message).
    rebuild_due: bool,
    /// The forward message's buffers, kept from step to step.
    forward_buffers: ForwardBuffers,
    /// Every rank holds ghosts of every other (a few ranks, or bricks that all touch): each
    /// step's heads and kinematics go in one all-to-all. Otherwise the heads go by an all-gather
    /// and the kinematics only to the bricks that touch ([`Ranks::exchange_among_into`]). The
    /// same on every rank (decided together at each rebuild).
    dense: bool,
}

/// The words of a forward message to every rank and from every rank, back to back.
#[derive(Default)]
struct ForwardBuffers {
    send: Vec<f64>,
    send_counts: Vec<usize>,
    recv: Vec<f64>,
    recv_counts: Vec<usize>,
}

/// Words at the head of every forward message: whether a rebuild is due, then the rank's sums
/// (the punch's reaction, the box's virial xx, yy, zz, xy, xz, yz).
const HEADER_WORDS: usize = 8;
/// The sums of a forward message's head.
type Sums = [f64; HEADER_WORDS - 1];

/// Words of a sphere's kinematics in the forward communication (position, velocity, angular
/// velocity).
const KINEMATIC_WORDS: usize = 9;
/// Words of a sphere's kinematics and forces in its record.
const MOTION_WORDS: usize = 15;

impl<L: ContactLaw + Clone> RankWorld<L> {
    fn take(whole: &World<L>, ranks: &dyn Ranks) -> Self {
        let grid = grid_for(whole, ranks.size());
        let reach = crate::engine::domain::reach(whole);
        let p = &whole.particles;
        let me = ranks.rank();
        let mut take: Vec<usize> = (0..p.len()).filter(|&i| grid.holds(me, reach, p.pos[i], p.radius[i])).collect();
        // by id, as after a migration
        take.sort_unstable_by_key(|&i| whole.particles.id[i]);
        let mut w = whole.sub_world(&take, &whole.states_by_id());
        for (k, &i) in take.iter().enumerate() {
            w.wall_out[k] = whole.wall_out[i];
        }
        let mut r = RankWorld {
            w,
            grid,
            reach,
            owned: Vec::new(),
            send: Vec::new(),
            recv: Vec::new(),
            counted: Vec::new(),
            uncounted: Vec::new(),
            rebuilds: 0,
            migrations: 0,
            migrated_among: 0,
            migrated_to_all: 0,
            rebuild_due: false,
            forward_buffers: ForwardBuffers::default(),
            dense: true,
        };
        r.relist(ranks);
        // the forces are the whole world's (copied with the spheres): the first half-kick and
        // drift, as `World::run` starts (a ghost moves as its owner moves it)
        r.w.set_flags(true, false);
        let t = Instant::now();
        r.w.first_kick_drift();
        r.w.times.integrate += t.elapsed();
        r.rebuild_due = ranks.any(r.w.flags().1);
        r
    }

    /// The start of a later chunk, as `World::run` starts: the slabs placed again (`recut`) or a
    /// rebuild asked for between the chunks (or due with forces to evaluate) migrate the
    /// spheres; forces no longer valid (an expansion) are evaluated again; then the first
    /// half-kick and drift. A ghost's force is this rank's share only, so its owner's kinematics
    /// replace it at once, in one forward message, which also sums the punch's reaction over the
    /// ranks (the first step reads it, the half-kick and drift do not).
    fn restart(&mut self, recut: Option<Grid>, ranks: &dyn Ranks) {
        let (valid, rebuild) = self.w.flags();
        let moved = recut.is_some();
        if let Some(s) = recut {
            self.grid = s;
        }
        self.follow_box();
        if rebuild || moved || (!valid && self.rebuild_due) {
            let t = Instant::now();
            self.migrate(ranks);
            self.w.times.neighbour += t.elapsed();
            self.rebuild_due = false;
        }
        // `World::compute_forces` on this rank's list (no rebuild pending), and the punch's
        // reaction from the owned spheres' shares (a migration alone carries the owners' forces
        // with the spheres); `valid` is alike on every rank (the changes between chunks are)
        let mine = (!valid).then(|| {
            self.w.set_flags(false, false);
            self.w.compute_forces();
            self.sums()
        });
        let t = Instant::now();
        self.w.first_kick_drift();
        self.w.times.integrate += t.elapsed();
        let far = self.w.flags().1;
        let (total, far) = self.forward(ranks, mine, far);
        if mine.is_some() {
            self.apply(total);
        }
        self.rebuild_due = far || self.rebuild_due;
    }

    /// Whether rank `d`'s brick touches this one: each step's forward messages go to it or come
    /// from it (since the forward counts agree pairwise, the relation holds both ways).
    fn touches(&self, d: usize) -> bool {
        !self.send[d].is_empty() || !self.recv[d].is_empty()
    }

    /// Whether sphere i is rank `d`'s: owned, or a ghost there.
    fn member(&self, d: usize, i: usize) -> bool {
        self.grid.holds(d, self.reach, self.w.particles.pos[i], self.w.particles.radius[i])
    }

    /// Owners and the forward lists, after a rebuild (positions as at the rebuild).
    fn index(&mut self, ranks: &dyn Ranks) {
        let (me, size) = (ranks.rank(), ranks.size());
        let p = &self.w.particles;
        let n = p.len();
        self.owned = (0..n).map(|i| self.grid.owner(p.pos[i]) == me).collect();
        let mut by_id: Vec<u32> = (0..n as u32).collect();
        by_id.sort_unstable_by_key(|&i| p.id[i as usize]);
        let (mut send, mut recv) = (vec![Vec::new(); size], vec![Vec::new(); size]);
        for &i in &by_id {
            let x = p.pos[i as usize];
            if self.owned[i as usize] {
                for d in (0..size).filter(|&d| d != me && self.member(d, i as usize)) {
                    send[d].push(i);
                }
            } else {
                recv[self.grid.owner(x)].push(i);
            }
        }
        // the transport of the forward messages: one all-to-all while every rank touches every
        // other, else messages to the touching bricks only (the same choice on every rank)
        let touches = |l: &[Vec<u32>]| l.iter().enumerate().all(|(d, l)| d == me || !l.is_empty());
        let mine = f64::from(u8::from(touches(&send) && touches(&recv)));
        self.dense = ranks.gather_all(&[mine]).iter().all(|m| m[0] != 0.0);
        (self.send, self.recv) = (send, recv);
    }

    /// One step; `continue_step`: the particle stage also does the first half-kick and drift of
    /// the next step (as inside `World::run`), else the step ends with the forces and
    /// velocities at one time.
    fn step(&mut self, ranks: &dyn Ranks, continue_step: bool) {
        // whether any sphere drifted far enough: its owner found it and said so in the last
        // forward message (the ghosts' reference positions are NaN, so only owners find any)
        let mut need = std::mem::take(&mut self.rebuild_due);
        let t1 = Instant::now();
        self.w.advance_punch();
        if self.w.cell.is_some() {
            // the box moves alike on every rank (the same stress, summed over the ranks), and
            // its strain asks for a rebuild alike (the same list reach)
            self.w.advance_cell();
            self.follow_box();
            need |= self.w.flags().1;
        }
        self.w.times.punch += t1.elapsed();
        self.w.time += self.w.params.dt;
        self.w.step += 1;
        if need {
            let t = Instant::now();
            self.migrate(ranks);
            self.w.times.neighbour += t.elapsed();
        }
        let t2 = Instant::now();
        self.w.pair_stage();
        let t3 = Instant::now();
        self.w.times.pairs += t3 - t2;
        self.w.particle_stage(continue_step);
        // the punch's reaction and the box's virial: the rank's shares, then every rank's in rank
        // order
        let mine = self.sums();
        let far = self.w.flags().1;
        // the ghosts' kinematics after every step, the last one's too: a later chunk may evaluate
        // forces before it steps (after an expansion), and the damping reads the ghosts'
        // velocities (without them the thermal cycle drifted from one rank's by 3e-5 in density)
        self.w.times.particles += t3.elapsed();
        let (total, far) = self.forward(ranks, Some(mine), far);
        self.apply(total);
        self.rebuild_due = far;
    }

    /// The ghosts' positions, velocities and angular velocities from their owners (after the
    /// particle stage: the drift of the next step, or the last step's second half-kick); returns
    /// the sums over ranks of `sums` (in rank order; zeros for None) and whether `far` is true on
    /// any rank.
    fn forward(&mut self, ranks: &dyn Ranks, sums: Option<Sums>, far: bool) -> (Sums, bool) {
        let words = KINEMATIC_WORDS;
        let mut head = [0.0; HEADER_WORDS];
        head[0] = f64::from(u8::from(far));
        head[1..].copy_from_slice(&sums.unwrap_or_default());
        // the heads travel in the messages (dense) or by an all-gather (sparse)
        let in_message = if self.dense { HEADER_WORDS } else { 0 };
        let p = &self.w.particles;
        let f = &mut self.forward_buffers;
        f.send.clear();
        f.send_counts.clear();
        for list in &self.send {
            if self.dense {
                f.send.extend_from_slice(&head);
            }
            for &i in list {
                let i = i as usize;
                for v in [p.pos[i], p.vel[i], p.omega[i]] {
                    f.send.extend_from_slice(&v.to_array());
                }
            }
            f.send_counts.push(in_message + words * list.len());
        }
        f.recv_counts.clear();
        f.recv_counts.extend(self.recv.iter().map(|l| in_message + words * l.len()));
        let t = Instant::now();
        let heads = if self.dense {
            ranks.exchange_into(&f.send, &f.send_counts, &mut f.recv, &f.recv_counts);
            Vec::new()
        } else {
            let heads = ranks.gather_all_fixed(&head);
            ranks.exchange_among_into(&f.send, &f.send_counts, &mut f.recv, &f.recv_counts);
            heads
        };
        self.w.times.exchange += t.elapsed();
        let (mut total, mut any): (Sums, bool) = ([0.0; HEADER_WORDS - 1], false);
        let p = &mut self.w.particles;
        let mut at = 0;
        for (r, (list, &n)) in self.recv.iter().zip(&f.recv_counts).enumerate() {
            let m = &f.recv[at..at + n];
            at += n;
            // every rank's head in rank order, whichever way it came: the same sums
            let h = if self.dense { &m[..HEADER_WORDS] } else { &heads[HEADER_WORDS * r..HEADER_WORDS * (r + 1)] };
            any |= h[0] != 0.0;
            for (t, v) in total.iter_mut().zip(&h[1..HEADER_WORDS]) {
                *t += v;
            }
            for (k, &i) in list.iter().enumerate() {
                let i = i as usize;
                let v = |j: usize| DVec3::from_slice(&m[in_message + words * k + 3 * j..]);
                (p.pos[i], p.vel[i], p.omega[i]) = (v(0), v(1), v(2));
            }
        }
        (total, any)
    }

    /// The ghosts never trigger a rebuild: their owners watch them.
    fn blind_ghosts(&mut self) {
        for (r, &o) in self.w.ref_pos.iter_mut().zip(&self.owned) {
            if !o {
                *r = DVec3::NAN;
            }
        }
    }

    /// The states of the pairs whose lower id this rank owns (the copies that are kept).
    fn own_states(&self) -> Vec<(KeyedState<L::State>, usize, usize)> {
        let p = &self.w.particles;
        let mut local: Vec<(u32, u32)> = p.id.iter().enumerate().map(|(k, &id)| (id, k as u32)).collect();
        local.sort_unstable();
        let index_of = |id: u32| local[local.binary_search_by_key(&id, |e| e.0).expect("a listed sphere")].1 as usize;
        self.w.states_by_id().into_iter().map(|k| (k, index_of(k.ids[0]), index_of(k.ids[1]))).filter(|&(_, a, _)| self.owned[a]).collect()
    }

    /// A rebuild across ranks: every owned sphere and every kept state goes to the ranks whose
    /// slab or halo holds it now; each rank then sorts and lists its new set.
    fn migrate(&mut self, ranks: &dyn Ranks) {
        let (me, size) = (ranks.rank(), ranks.size());
        let states = self.own_states();
        let p = &self.w.particles;
        let mut spheres: Vec<Vec<f64>> = vec![Vec::new(); size];
        let mut keyed: Vec<Vec<f64>> = vec![Vec::new(); size];
        let peer: Vec<bool> = (0..size).map(|d| self.touches(d)).collect();
        let mut beyond = false;
        for i in (0..p.len()).filter(|&i| self.owned[i]) {
            let x = p.pos[i];
            if self.grid.owner(x) != me {
                self.migrations += 1;
            }
            for d in (0..size).filter(|&d| self.member(d, i)) {
                beyond |= d != me && !peer[d];
                pack_sphere(&self.w, i, &mut spheres[d]);
            }
        }
        for (k, a, b) in &states {
            for d in (0..size).filter(|&d| self.member(d, *a) && self.member(d, *b)) {
                pack_state(k, &mut keyed[d]);
            }
        }
        // to the touching bricks alone when no rank's spheres go beyond them (a sphere moves at
        // most half the skin between rebuilds, so it stays within them unless the cuts moved),
        // else to every rank; the same choice on every rank. While every brick touches every
        // other, the all-to-all carries the same messages.
        let among = !self.dense && ranks.gather_all(&[f64::from(u8::from(beyond))]).iter().all(|m| m[0] == 0.0);
        let out: Vec<Vec<f64>> = spheres
            .into_iter()
            .zip(keyed)
            .enumerate()
            .map(|(d, (s, k))| {
                if among && d != me && !peer[d] {
                    return Vec::new();
                }
                let mut m = vec![s.len() as f64];
                m.extend(s);
                m.extend(k);
                m
            })
            .collect();
        let t = Instant::now();
        let back = if among {
            self.migrated_among += 1;
            let peers: Vec<usize> = (0..size).filter(|&d| peer[d]).collect();
            ranks.exchange_among(out, &peers)
        } else {
            self.migrated_to_all += u64::from(!self.dense);
            ranks.exchange(out)
        };
        self.w.times.exchange += t.elapsed();
        let mut records: Vec<&[f64]> = Vec::new();
        let mut states: Vec<KeyedState<L::State>> = Vec::new();
        let words = sphere_words::<L::State>();
        for m in back.iter().filter(|m| !m.is_empty()) {
            let ns = m[0] as usize;
            records.extend(m[1..1 + ns].chunks_exact(words));
            states.extend(m[1 + ns..].chunks_exact(2 + L::State::WORDS).map(unpack_state::<L::State>));
        }
        records.sort_unstable_by_key(|r| r[0] as u32);
        states.sort_unstable_by_key(|k| k.ids);
        self.w.adopt(&records, &states);
        self.relist(ranks);
    }

    /// The rank world's rebuild, at one step on every rank: its sort and pair list, owners and
    /// forward lists, the ghost pairs dropped, the ghosts blind to the rebuild trigger, the pairs
    /// counted for the virial. In a periodic box the list's reach (which with the box's strain
    /// triggers the next rebuild) is the largest over the ranks, so that all rebuild together.
    fn relist(&mut self, ranks: &dyn Ranks) {
        self.w.rebuild();
        self.rebuilds += 1;
        self.index(ranks);
        self.drop_ghost_pairs();
        self.blind_ghosts();
        if self.w.cell.is_none() {
            // the die's particle stage skips the ghosts: the forward message replaces their motion
            self.w.ghosts = self.owned.iter().map(|&o| !o).collect();
        }
        let (p, c) = (&self.w.particles, &self.w.contacts);
        self.counted = c
            .pairs
            .iter()
            .map(|&[a, b]| {
                let (a, b) = (a as usize, b as usize);
                self.owned[if p.id[a] < p.id[b] { a } else { b }]
            })
            .collect();
        self.uncounted = (0..self.counted.len() as u32).filter(|&k| !self.counted[k as usize]).collect();
        if let Some(reach) = self.w.cell.as_ref().map(|c| c.list_reach) {
            let most = ranks.gather_all(&[reach]).iter().map(|m| m[0]).fold(reach, f64::max);
            if let Some(c) = self.w.cell.as_mut() {
                c.list_reach = most;
            }
        }
    }

    /// The grid's cuts follow the periodic box along their axes (its strain, an expansion), as
    /// every centre is remapped with it.
    fn follow_box(&mut self) {
        if let Some(c) = self.w.cell.as_ref() {
            self.grid.fit_box(c.lengths);
        }
    }

    /// This rank's sums, after a particle stage (a step's, or `compute_forces`'): the punch's
    /// reaction from its owned spheres, as the stage summed it by blocks (a die's stage skips the
    /// ghosts; a periodic cell has no punch), and the virial of the pairs it counts.
    fn sums(&self) -> Sums {
        debug_assert!(self.w.cell.is_some() || self.w.ghosts.len() == self.owned.len(), "a die's rank world skips its ghosts");
        let punch = self.w.punch_share();
        let v = self.w.virial_without(&self.uncounted);
        [punch, v[0], v[1], v[2], v[3], v[4], v[5]]
    }

    /// The sums over the ranks set the punch force and the box's stress, as `World::run`'s
    /// measures set them.
    fn apply(&mut self, total: Sums) {
        if let Some(p) = self.w.die.punch.as_mut() {
            p.force = -total[0];
        }
        if self.w.cell.is_some() {
            self.w.set_cell_virial([total[1], total[2], total[3], total[4], total[5], total[6]]);
        }
    }

    /// Drops the pairs of two ghosts from the list: their forces are the owners' to compute (the
    /// ghosts' forces come with the forward message), and their states the owners' to keep. The
    /// owned spheres' sums keep their pairs in the same order.
    fn drop_ghost_pairs(&mut self) {
        let c = &self.w.contacts;
        let keep: Vec<usize> = (0..c.len())
            .filter(|&k| {
                let [a, b] = c.pairs[k];
                self.owned[a as usize] || self.owned[b as usize]
            })
            .collect();
        if keep.len() == c.len() {
            return;
        }
        let pairs: Vec<[u32; 2]> = keep.iter().map(|&k| c.pairs[k]).collect();
        let carry: Vec<([u32; 2], L::State)> =
            keep.iter().filter(|&&k| !c.state[k].is_fresh()).map(|&k| (c.pairs[k], c.state[k])).collect();
        let n = self.w.particles.len();
        self.w.lost_states += self.w.contacts.install(n, pairs, &carry) as u64;
    }

    /// Every rank's owned spheres and kept pairs (with their last results) into `whole`, on every
    /// rank; the spheres sorted by id. The rank's stage times move into the whole world's.
    fn gather_into(&mut self, whole: &mut World<L>, ranks: &dyn Ranks) {
        let mut m = Vec::new();
        let owned: Vec<usize> = (0..self.owned.len()).filter(|&i| self.owned[i]).collect();
        m.push(owned.len() as f64);
        for &i in &owned {
            pack_sphere(&self.w, i, &mut m);
        }
        // each pair that interacted or holds a state, from the rank that owns its lower id
        let c = &self.w.contacts;
        let p = &self.w.particles;
        for (k, &[a, b]) in c.pairs.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            let (lo, hi) = if p.id[a] < p.id[b] { (a, b) } else { (b, a) };
            if !self.owned[lo] || (c.live[k] == 0 && c.state[k].is_fresh()) {
                continue;
            }
            let flip = lo != a;
            let state = if flip { c.state[k].mirrored() } else { c.state[k] };
            pack_state(&KeyedState { ids: [p.id[lo], p.id[hi]], state }, &mut m);
            // the result seen from the lower id: the force on it flips, n × F_t does not
            let o = c.out[k];
            let f = if flip { -o.f } else { o.f };
            m.extend_from_slice(&f.to_array());
            m.extend_from_slice(&o.c.to_array());
            m.push(o.h);
            m.push(c.live[k] as f64);
        }
        let back = ranks.gather_all(&m);
        let words = sphere_words::<L::State>();
        let mut records: Vec<&[f64]> = Vec::new();
        let mut pairs: Vec<(KeyedState<L::State>, PairOut, u8)> = Vec::new();
        for m in &back {
            let ns = m[0] as usize * words;
            records.extend(m[1..1 + ns].chunks_exact(words));
            for r in m[1 + ns..].chunks_exact(2 + L::State::WORDS + 8) {
                let (k, o) = r.split_at(2 + L::State::WORDS);
                let out = PairOut { f: DVec3::from_slice(o), c: DVec3::from_slice(&o[3..]), h: o[6] };
                pairs.push((unpack_state::<L::State>(k), out, o[7] as u8));
            }
        }
        records.sort_unstable_by_key(|r| r[0] as u32);
        pairs.sort_unstable_by_key(|e| e.0.ids);
        let keyed: Vec<KeyedState<L::State>> = pairs.iter().map(|e| e.0).collect();
        whole.adopt(&records, &keyed);
        // the pairs' last results, so that the whole world measures as after `run`
        let c = &mut whole.contacts;
        for (k, e) in pairs.iter().enumerate() {
            c.out[k] = e.1;
            c.live[k] = e.2;
        }
        whole.die = self.w.die.clone();
        whole.cell = self.w.cell.clone();
        whole.time = self.w.time;
        whole.step = self.w.step;
        let t = self.w.times;
        whole.times.integrate += t.integrate;
        whole.times.punch += t.punch;
        whole.times.neighbour += t.neighbour;
        whole.times.pairs += t.pairs;
        whole.times.particles += t.particles;
        whole.times.exchange += t.exchange;
        self.w.times = Default::default();
        // forces valid; the list is the gathered pairs', rebuilt before the next step
        whole.set_flags(true, true);
    }
}

/// Words of a sphere's record: id, kinematics and forces, radius, masses and inertias, material,
/// wall states, wall results.
fn sphere_words<S: ContactState>() -> usize {
    1 + MOTION_WORDS + 5 + 1 + N_WALLS * S::WORDS + 11
}

fn pack_sphere<L: ContactLaw>(w: &World<L>, i: usize, m: &mut Vec<f64>) {
    let p = &w.particles;
    m.push(p.id[i] as f64);
    for v in [p.pos[i], p.vel[i], p.omega[i], p.force[i], p.torque[i]] {
        m.extend_from_slice(&v.to_array());
    }
    m.extend_from_slice(&[p.radius[i], p.mass[i], p.inv_mass[i], p.inertia[i], p.inv_inertia[i], p.material[i] as f64]);
    for s in &w.wall_state[N_WALLS * i..N_WALLS * (i + 1)] {
        s.pack(m);
    }
    let o = w.wall_out[i];
    m.extend_from_slice(&o.bottom.to_array());
    m.extend_from_slice(&o.cylinder.to_array());
    m.push(o.cylinder_normal);
    m.extend_from_slice(&o.punch.to_array());
    m.push(o.touching as f64);
}

fn pack_state<S: ContactState>(k: &KeyedState<S>, m: &mut Vec<f64>) {
    m.push(k.ids[0] as f64);
    m.push(k.ids[1] as f64);
    k.state.pack(m);
}

fn unpack_state<S: ContactState>(r: &[f64]) -> KeyedState<S> {
    KeyedState { ids: [r[0] as u32, r[1] as u32], state: S::unpack(&r[2..2 + S::WORDS]) }
}

impl<L: ContactLaw> World<L> {
    /// Replaces the spheres by `records` (sphere records, sorted by id) and installs `states`
    /// (keyed by ids, sorted) as the current pair list; the caller rebuilds or sets the results.
    fn adopt(&mut self, records: &[&[f64]], states: &[KeyedState<L::State>]) {
        let sw = L::State::WORDS;
        let mut p = Particles::new();
        let mut wall_state = Vec::with_capacity(N_WALLS * records.len());
        let mut wall_out = Vec::with_capacity(records.len());
        for r in records {
            let v = |j: usize| DVec3::from_slice(&r[1 + 3 * j..]);
            let s = &r[1 + MOTION_WORDS..];
            p.id.push(r[0] as u32);
            p.pos.push(v(0));
            p.vel.push(v(1));
            p.omega.push(v(2));
            p.force.push(v(3));
            p.torque.push(v(4));
            p.radius.push(s[0]);
            p.mass.push(s[1]);
            p.inv_mass.push(s[2]);
            p.inertia.push(s[3]);
            p.inv_inertia.push(s[4]);
            p.material.push(s[5] as u16);
            let ws = &s[6..6 + N_WALLS * sw];
            wall_state.extend(ws.chunks_exact(sw.max(1)).take(N_WALLS).map(L::State::unpack));
            if sw == 0 {
                wall_state.extend((0..N_WALLS).map(|_| L::State::default()));
            }
            let o = &s[6 + N_WALLS * sw..];
            wall_out.push(WallOut {
                bottom: DVec3::from_slice(o),
                cylinder: DVec3::from_slice(&o[3..]),
                cylinder_normal: o[6],
                punch: DVec3::from_slice(&o[7..]),
                touching: o[10] as u8,
            });
        }
        self.particles = p;
        self.lost_states += self.install_keyed(states) as u64;
        self.wall_state = wall_state;
        self.wall_out = wall_out;
        self.ref_pos.clone_from(&self.particles.pos);
    }
}
