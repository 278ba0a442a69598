//! The viscoelastic sintering contact (docs/model.md §2.3; Nosewicz et al.'s model, the paper's
//! eqs. 5–7), switched on per contact when the temperature passes T_start; below it, or before a
//! contact forms, the cold Hertz–Mindlin contact acts.
//!
//! Normal direction: a Maxwell branch (spring k_n in series with a dashpot η_n) carries the
//! elastic force F_e; the sintering driving force F_s acts in parallel and pulls the pair together:
//!
//!   F_n = F_e − F_s + F_d  (positive pushes apart),   η_n = π a⁴/(8 D_eff),
//!   D_eff = D_gb δ Ω/(k_B T),   D_gb = D0 exp(−Q/(R T)),
//!   F_s = π γ_s [4 r (1 − cos(Ψ/2)) + a sin(Ψ/2)],   r = 2R*,   a² = 4 R* u.
//!
//! The Maxwell branch is updated with the trapezoidal rule (unconditionally stable):
//! F_e⁺ = [F_e (1/k_n − Δt/(2η_n)) + v Δt]/(1/k_n + Δt/(2η_n)), v_s = (F_e⁺ + F_e)/(2η_n),
//! u_s += v_s Δt, with k_n = 2E* sqrt(R*(u − u_s)) (floored), and damping F_d = c_n (v − v_s),
//! c_n = 2 γ_d sqrt(m* k_n). The approach rate v is the kinematic closing speed of the centres:
//! the radius growth of thermal expansion, α (r_i + r_j) dT/dt, is not part of it, so expansion
//! alone makes no force. Tangential: F_t = −η_t π a² R*²/(2 D_eff) v_t in the slow limit, as a
//! Maxwell element with the Mindlin spring k_t = 8 G* a in series, by backward Euler,
//! F_t⁺ = (F_t/k_t − v_t Δt)/(1/k_t + Δt/η) (at low T, where η_t ∝ 1/D_eff is huge, the neck is
//! elastic in shear instead of an explicit dashpot no step could resolve). Not the trapezoidal
//! rule of the normal branch: that one is A-stable but not L-stable, its factor
//! (1 − Δt/2τ)/(1 + Δt/2τ) on F_t is negative once Δt > 2τ (τ = η/k_t, short for small hot
//! necks), and F_t then flips sign every step; the tangential dashpot, which acts on
//! v_t + F_t/η, turned that ringing into net forces twice the mean contact force at a low kinetic
//! energy (measured: the periodic cell's die runs at 15 and 30 MPa left the quasi-static state at
//! ρ 0.78–0.90, docs/rve.md). Backward Euler's factor 1/(1 + Δt/τ) lies in (0, 1). Once the neck reaches
//! a ≥ r sin(Ψ/2) it stops growing: F_s = 0 and the branch is elastic about u_s.
//!
//! When a cold contact turns into a sintering one, F_e starts from the Hertz force it carried and
//! u_s from the overlap that force does not explain, so the switch makes no jump.
//!
//! Choices: particle–wall contacts stay cold (the die and punch do not sinter to the powder).
//! T_start = 1073 K by default (about 0.6 of NiAl's melting point 1911 K; below it the
//! diffusivity of the card, D_gb(1073 K) ≈ 4e-15 m²/s, densifies nothing within a cycle).
//! The tangential force of a sintering contact is stored in `cold.xi` (the Hertz spring is unused then).

use crate::laws::PairOut;
use crate::laws::{
    pair_out, ContactForce, ContactGeometry, ContactLaw, ContactState, HertzMindlin, PairView, Partner, StepContext, TangentialHistory,
};
use glam::DVec3;
use sinterscale_core::arrhenius::Arrhenius;
use sinterscale_core::constants::K_B_J_PER_K;

/// Sintering constants of one material (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinterMaterial {
    /// Grain-boundary diffusivity D_gb(T).
    pub gb_diffusion: Arrhenius,
    /// Grain-boundary width δ, m.
    pub gb_width: f64,
    /// Atomic volume Ω, m³.
    pub atomic_volume: f64,
    /// Surface energy γ_s, J/m².
    pub surface_energy: f64,
    /// Dihedral angle Ψ, rad.
    pub dihedral_angle: f64,
}

