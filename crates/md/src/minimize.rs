//! Energy minimisation: FIRE (Bitzek et al., PRL 97, 170201, 2006) on the atoms, and optional
//! relaxation of the box to a target stress by secant iterations on the pressure tensor, each
//! with the atoms relaxed at fixed box.

use crate::dynamics::Md;
use crate::MdError;
use serde::{Deserialize, Serialize};
use sinterscale_core::constants::lammps_metal::NKTV2P;

/// Settings of a minimisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MinSettings {
    /// Converged when the largest force component is below this (eV/Å).
    #[serde(default = "d_ftol")]
    pub ftol: f64,
    /// Maximum number of force evaluations per atom relaxation.
    #[serde(default = "d_max_iter")]
    pub max_iter: usize,
    /// FIRE's initial and maximum time steps (ps).
    #[serde(default = "d_dt")]
    pub dt_ps: f64,
    #[serde(default = "d_dtmax")]
    pub dtmax_ps: f64,
    /// Relax the box: none, iso or aniso.
    #[serde(default)]
    pub box_relax: BoxRelax,
    /// Target pressure for the box relaxation (bar).
    #[serde(default)]
    pub p_bar: f64,
    /// Converged when every coupled pressure component is within this of the target (bar).
    #[serde(default = "d_ptol")]
    pub ptol_bar: f64,
    /// Largest box iterations.
    #[serde(default = "d_box_iter")]
    pub max_box_iter: usize,
}

fn d_ftol() -> f64 {
    1e-8
}
fn d_max_iter() -> usize {
    20_000
}
fn d_dt() -> f64 {
    0.002
}
fn d_dtmax() -> f64 {
    0.01
}
fn d_ptol() -> f64 {
    1e-4
}
fn d_box_iter() -> usize {
    60
}

