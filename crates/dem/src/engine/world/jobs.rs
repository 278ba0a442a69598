//! The stages' jobs: raw views of the particle and contact arrays that a team's threads share
//! (each touching only its own ranges between meetings), the pair stage (law evaluation in
//! blocks) and the particle stage (fixed-order force sums, walls, Verlet kicks and drift).

use super::{WallOut, PUNCH_BLOCK};
use crate::engine::contacts::ContactStore;
use crate::engine::particles::Particles;
use crate::engine::team::{StagePlan, StageQueue, TeamSync};
use crate::engine::walls::{WallId, N_WALLS};
use crate::laws::{ContactGeometry, ContactLaw, ContactState, PairOut, PairView, Partner, StepContext};
use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::AtomicBool;

/// The world, shared by a team's threads (each touches only its ranges between meetings).
pub(super) struct WorldPtr<T>(pub(super) *mut T);
unsafe impl<T> Send for WorldPtr<T> {}
unsafe impl<T> Sync for WorldPtr<T> {}

/// A raw view of an array that the stages share between threads; each stage's ranges are
/// disjoint, and the stages are separated by joins or team meetings.
pub(super) struct Shared<T> {
    pub(super) ptr: *mut T,
    pub(super) len: usize,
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
    pub(super) fn of(v: &mut [T]) -> Self {
        Shared { ptr: v.as_mut_ptr(), len: v.len() }
    }
    /// # Safety
    /// `i` in bounds, and no other thread touches element `i` meanwhile.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn at(&self, i: usize) -> &mut T {
        debug_assert!(i < self.len);
        &mut *self.ptr.add(i)
    }
    /// # Safety
    /// Nobody writes the array while the slice is alive.
    #[inline(always)]
    pub(super) unsafe fn slice<'a>(&self) -> &'a [T] {
        std::slice::from_raw_parts(self.ptr, self.len)
    }
}

/// The particle arrays as raw views, for the stages' jobs.
#[derive(Clone, Copy)]
pub(super) struct ParticleViews {
    pub(super) pos: Shared<DVec3>,
    pub(super) vel: Shared<DVec3>,
    pub(super) omega: Shared<DVec3>,
    pub(super) force: Shared<DVec3>,
    pub(super) torque: Shared<DVec3>,
    pub(super) radius: Shared<f64>,
    pub(super) mass: Shared<f64>,
    pub(super) inv_mass: Shared<f64>,
    pub(super) inv_inertia: Shared<f64>,
    pub(super) material: Shared<u16>,
}

