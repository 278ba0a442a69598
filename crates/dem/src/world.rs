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

use crate::contacts::{ContactStore, PairOut};
use crate::law::{ContactGeometry, ContactLaw, ContactState, PairView, Partner, StepContext};
use crate::particles::Particles;
use crate::team::{Shares, StagePlan, StageQueue, TeamSync};
use crate::walls::{Die, WallId, N_WALLS};
use glam::DVec3;
use rayon::prelude::*;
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
        })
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
    pub die: Die,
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
    forces_valid: bool,
    needs_rebuild: bool,
}

/// Particles per partial sum of the punch force (fixed, independent of the thread count).
const PUNCH_BLOCK: usize = 64;

/// The world, shared by a team's threads (each touches only its ranges between meetings).
struct WorldPtr<T>(*mut T);
unsafe impl<T> Send for WorldPtr<T> {}
unsafe impl<T> Sync for WorldPtr<T> {}

/// A raw view of an array that the stages share between threads; each stage's ranges are
/// disjoint, and the stages are separated by joins or team meetings.
struct Shared<T> {
    ptr: *mut T,
    len: usize,
}
impl<T> Clone for Shared<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Shared<T> {}
unsafe impl<T> Send for Shared<T> {}
unsafe impl<T> Sync for Shared<T> {}
impl<T> Shared<T> {
    fn of(v: &mut [T]) -> Self {
        Shared { ptr: v.as_mut_ptr(), len: v.len() }
    }
    /// # Safety
    /// `i` in bounds, and no other thread touches element `i` meanwhile.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    unsafe fn at(&self, i: usize) -> &mut T {
        debug_assert!(i < self.len);
        &mut *self.ptr.add(i)
    }
    /// # Safety
    /// Nobody writes the array while the slice is alive.
    #[inline(always)]
    unsafe fn slice<'a>(&self) -> &'a [T] {
        std::slice::from_raw_parts(self.ptr, self.len)
    }
}

/// The particle arrays as raw views, for the stages' jobs.
#[derive(Clone, Copy)]
struct ParticleViews {
    pos: Shared<DVec3>,
    vel: Shared<DVec3>,
    omega: Shared<DVec3>,
    force: Shared<DVec3>,
    torque: Shared<DVec3>,
    radius: Shared<f64>,
    mass: Shared<f64>,
    inv_mass: Shared<f64>,
    inv_inertia: Shared<f64>,
    material: Shared<u16>,
}

impl ParticleViews {
    fn of(p: &mut Particles) -> Self {
        ParticleViews {
            pos: Shared::of(&mut p.pos),
            vel: Shared::of(&mut p.vel),
            omega: Shared::of(&mut p.omega),
            force: Shared::of(&mut p.force),
            torque: Shared::of(&mut p.torque),
            radius: Shared::of(&mut p.radius),
            mass: Shared::of(&mut p.mass),
            inv_mass: Shared::of(&mut p.inv_mass),
            inv_inertia: Shared::of(&mut p.inv_inertia),
            material: Shared::of(&mut p.material),
        }
    }
}

/// The contact store's arrays as raw views, for the stages' jobs.
struct ContactViews<S> {
    pairs: Shared<[u32; 2]>,
    state: Shared<S>,
    out: Shared<PairOut>,
    out2: Shared<PairOut>,
    live: Shared<u8>,
    slot: Shared<u32>,
    first: Shared<u32>,
    second_off: Shared<u32>,
}
impl<S> Clone for ContactViews<S> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<S> Copy for ContactViews<S> {}

impl<S> ContactViews<S> {
    fn of(c: &mut ContactStore<S>) -> Self {
        ContactViews {
            pairs: Shared::of(&mut c.pairs),
            state: Shared::of(&mut c.state),
            out: Shared::of(&mut c.out),
            out2: Shared::of(&mut c.out2),
            live: Shared::of(&mut c.live),
            slot: Shared::of(&mut c.second_slot),
            first: Shared::of(&mut c.first),
            second_off: Shared::of(&mut c.second_off),
        }
    }
}

