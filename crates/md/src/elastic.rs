//! Static properties of B2 from the potential (docs/model.md §1.6): cubic elastic constants by finite
//! strains, isotropic E and ν (Voigt–Reuss–Hill), and the energies of low-index surfaces.
//!
//! The box is orthogonal, so C44 comes from a crystal rotated by 45° about z (x ∥ [110],
//! y ∥ [-110]): a uniaxial strain along x there gives σ_xx = C'11 ε with
//! C'11 = (C11 + C12)/2 + C44. Every atom of B2 sits on an inversion centre, so a homogeneous
//! strain needs no internal relaxation; the stresses come from ±ε central differences at 0 K.
//! Surfaces: a slab of whole periods along z with a vacuum gap, relaxed by FIRE at fixed box,
//! γ_s = (E_slab − N E_coh)/(2A); a (100) slab of whole cells has one Ni and one Al face (γ_s
//! is their mean), a (110) slab has two mixed, stoichiometric faces.

use crate::dynamics::Md;
use crate::force::Eam;
use crate::gb::B2_SPECIES;
use crate::minimize::{fire, MinSettings};
use crate::properties::{vrh_cubic, IsotropicModuli};
use crate::system::{SimBox, System};
use crate::MdError;
use serde::{Deserialize, Serialize};
use sinterscale_core::units::ev_a2_to_j_m2;
use std::sync::Arc;

/// B2 in the box x ∥ axes[0], y ∥ axes[1], z ∥ axes[2] (given as orthonormal combinations of the
/// cube axes), built from an explicit orthogonal cell with its 4-atom basis in fractional
/// coordinates, repeated `n` times.
fn oriented(eam: &Eam, cell: [f64; 3], basis: &[([f64; 3], u32)], n: [usize; 3], vacuum_z: f64) -> System {
    let names: Vec<String> = B2_SPECIES.iter().map(|s| s.to_string()).collect();
    let masses: Vec<f64> = eam.type_elem().iter().map(|&e| eam.tables.elements[e].mass).collect();
    let len = [cell[0] * n[0] as f64, cell[1] * n[1] as f64, cell[2] * n[2] as f64 + vacuum_z];
    let mut sys = System::new(SimBox::orthogonal([0.0; 3], len), names, masses);
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                for (f, t) in basis {
                    let x = [(i as f64 + f[0]) * cell[0], (j as f64 + f[1]) * cell[1], (k as f64 + f[2]) * cell[2]];
                    sys.push(*t, x);
                }
            }
        }
    }
    sys
}

/// Cube cell: Ni at the corner, Al at the centre.
fn cube(a: f64) -> ([f64; 3], Vec<([f64; 3], u32)>) {
    ([a; 3], vec![([0.0; 3], 0), ([0.5; 3], 1)])
}

/// x ∥ [110], y ∥ [-110], z ∥ [001]: cell √2a × √2a × a, 4 atoms.
fn rotated_z(a: f64) -> ([f64; 3], Vec<([f64; 3], u32)>) {
    let s = a * std::f64::consts::SQRT_2;
    ([s, s, a], vec![([0.0, 0.0, 0.0], 0), ([0.5, 0.5, 0.0], 0), ([0.5, 0.0, 0.5], 1), ([0.0, 0.5, 0.5], 1)])
}

/// x ∥ [001], y ∥ [-110], z ∥ [110]: cell a × √2a × √2a, 4 atoms (two mixed (110) planes).
fn normal_110(a: f64) -> ([f64; 3], Vec<([f64; 3], u32)>) {
    let s = a * std::f64::consts::SQRT_2;
    ([a, s, s], vec![([0.0, 0.0, 0.0], 0), ([0.5, 0.5, 0.0], 1), ([0.0, 0.5, 0.5], 0), ([0.5, 0.0, 0.5], 1)])
}