/// Parameters of the sintering law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinterParams {
    pub material: SinterMaterial,
    /// Contacts become sintering contacts at T ≥ t_start (K).
    pub t_start: f64,
    /// Dimensionless tangential viscosity factor η_t (docs/model.md default 0.01).
    pub eta_t: f64,
    /// Damping ratio γ_d of the normal dashpot F_d.
    pub damping_ratio: f64,
    /// Smallest neck radius, as a fraction of r = 2R* (keeps η_n > 0).
    pub a_min_fraction: f64,
    /// Damping ratio of a dashpot on the tangential spring of a sintering contact,
    /// c_t = 2 γ_t sqrt(m* k_t), acting on the spring's rate (v_t less the viscous sliding rate,
    /// as F_d acts on v − v_s; default 0: none, as before). The tangential Maxwell element is a
    /// nearly undamped spring at low temperature (η_t ∝ 1/D_eff); with scaled masses it rings,
    /// excited by every step's small change (necks, expansion), so that the unbalanced force
    /// grows with the step. Steady viscous sliding is not resisted: with scaled masses c_t
    /// exceeds the physical η_t π a² R*²/(2 D_eff) at the hold (8e5 against 5e4 N s/m for
    /// mean NiAl spheres at 1673 K), so a dashpot on v_t itself would change the flow. The RVE
    /// runs use γ_t = `damping_ratio`.
    pub tangential_damping_ratio: f64,
}

impl SinterParams {
    pub fn new(material: SinterMaterial) -> Self {
        SinterParams { material, t_start: 1073.0, eta_t: 0.01, damping_ratio: 0.5, a_min_fraction: 0.01, tangential_damping_ratio: 0.0 }
    }

    /// D_eff = D_gb δ Ω/(k_B T), m⁵/(N s) … the mobility in η_n = π a⁴/(8 D_eff).
    pub fn d_eff(&self, t: f64) -> f64 {
        let m = &self.material;
        m.gb_diffusion.eval(t) * m.gb_width * m.atomic_volume / (K_B_J_PER_K * t)
    }

    /// η_ref = k_B T r³/(D_gb δ Ω) = r³/D_eff, the scale of the viscous moduli of a compact of
    /// spheres of radius r (docs/model.md §4): the moduli divided by it depend on the microstructure
    /// only. Written in this order of operations (the chain's moduli tables are computed with it).
    pub fn eta_ref(&self, t: f64, r: f64) -> f64 {
        let m = &self.material;
        K_B_J_PER_K * t * r.powi(3) / (m.gb_diffusion.eval(t) * m.gb_width * m.atomic_volume)
    }

    /// Sintering driving force F_s(a) for r = 2R*.
    pub fn driving_force(&self, r: f64, a: f64) -> f64 {
        let m = &self.material;
        let h = 0.5 * m.dihedral_angle;
        std::f64::consts::PI * m.surface_energy * (4.0 * r * (1.0 - h.cos()) + a * h.sin())
    }

    /// Normal viscosity η_n(a) at temperature t.
    pub fn eta_n(&self, a: f64, t: f64) -> f64 {
        std::f64::consts::PI * a.powi(4) / (8.0 * self.d_eff(t))
    }

    /// Neck radius at which growth stops, r sin(Ψ/2).
    pub fn neck_limit(&self, r: f64) -> f64 {
        r * (0.5 * self.material.dihedral_angle).sin()
    }
}

/// Per-contact state: the cold contact's tangential spring and the Maxwell branch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SinterState {
    pub cold: TangentialHistory,
    /// Elastic force of the Maxwell branch, N (positive: compression).
    pub f_e: f64,
    /// Accumulated viscous approach u_s, m.
    pub u_s: f64,
    /// Neck radius a at the last evaluation, m (0 for a cold contact).
    pub neck: f64,
    /// 1 once the contact sinters.
    pub sintering: f64,
}

impl ContactState for SinterState {
    const WORDS: usize = 7;
    fn pack(&self, out: &mut Vec<f64>) {
        self.cold.pack(out);
        out.extend_from_slice(&[self.f_e, self.u_s, self.neck, self.sintering]);
    }
    fn unpack(w: &[f64]) -> Self {
        SinterState { cold: TangentialHistory::unpack(&w[..3]), f_e: w[3], u_s: w[4], neck: w[5], sintering: w[6] }
    }
    /// The cold contact's spring changes sign; the normal force, the approach and the neck are
    /// the pair's, whichever sphere is first.
    fn mirrored(&self) -> Self {
        SinterState { cold: self.cold.mirrored(), ..*self }
    }
}

