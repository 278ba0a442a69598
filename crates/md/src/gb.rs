//! Grain boundaries from the [`crate::bicrystal`] builder: conversion to an MD [`System`], the B2
//! reference energy, the rigid-translation scan of grain B and the boundary energy γ_gb.
//!
//! γ_gb = (E − N·E_coh)/(2A) for the periodic bicrystal with two boundaries of area A each, with
//! E_coh the relaxed per-atom energy of perfect B2 at the same lattice constant. Removing atoms
//! across the plane can break the stoichiometry (more Ni than Al or the reverse); the reference is
//! then still N·E_coh, i.e. the missing atoms are counted at the B2 per-atom energy, not at their
//! elemental chemical potentials (the difference is an energy of order of the antisite/vacancy
//! formation energies per removed atom, spread over 2A). The residual in-plane strain of the common
//! cell (≤ the builder's tolerance) stays in E, so γ_gb includes its elastic energy.

use crate::bicrystal::{build, Bicrystal, BicrystalSpec, CellChoice};
use crate::dynamics::Md;
use crate::force::Eam;
use crate::lattice::{Lattice, LatticeKind};
use crate::minimize::{fire, minimize, BoxRelax, MinSettings};
use crate::system::{SimBox, System};
use crate::MdError;
use serde::Serialize;
use sinterscale_core::units::ev_a2_to_j_m2;
use std::sync::Arc;

/// Atom type names of the two B2 sublattices: species 0 (cube corner) and 1 (cube centre).
pub const B2_SPECIES: [&str; 2] = ["Ni", "Al"];

/// Converts a bicrystal into a [`System`] with types Ni (0) and Al (1), masses from the
/// potential, ids 1..N in the builder's atom order (so `grain[id − 1]` is the grain of atom `id`).
pub fn to_system(b: &Bicrystal, eam: &Eam) -> System {
    let names: Vec<String> = B2_SPECIES.iter().map(|s| s.to_string()).collect();
    let masses: Vec<f64> = eam.type_elem().iter().map(|&e| eam.tables.elements[e].mass).collect();
    let mut sys = System::new(SimBox::orthogonal([0.0; 3], b.box_lengths), names, masses);
    for (k, (p, s)) in b.positions.iter().zip(&b.species).enumerate() {
        sys.push_with_id(k as u64 + 1, *s as u32, *p);
    }
    sys.wrap_all();
    sys
}

/// Binds the potential to the B2 species (Ni, Al).
pub fn b2_potential(tables: crate::eam::EamTables) -> Result<Arc<Eam>, MdError> {
    let names: Vec<String> = B2_SPECIES.iter().map(|s| s.to_string()).collect();
    Ok(Arc::new(Eam::for_species(tables, &names)?))
}

/// Perfect B2 relaxed to zero pressure: (lattice constant Å, per-atom energy eV).
pub fn b2_reference(eam: &Arc<Eam>, a_guess: f64) -> Result<(f64, f64), MdError> {
    let names: Vec<String> = B2_SPECIES.iter().map(|s| s.to_string()).collect();
    let masses: Vec<f64> = eam.type_elem().iter().map(|&e| eam.tables.elements[e].mass).collect();
    let cells = 5;
    let sys = Lattice::new(LatticeKind::B2, a_guess).build([cells; 3], &names, &masses);
    let mut md = Md::new(sys, eam.clone(), 1.0)?;
    let r = minimize(&mut md, &MinSettings { box_relax: BoxRelax::Iso, ptol_bar: 1e-2, ..Default::default() })?;
    if !r.converged {
        return Err(MdError::Invalid(format!("B2 reference relaxation did not converge: {}", r.reason)));
    }
    Ok((md.sys.bx.len[0] / cells as f64, md.potential_energy() / md.sys.len() as f64))
}