/// σ_xx and σ_yy (GPa, tension positive) of a system under uniaxial strain ε along x.
fn stress_xx_yy(sys: &System, eam: &Arc<Eam>, eps: f64) -> Result<[f64; 2], MdError> {
    let mut s = sys.clone();
    s.bx.len[0] *= 1.0 + eps;
    for x in s.x.iter_mut() {
        x[0] *= 1.0 + eps;
    }
    let md = Md::new(s, eam.clone(), 1.0)?;
    let p = md.pressure_tensor();
    Ok([-p[0] * 1e-4, -p[1] * 1e-4])
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Elastic {
    pub c11_gpa: f64,
    pub c12_gpa: f64,
    pub c44_gpa: f64,
    pub youngs_gpa: f64,
    pub poisson: f64,
    pub bulk_gpa: f64,
    pub shear_gpa: f64,
    pub strain: f64,
}

/// C11, C12, C44 at lattice constant `a` by ±`eps` uniaxial strains; E, ν by Voigt–Reuss–Hill.
pub fn elastic_constants(eam: &Arc<Eam>, a: f64, eps: f64) -> Result<Elastic, MdError> {
    let (c, b) = cube(a);
    let s = oriented(eam, c, &b, [4; 3], 0.0);
    let (p, m) = (stress_xx_yy(&s, eam, eps)?, stress_xx_yy(&s, eam, -eps)?);
    let c11 = (p[0] - m[0]) / (2.0 * eps);
    let c12 = (p[1] - m[1]) / (2.0 * eps);
    let (c, b) = rotated_z(a);
    let s = oriented(eam, c, &b, [3, 3, 4], 0.0);
    let (p, m) = (stress_xx_yy(&s, eam, eps)?, stress_xx_yy(&s, eam, -eps)?);
    let c11r = (p[0] - m[0]) / (2.0 * eps);
    let c44 = c11r - 0.5 * (c11 + c12);
    let IsotropicModuli { youngs, poisson, bulk, shear, .. } = vrh_cubic(c11, c12, c44);
    Ok(Elastic { c11_gpa: c11, c12_gpa: c12, c44_gpa: c44, youngs_gpa: youngs, poisson, bulk_gpa: bulk, shear_gpa: shear, strain: eps })
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Surface {
    pub plane: String,
    pub gamma_j_m2: f64,
    pub atoms: usize,
    pub faces: String,
}

/// γ_s of the (100) and (110) surfaces at lattice constant `a` (E_coh per atom of bulk B2).
pub fn surface_energies(eam: &Arc<Eam>, a: f64, e_coh: f64) -> Result<Vec<Surface>, MdError> {
    let mut out = Vec::new();
    for (plane, (c, b), n, faces) in
        [("(100)", cube(a), [4, 4, 10], "one Ni and one Al face (mean)"), ("(110)", normal_110(a), [4, 3, 7], "two mixed faces")]
    {
        let s = oriented(eam, c, &b, n, 15.0);
        let area = s.bx.len[0] * s.bx.len[1];
        let natoms = s.len();
        let mut md = Md::new(s, eam.clone(), 1.0)?;
        let r = fire(&mut md, &MinSettings { ftol: 1e-4, max_iter: 5000, ..Default::default() })?;
        let g = ev_a2_to_j_m2((r.energy_ev - natoms as f64 * e_coh) / (2.0 * area));
        out.push(Surface { plane: plane.into(), gamma_j_m2: g, atoms: natoms, faces: faces.into() });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eam::EamTables;

    fn potential() -> Option<Arc<Eam>> {
        let p = sinterscale_core::test_support::shared_file(sinterscale_core::test_support::NIAL_POTENTIAL)?;
        Some(crate::gb::b2_potential(EamTables::read(&p).unwrap()).unwrap())
    }

    /// The rotated cells are B2 at the same density and energy as the cube cell, and the
    /// elastic constants match LAMMPS's reference (C11, C12, C44 = 190.87, 142.91, 121.49 GPa)
    /// to the finite-difference error of ε = 1e-4 (well below 0.5 GPa).
    #[test]
    fn elastic_constants_match_lammps() {
        let Some(eam) = potential() else { return };
        let a = 2.8319899;
        let e = |c: ([f64; 3], Vec<([f64; 3], u32)>), n| {
            let s = oriented(&eam, c.0, &c.1, n, 0.0);
            let k = s.len() as f64;
            Md::new(s, eam.clone(), 1.0).unwrap().potential_energy() / k
        };
        let e0 = e(cube(a), [4; 3]);
        assert!((e(rotated_z(a), [3, 3, 4]) - e0).abs() < 1e-10);
        assert!((e(normal_110(a), [4, 3, 3]) - e0).abs() < 1e-10);
        let c = elastic_constants(&eam, a, 1e-4).unwrap();
        for (v, r) in [(c.c11_gpa, 190.87), (c.c12_gpa, 142.91), (c.c44_gpa, 121.49)] {
            assert!((v - r).abs() < 0.5, "{c:?}");
        }
    }
}