/// Cold Hertz–Mindlin below T_start, the viscoelastic sintering law above.
#[derive(Debug, Clone, PartialEq)]
pub struct SinteringLaw {
    pub cold: HertzMindlin,
    pub params: SinterParams,
    /// sin(Ψ/2), cos(Ψ/2) of `params.material.dihedral_angle`, taken once: the driving force and
    /// the neck limit used to take two sines and a cosine per contact per step, ~15 % of a
    /// sintering step (perf, 1000-sphere periodic cell). The material is not changed after `new`.
    half_dihedral: (f64, f64),
}

impl SinteringLaw {
    pub fn new(cold: HertzMindlin, params: SinterParams) -> Self {
        let h = 0.5 * params.material.dihedral_angle;
        SinteringLaw { cold, params, half_dihedral: (h.sin(), h.cos()) }
    }

    /// [`SinterParams::neck_limit`] with the cached sine (the same number).
    #[inline(always)]
    fn neck_limit(&self, r: f64) -> f64 {
        debug_assert_eq!(
            (0.5 * self.params.material.dihedral_angle).sin(),
            self.half_dihedral.0,
            "the material changed after SinteringLaw::new"
        );
        r * self.half_dihedral.0
    }

    /// [`SinterParams::driving_force`] with the cached sine and cosine (the same number).
    #[inline(always)]
    fn driving_force(&self, r: f64, a: f64) -> f64 {
        let (sin, cos) = self.half_dihedral;
        std::f64::consts::PI * self.params.material.surface_energy * (4.0 * r * (1.0 - cos) + a * sin)
    }

    /// Turns a cold contact into a sintering one without a force jump.
    fn start(&self, g: &ContactGeometry, s: &mut SinterState) {
        let e_star = self.cold.pair(g.mat_i, g.mat_j).e_star;
        let u = g.overlap.max(0.0);
        let f = (4.0 / 3.0) * e_star * g.r_eff.sqrt() * u.powf(1.5);
        s.f_e = f;
        s.u_s = 0.0;
        s.sintering = 1.0;
        s.cold = TangentialHistory::default();
    }

    /// The sintering force F_s a contact carries now (0 for a cold contact or a grown neck), N:
    /// the attraction counted in σ_sint by `World::averaged_stress`.
    pub fn sintering_force(&self, g: &ContactGeometry, s: &SinterState) -> f64 {
        if s.sintering == 0.0 {
            return 0.0;
        }
        let p = &self.params;
        let r = 2.0 * g.r_eff;
        let a = (4.0 * g.r_eff * g.overlap.max(0.0)).sqrt().max(p.a_min_fraction * r);
        if a >= self.neck_limit(r) {
            0.0
        } else {
            self.driving_force(r, a)
        }
    }
}

impl ContactLaw for SinteringLaw {
    type State = SinterState;