impl ParticleViews {
    pub(super) fn of(p: &mut Particles) -> Self {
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
pub(super) struct ContactViews<S> {
    pub(super) pairs: Shared<[u32; 2]>,
    pub(super) state: Shared<S>,
    pub(super) out: Shared<PairOut>,
    pub(super) live: Shared<u8>,
    pub(super) first: Shared<u32>,
    pub(super) second_off: Shared<u32>,
    pub(super) second: Shared<u32>,
}
impl<S> Clone for ContactViews<S> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<S> Copy for ContactViews<S> {}

impl<S> ContactViews<S> {
    pub(super) fn of(c: &mut ContactStore<S>) -> Self {
        ContactViews {
            pairs: Shared::of(&mut c.pairs),
            state: Shared::of(&mut c.state),
            out: Shared::of(&mut c.out),
            live: Shared::of(&mut c.live),
            first: Shared::of(&mut c.first),
            second_off: Shared::of(&mut c.second_off),
            second: Shared::of(&mut c.second),
        }
    }
}

/// Calls `f` on disjoint index ranges covering 0..n, in parallel when the pool has threads.
/// Range starts are multiples of `PUNCH_BLOCK`, so per-block partial sums do not depend on the
/// number of threads.
pub(super) fn par_ranges(n: usize, min_chunk: usize, f: impl Fn(std::ops::Range<usize>) + Sync) {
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
pub(super) const PAIR_BLOCK: usize = 128;

/// A thread's working arrays for the pair stage's blocks (two passes per block: find the
/// interacting pairs without branching on it, the test being unpredictable, then evaluate only
/// those), made once per thread and stage, not per block.
pub(super) struct PairScratch<S> {
    pub(super) touch: [u32; PAIR_BLOCK],
    pub(super) ij: [[u32; 2]; PAIR_BLOCK],
    pub(super) st: [S; PAIR_BLOCK],
    pub(super) po: [PairOut; PAIR_BLOCK],
}

impl<S: ContactState> PairScratch<S> {
    pub(super) fn new() -> Box<Self> {
        Box::new(PairScratch {
            touch: [0; PAIR_BLOCK],
            ij: [[0; 2]; PAIR_BLOCK],
            st: [S::default(); PAIR_BLOCK],
            po: [PairOut::default(); PAIR_BLOCK],
        })
    }
}

/// The periodic box as the stages see it during one step.
#[derive(Clone, Copy)]
pub(super) struct CellView {
    pub(super) lengths: DVec3,
    pub(super) inv_lengths: DVec3,
    /// Strain rates D_a of the step (the affine velocity D x).
    pub(super) rate: DVec3,
    /// Branch vector of each pair (minimum image of x_j − x_i), written by the pair stage for
    /// the particle stage's stress sum.
    pub(super) branch: Shared<DVec3>,
}

/// Everything the pair stage reads and writes, as raw views: one step's pair evaluation.
pub(super) struct PairJob<L: ContactLaw> {
    pub(super) law: *const L,
    pub(super) ctx: StepContext,
    pub(super) p: ParticleViews,
    pub(super) c: ContactViews<L::State>,
    /// Some in a periodic world: minimum-image branch vectors and affine relative velocities.
    pub(super) cell: Option<CellView>,
}
unsafe impl<L: ContactLaw> Send for PairJob<L> {}
unsafe impl<L: ContactLaw> Sync for PairJob<L> {}

impl<L: ContactLaw> PairJob<L> {
    /// Evaluates the pairs `r` into their results.
    ///
    /// # Safety
    /// The views are those of a live world; no other thread evaluates a pair in `r`, and nobody
    /// writes the particle arrays meanwhile.
    pub(super) unsafe fn run(&self, r: std::ops::Range<usize>, scratch: &mut PairScratch<L::State>) {
        if let Some(cell) = self.cell {
            return self.run_periodic(r, cell);
        }
        let law = &*self.law;
        let ctx = self.ctx;
        let max_gap = law.max_gap();
        let (p, c) = (&self.p, &self.c);
        let (pos, rad, pairs) = (p.pos.slice(), p.radius.slice(), c.pairs.slice());
        let view =
            PairView { pos, vel: p.vel.slice(), omega: p.omega.slice(), radius: rad, mass: p.mass.slice(), material: p.material.slice() };
        let (state, out, live) = (c.state, c.out, c.live);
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
            }
            lo = hi;
        }
    }
}

impl<L: ContactLaw> PairJob<L> {
    /// The pair stage of a periodic world: the branch vector is the minimum image of x_j − x_i,
    /// and the relative velocity at the contact includes the affine part −D d. Pairs go one by
    /// one through the law's `force` (the same law and state handling as the batched path).
    ///
    /// # Safety
    /// As [`PairJob::run`].
    unsafe fn run_periodic(&self, r: std::ops::Range<usize>, cell: CellView) {
        let law = &*self.law;
        let ctx = self.ctx;
        let max_gap = law.max_gap();
        let (p, c) = (&self.p, &self.c);
        let (pos, vel, om, rad, mass, mat) =
            (p.pos.slice(), p.vel.slice(), p.omega.slice(), p.radius.slice(), p.mass.slice(), p.material.slice());
        let pairs = c.pairs.slice();
        let (state, out, live) = (c.state, c.out, c.live);
        for k in r {
            let [i, j] = *pairs.get_unchecked(k);
            let (i, j) = (i as usize, j as usize);
            let d = crate::engine::cell::minimum_image(*pos.get_unchecked(j) - *pos.get_unchecked(i), cell.lengths, cell.inv_lengths);
            let (ri, rj) = (*rad.get_unchecked(i), *rad.get_unchecked(j));
            let reach = ri + rj + max_gap;
            let d2 = d.length_squared();
            let t = d2 < reach * reach;
            let lv = live.at(k);
            if *lv != t as u8 {
                *lv = t as u8;
                if !t {
                    *out.at(k) = PairOut::default();
                    *state.at(k) = L::State::default();
                }
            }
            if !t {
                continue;
            }
            *cell.branch.at(k) = d;
            let dist = d2.sqrt();
            let n = d * (1.0 / dist);
            let rs = ri + rj;
            let u = rs - dist;
            let h = 0.5 * u;
            let (ai, aj) = (ri - h, rj - h);
            let (mi, mj) = (*mass.get_unchecked(i), *mass.get_unchecked(j));
            let ms = mi + mj;
            let q = 1.0 / (rs * ms);
            let v_rel = *vel.get_unchecked(i) - *vel.get_unchecked(j) - cell.rate * d
                + (ai * *om.get_unchecked(i) + aj * *om.get_unchecked(j)).cross(n);
            let g = ContactGeometry {
                overlap: u,
                normal: n,
                v_rel,
                r_eff: ri * rj * ms * q,
                m_eff: mi * mj * rs * q,
                r_i: ri,
                r_j: rj,
                mat_i: *mat.get_unchecked(i),
                mat_j: *mat.get_unchecked(j),
                partner: Partner::Particle,
            };
            let cf = law.force(&g, state.at(k), &ctx);
            let po = PairOut { f: cf.on_i(n), c: n.cross(cf.tangential), h };
            *out.at(k) = po;
        }
    }
}

/// Everything the particle stage reads and writes: the fixed-order force sums, the wall
/// contacts, gravity, and the Verlet kicks and drift of one step.
pub(super) struct ParticleJob<L: ContactLaw> {
    pub(super) law: *const L,
    pub(super) ctx: StepContext,
    pub(super) dt: f64,
    pub(super) skin2: f64,
    pub(super) gscale: DVec3,
    pub(super) bottom_z: f64,
    pub(super) die_radius: f64,
    pub(super) wall_mat: u16,
    /// Punch face height and velocity.
    pub(super) punch: Option<(f64, f64)>,
    /// Second half-kick of this step (forces of the previous evaluation are valid).
    pub(super) do_kick: bool,
    /// First half-kick and drift of the next step.
    pub(super) continue_step: bool,
    pub(super) p: ParticleViews,
    pub(super) c: ContactViews<L::State>,
    pub(super) punch_blocks: Shared<f64>,
    pub(super) wall_state: Shared<L::State>,
    pub(super) wall_out: Shared<WallOut>,
    pub(super) ref_pos: Shared<DVec3>,
    /// `World::ghosts`: skipped in a die when not empty (a periodic world's ghosts still add the
    /// virial of the pairs they are first member of, which the rank counts).
    pub(super) ghosts: Shared<bool>,
    /// Some in a periodic world: no walls; the virial Σ sym(d ⊗ f) of the pairs each particle is
    /// first member of, summed per block of `PUNCH_BLOCK` particles into `stress_blocks`.
    pub(super) cell: Option<(CellView, Shared<[f64; 6]>)>,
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
    pub(super) unsafe fn run(&self, r: std::ops::Range<usize>) -> bool {
        // one body for both boundaries, specialised at compile time: the die's is unchanged
        if self.cell.is_some() {
            self.run_impl::<true>(r)
        } else {
            self.run_impl::<false>(r)
        }
    }