/// Settings of the translation scan and the final relaxation.
#[derive(Debug, Clone, Serialize)]
pub struct ScanSettings {
    /// Grid of rigid shifts of grain B over one in-plane lattice period of grain B: nx × ny points.
    pub grid: [usize; 2],
    /// FIRE at fixed box per grid point: force tolerance (eV/Å) and force evaluations.
    pub scan_ftol: f64,
    pub scan_max_iter: usize,
    /// Final relaxation of the best translation (with the box relaxed along z).
    pub final_ftol: f64,
    pub final_max_iter: usize,
}

impl Default for ScanSettings {
    fn default() -> Self {
        ScanSettings { grid: [3, 3], scan_ftol: 0.02, scan_max_iter: 400, final_ftol: 1e-3, final_max_iter: 4000 }
    }
}

/// One grid point of the scan.
#[derive(Debug, Clone, Serialize)]
pub struct ScanPoint {
    pub shift_a: [f64; 2],
    pub atoms: usize,
    pub removed: usize,
    pub energy_ev: f64,
    pub gamma_j_m2: f64,
}

/// A relaxed bicrystal with its boundary energy.
#[derive(Debug, Clone)]
pub struct RelaxedGb {
    pub system: System,
    /// Grain (0 = A, 1 = B) of atom id, at index id − 1.
    pub grain_of_id: Vec<u8>,
    /// The two boundary planes after relaxation (z, Å; periodic in Lz).
    pub boundary_z: [f64; 2],
    pub cell: CellChoice,
    pub shift_a: [f64; 2],
    pub gamma_j_m2: f64,
    pub area_a2: f64,
    pub energy_ev: f64,
    pub e_coh_ev: f64,
    pub scan: Vec<ScanPoint>,
    pub removed: usize,
    /// Ni and Al counts.
    pub counts: [usize; 2],
}

fn gamma(e: f64, n: usize, e_coh: f64, area: f64) -> f64 {
    ev_a2_to_j_m2((e - n as f64 * e_coh) / (2.0 * area))
}

