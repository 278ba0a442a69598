//! The world: particles, die and punch, contact store and law, and the time step.
//!
//! One step (velocity Verlet, as LIGGGHTS nve/sphere) is a sequence of named, timed stages:
//!
//! 1. `integrate`: second half-kick of the previous step, first half-kick and drift of this one,
//!    and the displacement check for the Verlet list (parallel over particles);
//! 2. `punch`: the punch controller sets the punch velocity from the last measured force and
//!    moves it;
//! 3. `neighbour`: when a particle moved more than skin/2 since the last build, the particles are
//!    sorted by cell, the pair list rebuilt from a cell grid and the contact states merged into it;
//! 4. `pairs`: every pair in the list is evaluated by the contact law into a per-pair result
//!    (parallel over pairs, each pair written by one task);
//! 5. `particles`: each particle sums its pair results in a fixed order (pairs where it is first,
//!    then pairs where it is second, each in increasing pair index), adds its wall contacts and
//!    gravity (parallel over particles).
//!
//! Stages 5 and 1 of the next step run in one pass. Every sum has a fixed order, so the results
//! are bit-for-bit the same for any number of threads.
//!
//! With several threads, `run` keeps one team of threads for all its steps (`run_team` and the
//! `team` module): stages 4 and 5 are shared out in chunks, stages 2 and 3 are done by the
//! leader while the others wait, and the team meets twice a step.

use crate::engine::cell::PeriodicCell;
use crate::engine::contacts::ContactStore;
use crate::engine::particles::Particles;
use crate::engine::team::{Shares, StagePlan, StageQueue, TeamSync};
use crate::engine::walls::{Die, N_WALLS};
use crate::laws::{ContactLaw, StepContext};
use glam::DVec3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Forces of the walls on one particle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WallOut {
    /// Force of the bottom plate on the particle.
    pub bottom: DVec3,
    /// Force of the die wall on the particle.
    pub cylinder: DVec3,
    /// Normal (radial, inward) force magnitude of the die wall on the particle.
    pub cylinder_normal: f64,
    /// Force of the punch on the particle.
    pub punch: DVec3,
    /// Bit w set: in contact with wall w.
    pub touching: u8,
}

/// Wall time spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub integrate: Duration,
    pub punch: Duration,
    pub neighbour: Duration,
    pub pairs: Duration,
    pub particles: Duration,
    /// A decomposed run's exchanges between the ranks, waiting for the others included
    /// ([`crate::engine::decomposed`]): each step's forward message, beside the other stages,
    /// and the migrations' messages, which are also part of `neighbour`.
    pub exchange: Duration,
}

impl StageTimes {
    pub fn total(&self) -> Duration {
        self.integrate + self.punch + self.neighbour + self.pairs + self.particles
    }
    pub fn as_json(&self) -> serde_json::Value {
        serde_json::json!({
            "integrate_and_particles_s": (self.integrate + self.particles).as_secs_f64(),
            "punch_s": self.punch.as_secs_f64(),
            "neighbour_s": self.neighbour.as_secs_f64(),
            "pairs_s": self.pairs.as_secs_f64(),
            "exchange_s": self.exchange.as_secs_f64(),
        })
    }

    /// Every rank's stage times (collective), in rank order, as [`StageTimes::as_json`]: where a
    /// decomposed run's time goes on each rank (a rank that waits long in `exchange_s` while
    /// another does not is the lighter of the two). Empty on one rank.
    pub fn by_rank(&self, ranks: &dyn sinterscale_core::ranks::Ranks) -> Vec<serde_json::Value> {
        if ranks.size() <= 1 {
            return Vec::new();
        }
        let mine = [self.integrate, self.punch, self.neighbour, self.pairs, self.particles, self.exchange].map(|d| d.as_secs_f64());
        let secs = |v: f64| Duration::from_secs_f64(v.max(0.0));
        ranks
            .gather_all(&mine)
            .iter()
            .map(|m| {
                let t = StageTimes {
                    integrate: secs(m[0]),
                    punch: secs(m[1]),
                    neighbour: secs(m[2]),
                    pairs: secs(m[3]),
                    particles: secs(m[4]),
                    exchange: secs(m[5]),
                };
                t.as_json()
            })
            .collect()
    }
}