    /// # Safety
    /// As [`ParticleJob::run`].
    #[inline(always)]
    unsafe fn run_impl<const PERIODIC: bool>(&self, r: std::ops::Range<usize>) -> bool {
        let law = &*self.law;
        let ctx = self.ctx;
        let max_gap = law.max_gap();
        let (dt, half, skin2, gscale) = (self.dt, 0.5 * self.dt, self.skin2, self.gscale);
        let (zb, rc, wall_mat, punch) = (self.bottom_z, self.die_radius, self.wall_mat, self.punch);
        let (p, c) = (&self.p, &self.c);
        let (first, second_off, second, out) = (c.first.slice(), c.second_off.slice(), c.second.slice(), c.out.slice());
        let (rad, mass, im, ii, mat) = (p.radius.slice(), p.mass.slice(), p.inv_mass.slice(), p.inv_inertia.slice(), p.material.slice());
        let refp = self.ref_pos.slice();
        let (pos, vel, om, force, torque) = (p.pos, p.vel, p.omega, p.force, p.torque);
        let (pblocks, wstate, wout) = (self.punch_blocks, self.wall_state, self.wall_out);
        let mut far = false;
        let end = r.end;
        let mut psum = 0.0;
        let mut vsum = [0.0f64; 6];
        // (a mask of another length, which a rebuild never leaves, is no mask)
        let ghosts = if PERIODIC || self.ghosts.len != rad.len() { &[][..] } else { self.ghosts.slice() };
        for i in r {
            if !ghosts.is_empty() && *ghosts.get_unchecked(i) {
                // a ghost adds nothing to the punch's partial sum; the block's sum is still due
                if (i + 1) % PUNCH_BLOCK == 0 || i + 1 == end {
                    *pblocks.at(i / PUNCH_BLOCK) = psum;
                    psum = 0.0;
                }
                continue;
            }
            let ri = *rad.get_unchecked(i);
            let mi = *mass.get_unchecked(i);
            // two independent chains (pairs as first, pairs as second member), each in
            // increasing pair order, then combined: a fixed order for any thread count
            let (mut f1, mut t1, mut f2, mut t2) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
            for k in *first.get_unchecked(i)..*first.get_unchecked(i + 1) {
                let o = out.get_unchecked(k as usize);
                f1 += o.f;
                t1 += (ri - o.h) * o.c;
                if PERIODIC {
                    // pairs that do not interact have f = 0 (and a stale branch vector)
                    let (cell, _) = self.cell.unwrap_unchecked();
                    let d = *cell.branch.at(k as usize);
                    let f = o.f;
                    vsum[0] += d.x * f.x;
                    vsum[1] += d.y * f.y;
                    vsum[2] += d.z * f.z;
                    vsum[3] += 0.5 * (d.x * f.y + d.y * f.x);
                    vsum[4] += 0.5 * (d.x * f.z + d.z * f.x);
                    vsum[5] += 0.5 * (d.y * f.z + d.z * f.y);
                }
            }
            for m in *second_off.get_unchecked(i)..*second_off.get_unchecked(i + 1) {
                let o = out.get_unchecked(*second.get_unchecked(m as usize) as usize);
                f2 -= o.f;
                t2 += (ri - o.h) * o.c;
            }
            let mut f = mi * gscale + (f1 + f2);
            let mut t = t1 + t2;
            let mut wo = WallOut::default();
            if !PERIODIC {
                // walls
                let x = *pos.at(i);
                let v = *vel.at(i);
                let w = *om.at(i);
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
            }
            psum += wo.punch.z;
            if (i + 1) % PUNCH_BLOCK == 0 || i + 1 == end {
                *pblocks.at(i / PUNCH_BLOCK) = psum;
                psum = 0.0;
                if PERIODIC {
                    let (_, blocks) = self.cell.unwrap_unchecked();
                    *blocks.at(i / PUNCH_BLOCK) = vsum;
                    vsum = [0.0; 6];
                }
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
pub(super) const TEAM_MIN_PARTICLES_PER_THREAD: usize = 2 * PUNCH_BLOCK;
pub(super) const TEAM_MIN_STEPS: u64 = 64;
/// Cores this process may run on.
pub(super) fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Steps between two adaptations of the members' shares.
pub(super) const BALANCE_WINDOW: u64 = 16;

/// The jobs of one step, published by the team leader for the other members.
pub(super) struct StepJobs<L: ContactLaw> {
    pub(super) pairs: PairJob<L>,
    pub(super) particles: ParticleJob<L>,
    /// Who owns which chunks of `PUNCH_BLOCK` particles, in both stages: in the pair stage a
    /// chunk is the pairs whose first member is one of its particles, so that a member mostly
    /// reads the particles it moved and writes the pair results it sums next.
    pub(super) plan: StagePlan,
    /// The run is over: members leave.
    pub(super) stop: bool,
}

impl<L: ContactLaw> StepJobs<L> {
    /// Particles of chunk `c`.
    pub(super) fn particle_range(&self, c: usize) -> std::ops::Range<usize> {
        let n = self.particles.p.pos.len;
        c * PUNCH_BLOCK..((c + 1) * PUNCH_BLOCK).min(n)
    }
    /// Pairs whose first member is in chunk `c` (the list is sorted by first member).
    ///
    /// # Safety
    /// The jobs are those of a live world.
    pub(super) unsafe fn pair_range(&self, c: usize) -> std::ops::Range<usize> {
        let first = self.particles.c.first.slice();
        let r = self.particle_range(c);
        first[r.start] as usize..first[r.end] as usize
    }
}

/// What the team shares: the meeting point, the current step's jobs, the stages' chunk queues,
/// the skin alarm.
pub(super) struct TeamState<L: ContactLaw> {
    pub(super) sync: TeamSync,
    pub(super) jobs: std::cell::UnsafeCell<Option<StepJobs<L>>>,
    pub(super) pair_queue: StageQueue,
    pub(super) particle_queue: StageQueue,
    pub(super) moved: AtomicBool,
}
unsafe impl<L: ContactLaw> Sync for TeamState<L> {}
