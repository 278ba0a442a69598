//! Molecular dynamics: the engine ([`Md`]: system + potential + neighbour list), velocity
//! Verlet, and the ensembles: NVE, NVT and NPT with Nosé–Hoover chains and an MTK barostat
//! (the scheme of LAMMPS's `fix nvt`/`fix npt`: Tuckerman et al. 2006, Shinoda et al. 2004,
//! chains of 3, one loop, isotropic or orthorhombic coupling), and Langevin (velocity Verlet +
//! friction and noise, LAMMPS `fix langevin` with Gaussian noise).
//!
//! (Over 600 lines on purpose: the ensembles share the half-step structure and the stability
//! watchdog of one `Md::run` loop; split, each would repeat it.)
//!
//! Everything is deterministic: the Langevin noise is a counter-based hash of (seed, step, atom
//! id, component), so it does not depend on storage order, thread count or restarts.

use crate::force::{Eam, ForceOutput, Workspace};
use crate::neighbor::NeighborList;
use crate::system::{System, PER_ATOM_MIN};
use crate::MdError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sinterscale_core::constants::lammps_metal::{BOLTZ, FTM2V, MVV2E, NKTV2P};

/// Thermodynamic state after a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Thermo {
    pub step: u64,
    pub time_ps: f64,
    pub temp_k: f64,
    pub pe_ev: f64,
    pub ke_ev: f64,
    pub etotal_ev: f64,
    /// Pressure, bar (virial + kinetic).
    pub press_bar: f64,
    /// Pressure tensor diagonal, bar.
    pub pxx_bar: f64,
    pub pyy_bar: f64,
    pub pzz_bar: f64,
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    pub vol_a3: f64,
    /// Conserved quantity of the integrator (E for NVE; E plus thermostat/barostat terms).
    pub econserve_ev: f64,
}

impl Thermo {
    pub const CSV_HEADER: &'static str =
        "step,time_ps,temperature_k,pe_ev,ke_ev,etotal_ev,press_bar,pxx_bar,pyy_bar,pzz_bar,lx_a,ly_a,lz_a,volume_a3,econserve_ev";
    pub fn csv_row(&self) -> String {
        use sinterscale_core::io::fmt_num as f;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.step,
            f(self.time_ps),
            f(self.temp_k),
            f(self.pe_ev),
            f(self.ke_ev),
            f(self.etotal_ev),
            f(self.press_bar),
            f(self.pxx_bar),
            f(self.pyy_bar),
            f(self.pzz_bar),
            f(self.lx),
            f(self.ly),
            f(self.lz),
            f(self.vol_a3),
            f(self.econserve_ev)
        )
    }
}

/// Barostat coupling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Coupling {
    /// One strain rate for all three axes (volume fluctuates, shape fixed).
    Iso,
    /// Independent strain rates along x, y, z (orthorhombic cell).
    Aniso,
}

/// The ensemble of an MD stage.
#[derive(Debug, Clone, PartialEq)]
pub enum Ensemble {
    Nve,
    /// Nosé–Hoover chain thermostat; damping time in ps (LAMMPS Tdamp).
    Nvt {
        t_k: f64,
        tdamp_ps: f64,
    },
    /// NHC thermostat + MTK barostat; target pressure in bar, damping times in ps.
    Npt {
        t_k: f64,
        tdamp_ps: f64,
        p_bar: f64,
        pdamp_ps: f64,
        coupling: Coupling,
    },
    /// Langevin thermostat on velocity Verlet; damping time in ps.
    Langevin {
        t_k: f64,
        damp_ps: f64,
        seed: u64,
    },
}

const CHAIN: usize = 3;

/// Integrator state (all that a restart needs besides the system).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NhState {
    pub eta: [f64; CHAIN],
    pub eta_dot: [f64; CHAIN + 1],
    pub eta_dotdot: [f64; CHAIN],
    pub omega_dot: [f64; 3],
    pub etap: [f64; CHAIN],
    pub etap_dot: [f64; CHAIN + 1],
    pub etap_dotdot: [f64; CHAIN],
    /// ∫ P_target dV for the conserved quantity (eV).
    pub pv_work: f64,
}

