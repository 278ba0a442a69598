//! Hertz–Mindlin with tangential history and Coulomb friction (the cold contact, docs/model.md §2.2),
//! the damping from the restitution coefficient, and the time scales (Rayleigh, Hertz contact
//! time) that set the step. The batched AVX2 kernel of the same law is [`super::hertz_batch`].

use super::{pair_out, ContactForce, ContactGeometry, ContactLaw, ContactState, PairOut, PairView, StepContext};
use glam::DVec3;

/// Elastic and frictional constants of one material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticMaterial {
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    pub density: f64,
}

/// How the damping coefficient follows from the restitution coefficient e.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DampingModel {
    /// As LIGGGHTS hertz/mindlin: β = ln e/sqrt(ln² e + π²), γ = −2 sqrt(5/6) β sqrt(S m*).
    /// The restitution obtained is then only close to e (the β formula is the linear spring's).
    Liggghts,
    /// The same viscous law, with β solved once so that a Hertz impact rebounds with exactly e
    /// (the restitution of this law does not depend on the impact speed).
    ExactRestitution,
}

/// Pair constants of Hertz–Mindlin between two materials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzPair {
    pub e_star: f64,
    pub g_star: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    pub restitution: f64,
    /// −2 sqrt(5/6) β ≥ 0.
    pub damping_factor: f64,
    // derived: sqrt(2 E*), sqrt(8 G*), 4/3 E*, 8 G*
    pub(super) c_n: f64,
    pub(super) c_t: f64,
    pub(super) k43: f64,
    pub(super) g8: f64,
}

/// Hertz–Mindlin with tangential history: normal F = 4/3 E* sqrt(R*) u^{3/2} + γ_n v_n,
/// tangential spring k_t = 8 G* sqrt(R* u) on the accumulated tangential displacement
/// (projected into the current tangent plane each step) plus damping γ_t v_t, capped by
/// Coulomb μ |F_n| (the spring is then shortened to the sliding limit).
#[derive(Debug, Clone, PartialEq)]
pub struct HertzMindlin {
    n_mat: usize,
    pairs: Vec<HertzPair>,
    /// Forbid tensile normal forces (the damping term can pull at the end of an impact).
    pub limit_force: bool,
}

/// Tangential displacement of a Hertz–Mindlin contact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TangentialHistory {
    pub xi: DVec3,
}

impl ContactState for TangentialHistory {
    const WORDS: usize = 3;
    fn pack(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(&[self.xi.x, self.xi.y, self.xi.z]);
    }
    fn unpack(w: &[f64]) -> Self {
        TangentialHistory { xi: DVec3::new(w[0], w[1], w[2]) }
    }
    /// The spring is the tangential displacement of i relative to j: −ξ from j's side.
    fn mirrored(&self) -> Self {
        TangentialHistory { xi: -self.xi }
    }
}

/// β in the LIGGGHTS convention, ln e/sqrt(ln² e + π²) (≤ 0).
pub fn beta_liggghts(e: f64) -> f64 {
    if e <= 0.0 {
        return -1.0;
    }
    let l = e.ln();
    l / (l * l + std::f64::consts::PI.powi(2)).sqrt()
}

/// Restitution of a Hertz impact with damping γ = d sqrt(2 E* sqrt(R* u) m*) where d =
/// −2 sqrt(5/6) β: in units where the undamped law is y'' = −y^{3/2}, the motion is
/// y'' = −y^{3/2} − c y^{1/4} y' with c = d sqrt(3/2), y(0) = 0, y'(0) = 1; e = −y'(end).
/// Integrated with classical RK4 (independent of the engine).
pub fn hertz_restitution_for_damping(d: f64) -> f64 {
    let c = d * 1.5f64.sqrt();
    let acc = |y: f64, v: f64| -> f64 {
        let yp = y.max(0.0);
        -(yp * yp.sqrt()) - c * yp.sqrt().sqrt() * v
    };
    let h = 1e-4;
    let (mut y, mut v) = (0.0f64, 1.0f64);
    for _ in 0..2_000_000 {
        let (k1y, k1v) = (v, acc(y, v));
        let (k2y, k2v) = (v + 0.5 * h * k1v, acc(y + 0.5 * h * k1y, v + 0.5 * h * k1v));
        let (k3y, k3v) = (v + 0.5 * h * k2v, acc(y + 0.5 * h * k2y, v + 0.5 * h * k2v));
        let (k4y, k4v) = (v + h * k3v, acc(y + h * k3y, v + h * k3v));
        let yn = y + h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if yn <= 0.0 && v < 0.0 {
            // linear interpolation of the exit velocity to y = 0
            let f = y / (y - yn);
            return -(v + f * (vn - v));
        }
        if vn > 0.0 && v <= 0.0 && yn > 0.0 {
            // stopped inside the contact (overdamped): no rebound
            return 0.0;
        }
        y = yn;
        v = vn;
    }
    0.0
}