/// Calls `f` on disjoint index ranges covering 0..n, in parallel when the pool has threads.
/// Range starts are multiples of `PUNCH_BLOCK`, so per-block partial sums do not depend on the
/// number of threads.
fn par_ranges(n: usize, min_chunk: usize, f: impl Fn(std::ops::Range<usize>) + Sync) {
    let threads = rayon::current_num_threads();
    if threads <= 1 || n < 2 * min_chunk {
        f(0..n);
        return;
    }
    let chunks = (threads * 4).min(n.div_ceil(min_chunk)).max(1);
    let size = n.div_ceil(chunks).next_multiple_of(PUNCH_BLOCK);
    let chunks = n.div_ceil(size);
    (0..chunks).into_par_iter().for_each(|c| {
        let lo = c * size;
        let hi = ((c + 1) * size).min(n);
        if lo < hi {
            f(lo..hi)
        }
    });
}

/// Pairs per block of the pair stage: the interacting ones of a block are gathered and evaluated
/// together.
const PAIR_BLOCK: usize = 128;

/// A thread's working arrays for the pair stage's blocks (two passes per block: find the
/// interacting pairs without branching on it, the test being unpredictable, then evaluate only
/// those), made once per thread and stage, not per block.
struct PairScratch<S> {
    touch: [u32; PAIR_BLOCK],
    ij: [[u32; 2]; PAIR_BLOCK],
    st: [S; PAIR_BLOCK],
    po: [PairOut; PAIR_BLOCK],
}

impl<S: ContactState> PairScratch<S> {
    fn new() -> Box<Self> {
        Box::new(PairScratch {
            touch: [0; PAIR_BLOCK],
            ij: [[0; 2]; PAIR_BLOCK],
            st: [S::default(); PAIR_BLOCK],
            po: [PairOut::default(); PAIR_BLOCK],
        })
    }
}

/// Everything the pair stage reads and writes, as raw views: one step's pair evaluation.
struct PairJob<L: ContactLaw> {
    law: *const L,
    ctx: StepContext,
    p: ParticleViews,
    c: ContactViews<L::State>,
}
unsafe impl<L: ContactLaw> Send for PairJob<L> {}
unsafe impl<L: ContactLaw> Sync for PairJob<L> {}

impl<L: ContactLaw> PairJob<L> {
    /// Evaluates the pairs `r` into their results.
    ///
    /// # Safety
    /// The views are those of a live world; no other thread evaluates a pair in `r`, and nobody
    /// writes the particle arrays meanwhile.
    unsafe fn run(&self, r: std::ops::Range<usize>, scratch: &mut PairScratch<L::State>) {
        let law = &*self.law;
        let ctx = self.ctx;
        let max_gap = law.max_gap();
        let (p, c) = (&self.p, &self.c);
        let (pos, rad, pairs, slot) = (p.pos.slice(), p.radius.slice(), c.pairs.slice(), c.slot.slice());
        let view =
            PairView { pos, vel: p.vel.slice(), omega: p.omega.slice(), radius: rad, mass: p.mass.slice(), material: p.material.slice() };
        let (state, out, out2, live) = (c.state, c.out, c.out2, c.live);
        let PairScratch { touch, ij, st, po } = scratch;
        let mut lo = r.start;
        while lo < r.end {
            let hi = (lo + PAIR_BLOCK).min(r.end);
            let mut cnt = 0usize;
            for k in lo..hi {
                // indices come from the pair list built for these arrays; k is unique to this range
                let [i, j] = *pairs.get_unchecked(k);
                let (i, j) = (i as usize, j as usize);
                let d = *pos.get_unchecked(j) - *pos.get_unchecked(i);
                let reach = *rad.get_unchecked(i) + *rad.get_unchecked(j) + max_gap;
                let t = d.length_squared() < reach * reach;
                *touch.get_unchecked_mut(cnt) = k as u32;
                cnt += t as usize;
                let lv = live.at(k);
                if *lv != t as u8 {
                    // the pair starts or stops interacting (rare): keep `out` zero and the
                    // state fresh while it does not
                    *lv = t as u8;
                    if !t {
                        *out.at(k) = PairOut::default();
                        *out2.at(*slot.get_unchecked(k) as usize) = PairOut::default();
                        *state.at(k) = L::State::default();
                    }
                }
            }
            // the law evaluates the interacting pairs of the block together (batched kernels)
            for (m, &k) in touch[..cnt].iter().enumerate() {
                let k = k as usize;
                *ij.get_unchecked_mut(m) = *pairs.get_unchecked(k);
                *st.get_unchecked_mut(m) = *state.at(k);
            }
            law.eval_pairs(&view, &ij[..cnt], &mut st[..cnt], &mut po[..cnt], &ctx);
            for (m, &k) in touch[..cnt].iter().enumerate() {
                let k = k as usize;
                *state.at(k) = *st.get_unchecked(m);
                *out.at(k) = *po.get_unchecked(m);
                *out2.at(*slot.get_unchecked(k) as usize) = *po.get_unchecked(m);
            }
            lo = hi;
        }
    }
}