/// Run-time parameters of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldParams {
    pub dt: f64,
    pub gravity: DVec3,
    /// Verlet skin, m.
    pub skin: f64,
    /// Masses are multiplied by this (density scaling); gravity acts on the true mass.
    pub mass_scale: f64,
}

pub struct World<L: ContactLaw> {
    pub particles: Particles,
    /// The die's walls and punch; unused (no punch, no walls act) in a periodic world.
    pub die: Die,
    /// Some: a periodic world (the box of an RVE, [`crate::engine::cell`]) with no walls.
    pub cell: Option<PeriodicCell>,
    pub law: L,
    pub contacts: ContactStore<L::State>,
    /// Wall history, `N_WALLS` per particle: index `N_WALLS * i + wall`.
    pub wall_state: Vec<L::State>,
    pub wall_out: Vec<WallOut>,
    pub params: WorldParams,
    pub time: f64,
    pub step: u64,
    pub temperature: f64,
    pub dtemperature_dt: f64,
    /// Positions at the last neighbour-list build.
    pub ref_pos: Vec<DVec3>,
    pub rebuilds: u64,
    /// Carried states that found no pair at a rebuild (a correctness alarm; stays 0).
    pub lost_states: u64,
    pub times: StageTimes,
    /// Set while `compute_forces` evaluates without advancing contact states.
    eval_only: bool,
    /// Punch force partial sums per block of `PUNCH_BLOCK` particles (z force on the particles).
    punch_blocks: Vec<f64>,
    /// The pair stage's working arrays when it runs on this thread alone.
    pair_scratch: Box<PairScratch<L::State>>,
    /// Periodic world: each pair's branch vector (written by the pair stage) and the virial
    /// partial sums per block of `PUNCH_BLOCK` particles (xx, yy, zz, xy, xz, yz).
    branch: Vec<DVec3>,
    stress_blocks: Vec<[f64; 6]>,
    /// By particle, in a die: a rank world's ghost, whose motion its owner sends each step
    /// (`engine::decomposed`), so that the particle stage skips it (its sums, wall contacts and
    /// kicks would be overwritten unread). Empty: every particle is integrated. Cleared at every
    /// rebuild (which reorders the particles); the rank world sets it again.
    pub(crate) ghosts: Vec<bool>,
    forces_valid: bool,
    needs_rebuild: bool,
}

/// Particles per partial sum of the punch force (fixed, independent of the thread count).
const PUNCH_BLOCK: usize = 64;

mod jobs;
mod rebuild;

use jobs::*;

impl<L: ContactLaw> World<L> {
    /// A world; `params.mass_scale` must be positive and finite (input checks say so to the user).
    pub fn new(particles: Particles, die: Die, law: L, params: WorldParams) -> Self {
        assert!(params.mass_scale.is_finite() && params.mass_scale > 0.0, "mass_scale must be positive");
        let mut particles = particles;
        // the arrays are permuted in place at every rebuild: their capacity is the run's
        particles.shrink_to_fit();
        if params.mass_scale != 1.0 {
            particles.scale_mass(params.mass_scale);
        }
        let n = particles.len();
        World {
            particles,
            die,
            cell: None,
            law,
            contacts: ContactStore::default(),
            wall_state: vec![L::State::default(); N_WALLS * n],
            wall_out: vec![WallOut::default(); n],
            params,
            time: 0.0,
            step: 0,
            temperature: 293.0,
            dtemperature_dt: 0.0,
            ref_pos: Vec::new(),
            rebuilds: 0,
            lost_states: 0,
            times: StageTimes::default(),
            punch_blocks: Vec::new(),
            pair_scratch: PairScratch::new(),
            branch: Vec::new(),
            stress_blocks: Vec::new(),
            ghosts: Vec::new(),
            eval_only: false,
            forces_valid: false,
            needs_rebuild: true,
        }
    }