impl NhState {
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = Vec::new();
        v.extend_from_slice(&self.eta);
        v.extend_from_slice(&self.eta_dot);
        v.extend_from_slice(&self.eta_dotdot);
        v.extend_from_slice(&self.omega_dot);
        v.extend_from_slice(&self.etap);
        v.extend_from_slice(&self.etap_dot);
        v.extend_from_slice(&self.etap_dotdot);
        v.push(self.pv_work);
        v
    }
    pub fn from_slice(v: &[f64]) -> Option<NhState> {
        if v.len() != 3 * CHAIN + 2 * (CHAIN + 1) + CHAIN + 3 + 1 {
            return None;
        }
        let mut s = NhState::default();
        let mut k = 0;
        let mut take = |dst: &mut [f64]| {
            dst.copy_from_slice(&v[k..k + dst.len()]);
            k += dst.len();
        };
        take(&mut s.eta);
        take(&mut s.eta_dot);
        take(&mut s.eta_dotdot);
        take(&mut s.omega_dot);
        take(&mut s.etap);
        take(&mut s.etap_dot);
        take(&mut s.etap_dotdot);
        s.pv_work = v[v.len() - 1];
        Some(s)
    }
}

/// The MD engine: system, potential, neighbour list, and the state of the integration.
#[derive(Debug, Clone)]
pub struct Md {
    pub sys: System,
    pub eam: std::sync::Arc<Eam>,
    pub nl: NeighborList,
    pub ws: Workspace,
    /// Step counter (continues across stages).
    pub step: u64,
    /// Simulated time, ps.
    pub time_ps: f64,
    /// Result of the last force evaluation (energy/virial valid when `ev_valid`).
    pub last: ForceOutput,
    pub ev_valid: bool,
    pub nh: NhState,
}