/// Everything the particle stage reads and writes: the fixed-order force sums, the wall
/// contacts, gravity, and the Verlet kicks and drift of one step.
struct ParticleJob<L: ContactLaw> {
    law: *const L,
    ctx: StepContext,
    dt: f64,
    skin2: f64,
    gscale: DVec3,
    bottom_z: f64,
    die_radius: f64,
    wall_mat: u16,
    /// Punch face height and velocity.
    punch: Option<(f64, f64)>,
    /// Second half-kick of this step (forces of the previous evaluation are valid).
    do_kick: bool,
    /// First half-kick and drift of the next step.
    continue_step: bool,
    p: ParticleViews,
    c: ContactViews<L::State>,
    punch_blocks: Shared<f64>,
    wall_state: Shared<L::State>,
    wall_out: Shared<WallOut>,
    ref_pos: Shared<DVec3>,
}
unsafe impl<L: ContactLaw> Send for ParticleJob<L> {}
unsafe impl<L: ContactLaw> Sync for ParticleJob<L> {}

impl<L: ContactLaw> ParticleJob<L> {
    /// Accumulates and integrates the particles `r` (whose start is a multiple of
    /// `PUNCH_BLOCK`); true when one of them moved more than skin/2 since the last build.
    ///
    /// # Safety
    /// The views are those of a live world; no other thread works on a particle in `r`, and
    /// nobody writes the pair results meanwhile.
    unsafe fn run(&self, r: std::ops::Range<usize>) -> bool {
        let law = &*self.law;
        let ctx = self.ctx;
        let max_gap = law.max_gap();
        let (dt, half, skin2, gscale) = (self.dt, 0.5 * self.dt, self.skin2, self.gscale);
        let (zb, rc, wall_mat, punch) = (self.bottom_z, self.die_radius, self.wall_mat, self.punch);
        let (p, c) = (&self.p, &self.c);
        let (first, second_off, out, out2) = (c.first.slice(), c.second_off.slice(), c.out.slice(), c.out2.slice());
        let (rad, mass, im, ii, mat) = (p.radius.slice(), p.mass.slice(), p.inv_mass.slice(), p.inv_inertia.slice(), p.material.slice());
        let refp = self.ref_pos.slice();
        let (pos, vel, om, force, torque) = (p.pos, p.vel, p.omega, p.force, p.torque);
        let (pblocks, wstate, wout) = (self.punch_blocks, self.wall_state, self.wall_out);
        let mut far = false;
        let end = r.end;
        let mut psum = 0.0;
        for i in r {
            let ri = *rad.get_unchecked(i);
            let mi = *mass.get_unchecked(i);
            // two independent chains (pairs as first, pairs as second member), each in
            // increasing pair order, then combined: a fixed order for any thread count
            let (mut f1, mut t1, mut f2, mut t2) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
            for k in *first.get_unchecked(i)..*first.get_unchecked(i + 1) {
                let o = out.get_unchecked(k as usize);
                f1 += o.f;
                t1 += (ri - o.h) * o.c;
            }
            for m in *second_off.get_unchecked(i)..*second_off.get_unchecked(i + 1) {
                let o = out2.get_unchecked(m as usize);
                f2 -= o.f;
                t2 += (ri - o.h) * o.c;
            }
            let mut f = mi * gscale + (f1 + f2);
            let mut t = t1 + t2;
            // walls
            let x = *pos.at(i);
            let v = *vel.at(i);
            let w = *om.at(i);
            let mut wo = WallOut::default();
            let wall = |id: WallId, u: f64, nrm: DVec3, vw: DVec3, f: &mut DVec3, t: &mut DVec3| -> DVec3 {
                let arm = ri - u;
                let g = ContactGeometry {
                    overlap: u,
                    normal: nrm,
                    v_rel: v + (arm * w).cross(nrm) - vw,
                    r_eff: ri,
                    m_eff: mi,
                    r_i: ri,
                    r_j: f64::INFINITY,
                    mat_i: *mat.get_unchecked(i),
                    mat_j: wall_mat,
                    partner: Partner::Wall(id),
                };
                let cf = law.force(&g, wstate.at(N_WALLS * i + id as usize), &ctx);
                let fi = cf.on_i(nrm);
                *f += fi;
                *t += arm * nrm.cross(cf.tangential);
                fi
            };
            let reset = |id: WallId| {
                let s = wstate.at(N_WALLS * i + id as usize);
                if !s.is_fresh() {
                    *s = L::State::default();
                }
            };
            // bottom plate
            let u = ri - (x.z - zb);
            if u > -max_gap {
                wo.bottom = wall(WallId::Bottom, u, DVec3::NEG_Z, DVec3::ZERO, &mut f, &mut t);
                wo.touching |= 1;
            } else {
                reset(WallId::Bottom);
            }
            // die wall
            let rho2 = x.x * x.x + x.y * x.y;
            let inner = rc - ri - max_gap;
            if inner <= 0.0 || rho2 > inner * inner {
                let rho = rho2.sqrt();
                let u = ri + rho - rc;
                if u > -max_gap && rho > 0.0 {
                    let nrm = DVec3::new(x.x / rho, x.y / rho, 0.0);
                    let fw = wall(WallId::Cylinder, u, nrm, DVec3::ZERO, &mut f, &mut t);
                    wo.cylinder = fw;
                    wo.cylinder_normal = -fw.dot(nrm);
                    wo.touching |= 2;
                } else {
                    reset(WallId::Cylinder);
                }
            } else {
                reset(WallId::Cylinder);
            }
            // punch
            match punch {
                Some((zp, vp)) => {
                    let u = ri - (zp - x.z);
                    if u > -max_gap {
                        wo.punch = wall(WallId::Punch, u, DVec3::Z, DVec3::new(0.0, 0.0, vp), &mut f, &mut t);
                        wo.touching |= 4;
                    } else {
                        reset(WallId::Punch);
                    }
                }
                None => reset(WallId::Punch),
            }
            psum += wo.punch.z;
            if (i + 1) % PUNCH_BLOCK == 0 || i + 1 == end {
                *pblocks.at(i / PUNCH_BLOCK) = psum;
                psum = 0.0;
            }
            *wout.at(i) = wo;
            *force.at(i) = f;
            *torque.at(i) = t;
            let (imi, iii) = (*im.get_unchecked(i), *ii.get_unchecked(i));
            if self.do_kick {
                // second half-kick of this step
                *vel.at(i) += half * imi * f;
                *om.at(i) += half * iii * t;
            }
            if self.continue_step {
                // first half-kick and drift of the next step
                let v = vel.at(i);
                *v += half * imi * f;
                *om.at(i) += half * iii * t;
                let x = pos.at(i);
                *x += dt * *v;
                far |= (*x - *refp.get_unchecked(i)).length_squared() > skin2;
            }
        }
        far
    }
}