    #[inline(always)]
    fn force(&self, g: &ContactGeometry, s: &mut SinterState, ctx: &StepContext) -> ContactForce {
        if s.sintering == 0.0 {
            if ctx.temperature < self.params.t_start || g.overlap <= 0.0 || matches!(g.partner, Partner::Wall(_)) {
                return self.cold.force(g, &mut s.cold, ctx);
            }
            self.start(g, s);
        }
        let p = &self.params;
        let e_star = self.cold.pair(g.mat_i, g.mat_j).e_star;
        let n = g.normal;
        let u = g.overlap;
        let r = 2.0 * g.r_eff;
        let a = (4.0 * g.r_eff * u.max(0.0)).sqrt().max(p.a_min_fraction * r);
        let grown = a >= self.neck_limit(r);
        let d_eff = ctx.law_constant().unwrap_or_else(|| p.d_eff(ctx.temperature));
        // Written with reciprocals: 6 divisions where the direct form took 17 (they were
        // most of a sintering step's contact time, perf): the mobility 1/(2η_n), η_n = π a⁴/(8 D_eff)
        // (0 for a grown neck: η_n = ∞), and 1/k_n.
        let mobility = if grown { 0.0 } else { 4.0 * d_eff / (std::f64::consts::PI * a.powi(4)) };
        let u_el = (u - s.u_s).max(1e-4 * g.r_eff);
        let k_n = 2.0 * e_star * (g.r_eff * u_el).sqrt();
        let inv_k_n = 1.0 / k_n;
        let v = g.v_normal();
        let dt = ctx.dt;
        // the Maxwell element by the trapezoidal rule: F_e⁺ = (F_e (1/k_n − c) + v Δt)/(1/k_n + c),
        // c = Δt/(2η_n), and the viscous rate v_s = (F_e⁺ + F_e)/(2η_n)
        let c = dt * mobility;
        let f_e = (s.f_e * (inv_k_n - c) + v * dt) / (inv_k_n + c);
        let v_s = (f_e + s.f_e) * mobility;
        s.u_s += v_s * dt;
        s.f_e = f_e;
        s.neck = a;
        let f_s = if grown { 0.0 } else { self.driving_force(r, a) };
        let c_n = 2.0 * p.damping_ratio * (g.m_eff * k_n).sqrt();
        let f_d = c_n * (v - v_s);
        // tangential: a Maxwell element too, spring k_t = 8 G* a (Mindlin) in series with the
        // dashpot η_tan = η_t π a² R*²/(2 D_eff), by backward Euler (the module doc says why):
        // F_t⁺ = (F_t/k_t − v_t Δt)/(1/k_t + Δt/η_tan). F_t (the force on i, opposing the sliding)
        // is kept in the state's `cold.xi` and turned into the current tangent plane every step.
        let vt = g.v_rel - v * n;
        let fluidity_t = 2.0 * d_eff / (p.eta_t * std::f64::consts::PI * a * a * g.r_eff * g.r_eff);
        let inv_k_t = 1.0 / (8.0 * self.cold.pair(g.mat_i, g.mat_j).g_star * a);
        let ft_old = s.cold.xi - s.cold.xi.dot(n) * n;
        let ft = (ft_old * inv_k_t - vt * dt) * (1.0 / (inv_k_t + dt * fluidity_t));
        if dt > 0.0 {
            s.cold.xi = ft;
        }
        // the dashpot acts on the spring's rate only, v_t minus the viscous sliding rate
        // −F_t/η_tan, as F_d on v − v_s: steady viscous sliding is not resisted
        let f_td = if p.tangential_damping_ratio > 0.0 {
            let v_el = vt + ft * fluidity_t;
            -2.0 * p.tangential_damping_ratio * (g.m_eff / inv_k_t).sqrt() * v_el
        } else {
            DVec3::ZERO
        };
        ContactForce { normal: f_e - f_s + f_d, tangential: ft + f_td }
    }

    /// D_eff(T).
    fn temperature_constant(&self, temperature: f64) -> f64 {
        self.params.d_eff(temperature)
    }

    fn elastic_energy(&self, g: &ContactGeometry, s: &SinterState) -> f64 {
        if s.sintering == 0.0 {
            return self.cold.elastic_energy(g, &s.cold);
        }
        let e_star = self.cold.pair(g.mat_i, g.mat_j).e_star;
        let u_el = (g.overlap - s.u_s).max(1e-4 * g.r_eff);
        let k_n = 2.0 * e_star * (g.r_eff * u_el).sqrt();
        0.5 * s.f_e * s.f_e / k_n
    }

    /// u_s and the neck grow with the spheres (the matter moved into the neck expands too); the
    /// elastic force F_e and the tangential force are left as they are (expansion is no velocity).
    fn scale_lengths(&self, s: &mut SinterState, q: f64) {
        s.u_s *= q;
        s.neck *= q;
    }