impl Default for MinSettings {
    fn default() -> Self {
        MinSettings {
            ftol: d_ftol(),
            max_iter: d_max_iter(),
            dt_ps: d_dt(),
            dtmax_ps: d_dtmax(),
            box_relax: BoxRelax::None,
            p_bar: 0.0,
            ptol_bar: d_ptol(),
            max_box_iter: d_box_iter(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoxRelax {
    #[default]
    None,
    Iso,
    Aniso,
    /// Only the z length (slabs and bicrystals with the boundary normal to z).
    Z,
}

/// What a minimisation did.
#[derive(Debug, Clone, Serialize)]
pub struct MinResult {
    pub energy_ev: f64,
    pub max_force: f64,
    pub force_evals: usize,
    pub box_iterations: usize,
    pub converged: bool,
    pub pressure_bar: [f64; 3],
    pub box_len: [f64; 3],
    /// Why it stopped.
    pub reason: String,
}

fn max_force(md: &Md) -> f64 {
    md.sys.f.iter().flat_map(|f| f.iter()).fold(0.0f64, |m, c| m.max(c.abs()))
}

/// FIRE on the atom positions at fixed box. Velocities are used as FIRE's and zeroed at the end.
pub fn fire(md: &mut Md, s: &MinSettings) -> Result<MinResult, MdError> {
    let (n_min, f_inc, f_dec, a0, f_a) = (5usize, 1.1, 0.5, 0.1, 0.99);
    md.refresh()?;
    for v in md.sys.v.iter_mut() {
        *v = [0.0; 3];
    }
    let mut dt = s.dt_ps;
    let mut alpha = a0;
    let mut since_neg = 0usize;
    let mut evals = 1;
    let mut reason = String::from("max_iter reached");
    let mut converged = false;
    // Unit masses: FIRE's path does not need the physical ones. x in Å, F in eV/Å, dt in "ps"
    // of a unit-mass system (a = F).
    while evals < s.max_iter {
        let fmax = max_force(md);
        if fmax < s.ftol {
            converged = true;
            reason = format!("max force {fmax:.3e} < ftol {:e}", s.ftol);
            break;
        }
        // P = F·v
        let mut p = 0.0;
        let (mut vv, mut ff) = (0.0, 0.0);
        for (v, f) in md.sys.v.iter().zip(md.sys.f.iter()) {
            for d in 0..3 {
                p += f[d] * v[d];
                vv += v[d] * v[d];
                ff += f[d] * f[d];
            }
        }
        if p > 0.0 {
            let scale = if ff > 0.0 { alpha * (vv / ff).sqrt() } else { 0.0 };
            for (v, f) in md.sys.v.iter_mut().zip(md.sys.f.iter()) {
                for d in 0..3 {
                    v[d] = (1.0 - alpha) * v[d] + scale * f[d];
                }
            }
            since_neg += 1;
            if since_neg > n_min {
                dt = (dt * f_inc).min(s.dtmax_ps);
                alpha *= f_a;
            }
        } else {
            since_neg = 0;
            dt *= f_dec;
            alpha = a0;
            // Step back half a step and stop.
            for (x, v) in md.sys.x.iter_mut().zip(md.sys.v.iter_mut()) {
                for d in 0..3 {
                    x[d] -= 0.5 * dt * v[d];
                }
                *v = [0.0; 3];
            }
        }
        // Semi-implicit Euler: v += F dt; x += v dt (with a cap on the displacement).
        let mut vmax = 0.0f64;
        for (v, f) in md.sys.v.iter_mut().zip(md.sys.f.iter()) {
            for d in 0..3 {
                v[d] += dt * f[d];
                vmax = vmax.max(v[d].abs());
            }
        }
        let cap = 0.1; // Å per step
        let h = if vmax * dt > cap { cap / vmax } else { dt };
        for (x, v) in md.sys.x.iter_mut().zip(md.sys.v.iter()) {
            for d in 0..3 {
                x[d] += h * v[d];
            }
        }
        md.compute_forces(true)?;
        evals += 1;
    }
    for v in md.sys.v.iter_mut() {
        *v = [0.0; 3];
    }
    md.compute_forces(true)?;
    let p = md.pressure_tensor();
    Ok(MinResult {
        energy_ev: md.last.energy,
        max_force: max_force(md),
        force_evals: evals,
        box_iterations: 0,
        converged,
        pressure_bar: [p[0], p[1], p[2]],
        box_len: md.sys.bx.len,
        reason,
    })
}

/// Scales box and positions affinely by factors per axis.
fn scale_box(md: &mut Md, f: [f64; 3]) -> Result<(), MdError> {
    let old = md.sys.bx;
    let mut nb = old;
    for a in 0..3 {
        nb.len[a] *= f[a];
        nb.lo[a] *= f[a];
    }
    for x in md.sys.x.iter_mut() {
        *x = nb.from_frac(old.to_frac(*x));
    }
    md.sys.bx = nb;
    md.refresh()
}

/// Minimises: FIRE on the atoms; with box relaxation, secant iterations on the box lengths
/// until the (coupled) pressure equals the target.
pub fn minimize(md: &mut Md, s: &MinSettings) -> Result<MinResult, MdError> {
    let mut r = fire(md, s)?;
    if s.box_relax == BoxRelax::None {
        return Ok(r);
    }
    let iso = s.box_relax == BoxRelax::Iso;
    let z_only = s.box_relax == BoxRelax::Z;
    let coupled = |md: &Md| -> [f64; 3] {
        let p = md.pressure_tensor();
        if iso {
            [(p[0] + p[1] + p[2]) / 3.0; 3]
        } else {
            [p[0], p[1], p[2]]
        }
    };
    // Initial stiffness guess: 100 GPa bulk modulus, dP/d(ln L) = -3B.
    let mut slope = [-3.0 * 1e6; 3];
    let mut prev: Option<([f64; 3], [f64; 3])> = None; // (ln L, P)
    let mut evals = r.force_evals;
    for it in 0..s.max_box_iter {
        let p = coupled(md);
        let l = md.sys.bx.len;
        if p.iter().enumerate().all(|(a, &pa)| (z_only && a != 2) || (pa - s.p_bar).abs() < s.ptol_bar) && r.converged {
            r.box_iterations = it;
            r.reason = format!("max force {:.3e} eV/Å and |P - P_target| < {} bar", r.max_force, s.ptol_bar);
            r.pressure_bar = p;
            r.box_len = l;
            r.force_evals = evals;
            return Ok(r);
        }
        let lnl = l.map(f64::ln);
        if let Some((pl, pp)) = prev {
            for a in 0..3 {
                let dl = lnl[a] - pl[a];
                if dl.abs() > 1e-15 && (p[a] - pp[a]).abs() > 0.0 {
                    let sl = (p[a] - pp[a]) / dl;
                    if sl < 0.0 {
                        slope[a] = sl;
                    }
                }
            }
        }
        prev = Some((lnl, p));
        let mut f = [1.0; 3];
        for a in 0..3 {
            let step = ((s.p_bar - p[a]) / slope[a]).clamp(-0.02, 0.02);
            f[a] = step.exp();
        }
        if iso {
            f = [f[0]; 3];
        }
        if z_only {
            f[0] = 1.0;
            f[1] = 1.0;
        }
        scale_box(md, f)?;
        r = fire(md, s)?;
        evals += r.force_evals;
    }
    r.box_iterations = s.max_box_iter;
    r.converged = false;
    r.reason = format!("box relaxation did not converge in {} iterations", s.max_box_iter);
    r.pressure_bar = coupled(md);
    r.force_evals = evals;
    Ok(r)
}

/// Converts a pressure in bar to eV/Å³.
pub fn bar_to_ev_a3(p: f64) -> f64 {
    p / NKTV2P
}