/// Scans rigid in-plane translations of grain B on a grid over one lattice period of grain B,
/// relaxing each at fixed box (coarse), then relaxes the lowest-energy one fully with the box
/// relaxed along z, and returns it with γ_gb.
pub fn scan_and_relax(
    spec: &BicrystalSpec,
    eam: &Arc<Eam>,
    e_coh: f64,
    s: &ScanSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<RelaxedGb, MdError> {
    if s.grid[0] == 0 || s.grid[1] == 0 {
        return Err(MdError::Invalid("the translation grid needs at least one point along x and y".into()));
    }
    let base = build(spec).map_err(MdError::Invalid)?;
    let cell = base.cell.clone();
    // One lattice period of grain B along x and y, in the strained box.
    let period = [cell.length_xy[0] / cell.repeats_b[0] as f64, cell.length_xy[1] / cell.repeats_b[1] as f64];
    let area = cell.length_xy[0] * cell.length_xy[1];
    let mut scan = Vec::new();
    let mut best: Option<(f64, [f64; 2])> = None;
    let total = s.grid[0] * s.grid[1];
    for i in 0..s.grid[0] {
        for j in 0..s.grid[1] {
            let shift = [period[0] * i as f64 / s.grid[0] as f64, period[1] * j as f64 / s.grid[1] as f64];
            let mut sp = spec.clone();
            sp.shift_b = [spec.shift_b[0] + shift[0], spec.shift_b[1] + shift[1]];
            let b = build(&sp).map_err(MdError::Invalid)?;
            let mut md = Md::new(to_system(&b, eam), eam.clone(), 1.0)?;
            let r = fire(&mut md, &MinSettings { ftol: s.scan_ftol, max_iter: s.scan_max_iter, ..Default::default() })?;
            let g = gamma(r.energy_ev, b.positions.len(), e_coh, area);
            progress(&format!(
                "translation {}/{total}: shift ({:.3}, {:.3}) Å, {} atoms ({} removed), γ ≈ {:.3} J/m²",
                scan.len() + 1,
                sp.shift_b[0],
                sp.shift_b[1],
                b.positions.len(),
                b.removed,
                g
            ));
            scan.push(ScanPoint {
                shift_a: sp.shift_b,
                atoms: b.positions.len(),
                removed: b.removed,
                energy_ev: r.energy_ev,
                gamma_j_m2: g,
            });
            if best.is_none_or(|(gb, _)| g < gb) {
                best = Some((g, sp.shift_b));
            }
        }
    }
    let (_, shift) = best.expect("at least one grid point");
    let mut sp = spec.clone();
    sp.shift_b = shift;
    let b = build(&sp).map_err(MdError::Invalid)?;
    let mut md = Md::new(to_system(&b, eam), eam.clone(), 1.0)?;
    let r = minimize(
        &mut md,
        &MinSettings {
            ftol: s.final_ftol,
            max_iter: s.final_max_iter,
            box_relax: BoxRelax::Z,
            ptol_bar: 50.0,
            max_box_iter: 25,
            ..Default::default()
        },
    )?;
    let lz0 = b.box_lengths[2];
    let lz = md.sys.bx.len[2];
    let g = gamma(r.energy_ev, b.positions.len(), e_coh, area);
    progress(&format!(
        "relaxed best translation ({:.3}, {:.3}) Å: γ_gb = {:.4} J/m², Lz {:.3} → {:.3} Å, Pzz {:.1} bar ({})",
        shift[0], shift[1], g, lz0, lz, r.pressure_bar[2], r.reason
    ));
    let mut sys = md.sys;
    sys.wrap_all();
    let guess = [b.boundary_z[0] * lz / lz0, b.boundary_z[1] * lz / lz0];
    let grain_of_id = b.grain.clone();
    let boundary_z = locate_boundaries(&sys, &grain_of_id, guess);
    let counts = [b.species.iter().filter(|s| **s == 0).count(), b.species.iter().filter(|s| **s == 1).count()];
    Ok(RelaxedGb {
        system: sys,
        grain_of_id,
        boundary_z,
        cell,
        shift_a: shift,
        gamma_j_m2: g,
        area_a2: area,
        energy_ev: r.energy_ev,
        e_coh_ev: e_coh,
        scan,
        removed: b.removed,
        counts,
    })
}

/// Periodic z offset in (−Lz/2, Lz/2].
pub fn dz_periodic(z: f64, c: f64, lz: f64) -> f64 {
    let d = z - c;
    d - lz * (d / lz).round()
}

/// Refines the two boundary planes from the grain labels: for each guess (boundary 0 has grain A
/// below and B above, boundary 1 the reverse), the midpoint between the highest atom of the lower
/// grain and the lowest atom of the upper grain within ±8 Å of the guess.
pub fn locate_boundaries(sys: &System, grain_of_id: &[u8], guess: [f64; 2]) -> [f64; 2] {
    let lz = sys.bx.len[2];
    let z: Vec<f64> = sys.x.iter().map(|p| p[2]).collect();
    let mut out = guess;
    for (k, &c) in guess.iter().enumerate() {
        let lower = if k == 0 { 0u8 } else { 1u8 };
        let upper: Vec<bool> = sys.id.iter().map(|&id| grain_of_id[(id - 1) as usize] != lower).collect();
        if let Some(zb) = refine_plane(&z, &upper, c, lz) {
            out[k] = zb;
        }
    }
    out
}

/// One boundary plane refined from grain labels: the midpoint between the highest atom of the
/// grain below (`upper[i]` false) and the lowest atom of the grain above within ±8 Å of the guess
/// `c` (z periodic in `lz`; the atoms more than 2 Å on the wrong side are ignored, so a rough
/// interface does not pull the plane). `None` when either side has no atom there.
pub fn refine_plane(z: &[f64], upper: &[bool], c: f64, lz: f64) -> Option<f64> {
    let (mut top_lower, mut bottom_upper) = (f64::NEG_INFINITY, f64::INFINITY);
    for (&zi, &up) in z.iter().zip(upper) {
        let d = dz_periodic(zi, c, lz);
        if d.abs() > 8.0 {
            continue;
        }
        if !up && d < 2.0 {
            top_lower = top_lower.max(d);
        } else if up && d > -2.0 {
            bottom_upper = bottom_upper.min(d);
        }
    }
    (top_lower.is_finite() && bottom_upper.is_finite()).then_some(c + 0.5 * (top_lower + bottom_upper))
}

/// The boundary planes of a bicrystal whose grains are known per atom (`is_b`), for a box
/// periodic in z from `z_lo` over `lz`: the z profile in bins of about 2 Å (more than any B2
/// interplanar spacing, so no bin inside a grain is empty) labelled by its majority grain; every
/// change of label between neighbouring occupied bins is an interface, refined by
/// [`refine_plane`]. A periodic bicrystal has two; an error names the count when the grains do not
/// form two slabs along z.
pub fn planes_from_grains(z: &[f64], is_b: &[bool], z_lo: f64, lz: f64) -> Result<Vec<f64>, String> {
    if !(lz > 0.0 && lz.is_finite()) || z.is_empty() {
        return Err("no atoms, or no z period, to locate the planes in".into());
    }
    let nb = ((lz / 2.0).floor() as usize).max(2);
    let w = lz / nb as f64;
    let mut count = vec![[0usize; 2]; nb];
    for (&zi, &b) in z.iter().zip(is_b) {
        let k = (((zi - z_lo).rem_euclid(lz) / w) as usize).min(nb - 1);
        count[k][usize::from(b)] += 1;
    }
    let occupied: Vec<(usize, bool)> = (0..nb).filter(|&k| count[k][0] + count[k][1] > 0).map(|k| (k, count[k][1] > count[k][0])).collect();
    let mut planes = Vec::new();
    for (j, &(k, b)) in occupied.iter().enumerate() {
        let (_, b1) = occupied[(j + 1) % occupied.len()];
        if b1 != b {
            // Guess: the top edge of the lower bin (the gap to the next occupied bin is < 8 Å).
            let guess = z_lo + (k + 1) as f64 * w;
            let upper: Vec<bool> = is_b.iter().map(|&x| x == b1).collect();
            let zb = refine_plane(z, &upper, guess, lz).unwrap_or(guess);
            planes.push(z_lo + (zb - z_lo).rem_euclid(lz));
        }
    }
    if planes.len() != 2 {
        return Err(format!(
            "the grain types do not form two slabs along z: {} interfaces found (a periodic bicrystal has 2)",
            planes.len()
        ));
    }
    planes.sort_by(f64::total_cmp);
    Ok(planes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eam::EamTables;

    fn potential() -> Option<Arc<Eam>> {
        let p = sinterscale_core::test_support::shared_file(sinterscale_core::test_support::NIAL_POTENTIAL)?;
        Some(b2_potential(EamTables::read(&p).unwrap()).unwrap())
    }

    /// The System keeps every atom, its species (type 0 = Ni, 1 = Al), its position and the
    /// id ↔ builder-index map; masses come from the potential.
    #[test]
    fn bicrystal_to_system_keeps_atoms_and_species() {
        let Some(eam) = potential() else { return };
        let mut spec = BicrystalSpec::new("[100-110]", 2.8319899).unwrap();
        spec.grain_thickness = 10.0;
        let b = build(&spec).unwrap();
        let sys = to_system(&b, &eam);
        assert_eq!(sys.len(), b.positions.len());
        assert_eq!(sys.type_names, vec!["Ni".to_string(), "Al".to_string()]);
        // Standard atomic weights 58.693 and 26.982 (the setfl file carries 58.71 and 26.982).
        assert!((sys.type_mass[0] - 58.693).abs() < 0.05 && (sys.type_mass[1] - 26.982).abs() < 0.01, "{:?}", sys.type_mass);
        let counts = sys.type_counts();
        assert_eq!(counts[0], b.species.iter().filter(|s| **s == 0).count());
        assert_eq!(counts[1], b.species.iter().filter(|s| **s == 1).count());
        for i in 0..sys.len() {
            let k = (sys.id[i] - 1) as usize;
            assert_eq!(sys.typ[i], b.species[k] as u32);
            for d in 0..3 {
                assert!((sys.x[i][d] - b.positions[k][d]).abs() < 1e-9);
            }
        }
        // The refined boundary planes lie within one interplanar spacing of the builder's.
        let z = locate_boundaries(&sys, &b.grain, b.boundary_z);
        for k in 0..2 {
            assert!(dz_periodic(z[k], b.boundary_z[k], b.box_lengths[2]).abs() < 1.5, "{z:?} vs {:?}", b.boundary_z);
        }
    }

    /// The planes found from the grain labels alone (no guess), as `sinter md msd` does for a
    /// LAMMPS dump, are the planes refined from the builder's guesses: the same atoms decide both.
    #[test]
    fn planes_from_grain_labels_match_the_refined_builder_planes() {
        for name in ["[100-110]", "[100-111]", "[110-111]"] {
            let mut spec = BicrystalSpec::new(name, 2.8319899).unwrap();
            spec.grain_thickness = 12.0;
            let b = build(&spec).unwrap();
            let lz = b.box_lengths[2];
            let z: Vec<f64> = b.positions.iter().map(|p| p[2]).collect();
            let is_b: Vec<bool> = b.grain.iter().map(|&g| g == 1).collect();
            let found = planes_from_grains(&z, &is_b, 0.0, lz).unwrap();
            let mut want: Vec<f64> = (0..2)
                .map(|k| {
                    let upper: Vec<bool> = b.grain.iter().map(|&g| g != k as u8).collect();
                    refine_plane(&z, &upper, b.boundary_z[k], lz).unwrap().rem_euclid(lz)
                })
                .collect();
            want.sort_by(f64::total_cmp);
            for k in 0..2 {
                assert!(dz_periodic(found[k], want[k], lz).abs() < 1e-9, "{name}: {found:?} vs {want:?}");
            }
            // A shift of the whole bicrystal along z (the box origin moves with it) moves the planes by as much.
            let zs: Vec<f64> = z.iter().map(|v| v + 7.3).collect();
            let moved = planes_from_grains(&zs, &is_b, 7.3, lz).unwrap();
            for k in 0..2 {
                assert!(dz_periodic(moved[k], found[k] + 7.3, lz).abs() < 1e-9, "{name}: {moved:?}");
            }
        }
        // One grain only: no interface, and the error says so.
        let err = planes_from_grains(&[1.0, 3.0, 5.0, 7.0], &[false; 4], 0.0, 8.0).unwrap_err();
        assert!(err.contains("0 interfaces"), "{err}");
    }

    /// A perfect crystal split into "two grains" of the same orientation has γ = 0 against the
    /// B2 reference: the energy bookkeeping of γ_gb is consistent.
    #[test]
    fn gamma_of_perfect_crystal_is_zero() {
        let Some(eam) = potential() else { return };
        let (a0, ecoh) = b2_reference(&eam, 2.85).unwrap();
        assert!((a0 - 2.8319899).abs() < 1e-4, "{a0}");
        let names: Vec<String> = B2_SPECIES.iter().map(|s| s.to_string()).collect();
        let sys = Lattice::new(LatticeKind::B2, a0).build([4, 4, 6], &names, &[58.69, 26.98]);
        let n = sys.len();
        let md = Md::new(sys, eam.clone(), 1.0).unwrap();
        let g = gamma(md.potential_energy(), n, ecoh, 16.0 * a0 * a0);
        assert!(g.abs() < 1e-6, "{g}");
    }
}
