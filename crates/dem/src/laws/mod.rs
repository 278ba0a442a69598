//! Contact laws: the interface the engine calls for every touching pair (particle–particle and
//! particle–wall), and the Hertz–Mindlin law with tangential history and Coulomb friction.
//!
//! A law is a plain value with its parameters; its per-contact state ([`ContactLaw::State`]) is
//! owned by the engine's contact store (one flat array) and carried across neighbour-list
//! rebuilds. Everything that changes with the step (time step, temperature and its rate) comes
//! in as a [`StepContext`] argument, never from a global, so a sintering law (docs/model.md §2.3) can
//! read T and dT/dt and integrate its own Maxwell branch with the current dt.

use glam::DVec3;

mod hertz_batch;
mod hertz_mindlin;
pub mod sintering;

pub use hertz_mindlin::{
    beta_liggghts, damping_factor_for_restitution, hertz_contact_time, hertz_max_overlap, hertz_restitution_for_damping, rayleigh_time,
    DampingModel, ElasticMaterial, HertzMindlin, HertzPair, TangentialHistory,
};
pub use sintering::{SinterMaterial, SinterParams, SinterState, SinteringLaw};

/// What the engine knows about the current step, passed to every contact evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepContext {
    /// Time step, s. It is 0 when the engine only re-evaluates the forces at the current state
    /// (after a change from outside, e.g. the punch inserted): laws must then leave their
    /// states as they are.
    pub dt: f64,
    /// Simulated time at the start of the step, s.
    pub time: f64,
    /// Uniform temperature, K.
    pub temperature: f64,
    /// Its rate, K/s.
    pub dtemperature_dt: f64,
    /// (T, c): the law's [`ContactLaw::temperature_constant`] c taken at T by the engine once a
    /// step, so that a law does not take an Arrhenius exponential per contact (the sintering law's
    /// D_eff(T): 9 % of a periodic sintering step, perf). A law uses c only while T equals
    /// `temperature` and computes its own otherwise, so a context changed by hand stays right;
    /// [`StepContext::NO_CONSTANT`] leaves it to the law.
    pub law_constant: (f64, f64),
}

impl StepContext {
    pub const NO_CONSTANT: (f64, f64) = (f64::NAN, f64::NAN);

    /// The law's constant if it was taken at this step's temperature.
    #[inline(always)]
    pub fn law_constant(&self) -> Option<f64> {
        (self.law_constant.0 == self.temperature).then_some(self.law_constant.1)
    }
}

/// The three analytic walls; the index is the slot of a particle's wall history.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WallId {
    Bottom = 0,
    Cylinder = 1,
    Punch = 2,
}

/// Which partner particle i touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Partner {
    Particle,
    Wall(WallId),
}

/// The kinematics of one contact, as seen from particle i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactGeometry {
    /// Overlap u = r_i + r_j − d (> 0 when touching; may be negative down to −max_gap).
    pub overlap: f64,
    /// Unit normal from i towards j (or towards the wall).
    pub normal: DVec3,
    /// Velocity of i's material point at the contact relative to j's (or the wall's).
    pub v_rel: DVec3,
    /// R* = r_i r_j/(r_i + r_j) (r_i for a wall).
    pub r_eff: f64,
    /// m* = m_i m_j/(m_i + m_j) (m_i for a wall).
    pub m_eff: f64,
    pub r_i: f64,
    /// Radius of j (infinite for a wall).
    pub r_j: f64,
    pub mat_i: u16,
    /// Material of j (the wall's material for a wall).
    pub mat_j: u16,
    pub partner: Partner,
}

impl ContactGeometry {
    /// Normal approach speed (positive when closing).
    #[inline(always)]
    pub fn v_normal(&self) -> f64 {
        self.v_rel.dot(self.normal)
    }
}

/// The force a law returns, acting on particle i (j gets the opposite).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Normal force magnitude along −normal on i (positive pushes the pair apart).
    pub normal: f64,
    /// Tangential force on i (perpendicular to the normal).
    pub tangential: DVec3,
}

impl ContactForce {
    /// The total force vector on particle i.
    #[inline(always)]
    pub fn on_i(&self, normal: DVec3) -> DVec3 {
        self.tangential - self.normal * normal
    }
}

/// Per-contact state: plain data, a fixed number of f64 words for checkpoints.
pub trait ContactState: Copy + Default + PartialEq + Send + Sync + std::fmt::Debug + 'static {
    /// Number of f64 words in [`ContactState::pack`].
    const WORDS: usize;
    fn pack(&self, out: &mut Vec<f64>);
    fn unpack(words: &[f64]) -> Self;
    /// The state seen from the other sphere of the pair. A pair (i, j) is evaluated with the
    /// normal, the relative velocity and the force of i; when the two exchange roles (a re-sort
    /// numbers j before i, or another rank numbers them otherwise), a directed part of the state
    /// (a tangential spring) changes sign, and a scalar part (a neck radius) does not.
    fn mirrored(&self) -> Self;
    /// True when the state equals the state of a fresh contact (then it need not be kept).
    fn is_fresh(&self) -> bool {
        *self == Self::default()
    }
}