/// The damping factor d = −2 sqrt(5/6) β that gives restitution `e` in a Hertz impact.
///
/// Each value takes ~60 impact integrations (~40 ms); a config loader asks for the same few
/// restitutions again and again (every pair of materials, every setup of a calibration or a
/// sweep), so the results are kept, keyed by the bits of `e`.
pub fn damping_factor_for_restitution(e: f64) -> f64 {
    static CACHE: std::sync::Mutex<Vec<(u64, f64)>> = std::sync::Mutex::new(Vec::new());
    if let Some(&(_, d)) = CACHE.lock().ok().and_then(|c| c.iter().find(|x| x.0 == e.to_bits()).copied()).as_ref() {
        return d;
    }
    let d = damping_factor_uncached(e);
    if let Ok(mut c) = CACHE.lock() {
        if c.len() >= 256 {
            c.remove(0);
        }
        c.push((e.to_bits(), d));
    }
    d
}

fn damping_factor_uncached(e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 0.5f64);
    while hertz_restitution_for_damping(hi) > e {
        hi *= 2.0;
        if hi > 1e3 {
            return hi;
        }
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if hertz_restitution_for_damping(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

impl HertzMindlin {
    /// Builds the pair table for `materials`; `friction[a][b]` and `restitution[a][b]` are the
    /// pair coefficients (symmetric).
    pub fn new(materials: &[ElasticMaterial], friction: &[Vec<f64>], restitution: &[Vec<f64>], damping: DampingModel) -> Self {
        let n = materials.len();
        let mut pairs = Vec::with_capacity(n * n);
        let mut cache: Vec<(f64, f64)> = Vec::new();
        for a in 0..n {
            for b in 0..n {
                let (ma, mb) = (materials[a], materials[b]);
                let e_star =
                    1.0 / ((1.0 - ma.poisson_ratio.powi(2)) / ma.youngs_modulus + (1.0 - mb.poisson_ratio.powi(2)) / mb.youngs_modulus);
                let g_star = 1.0
                    / (2.0 * (2.0 - ma.poisson_ratio) * (1.0 + ma.poisson_ratio) / ma.youngs_modulus
                        + 2.0 * (2.0 - mb.poisson_ratio) * (1.0 + mb.poisson_ratio) / mb.youngs_modulus);
                let e = restitution[a][b];
                let damping_factor = match damping {
                    DampingModel::Liggghts => -2.0 * (5.0f64 / 6.0).sqrt() * beta_liggghts(e),
                    DampingModel::ExactRestitution => match cache.iter().find(|c| c.0 == e) {
                        Some(c) => c.1,
                        None => {
                            let d = damping_factor_for_restitution(e);
                            cache.push((e, d));
                            d
                        }
                    },
                };
                pairs.push(HertzPair {
                    e_star,
                    g_star,
                    friction: friction[a][b],
                    restitution: e,
                    damping_factor,
                    c_n: damping_factor * (2.0 * e_star).sqrt(),
                    c_t: damping_factor * (8.0 * g_star).sqrt(),
                    k43: 4.0 / 3.0 * e_star,
                    g8: 8.0 * g_star,
                });
            }
        }
        HertzMindlin { n_mat: n, pairs, limit_force: false }
    }

    /// One material with friction μ and restitution e for every contact.
    pub fn single(m: ElasticMaterial, friction: f64, restitution: f64, damping: DampingModel) -> Self {
        Self::new(&[m], &[vec![friction]], &[vec![restitution]], damping)
    }

    #[inline(always)]
    /// Sets the Coulomb friction of the material pair (a, b) (both orders).
    pub fn set_friction(&mut self, a: u16, b: u16, mu: f64) {
        let n = self.n_mat;
        self.pairs[a as usize * n + b as usize].friction = mu;
        self.pairs[b as usize * n + a as usize].friction = mu;
    }

    pub fn pair(&self, a: u16, b: u16) -> &HertzPair {
        // SAFETY-free fast path: the table is n_mat², materials are validated at insertion.
        &self.pairs[a as usize * self.n_mat + b as usize]
    }

    pub fn n_materials(&self) -> usize {
        self.n_mat
    }
}

impl ContactLaw for HertzMindlin {
    type State = TangentialHistory;

    #[inline(always)]
    fn force(&self, g: &ContactGeometry, s: &mut TangentialHistory, ctx: &StepContext) -> ContactForce {
        let p = self.pair(g.mat_i, g.mat_j);
        let n = g.normal;
        let u = g.overlap;
        let sq = (g.r_eff * u).sqrt(); // sqrt(R* u)
        let gd = (g.m_eff * sq).sqrt(); // sqrt(m* sqrt(R* u))
        let vn = g.v_rel.dot(n);
        let vt = g.v_rel - vn * n;
        let mut fnorm = p.k43 * sq * u + p.c_n * gd * vn;
        if self.limit_force && fnorm < 0.0 {
            fnorm = 0.0;
        }
        // keep the spring in the current tangent plane (projection, as LIGGGHTS and LAMMPS do; the
        // normal turns by ~1e-6 rad per step, so the length lost, ½ θ² per step, is negligible)
        let mut xi = s.xi;
        xi -= xi.dot(n) * n;
        xi += vt * ctx.dt;
        let kt = p.g8 * sq;
        let fs = -kt * xi;
        let mut ft = fs - p.c_t * gd * vt;
        let fmax = p.friction * fnorm.abs();
        let fs2 = fs.length_squared();
        if fs2 > fmax * fmax {
            // sliding: the spring force is capped at the Coulomb limit, damping dropped (LIGGGHTS)
            let ratio = fmax / fs2.sqrt();
            ft = fs * ratio;
            xi *= ratio;
        }
        s.xi = xi;
        ContactForce { normal: fnorm, tangential: ft }
    }

    /// Four pairs at a time with AVX2 where the CPU has it (the same operations in the same
    /// order as [`pair_out`] + [`HertzMindlin::force`], so the numbers are identical; tested).
    #[inline(always)]
    fn eval_pairs(&self, v: &PairView, ij: &[[u32; 2]], state: &mut [TangentialHistory], out: &mut [PairOut], ctx: &StepContext) {
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if ij.len() >= 4 && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present; indices are checked against the arrays inside
            done = unsafe { super::hertz_batch::avx2::hertz_pairs(self, v, ij, state, out, ctx.dt) };
        }
        for m in done..ij.len() {
            out[m] = pair_out(self, v, ij[m], &mut state[m], ctx);
        }
    }

    fn elastic_energy(&self, g: &ContactGeometry, s: &TangentialHistory) -> f64 {
        if g.overlap <= 0.0 {
            return 0.0;
        }
        let p = self.pair(g.mat_i, g.mat_j);
        let sq = (g.r_eff * g.overlap).sqrt();
        // ∫ 4/3 E* sqrt(R*) u^{3/2} du = 8/15 E* sqrt(R*) u^{5/2}; tangential ½ k_t ξ²
        0.4 * p.k43 * sq * g.overlap * g.overlap + 0.5 * p.g8 * sq * s.xi.length_squared()
    }

    fn name(&self) -> &'static str {
        "hertz_mindlin"
    }
}