    /// A periodic world: the particles in the box `cell` (periodic in x, y and z), no walls and
    /// no gravity unless `params` sets it.
    pub fn periodic(particles: Particles, cell: PeriodicCell, law: L, params: WorldParams) -> Self {
        let mut w = World::new(particles, Die::new(1.0), law, params);
        w.cell = Some(cell);
        w
    }

    /// (forces valid, rebuild pending): for checkpoints.
    pub fn flags(&self) -> (bool, bool) {
        (self.forces_valid, self.needs_rebuild)
    }

    pub(crate) fn set_flags(&mut self, forces_valid: bool, needs_rebuild: bool) {
        self.forces_valid = forces_valid;
        self.needs_rebuild = needs_rebuild;
    }

    /// The context of the next force evaluation; dt is 0 while `compute_forces` only re-evaluates
    /// forces at the current state (laws must then not advance their states).
    pub fn context(&self) -> StepContext {
        StepContext {
            dt: if self.eval_only { 0.0 } else { self.params.dt },
            time: self.time,
            temperature: self.temperature,
            dtemperature_dt: self.dtemperature_dt,
            law_constant: (self.temperature, self.law.temperature_constant(self.temperature)),
        }
    }

    /// Affine thermal expansion by the factor `q` about the die axis and its bottom plate
    /// (docs/model.md §2.3, revised): centres, radii, the die radius and the punch height scale alike,
    /// and every contact state scales the lengths it holds ([`ContactLaw::scale_lengths`]).
    /// Overlaps and neck radii then grow with the radii, so the relative density, the
    /// coordination and a/r are unchanged: expansion alone neither densifies the compact nor
    /// stiffens its necks. Velocities are left alone (the expansion is applied between steps, not
    /// as a velocity the dashpots would see). The Verlet list's displacement check sees the moved
    /// centres; growing radii are the caller's to watch (rebuild when they pass a share of the
    /// skin).
    pub fn expand(&mut self, q: f64) {
        if let Some(c) = self.cell.as_mut() {
            // the box and everything in it, about the origin; the list's reference with them
            c.lengths *= q;
            c.ref_lengths *= q;
            c.velocity *= q;
            for x in self.particles.pos.iter_mut().chain(self.ref_pos.iter_mut()) {
                *x *= q;
            }
            for r in self.particles.radius.iter_mut() {
                *r *= q;
            }
            for st in self.contacts.state.iter_mut() {
                self.law.scale_lengths(st, q);
            }
            self.forces_valid = false;
            return;
        }
        let z0 = self.die.bottom_z;
        for x in self.particles.pos.iter_mut() {
            *x = DVec3::new(x.x * q, x.y * q, z0 + (x.z - z0) * q);
        }
        for r in self.particles.radius.iter_mut() {
            *r *= q;
        }
        self.die.radius *= q;
        if let Some(p) = self.die.punch.as_mut() {
            p.z = z0 + (p.z - z0) * q;
        }
        for st in self.contacts.state.iter_mut() {
            self.law.scale_lengths(st, q);
        }
        self.forces_valid = false;
    }

    /// Call after changing particles, walls or the punch from outside: forces are recomputed
    /// (and the pair list rebuilt) before the next step.
    pub fn invalidate(&mut self) {
        self.forces_valid = false;
        self.needs_rebuild = true;
    }