/// Steps of fewer particles than this per thread, or runs of fewer steps, go through the
/// pool's parallel loops instead of a team (a team's start costs tens of microseconds).
const TEAM_MIN_PARTICLES_PER_THREAD: usize = 2 * PUNCH_BLOCK;
const TEAM_MIN_STEPS: u64 = 64;
/// Cores this process may run on.
fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Steps between two adaptations of the members' shares.
const BALANCE_WINDOW: u64 = 16;

/// The jobs of one step, published by the team leader for the other members.
struct StepJobs<L: ContactLaw> {
    pairs: PairJob<L>,
    particles: ParticleJob<L>,
    /// Who owns which chunks of `PUNCH_BLOCK` particles, in both stages: in the pair stage a
    /// chunk is the pairs whose first member is one of its particles, so that a member mostly
    /// reads the particles it moved and writes the pair results it sums next.
    plan: StagePlan,
    /// The run is over: members leave.
    stop: bool,
}

impl<L: ContactLaw> StepJobs<L> {
    /// Particles of chunk `c`.
    fn particle_range(&self, c: usize) -> std::ops::Range<usize> {
        let n = self.particles.p.pos.len;
        c * PUNCH_BLOCK..((c + 1) * PUNCH_BLOCK).min(n)
    }
    /// Pairs whose first member is in chunk `c` (the list is sorted by first member).
    ///
    /// # Safety
    /// The jobs are those of a live world.
    unsafe fn pair_range(&self, c: usize) -> std::ops::Range<usize> {
        let first = self.particles.c.first.slice();
        let r = self.particle_range(c);
        first[r.start] as usize..first[r.end] as usize
    }
}