/// Rayleigh time step of a sphere: π r sqrt(ρ/G) / (0.1631 ν + 0.8766).
pub fn rayleigh_time(radius: f64, m: &ElasticMaterial) -> f64 {
    let g = m.youngs_modulus / (2.0 * (1.0 + m.poisson_ratio));
    std::f64::consts::PI * radius * (m.density / g).sqrt() / (0.1631 * m.poisson_ratio + 0.8766)
}

/// Hertz contact duration of an elastic impact at relative speed `v`:
/// 2.9432 u_max/v with u_max = (15 m* v²/(16 E* sqrt(R*)))^{2/5}.
pub fn hertz_contact_time(r_eff: f64, m_eff: f64, e_star: f64, v: f64) -> f64 {
    2.943_2 * hertz_max_overlap(r_eff, m_eff, e_star, v) / v
}

/// Maximum overlap of an elastic Hertz impact at relative speed `v`.
pub fn hertz_max_overlap(r_eff: f64, m_eff: f64, e_star: f64, v: f64) -> f64 {
    (15.0 * m_eff * v * v / (16.0 * e_star * r_eff.sqrt())).powf(0.4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::{pair_out, PairOut, PairView, StepContext};

    #[test]
    fn exact_damping_reproduces_restitution() {
        for e in [0.2, 0.5, 0.9] {
            let d = damping_factor_for_restitution(e);
            assert!((hertz_restitution_for_damping(d) - e).abs() < 1e-6);
        }
        // undamped: elastic rebound
        assert!((hertz_restitution_for_damping(0.0) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn batched_pairs_equal_scalar_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let m = ElasticMaterial { youngs_modulus: 188e9, poisson_ratio: 0.31, density: 5910.0 };
        let mut law =
            HertzMindlin::new(&[m, m], &[vec![0.3, 0.2], vec![0.2, 0.1]], &[vec![0.5, 0.6], vec![0.6, 0.7]], DampingModel::Liggghts);
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
        let ctx = StepContext { dt: 5e-10, time: 0.0, temperature: 293.0, dtemperature_dt: 0.0, law_constant: StepContext::NO_CONSTANT };
        let n = 64;
        let r = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus, s: f64| {
            DVec3::new(rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5) * s
        };
        for limit in [false, true] {
            law.limit_force = limit;
            let pos: Vec<DVec3> = (0..n).map(|_| r(&mut rng, 1e-5)).collect();
            let vel: Vec<DVec3> = (0..n).map(|_| r(&mut rng, 1.0)).collect();
            let omega: Vec<DVec3> = (0..n).map(|_| r(&mut rng, 1e5)).collect();
            let mass: Vec<f64> = (0..n).map(|_| 1e-12 * (1.0 + rng.gen::<f64>())).collect();
            let material: Vec<u16> = (0..n).map(|_| rng.gen_range(0..2)).collect();
            // radii so that every pair overlaps slightly
            let mut ij = Vec::new();
            let mut radius = vec![0.0; n];
            for k in 0..n / 2 {
                let (i, j) = (2 * k, 2 * k + 1);
                let d = (pos[j] - pos[i]).length();
                radius[i] = 0.5 * d * (1.0 + 1e-3 * rng.gen::<f64>());
                radius[j] = 0.5 * d * (1.0 + 1e-3 * rng.gen::<f64>());
                ij.push([i as u32, j as u32]);
            }
            let v = PairView { pos: &pos, vel: &vel, omega: &omega, radius: &radius, mass: &mass, material: &material };
            let mut st: Vec<TangentialHistory> = (0..ij.len()).map(|_| TangentialHistory { xi: r(&mut rng, 1e-8) }).collect();
            let mut st2 = st.clone();
            let mut out = vec![PairOut::default(); ij.len()];
            law.eval_pairs(&v, &ij, &mut st, &mut out, &ctx);
            for m in 0..ij.len() {
                let o = pair_out(&law, &v, ij[m], &mut st2[m], &ctx);
                assert_eq!(o, out[m], "pair {m}");
                assert_eq!(st[m], st2[m]);
            }
        }
    }

    #[test]
    fn hertz_contact_time_constant() {
        // The dimensionless undamped Hertz impact y'' = −y^{3/2}, y'(0) = 1 lasts
        // 2.9432 y_max with y_max = (5/4)^{2/5}: check the constant by direct integration.
        let (mut y, mut v, mut t, h) = (0.0f64, 1.0f64, 0.0, 1e-5);
        let mut ymax = 0.0f64;
        loop {
            let a = -y.max(0.0).powf(1.5);
            v += a * h;
            y += v * h;
            t += h;
            ymax = ymax.max(y);
            if y <= 0.0 {
                break;
            }
        }
        assert!((ymax - 1.25f64.powf(0.4)).abs() < 1e-4);
        assert!((t / ymax - 2.9432).abs() < 1e-3, "{}", t / ymax);
    }
}