    /// Forces at the current positions (valid after `run` or `compute_forces`).
    pub fn compute_forces(&mut self) {
        // an evaluation, not the end of a step: no half-kick of the velocities (the particle
        // stage kicks when the forces of a previous evaluation are valid, as inside `run`)
        self.forces_valid = false;
        if self.needs_rebuild {
            self.rebuild();
        }
        // like LIGGGHTS' setup: forces at the current state, contact histories not advanced
        self.eval_only = true;
        self.pair_stage();
        self.particle_stage(false);
        self.eval_only = false;
        self.measure_punch();
        self.measure_cell();
        self.forces_valid = true;
    }

    /// Advances `nsteps` steps. Before and after, positions, velocities and forces refer to the
    /// same time; `run(a)` then `run(b)` gives bit-for-bit the state of `run(a + b)`, and the
    /// state does not depend on the number of threads.
    pub fn run(&mut self, nsteps: u64) {
        if nsteps == 0 {
            return;
        }
        if !self.forces_valid {
            self.compute_forces();
        }
        // first half-kick and drift of the first step
        let t0 = Instant::now();
        self.first_kick_drift();
        self.times.integrate += t0.elapsed();
        let threads = rayon::current_num_threads();
        // a team spins between stages: with more threads than cores it would fight itself
        if threads > 1 && threads <= cores() && nsteps >= TEAM_MIN_STEPS && self.particles.len() >= threads * TEAM_MIN_PARTICLES_PER_THREAD
        {
            self.run_team(nsteps, threads);
            return;
        }
        for s in 0..nsteps {
            self.begin_step();
            let t2 = Instant::now();
            self.pair_stage();
            let t3 = Instant::now();
            self.times.pairs += t3 - t2;
            self.particle_stage(s + 1 < nsteps);
            self.measure_punch();
            self.measure_cell();
            self.times.particles += t3.elapsed();
        }
    }

    /// The serial start of a step: punch control and motion, the clock, a pending rebuild.
    fn begin_step(&mut self) {
        let t0 = Instant::now();
        self.advance_punch();
        if self.cell.is_some() {
            self.advance_cell();
        }
        self.times.punch += t0.elapsed();
        self.time += self.params.dt;
        self.step += 1;
        if self.needs_rebuild {
            self.rebuild();
        }
    }