    fn name(&self) -> &'static str {
        "sintering"
    }

    /// Below T_start a block whose contacts are all cold goes through the Hertz–Mindlin kernel
    /// (the same numbers as `force`, batched).
    fn eval_pairs(&self, v: &PairView, ij: &[[u32; 2]], state: &mut [SinterState], out: &mut [PairOut], ctx: &StepContext) {
        if ctx.temperature < self.params.t_start && state.iter().all(|s| s.sintering == 0.0) {
            const B: usize = 128;
            let mut h = [TangentialHistory::default(); B];
            let mut lo = 0;
            while lo < ij.len() {
                let hi = (lo + B).min(ij.len());
                for (k, s) in state[lo..hi].iter().enumerate() {
                    h[k] = s.cold;
                }
                self.cold.eval_pairs(v, &ij[lo..hi], &mut h[..hi - lo], &mut out[lo..hi], ctx);
                for (k, s) in state[lo..hi].iter_mut().enumerate() {
                    s.cold = h[k];
                }
                lo = hi;
            }
            return;
        }
        for m in 0..ij.len() {
            out[m] = pair_out(self, v, ij[m], &mut state[m], ctx);
        }
    }
}

/// The two-particle neck-growth ODE du/dt = (F_ext + F_s(a))/η_n(a), a² = 4 R* u, integrated
/// with classical RK4, independently of the DEM. The step is at most `h` and at most 1e-3 of
/// u/(du/dt) (the ODE is stiff while the neck is small). Returns u at each of `times`.
pub fn neck_growth_ode(p: &SinterParams, r_eff: f64, t_k: f64, f_ext: f64, u0: f64, times: &[f64], h: f64) -> Vec<f64> {
    let r = 2.0 * r_eff;
    let rate = |u: f64| {
        let a = (4.0 * r_eff * u).sqrt().max(p.a_min_fraction * r);
        let fs = if a >= p.neck_limit(r) { 0.0 } else { p.driving_force(r, a) };
        (f_ext + fs) / p.eta_n(a, t_k)
    };
    let (mut t, mut u) = (0.0, u0);
    let mut out = Vec::with_capacity(times.len());
    for &target in times {
        while t < target - 1e-15 * target.max(1.0) {
            let k1 = rate(u);
            let s = h.min(target - t).min(1e-3 * u / k1.abs().max(1e-300));
            let k2 = rate(u + 0.5 * s * k1);
            let k3 = rate(u + 0.5 * s * k2);
            let k4 = rate(u + s * k3);
            u += s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            t += s;
        }
        out.push(u);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::{DampingModel, ElasticMaterial, Partner};
    use glam::DVec3;

    fn nial() -> SinterParams {
        SinterParams::new(SinterMaterial {
            gb_diffusion: Arrhenius::from_kj_mol(9e-5, 213.0),
            gb_width: 0.5e-9,
            atomic_volume: 1.1357e-29,
            surface_energy: 2.0,
            dihedral_angle: 150f64.to_radians(),
        })
    }

    fn law() -> SinteringLaw {
        let m = ElasticMaterial { youngs_modulus: 188e9, poisson_ratio: 0.31, density: 5910.0 };
        SinteringLaw::new(HertzMindlin::single(m, 0.3, 0.5, DampingModel::Liggghts), nial())
    }

    /// The closed form of the ODE with F_s held constant: a⁶ = 48 r D_eff F_s t/π (docs/model.md §2.4).
    #[test]
    fn ode_matches_coble_closed_form_for_constant_force() {
        let p = nial();
        let (r, t_k) = (4e-6, 1673.0);
        let d = p.d_eff(t_k);
        // F_s constant: feed it as an external force with the neck force switched off (Ψ → 0).
        let mut q = p;
        q.material.dihedral_angle = 1e-12;
        q.a_min_fraction = 0.0;
        let fs = p.driving_force(r, 0.0);
        // Start from a tiny neck (a0 = 1e-3 r) so that the a0⁶ offset is negligible.
        let a0 = 1e-3 * r;
        let u0 = a0 * a0 / (2.0 * r);
        let times: Vec<f64> = (0..=20).map(|k| 1e-2 * 10f64.powf(k as f64 * 0.2)).collect();
        let u = neck_growth_ode(&q, r / 2.0, t_k, fs, u0, &times, 1e-4);
        for (t, u) in times.iter().zip(&u) {
            let a = (2.0 * r * u).sqrt();
            let exact = (a0.powi(6) + 48.0 * r * d * fs * t / std::f64::consts::PI).powf(1.0 / 6.0);
            assert!((a / exact - 1.0).abs() < 1e-6, "t = {t}: a = {a}, closed form {exact}");
        }
    }

    /// Two free equal spheres integrated through the law (relative coordinate, reduced mass,
    /// velocity Verlet) follow du/dt = F_s(a)/η_n(a) within 2 % over two decades of time; with an
    /// external force, du/dt = (F_ext + F_s)/η_n.
    #[test]
    fn pair_follows_neck_growth_ode() {
        let law = law();
        let p = law.params;
        let (r, t_k): (f64, f64) = (4e-6, 1673.0);
        let m = 5910.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        for f_ext in [0.0, 2e-3] {
            // Mass scaling: the dynamics must be quasi-static against the viscous time scales.
            let m_eff = 0.5 * m * 1e8;
            let u0 = 0.02 * r;
            let times: Vec<f64> = [0.1, 0.3, 1.0, 3.0, 10.0].into_iter().collect();
            let ode = neck_growth_ode(&p, r / 2.0, t_k, f_ext, u0, &times, 1e-4);
            let ctx = StepContext { dt: 2e-5, time: 0.0, temperature: t_k, dtemperature_dt: 0.0, law_constant: StepContext::NO_CONSTANT };
            let mut s = SinterState::default();
            let (mut u, mut v) = (u0, 0.0f64);
            let mut g = ContactGeometry {
                overlap: u,
                normal: DVec3::X,
                v_rel: DVec3::ZERO,
                r_eff: r / 2.0,
                m_eff,
                r_i: r,
                r_j: r,
                mat_i: 0,
                mat_j: 0,
                partner: Partner::Particle,
            };
            // Start from the equilibrium elastic force so the test measures the viscous flow.
            s.sintering = 1.0;
            s.f_e = f_ext + p.driving_force(r, (2.0 * r * u0).sqrt());
            // Elastic overlap of that force on the Hertz curve F = 4/3 E* sqrt(R*) u^{3/2}.
            let e_star = law.cold.pair(0, 0).e_star;
            s.u_s = u0 - (3.0 * s.f_e / (4.0 * e_star * (r / 2.0f64).sqrt())).powf(2.0 / 3.0);
            let mut t = 0.0;
            let mut k = 0;
            g.overlap = u;
            let mut f = law.force(&g, &mut s, &ctx).normal;
            for (ti, target) in times.iter().enumerate() {
                while t < *target - 1e-12 {
                    // m* du/dt² = F_ext − F_n (the external force pushes the pair together).
                    v += 0.5 * ctx.dt * (f_ext - f) / m_eff;
                    u += v * ctx.dt;
                    g.overlap = u;
                    g.v_rel = DVec3::X * v;
                    let c = StepContext { time: t, ..ctx };
                    f = law.force(&g, &mut s, &c).normal;
                    v += 0.5 * ctx.dt * (f_ext - f) / m_eff;
                    t += ctx.dt;
                    k += 1;
                }
                let du_dem = u - u0;
                let du_ode = ode[ti] - u0;
                assert!((du_dem / du_ode - 1.0).abs() < 0.02, "F_ext = {f_ext}, t = {target}: DEM Δu = {du_dem:e}, ODE {du_ode:e}");
            }
            assert!(k > 0);
        }
    }

    /// Energy bookkeeping of a pressure-assisted pair: the work of the external force and of the
    /// sintering force equals the change of kinetic and elastic energy plus what the Maxwell
    /// dashpot and the damper dissipate (to 1 % of the work done, measured 0.36 %: the elastic energy F_e²/2k_n with a
    /// stiffness that changes along the run is not an exact potential).
    #[test]
    fn pair_energy_balance() {
        let law = law();
        let (r, t_k): (f64, f64) = (4e-6, 1673.0);
        let m = 5910.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let m_eff = 0.5 * m * 1e8;
        let f_ext = 2e-3;
        let u0 = 0.02 * r;
        let ctx = StepContext { dt: 2e-5, time: 0.0, temperature: t_k, dtemperature_dt: 0.0, law_constant: StepContext::NO_CONSTANT };
        let mut g = ContactGeometry {
            overlap: u0,
            normal: DVec3::X,
            v_rel: DVec3::ZERO,
            r_eff: r / 2.0,
            m_eff,
            r_i: r,
            r_j: r,
            mat_i: 0,
            mat_j: 0,
            partner: Partner::Particle,
        };
        let mut s = SinterState { sintering: 1.0, f_e: 0.5 * f_ext, ..Default::default() };
        let e_el0 = law.elastic_energy(&g, &s);
        let (mut u, mut v) = (u0, 0.0f64);
        let (mut w_ext, mut w_s, mut w_visc, mut w_damp) = (0.0, 0.0, 0.0, 0.0);
        let mut f = law.force(&g, &mut s, &ctx);
        for _ in 0..200_000 {
            v += 0.5 * ctx.dt * (f_ext - f.normal) / m_eff;
            let du = v * ctx.dt;
            u += du;
            g.overlap = u;
            g.v_rel = DVec3::X * v;
            let (fe0, us0) = (s.f_e, s.u_s);
            f = law.force(&g, &mut s, &ctx);
            let fs = law.sintering_force(&g, &s);
            let fd = f.normal - s.f_e + fs;
            w_ext += f_ext * du;
            w_s += fs * du;
            w_visc += 0.5 * (fe0 + s.f_e) * (s.u_s - us0);
            w_damp += fd * du;
            v += 0.5 * ctx.dt * (f_ext - f.normal) / m_eff;
        }
        let ke = 0.5 * m_eff * v * v;
        let e_el = law.elastic_energy(&g, &s);
        let stored = ke + e_el - e_el0;
        let balance = w_ext + w_s - w_visc - w_damp;
        assert!(w_visc > 0.5 * (w_ext + w_s), "the viscous flow dissipates most of the work: {w_visc} of {}", w_ext + w_s);
        assert!(
            (stored - balance).abs() < 0.01 * (w_ext + w_s),
            "stored {stored:e} vs work − dissipation {balance:e} (work {:e})",
            w_ext + w_s
        );
    }

    #[test]
    fn expansion_alone_makes_no_force_and_cold_contact_below_t_start() {
        let law = law();
        let r = 4e-6;
        let g = ContactGeometry {
            overlap: 0.01 * r,
            normal: DVec3::X,
            v_rel: DVec3::ZERO,
            r_eff: r / 2.0,
            m_eff: 1e-12,
            r_i: r,
            r_j: r,
            mat_i: 0,
            mat_j: 0,
            partner: Partner::Particle,
        };
        // Heating at 1000 K/s with the centres at rest: the Maxwell branch sees no approach.
        let mut s = SinterState { sintering: 1.0, ..Default::default() };
        let ctx = StepContext { dt: 1e-3, time: 0.0, temperature: 1673.0, dtemperature_dt: 1000.0, law_constant: StepContext::NO_CONSTANT };
        let mut ctx2 = ctx;
        for _ in 0..100 {
            law.force(&g, &mut s, &ctx2);
            ctx2.time += ctx.dt;
        }
        assert_eq!(s.f_e, 0.0);
        // Below T_start the cold Hertz law acts and the state stays cold.
        let mut s = SinterState::default();
        let cold = StepContext { temperature: 900.0, ..ctx };
        let f = law.force(&g, &mut s, &cold);
        let e_star = law.cold.pair(0, 0).e_star;
        let hertz = 4.0 / 3.0 * e_star * (r / 2.0f64).sqrt() * (0.01 * r).powf(1.5);
        assert!((f.normal / hertz - 1.0).abs() < 1e-12 && s.sintering == 0.0);
        // Crossing T_start: the sintering branch starts from that Hertz force, no jump.
        // (a tiny step, so that the branch's viscous relaxation within it is negligible)
        let f2 = law.force(&g, &mut s, &StepContext { dt: 1e-15, ..ctx });
        assert_eq!(s.sintering, 1.0);
        let fs = law.params.driving_force(r, s.neck);
        assert!(((f2.normal + fs) / hertz - 1.0).abs() < 1e-6, "{} vs {hertz}", f2.normal + fs);
    }

    #[test]
    fn state_round_trips_through_words() {
        let s = SinterState { cold: TangentialHistory { xi: DVec3::new(1.0, 2.0, 3.0) }, f_e: 4.0, u_s: 5.0, neck: 6.0, sintering: 1.0 };
        let mut w = Vec::new();
        s.pack(&mut w);
        assert_eq!(w.len(), SinterState::WORDS);
        assert_eq!(SinterState::unpack(&w), s);
    }
}