/// What the team shares: the meeting point, the current step's jobs, the stages' chunk queues,
/// the skin alarm.
struct TeamState<L: ContactLaw> {
    sync: TeamSync,
    jobs: std::cell::UnsafeCell<Option<StepJobs<L>>>,
    pair_queue: StageQueue,
    particle_queue: StageQueue,
    moved: AtomicBool,
}
unsafe impl<L: ContactLaw> Sync for TeamState<L> {}

impl<L: ContactLaw> World<L> {
    /// A world; `params.mass_scale` must be positive and finite (input checks say so to the user).
    pub fn new(particles: Particles, die: Die, law: L, params: WorldParams) -> Self {
        assert!(params.mass_scale.is_finite() && params.mass_scale > 0.0, "mass_scale must be positive");
        let mut particles = particles;
        if params.mass_scale != 1.0 {
            particles.scale_mass(params.mass_scale);
        }
        let n = particles.len();
        World {
            particles,
            die,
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
            eval_only: false,
            forces_valid: false,
            needs_rebuild: true,
        }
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
        }
    }

    /// Call after changing particles, walls or the punch from outside: forces are recomputed
    /// (and the pair list rebuilt) before the next step.
    pub fn invalidate(&mut self) {
        self.forces_valid = false;
        self.needs_rebuild = true;
    }

    /// Forces at the current positions (valid after `run` or `compute_forces`).
    pub fn compute_forces(&mut self) {
        if self.needs_rebuild {
            self.rebuild();
        }
        // like LIGGGHTS' setup: forces at the current state, contact histories not advanced
        self.eval_only = true;
        self.pair_stage();
        self.particle_stage(false);
        self.eval_only = false;
        self.measure_punch();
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
            self.times.particles += t3.elapsed();
        }
    }

    /// The serial start of a step: punch control and motion, the clock, a pending rebuild.
    fn begin_step(&mut self) {
        let t0 = Instant::now();
        self.advance_punch();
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

    fn advance_punch(&mut self) {
        let area = self.die.area();
        let (t, dt) = (self.time, self.params.dt);
        if let Some(p) = self.die.punch.as_mut() {
            p.advance(t, dt, area);
        }
    }

    fn measure_punch(&mut self) {
        if let Some(p) = self.die.punch.as_mut() {
            // fixed-order sum of the punch's reactions
            let mut f = 0.0;
            for b in &self.punch_blocks {
                f -= b;
            }
            p.force = f;
        }
    }

    fn first_kick_drift(&mut self) {
        let dt = self.params.dt;
        let half = 0.5 * dt;
        let skin2 = 0.25 * self.params.skin * self.params.skin;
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

    fn pair_job(&mut self) -> PairJob<L> {
        PairJob { law: &self.law, ctx: self.context(), p: ParticleViews::of(&mut self.particles), c: ContactViews::of(&mut self.contacts) }
    }

    fn particle_job(&mut self, continue_step: bool) -> ParticleJob<L> {
        let n = self.particles.len();
        self.punch_blocks.resize(n.div_ceil(PUNCH_BLOCK), 0.0);
        ParticleJob {
            law: &self.law,
            ctx: self.context(),
            dt: self.params.dt,
            skin2: 0.25 * self.params.skin * self.params.skin,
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
        }
    }

    fn pair_stage(&mut self) {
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
    fn particle_stage(&mut self, continue_step: bool) {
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

    /// Sorts the particles by cell, rebuilds the pair list and merges the contact states.
    pub fn rebuild(&mut self) {
        let t0 = Instant::now();
        let n = self.particles.len();
        self.needs_rebuild = false;
        self.rebuilds += 1;
        if n == 0 {
            self.contacts.install(0, Vec::new(), &[]);
            self.ref_pos.clear();
            return;
        }
        let cut_extra = self.law.max_gap() + self.params.skin;
        let mut cell = 2.0 * self.particles.r_max() + cut_extra;
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for x in &self.particles.pos {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
        // a particle far away (an escaped or exploded one) must not make the grid huge: cells may
        // be larger than the cutoff, never smaller
        let span = (hi - lo).max(DVec3::ZERO);
        let count = |c: f64| ((span.x / c).floor() + 1.0) * ((span.y / c).floor() + 1.0) * ((span.z / c).floor() + 1.0);
        let max_cells = (8 * n).max(64) as f64;
        let too_many = |c: f64| {
            let k = count(c);
            k.is_nan() || k > max_cells
        };
        if too_many(cell) {
            cell = cell.max(span.max_element() / max_cells);
            while too_many(cell) && cell.is_finite() {
                cell *= 1.5;
            }
        }
        let dims = ((hi - lo) / cell).floor().as_uvec3() + glam::UVec3::ONE;
        let dims = [dims.x as usize, dims.y as usize, dims.z as usize];
        // cells numbered with the longest axis slowest: a cut through the particle order (the
        // threads' ranges) is then a plane across the short axes, with the fewest pairs across
        // it, and each particle's neighbours lie closest in index (a die: x, y, then z)
        let mut axes = [0usize, 1, 2];
        axes.sort_by_key(|&a| std::cmp::Reverse(dims[a]));
        let [a0, a1, a2] = axes;
        let (n0, n1, n2) = (dims[a0], dims[a1], dims[a2]);
        let ncell = n0 * n1 * n2;
        let coords = |x: DVec3| -> (usize, usize, usize) {
            let c = ((x - lo) / cell).floor().to_array();
            ((c[a0] as usize).min(n0 - 1), (c[a1] as usize).min(n1 - 1), (c[a2] as usize).min(n2 - 1))
        };
        let cell_of = |x: DVec3| -> usize {
            let (c0, c1, c2) = coords(x);
            (c0 * n1 + c1) * n2 + c2
        };
        let cells: Vec<usize> = self.particles.pos.iter().map(|&x| cell_of(x)).collect();
        // counting sort by cell (stable)
        let mut start = vec![0u32; ncell + 1];
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; n];
        for (i, &c) in cells.iter().enumerate() {
            order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        let identity = order.iter().enumerate().all(|(k, &o)| k as u32 == o);
        let carry = if identity {
            self.contacts.carry(None)
        } else {
            let mut new_of_old = vec![0u32; n];
            for (k, &o) in order.iter().enumerate() {
                new_of_old[o as usize] = k as u32;
            }
            let carry = self.contacts.carry(Some(&new_of_old));
            self.particles.permute(&order);
            let ws: Vec<L::State> =
                order.iter().flat_map(|&o| (0..N_WALLS).map(move |w| (o as usize) * N_WALLS + w)).map(|k| self.wall_state[k]).collect();
            self.wall_state = ws;
            let wo: Vec<WallOut> = order.iter().map(|&o| self.wall_out[o as usize]).collect();
            self.wall_out = wo;
            carry
        };
        // pairs from the 27 neighbouring cells, in increasing cell (hence particle) index
        let pos = &self.particles.pos;
        let rad = &self.particles.radius;
        let mut pairs: Vec<[u32; 2]> = Vec::with_capacity(self.contacts.pairs.len().max(8 * n));
        for i in 0..n {
            let (c0, c1, c2) = coords(pos[i]);
            let (xi, ri) = (pos[i], rad[i]);
            for u0 in c0.saturating_sub(1)..(c0 + 2).min(n0) {
                for u1 in c1.saturating_sub(1)..(c1 + 2).min(n1) {
                    let row = (u0 * n1 + u1) * n2;
                    let (u2a, u2b) = (c2.saturating_sub(1), (c2 + 2).min(n2));
                    let (a, b) = (start[row + u2a] as usize, start[row + u2b] as usize);
                    for j in a.max(i + 1)..b {
                        let reach = ri + rad[j] + cut_extra;
                        if (pos[j] - xi).length_squared() < reach * reach {
                            pairs.push([i as u32, j as u32]);
                        }
                    }
                }
            }
        }
        self.lost_states += self.contacts.install(n, pairs, &carry) as u64;
        self.ref_pos = self.particles.pos.clone();
        self.times.neighbour += t0.elapsed();
    }
}