    /// `run` with a team of `members` threads (this one and `members − 1` scoped threads) that
    /// keeps the same pair and particle ranges step after step. The numbers are those of the
    /// single-thread loop: every result is written by one thread into its own slot and every sum
    /// keeps its fixed order.
    fn run_team(&mut self, nsteps: u64, members: usize) {
        let team = TeamState::<L> {
            sync: TeamSync::new(members),
            jobs: std::cell::UnsafeCell::new(None),
            pair_queue: StageQueue::new(members),
            particle_queue: StageQueue::new(members),
            moved: AtomicBool::new(false),
        };
        let world = WorldPtr(self as *mut Self);
        let team = &team;
        // a member's body; a panic anywhere poisons the team so that nobody spins forever
        let guarded = |body: &dyn Fn()| {
            if let Err(e) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)) {
                team.sync.poison();
                std::panic::resume_unwind(e);
            }
        };
        // one member's part of the two parallel stages of a step
        let pairs = |jobs: &StepJobs<L>, m: usize, scratch: &mut PairScratch<L::State>| {
            // SAFETY: each chunk is claimed by one member; particles are not written meanwhile
            team.pair_queue.work(m, |c| unsafe { jobs.pairs.run(jobs.pair_range(c), scratch) });
        };
        let particles = |jobs: &StepJobs<L>, m: usize| {
            let mut far = false;
            // SAFETY: each chunk (one punch block) is claimed by one member; the pair results are
            // not written meanwhile
            team.particle_queue.work(m, |c| far |= unsafe { jobs.particles.run(jobs.particle_range(c)) });
            if far {
                team.moved.store(true, Ordering::Relaxed);
            }
        };
        // the leader: serial work between the meetings, the balance, its own part of each stage
        let lead = || {
            let mut shares = Shares::even(members);
            let mut s = 0u64;
            let mut t_particles = Instant::now();
            let mut t_pairs = Duration::ZERO;
            let mut scratch = PairScratch::new();
            loop {
                // SAFETY: the other members wait in `arrive` while the leader holds the world
                let stop = team.sync.lead(|| unsafe {
                    let w = &mut *world.0;
                    if s > 0 {
                        w.measure_punch();
                        w.measure_cell();
                        if team.moved.swap(false, Ordering::Relaxed) {
                            w.needs_rebuild = true;
                        }
                        w.times.particles += t_particles.elapsed();
                    }
                    w.times.pairs += std::mem::take(&mut t_pairs);
                    let slot = &mut *team.jobs.get();
                    if s == nsteps {
                        if let Some(j) = slot.as_mut() {
                            j.stop = true;
                        }
                        return true;
                    }
                    let rebalance = s > 0 && s.is_multiple_of(BALANCE_WINDOW);
                    if rebalance {
                        // a chunk's cost is its pairs' and its particles' (a zero: not measured)
                        let (cp, cq) = (team.pair_queue.take_window(), team.particle_queue.take_window());
                        let cost: Vec<f64> = cp.iter().zip(&cq).map(|(p, q)| if *p > 0.0 && *q > 0.0 { p + q } else { 0.0 }).collect();
                        shares.adapt(&cost);
                    }
                    w.begin_step();
                    let pairs = w.pair_job();
                    let particles = w.particle_job(s + 1 < nsteps);
                    let plan = match slot.take() {
                        Some(j) if !rebalance => j.plan,
                        _ => StagePlan::new(w.particles.len().div_ceil(PUNCH_BLOCK), &shares),
                    };
                    team.pair_queue.reset(&plan);
                    team.particle_queue.reset(&plan);
                    *slot = Some(StepJobs { pairs, particles, plan, stop: false });
                    false
                });
                if stop {
                    return;
                }
                // SAFETY: the jobs stay as published until the next `lead`
                let jobs = unsafe { (*team.jobs.get()).as_ref().unwrap() };
                let t2 = Instant::now();
                pairs(jobs, 0, &mut scratch);
                team.sync.lead(|| ());
                let t3 = Instant::now();
                t_pairs += t3 - t2;
                particles(jobs, 0);
                t_particles = t3;
                s += 1;
            }
        };
        // a member other than the leader
        let member = |m: usize| {
            let mut scratch = PairScratch::new();
            loop {
                team.sync.arrive();
                // SAFETY: published by the leader before it released the team
                let jobs = unsafe { (*team.jobs.get()).as_ref().unwrap() };
                if jobs.stop {
                    return;
                }
                pairs(jobs, m, &mut scratch);
                team.sync.arrive();
                particles(jobs, m);
            }
        };
        std::thread::scope(|scope| {
            for m in 1..members {
                let member = &member;
                let guarded = &guarded;
                scope.spawn(move || guarded(&|| member(m)));
            }
            guarded(&lead);
        });
    }

    pub(crate) fn advance_punch(&mut self) {
        let area = self.die.area();
        let (t, dt) = (self.time, self.params.dt);
        if let Some(p) = self.die.punch.as_mut() {
            p.advance(t, dt, area);
        }
    }

    /// The box's step: edge velocities from the controls, the edges moved, every centre and
    /// the list's reference positions remapped affinely; a rebuild when the box has strained
    /// enough since the last one to use up its share of the skin.
    pub(crate) fn advance_cell(&mut self) {
        let dt = self.params.dt;
        let Some(c) = self.cell.as_mut() else { return };
        let s = c.advance(dt);
        if s != DVec3::ONE {
            for x in self.particles.pos.iter_mut().chain(self.ref_pos.iter_mut()) {
                *x *= s;
            }
        }
        // the affine strain changes a pair's distance by up to strain × its reach; it gets a
        // fifth of the skin, the particles' own displacements the rest (0.4 skin each)
        if c.strain_since_build() * c.list_reach > 0.2 * self.params.skin {
            self.needs_rebuild = true;
        }
    }

    /// The averaged stress of the periodic box from the particle stage's block sums (fixed order).
    fn measure_cell(&mut self) {
        let mut v = [0.0f64; 6];
        for b in &self.stress_blocks {
            for k in 0..6 {
                v[k] += b[k];
            }
        }
        self.set_cell_virial(v);
    }

    /// The box's averaged stress from the virial Σ sym(d ⊗ f) over every pair (xx, yy, zz, xy,
    /// xz, yz): σ = virial / V.
    pub(crate) fn set_cell_virial(&mut self, v: [f64; 6]) {
        let Some(c) = self.cell.as_mut() else { return };
        let inv = 1.0 / c.volume();
        c.stress = [[v[0] * inv, v[3] * inv, v[4] * inv], [v[3] * inv, v[1] * inv, v[5] * inv], [v[4] * inv, v[5] * inv, v[2] * inv]];
    }

    /// The virial Σ sym(d ⊗ f) of every pair but the pairs `left_out`, from the last particle
    /// stage's block sums and the pair stage's branch vectors and forces (periodic worlds; zero in
    /// a die): a rank's share of the box's stress, leaving out the cross pairs another rank counts.
    pub(crate) fn virial_without(&self, left_out: &[u32]) -> [f64; 6] {
        let mut v = [0.0f64; 6];
        if self.cell.is_none() {
            return v;
        }
        for b in &self.stress_blocks {
            for k in 0..6 {
                v[k] += b[k];
            }
        }
        for &k in left_out {
            let (d, f) = (self.branch[k as usize], self.contacts.out[k as usize].f);
            v[0] -= d.x * f.x;
            v[1] -= d.y * f.y;
            v[2] -= d.z * f.z;
            v[3] -= 0.5 * (d.x * f.y + d.y * f.x);
            v[4] -= 0.5 * (d.x * f.z + d.z * f.x);
            v[5] -= 0.5 * (d.y * f.z + d.z * f.y);
        }
        v
    }

    /// The squared displacement since the last build that triggers a rebuild: (skin/2)² in a die,
    /// (0.4 skin)² in a periodic box (whose strain takes the rest, [`World::advance_cell`]).
    pub(crate) fn skin_trigger2(&self) -> f64 {
        let f = if self.cell.is_some() { 0.4 } else { 0.5 };
        (f * self.params.skin).powi(2)
    }

    /// The last particle stage's punch reaction (the z force on the particles), summed over its
    /// blocks in order: the world's, or a rank world's share (its stage skips the ghosts).
    pub(crate) fn punch_share(&self) -> f64 {
        self.punch_blocks.iter().fold(0.0, |f, b| f + b)
    }

    fn measure_punch(&mut self) {
        // 0 − Σ b is −b₀ − b₁ − … bit for bit (negation is exact), +0 when nothing touches
        let f = 0.0 - self.punch_share();
        if let Some(p) = self.die.punch.as_mut() {
            p.force = f;
        }
    }

    pub(crate) fn first_kick_drift(&mut self) {
        let dt = self.params.dt;
        let half = 0.5 * dt;
        let skin2 = self.skin_trigger2();
        let n = self.particles.len();
        let p = &mut self.particles;
        let pos = Shared::of(&mut p.pos);
        let vel = Shared::of(&mut p.vel);
        let om = Shared::of(&mut p.omega);
        let (force, torque, im, ii) = (&p.force, &p.torque, &p.inv_mass, &p.inv_inertia);
        let refp = &self.ref_pos;
        let moved = AtomicBool::new(false);
        par_ranges(n, 256, |r| {
            let mut far = false;
            for i in r {
                // SAFETY: each index is visited by exactly one range
                unsafe {
                    let v = vel.at(i);
                    *v += half * im[i] * force[i];
                    *om.at(i) += half * ii[i] * torque[i];
                    let x = pos.at(i);
                    *x += dt * *v;
                    far |= (*x - refp[i]).length_squared() > skin2;
                }
            }
            if far {
                moved.store(true, Ordering::Relaxed);
            }
        });
        if moved.into_inner() {
            self.needs_rebuild = true;
        }
    }

    fn cell_view(&mut self) -> Option<CellView> {
        let c = self.cell.as_ref()?;
        if self.branch.len() != self.contacts.len() {
            self.branch = vec![DVec3::ZERO; self.contacts.len()];
        }
        Some(CellView { lengths: c.lengths, inv_lengths: c.lengths.recip(), rate: c.strain_rate(), branch: Shared::of(&mut self.branch) })
    }

    fn pair_job(&mut self) -> PairJob<L> {
        let cell = self.cell_view();
        PairJob {
            law: &self.law,
            ctx: self.context(),
            p: ParticleViews::of(&mut self.particles),
            c: ContactViews::of(&mut self.contacts),
            cell,
        }
    }

    fn particle_job(&mut self, continue_step: bool) -> ParticleJob<L> {
        let n = self.particles.len();
        self.punch_blocks.resize(n.div_ceil(PUNCH_BLOCK), 0.0);
        let cell = match self.cell_view() {
            Some(v) => {
                self.stress_blocks.resize(n.div_ceil(PUNCH_BLOCK), [0.0; 6]);
                Some((v, Shared::of(&mut self.stress_blocks)))
            }
            None => None,
        };
        let skin2 = self.skin_trigger2();
        ParticleJob {
            law: &self.law,
            ctx: self.context(),
            dt: self.params.dt,
            skin2,
            gscale: self.params.gravity / self.params.mass_scale,
            bottom_z: self.die.bottom_z,
            die_radius: self.die.radius,
            wall_mat: self.die.material,
            punch: self.die.punch.as_ref().map(|p| (p.z, p.v)),
            // inside `run` (forces valid from the previous step) the second half-kick completes
            // the step; `compute_forces` alone only evaluates forces
            do_kick: self.forces_valid,
            continue_step,
            p: ParticleViews::of(&mut self.particles),
            c: ContactViews::of(&mut self.contacts),
            punch_blocks: Shared::of(&mut self.punch_blocks),
            wall_state: Shared::of(&mut self.wall_state),
            wall_out: Shared::of(&mut self.wall_out),
            ref_pos: Shared::of(&mut self.ref_pos),
            ghosts: Shared::of(&mut self.ghosts),
            cell,
        }
    }

    pub(crate) fn pair_stage(&mut self) {
        let job = self.pair_job();
        let n = self.contacts.len();
        // SAFETY: the ranges are disjoint; the particle arrays are not written meanwhile
        if rayon::current_num_threads() <= 1 {
            // the single-thread step loop: the world's scratch, not a new one per step
            unsafe { job.run(0..n, &mut self.pair_scratch) }
        } else {
            par_ranges(n, 512, |r| unsafe { job.run(r, &mut PairScratch::new()) });
        }
    }

    /// Accumulates forces, wall contacts and gravity; then the second half-kick, and when
    /// `continue_step`, the first half-kick and drift of the next step.
    pub(crate) fn particle_stage(&mut self, continue_step: bool) {
        let job = self.particle_job(continue_step);
        let moved = AtomicBool::new(false);
        // SAFETY: the ranges are disjoint and start at multiples of PUNCH_BLOCK; the pair results
        // are not written meanwhile
        par_ranges(self.particles.len(), 128, |r| {
            if unsafe { job.run(r) } {
                moved.store(true, Ordering::Relaxed);
            }
        });
        if moved.into_inner() {
            self.needs_rebuild = true;
        }
    }
}