/// A contact law. The engine calls [`ContactLaw::force`] for each pair whose gap is below
/// [`ContactLaw::max_gap`] (touching pairs for the cold contact) and resets the state of a pair
/// that has separated beyond it to `State::default()`.
pub trait ContactLaw: Send + Sync {
    type State: ContactState;
    /// Pairs interact while −overlap < max_gap (0: only touching pairs).
    fn max_gap(&self) -> f64 {
        0.0
    }
    /// A number that depends on the temperature alone and that `force` needs for every contact
    /// (see [`StepContext::law_constant`]); NaN: none.
    fn temperature_constant(&self, _temperature: f64) -> f64 {
        f64::NAN
    }
    /// The force on i; updates the contact's state for this step.
    fn force(&self, g: &ContactGeometry, state: &mut Self::State, ctx: &StepContext) -> ContactForce;
    /// Stored elastic energy of the contact (for quasi-static checks), J.
    fn elastic_energy(&self, _g: &ContactGeometry, _state: &Self::State) -> f64 {
        0.0
    }
    /// Scales the lengths a contact's state holds by `q` (an affine expansion of the assembly,
    /// [`crate::World::expand`]): a state whose geometry grows with the spheres (an accumulated
    /// viscous approach, a neck) scales with them, so that expansion alone changes no neck and
    /// no elastic overlap. The default holds no such length.
    fn scale_lengths(&self, _state: &mut Self::State, _q: f64) {}
    /// Short name for reports.
    fn name(&self) -> &'static str;
    /// Evaluates the interacting particle–particle pairs `ij` (with their states, results into
    /// `out`). The default calls [`pair_out`] (geometry + [`ContactLaw::force`]) for each; a law
    /// may override it with a data-parallel kernel that gives the same numbers.
    #[inline(always)]
    fn eval_pairs(&self, v: &PairView, ij: &[[u32; 2]], state: &mut [Self::State], out: &mut [PairOut], ctx: &StepContext)
    where
        Self: Sized,
    {
        for m in 0..ij.len() {
            out[m] = pair_out(self, v, ij[m], &mut state[m], ctx);
        }
    }
}

/// The result of one pair's force evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PairOut {
    /// Force on i (j gets −f).
    pub f: DVec3,
    /// n × F_t: the torque on i is (r_i − h) c, on j (r_j − h) c.
    pub c: DVec3,
    /// Half the overlap, u/2 (0 for a pair that does not interact).
    pub h: f64,
}

/// Read-only particle arrays for pair kernels.
#[derive(Clone, Copy)]
pub struct PairView<'a> {
    pub pos: &'a [DVec3],
    pub vel: &'a [DVec3],
    pub omega: &'a [DVec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub material: &'a [u16],
}

/// The geometry of an interacting pair (i, j) and the law's force on it, as a [`PairOut`].
#[inline(always)]
pub fn pair_out<L: ContactLaw>(law: &L, v: &PairView, [i, j]: [u32; 2], state: &mut L::State, ctx: &StepContext) -> PairOut {
    let (i, j) = (i as usize, j as usize);
    let (xi, xj) = (v.pos[i], v.pos[j]);
    let (ri, rj) = (v.radius[i], v.radius[j]);
    let d = xj - xi;
    let d2 = d.length_squared();
    let rs = ri + rj;
    let dist = d2.sqrt();
    let n = d * (1.0 / dist);
    let u = rs - dist;
    let h = 0.5 * u;
    let (ai, aj) = (ri - h, rj - h);
    let (mi, mj) = (v.mass[i], v.mass[j]);
    // one division for R* = ri rj/(ri + rj) and m* = mi mj/(mi + mj)
    let ms = mi + mj;
    let q = 1.0 / (rs * ms);
    let v_rel = v.vel[i] - v.vel[j] + (ai * v.omega[i] + aj * v.omega[j]).cross(n);
    let g = ContactGeometry {
        overlap: u,
        normal: n,
        v_rel,
        r_eff: ri * rj * ms * q,
        m_eff: mi * mj * rs * q,
        r_i: ri,
        r_j: rj,
        mat_i: v.material[i],
        mat_j: v.material[j],
        partner: Partner::Particle,
    };
    let cf = law.force(&g, state, ctx);
    PairOut { f: cf.on_i(n), c: n.cross(cf.tangential), h }
}