/// splitmix64: a counter-based hash for reproducible noise.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal number determined by (seed, step, id, component).
pub fn hashed_normal(seed: u64, step: u64, id: u64, comp: u64) -> f64 {
    let h = mix(seed ^ mix(step ^ mix(id.wrapping_mul(4).wrapping_add(comp))));
    let h2 = mix(h);
    let u1 = ((h >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64);
    let u2 = (h2 >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The stability watchdog of [`Md::run`]: every [`Watch::EVERY`] steps and at the end of the
/// call, an O(N) look at what a blow-up changes first. A run that fails stops with
/// [`MdError::Unstable`] before its state reaches a checkpoint or an output file:
/// - a non-finite position, velocity or energy;
/// - an atom moving more than [`Watch::MAX_STEP_A`] in one step (at 2 fs and 2000 K a Ni atom
///   moves ~0.02 Å; half an ångström means the time step is far too large or atoms overlap);
/// - a temperature above max(5 T_ref, T_ref + 3000 K), T_ref the larger of the ensemble's target,
///   the starting temperature and 300 K (a thermostat cannot hold it: energy is being created);
/// - a box edge growing or shrinking by more than a factor 1.5 within one call (an NPT blow-up,
///   before the neighbour grid would try to cover it).
struct Watch {
    dt: f64,
    t_ref: f64,
    box0: [f64; 3],
}

impl Watch {
    const EVERY: u64 = 50;
    const MAX_STEP_A: f64 = 0.5;

    fn new(md: &Md, ens: &Ensemble, dt: f64) -> Result<Watch, MdError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(MdError::Invalid(format!("time step {dt} ps: expected a positive number")));
        }
        let target = match *ens {
            Ensemble::Nve => 0.0,
            Ensemble::Langevin { t_k, .. } | Ensemble::Nvt { t_k, .. } | Ensemble::Npt { t_k, .. } => t_k,
        };
        let w = Watch { dt, t_ref: target.max(md.sys.temperature()).max(300.0), box0: md.sys.bx.len };
        w.check(md)?;
        Ok(w)
    }

    fn check(&self, md: &Md) -> Result<(), MdError> {
        let sys = &md.sys;
        let at = |what: String| {
            MdError::Unstable(format!("MD blew up at step {} (t = {:.4} ps, time step {} fs): {what}", md.step, md.time_ps, self.dt * 1e3))
        };
        let (mut vmax, mut imax) = (0.0f64, 0usize);
        for i in 0..sys.len() {
            let (x, v) = (sys.x[i], sys.v[i]);
            if !(x.iter().chain(&v).all(|c| c.is_finite())) {
                return Err(at(format!(
                    "atom {} has a non-finite position or velocity; likely two atoms overlap (check the start configuration) or the time step is too large",
                    sys.id[i]
                )));
            }
            let s = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            if s > vmax {
                (vmax, imax) = (s, i);
            }
        }
        let step = vmax.sqrt() * self.dt;
        if step > Self::MAX_STEP_A {
            return Err(at(format!(
                "atom {} moves {step:.3} Å per step (limit {} Å): the time step is too large (EAM metals need 1–5 fs), or the configuration blew up",
                sys.id[imax],
                Self::MAX_STEP_A
            )));
        }
        let t = sys.temperature();
        let t_max = (5.0 * self.t_ref).max(self.t_ref + 3000.0);
        if t.is_nan() || t > t_max {
            return Err(at(format!(
                "the temperature reached {t:.4e} K (limit {t_max:.0} K for a run at {:.0} K): energy is not conserved; reduce the time step",
                self.t_ref
            )));
        }
        if md.ev_valid && !md.last.energy.is_finite() {
            return Err(at("the potential energy is not finite; likely two atoms overlap".into()));
        }
        for d in 0..3 {
            let r = sys.bx.len[d] / self.box0[d];
            if !(r > 1.0 / 1.5 && r < 1.5) {
                return Err(at(format!(
                    "the box edge {} went from {:.4} to {:.4e} Å within one stage (NPT blow-up): increase pdamp_ps or reduce the time step, or start nearer the equilibrium lattice constant",
                    ["x", "y", "z"][d],
                    self.box0[d],
                    sys.bx.len[d]
                )));
            }
        }
        Ok(())
    }
}

impl Md {
    /// A new engine; `skin` in Å. Builds the neighbour list and evaluates the forces.
    pub fn new(sys: System, eam: std::sync::Arc<Eam>, skin: f64) -> Result<Md, MdError> {
        if sys.ntypes() != eam.type_elem().len() {
            return Err(MdError::Invalid(format!(
                "the system has {} atom types but the potential is bound to {}",
                sys.ntypes(),
                eam.type_elem().len()
            )));
        }
        let nl = NeighborList::new(eam.cutoff(), skin);
        let mut md = Md {
            sys,
            eam,
            nl,
            ws: Workspace::default(),
            step: 0,
            time_ps: 0.0,
            last: ForceOutput::default(),
            ev_valid: false,
            nh: NhState::default(),
        };
        md.nl.build(&mut md.sys)?;
        md.compute_forces(true)?;
        Ok(md)
    }

    /// Rebuilds the neighbour list if needed, then evaluates forces (and energy/virial if `ev`).
    pub fn compute_forces(&mut self, ev: bool) -> Result<(), MdError> {
        if self.nl.needs_rebuild(&self.sys) {
            self.nl.build(&mut self.sys)?;
        }
        self.last = self.eam.compute(&mut self.sys, &mut self.nl, &mut self.ws, ev);
        self.ev_valid = ev;
        Ok(())
    }

    /// Forces with energy and virial, rebuilding the list unconditionally (after the caller
    /// moved atoms or changed the box arbitrarily).
    pub fn refresh(&mut self) -> Result<(), MdError> {
        self.nl.build(&mut self.sys)?;
        self.last = self.eam.compute(&mut self.sys, &mut self.nl, &mut self.ws, true);
        self.ev_valid = true;
        Ok(())
    }

    pub fn potential_energy(&self) -> f64 {
        debug_assert!(self.ev_valid);
        self.last.energy
    }

    /// Pressure tensor (bar): xx, yy, zz, xy, xz, yz.
    pub fn pressure_tensor(&self) -> [f64; 6] {
        let kt = self.sys.kinetic_tensor();
        let v = self.sys.bx.volume();
        std::array::from_fn(|a| (kt[a] + self.last.virial[a]) / v * NKTV2P)
    }

    pub fn thermo(&self, ens: &Ensemble) -> Thermo {
        let p = self.pressure_tensor();
        let ke = self.sys.kinetic_energy();
        let pe = self.last.energy;
        let l = self.sys.bx.len;
        Thermo {
            step: self.step,
            time_ps: self.time_ps,
            temp_k: self.sys.temperature(),
            pe_ev: pe,
            ke_ev: ke,
            etotal_ev: pe + ke,
            press_bar: (p[0] + p[1] + p[2]) / 3.0,
            pxx_bar: p[0],
            pyy_bar: p[1],
            pzz_bar: p[2],
            lx: l[0],
            ly: l[1],
            lz: l[2],
            vol_a3: self.sys.bx.volume(),
            econserve_ev: pe + ke + self.extended_energy(ens),
        }
    }

    /// Energy of the thermostat and barostat variables (eV), for the conserved quantity.
    pub fn extended_energy(&self, ens: &Ensemble) -> f64 {
        let (t, tdamp, baro) = match *ens {
            Ensemble::Nvt { t_k, tdamp_ps } => (t_k, tdamp_ps, None),
            Ensemble::Npt { t_k, tdamp_ps, p_bar, pdamp_ps, coupling } => (t_k, tdamp_ps, Some((p_bar, pdamp_ps, coupling))),
            _ => return 0.0,
        };
        let kt = BOLTZ * t;
        let tdof = self.sys.dof();
        let tf = 1.0 / tdamp;
        let s = &self.nh;
        let mut e = 0.0;
        let q0 = tdof * kt / (tf * tf);
        let q1 = kt / (tf * tf);
        e += tdof * kt * s.eta[0] + 0.5 * q0 * s.eta_dot[0] * s.eta_dot[0];
        for k in 1..CHAIN {
            e += kt * s.eta[k] + 0.5 * q1 * s.eta_dot[k] * s.eta_dot[k];
        }
        if let Some((_p, pdamp, coupling)) = baro {
            let pf = 1.0 / pdamp;
            let w = (self.sys.len() as f64 + 1.0) * kt / (pf * pf);
            let pdim = 3.0;
            for a in 0..3 {
                e += 0.5 * w * s.omega_dot[a] * s.omega_dot[a];
            }
            let qp = kt / (pf * pf);
            let lkt = if coupling == Coupling::Iso { kt } else { pdim * kt };
            e += lkt * s.etap[0] + 0.5 * qp * s.etap_dot[0] * s.etap_dot[0];
            for k in 1..CHAIN {
                e += kt * s.etap[k] + 0.5 * qp * s.etap_dot[k] * s.etap_dot[k];
            }
            // P_target · V: with ∫P dV tracked as pv_work it equals p·V for constant p.
            e += s.pv_work;
        }
        e
    }

    /// Advances `nsteps` steps of `dt_ps` in ensemble `ens`, calling `observe` after every step
    /// (with whether energy/virial are current). `ev_every` asks for energies every so many steps
    /// (0: only when the ensemble needs them).
    pub fn run(
        &mut self,
        ens: &Ensemble,
        dt: f64,
        nsteps: u64,
        ev_every: u64,
        mut observe: impl FnMut(&Md) -> Result<(), MdError>,
    ) -> Result<(), MdError> {
        if !self.ev_valid {
            self.compute_forces(true)?;
        }
        let watch = Watch::new(self, ens, dt)?;
        for _ in 0..nsteps {
            let next = self.step + 1;
            let ev = matches!(ens, Ensemble::Npt { .. }) || (ev_every > 0 && next.is_multiple_of(ev_every));
            match *ens {
                Ensemble::Nve => self.step_verlet(dt, ev, None)?,
                Ensemble::Langevin { t_k, damp_ps, seed } => self.step_verlet(dt, ev, Some((t_k, damp_ps, seed)))?,
                Ensemble::Nvt { t_k, tdamp_ps } => self.step_nh(dt, ev, t_k, tdamp_ps, None)?,
                Ensemble::Npt { t_k, tdamp_ps, p_bar, pdamp_ps, coupling } => {
                    self.step_nh(dt, ev, t_k, tdamp_ps, Some((p_bar, pdamp_ps, coupling)))?
                }
            }
            self.step = next;
            self.time_ps += dt;
            if next.is_multiple_of(Watch::EVERY) {
                watch.check(self)?;
            }
            observe(self)?;
        }
        watch.check(self)
    }

    // Kick and drift are per atom (the same numbers in any split): in parallel, since serial they
    // left one of two threads idle for ~2 % of a step.
    fn kick(&mut self, dt: f64) {
        let dtf = 0.5 * dt * FTM2V;
        let sys = &mut self.sys;
        let (mass, typ, f) = (&sys.type_mass, &sys.typ, &sys.f);
        sys.v.par_iter_mut().with_min_len(PER_ATOM_MIN).enumerate().for_each(|(i, v)| {
            let c = dtf / mass[typ[i] as usize];
            let f = f[i];
            v[0] += c * f[0];
            v[1] += c * f[1];
            v[2] += c * f[2];
        });
    }

    fn drift(&mut self, dt: f64) {
        self.sys.x.par_iter_mut().with_min_len(PER_ATOM_MIN).zip(self.sys.v.par_iter()).for_each(|(x, v)| {
            x[0] += dt * v[0];
            x[1] += dt * v[1];
            x[2] += dt * v[2];
        });
    }

    /// Adds Langevin friction and noise to the forces (LAMMPS `fix langevin`, Gaussian).
    fn langevin_forces(&mut self, dt: f64, t: f64, damp: f64, seed: u64) {
        let step = self.step + 1;
        let sys = &mut self.sys;
        for i in 0..sys.len() {
            let m = sys.type_mass[sys.typ[i] as usize];
            let g1 = -m / damp / FTM2V;
            let g2 = (2.0 * m * BOLTZ * t / (damp * dt * MVV2E)).sqrt() / FTM2V;
            for d in 0..3 {
                sys.f[i][d] += g1 * sys.v[i][d] + g2 * hashed_normal(seed, step, sys.id[i], d as u64);
            }
        }
    }

    fn step_verlet(&mut self, dt: f64, ev: bool, langevin: Option<(f64, f64, u64)>) -> Result<(), MdError> {
        self.kick(dt);
        self.drift(dt);
        self.compute_forces(ev)?;
        if let Some((t, damp, seed)) = langevin {
            self.langevin_forces(dt, t, damp, seed);
        }
        self.kick(dt);
        Ok(())
    }

    /// LAMMPS `FixNH::nhc_temp_integrate`.
    fn nhc_temp(&mut self, dt: f64, t_target: f64, tdamp: f64) {
        let tdof = self.sys.dof();
        let kt = BOLTZ * t_target;
        let tf = 1.0 / tdamp;
        let mut mass = [kt / (tf * tf); CHAIN];
        mass[0] = tdof * kt / (tf * tf);
        let ke_target = tdof * kt;
        let (dt4, dt8, dthalf) = (0.25 * dt, 0.125 * dt, 0.5 * dt);
        let mut t_current = self.sys.temperature();
        let s = &mut self.nh;
        let mut kecurrent = tdof * BOLTZ * t_current;
        s.eta_dotdot[0] = if mass[0] > 0.0 { (kecurrent - ke_target) / mass[0] } else { 0.0 };
        for ich in (1..CHAIN).rev() {
            let expfac = (-dt8 * s.eta_dot[ich + 1]).exp();
            s.eta_dot[ich] *= expfac;
            s.eta_dot[ich] += s.eta_dotdot[ich] * dt4;
            s.eta_dot[ich] *= expfac;
        }
        let expfac = (-dt8 * s.eta_dot[1]).exp();
        s.eta_dot[0] *= expfac;
        s.eta_dot[0] += s.eta_dotdot[0] * dt4;
        s.eta_dot[0] *= expfac;
        let factor = (-dthalf * s.eta_dot[0]).exp();
        for v in self.sys.v.iter_mut() {
            v[0] *= factor;
            v[1] *= factor;
            v[2] *= factor;
        }
        t_current *= factor * factor;
        kecurrent = tdof * BOLTZ * t_current;
        s.eta_dotdot[0] = if mass[0] > 0.0 { (kecurrent - ke_target) / mass[0] } else { 0.0 };
        for ich in 0..CHAIN {
            s.eta[ich] += dthalf * s.eta_dot[ich];
        }
        s.eta_dot[0] *= expfac;
        s.eta_dot[0] += s.eta_dotdot[0] * dt4;
        s.eta_dot[0] *= expfac;
        for ich in 1..CHAIN {
            let expfac = (-dt8 * s.eta_dot[ich + 1]).exp();
            s.eta_dot[ich] *= expfac;
            s.eta_dotdot[ich] = (mass[ich - 1] * s.eta_dot[ich - 1] * s.eta_dot[ich - 1] - kt) / mass[ich];
            s.eta_dot[ich] += s.eta_dotdot[ich] * dt4;
            s.eta_dot[ich] *= expfac;
        }
    }

    fn omega_mass(&self, t_target: f64, pdamp: f64) -> f64 {
        let pf = 1.0 / pdamp;
        (self.sys.len() as f64 + 1.0) * BOLTZ * t_target / (pf * pf)
    }

    /// LAMMPS `FixNH::nhc_press_integrate` (the barostat's own chain).
    fn nhc_press(&mut self, dt: f64, t_target: f64, pdamp: f64, coupling: Coupling) {
        let kt = BOLTZ * t_target;
        let pf = 1.0 / pdamp;
        let w = self.omega_mass(t_target, pdamp);
        let mass = [kt / (pf * pf); CHAIN];
        let (dt4, dt8, dthalf) = (0.25 * dt, 0.125 * dt, 0.5 * dt);
        let s = &mut self.nh;
        for ich in 1..CHAIN {
            s.etap_dotdot[ich] = (mass[ich - 1] * s.etap_dot[ich - 1] * s.etap_dot[ich - 1] - kt) / mass[ich];
        }
        let lkt = if coupling == Coupling::Iso { kt } else { 3.0 * kt };
        // Isotropic coupling has one barostat degree of freedom (three equal rates, effective
        // mass 3W): its kinetic energy is still the sum over the three, its target k_B T.
        let ke: f64 = s.omega_dot.iter().map(|o| w * o * o).sum();
        s.etap_dotdot[0] = (ke - lkt) / mass[0];
        for ich in (1..CHAIN).rev() {
            let expfac = (-dt8 * s.etap_dot[ich + 1]).exp();
            s.etap_dot[ich] *= expfac;
            s.etap_dot[ich] += s.etap_dotdot[ich] * dt4;
            s.etap_dot[ich] *= expfac;
        }
        let expfac = (-dt8 * s.etap_dot[1]).exp();
        s.etap_dot[0] *= expfac;
        s.etap_dot[0] += s.etap_dotdot[0] * dt4;
        s.etap_dot[0] *= expfac;
        for ich in 0..CHAIN {
            s.etap[ich] += dthalf * s.etap_dot[ich];
        }
        let factor = (-dthalf * s.etap_dot[0]).exp();
        for o in s.omega_dot.iter_mut() {
            *o *= factor;
        }
        let ke: f64 = s.omega_dot.iter().map(|o| w * o * o).sum();
        s.etap_dotdot[0] = (ke - lkt) / mass[0];
        s.etap_dot[0] *= expfac;
        s.etap_dot[0] += s.etap_dotdot[0] * dt4;
        s.etap_dot[0] *= expfac;
        for ich in 1..CHAIN {
            let expfac = (-dt8 * s.etap_dot[ich + 1]).exp();
            s.etap_dot[ich] *= expfac;
            s.etap_dotdot[ich] = (mass[ich - 1] * s.etap_dot[ich - 1] * s.etap_dot[ich - 1] - kt) / mass[ich];
            s.etap_dot[ich] += s.etap_dotdot[ich] * dt4;
            s.etap_dot[ich] *= expfac;
        }
    }

    /// Current pressure (bar) as the barostat sees it: the tensor diagonal, or its mean for
    /// isotropic coupling.
    fn coupled_pressure(&self, coupling: Coupling) -> [f64; 3] {
        let p = self.pressure_tensor();
        match coupling {
            Coupling::Iso => [(p[0] + p[1] + p[2]) / 3.0; 3],
            Coupling::Aniso => [p[0], p[1], p[2]],
        }
    }

    /// LAMMPS `FixNH::nh_omega_dot` (MTK terms included); returns mtk_term2.
    fn omega_dot_update(&mut self, dt: f64, t_target: f64, p_target: f64, pdamp: f64, coupling: Coupling) -> f64 {
        let n = self.sys.len() as f64;
        let w = self.omega_mass(t_target, pdamp);
        let vol = self.sys.bx.volume();
        let pc = self.coupled_pressure(coupling);
        let mtk1 = match coupling {
            Coupling::Iso => self.sys.dof() * BOLTZ * self.sys.temperature() / (3.0 * n),
            Coupling::Aniso => {
                let kt = self.sys.kinetic_tensor();
                (kt[0] + kt[1] + kt[2]) / (3.0 * n)
            }
        };
        for a in 0..3 {
            let f = (pc[a] - p_target) * vol / (w * NKTV2P) + mtk1 / w;
            self.nh.omega_dot[a] += f * 0.5 * dt;
        }
        self.nh.omega_dot.iter().sum::<f64>() / (3.0 * n)
    }

    fn v_press(&mut self, dt: f64, mtk2: f64) {
        let f: [f64; 3] = std::array::from_fn(|a| (-0.25 * dt * (self.nh.omega_dot[a] + mtk2)).exp());
        for v in self.sys.v.iter_mut() {
            for a in 0..3 {
                v[a] *= f[a];
                v[a] *= f[a];
            }
        }
    }

    /// Half-step affine dilation of box and positions about the box centre.
    fn remap(&mut self, dt: f64, p_target: f64) {
        let v0 = self.sys.bx.volume();
        let bx = self.sys.bx;
        let mut nb = bx;
        let mut e = [1.0; 3];
        for a in 0..3 {
            e[a] = (0.5 * dt * self.nh.omega_dot[a]).exp();
            let c = bx.lo[a] + 0.5 * bx.len[a];
            nb.len[a] = bx.len[a] * e[a];
            nb.lo[a] = c - 0.5 * nb.len[a];
        }
        for x in self.sys.x.iter_mut() {
            let s = bx.to_frac(*x);
            *x = nb.from_frac(s);
        }
        self.sys.bx = nb;
        self.nh.pv_work += p_target / NKTV2P * (nb.volume() - v0);
    }

    fn step_nh(&mut self, dt: f64, ev: bool, t: f64, tdamp: f64, baro: Option<(f64, f64, Coupling)>) -> Result<(), MdError> {
        let mut mtk2 = 0.0;
        if let Some((_, pdamp, c)) = baro {
            self.nhc_press(dt, t, pdamp, c);
        }
        self.nhc_temp(dt, t, tdamp);
        if let Some((p, pdamp, c)) = baro {
            mtk2 = self.omega_dot_update(dt, t, p, pdamp, c);
            self.v_press(dt, mtk2);
        }
        self.kick(dt);
        if let Some((p, _, _)) = baro {
            self.remap(dt, p);
        }
        self.drift(dt);
        if let Some((p, _, _)) = baro {
            self.remap(dt, p);
        }
        self.compute_forces(ev || baro.is_some())?;
        self.kick(dt);
        if let Some((p, pdamp, c)) = baro {
            self.v_press(dt, mtk2);
            let _ = self.omega_dot_update(dt, t, p, pdamp, c);
        }
        self.nhc_temp(dt, t, tdamp);
        if let Some((_, pdamp, c)) = baro {
            self.nhc_press(dt, t, pdamp, c);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashed_normal_has_unit_variance() {
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for k in 0..n {
            let g = hashed_normal(3, k, 17, 1);
            s += g;
            s2 += g * g;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // standard errors: 1/sqrt(n) = 0.0022 for the mean, sqrt(2/n) = 0.0032 for the variance
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.015, "{mean} {var}");
    }
}
