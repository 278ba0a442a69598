//! Lattice builders (B2, fcc, bcc supercells) and point defects.

use crate::system::{SimBox, System};
use crate::MdError;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LatticeKind {
    /// CsCl: species 0 at (0,0,0), species 1 at (½,½,½).
    B2,
    /// Face-centred cubic, one species (4 sites per cell).
    Fcc,
    /// Body-centred cubic, one species (2 sites per cell).
    Bcc,
    /// Simple cubic, one species.
    Sc,
}

/// A cubic lattice: a basis of (fractional position, sublattice) in a cube of side `a`.
#[derive(Debug, Clone)]
pub struct Lattice {
    pub kind: LatticeKind,
    pub a: f64,
}

impl Lattice {
    pub fn new(kind: LatticeKind, a: f64) -> Self {
        Lattice { kind, a }
    }

    /// Basis sites: (fractional position in the cubic cell, sublattice index).
    pub fn basis(&self) -> Vec<([f64; 3], u32)> {
        match self.kind {
            LatticeKind::B2 => vec![([0.0; 3], 0), ([0.5; 3], 1)],
            LatticeKind::Fcc => vec![([0.0, 0.0, 0.0], 0), ([0.5, 0.5, 0.0], 0), ([0.5, 0.0, 0.5], 0), ([0.0, 0.5, 0.5], 0)],
            LatticeKind::Bcc => vec![([0.0; 3], 0), ([0.5; 3], 0)],
            LatticeKind::Sc => vec![([0.0; 3], 0)],
        }
    }

    /// Atoms of an n0×n1×n2 supercell (`None` when the count overflows).
    pub fn atoms(&self, n: [usize; 3]) -> Option<usize> {
        n.iter().try_fold(self.basis().len(), |acc, &k| acc.checked_mul(k))
    }

    /// Distance between nearest neighbours, Å.
    pub fn nearest_neighbour_distance(&self) -> f64 {
        match self.kind {
            LatticeKind::B2 | LatticeKind::Bcc => self.a * 3f64.sqrt() / 2.0,
            LatticeKind::Fcc => self.a / 2f64.sqrt(),
            LatticeKind::Sc => self.a,
        }
    }

    /// Checks an n0×n1×n2 supercell before it is built, for the potential's `cutoff` and the
    /// neighbour `skin` (Å): its nearest neighbours must lie within the cutoff (else no atom
    /// interacts: a lattice constant in the wrong unit) and the engine's memory within the limit
    /// ([`crate::memory::check_memory`]). The error names `a_key` or `cells_key`.
    pub fn check_supercell(&self, n: [usize; 3], cutoff: f64, skin: f64, a_key: &str, cells_key: &str) -> Result<usize, (String, String)> {
        let nn = self.nearest_neighbour_distance();
        if nn.is_nan() || nn >= cutoff {
            return Err((
                a_key.to_string(),
                format!(
                    "a = {} Å puts nearest neighbours {nn:e} Å apart, beyond the potential's cutoff {cutoff} Å: no two atoms would \
                     interact (expected a lattice constant of a few Å)",
                    self.a
                ),
            ));
        }
        let Some(atoms) = self.atoms(n) else {
            return Err((cells_key.to_string(), format!("{n:?} cells: the atom count overflows")));
        };
        let volume = n.iter().map(|&k| k as f64 * self.a).product::<f64>();
        crate::memory::check_memory(atoms, volume, cutoff + skin).map_err(|m| {
            // the lattice constant is to blame when the pairs are what no solid has (ten times the
            // per-atom bytes: ~340 pairs per atom, five times a dense metal's), else the size
            let (per_atom, pairs) = crate::memory::memory_estimate(atoms, volume, cutoff + skin);
            ((if pairs > 10.0 * per_atom { a_key } else { cells_key }).to_string(), m)
        })?;
        Ok(atoms)
    }

    /// Number of sublattices (species the lattice expects).
    pub fn sublattices(&self) -> usize {
        match self.kind {
            LatticeKind::B2 => 2,
            _ => 1,
        }
    }

    /// An n0×n1×n2 supercell, atoms in LAMMPS's loop order (ix, then iy, then iz slowest? no:
    /// ix outermost as in `data.fixed_6x6x6`: for ix, for iy, for iz, for basis), ids 1..N.
    /// Sublattice s gets type s (so B2 needs two names; fcc/bcc one).
    pub fn build(&self, n: [usize; 3], type_names: &[String], type_mass: &[f64]) -> System {
        let bx = SimBox::orthogonal([0.0; 3], [n[0] as f64 * self.a, n[1] as f64 * self.a, n[2] as f64 * self.a]);
        let mut sys = System::new(bx, type_names.to_vec(), type_mass.to_vec());
        let basis = self.basis();
        let mut id = 0;
        for ix in 0..n[0] {
            for iy in 0..n[1] {
                for iz in 0..n[2] {
                    for (f, s) in &basis {
                        id += 1;
                        let x = [(ix as f64 + f[0]) * self.a, (iy as f64 + f[1]) * self.a, (iz as f64 + f[2]) * self.a];
                        sys.push_with_id(id, (*s).min(type_names.len() as u32 - 1), x);
                    }
                }
            }
        }
        sys
    }
}

/// A point defect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DefectSpec {
    /// `vacancy` or `antisite` (an atom of type `from` turned into type `to`).
    pub kind: DefectKind,
    /// Atom ids (1-based) to act on; if empty, `count` random atoms of type `of` are chosen.
    #[serde(default)]
    pub ids: Vec<u64>,
    #[serde(default)]
    pub count: usize,
    /// Species the random choice is drawn from (vacancy), or the species replaced (antisite).
    #[serde(default)]
    pub of: Option<String>,
    /// New species of an antisite.
    #[serde(default)]
    pub to: Option<String>,
    #[serde(default)]
    pub seed: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DefectKind {
    Vacancy,
    Antisite,
}

fn type_index(sys: &System, name: &str) -> Result<u32, MdError> {
    sys.type_names
        .iter()
        .position(|n| n == name)
        .map(|p| p as u32)
        .ok_or_else(|| MdError::Invalid(format!("species `{name}` is not in the system (it has {})", sys.type_names.join(", "))))
}

/// Removes the atoms with the given ids.
pub fn make_vacancies(sys: &mut System, ids: &[u64]) -> Result<(), MdError> {
    let mut idx = Vec::new();
    for &id in ids {
        let i = sys.id.iter().position(|&x| x == id).ok_or_else(|| MdError::Invalid(format!("no atom with id {id}")))?;
        idx.push(i);
    }
    sys.remove(&idx);
    Ok(())
}

/// Changes the type of the atoms with the given ids.
pub fn make_antisites(sys: &mut System, ids: &[u64], to: u32) -> Result<(), MdError> {
    for &id in ids {
        let i = sys.id.iter().position(|&x| x == id).ok_or_else(|| MdError::Invalid(format!("no atom with id {id}")))?;
        sys.typ[i] = to;
    }
    Ok(())
}

/// `count` distinct random ids among atoms of type `of` (all atoms if None), from `seed`.
pub fn random_ids(sys: &System, of: Option<u32>, count: usize, seed: u64) -> Result<Vec<u64>, MdError> {
    let mut pool: Vec<u64> = (0..sys.len()).filter(|&i| of.is_none_or(|t| sys.typ[i] == t)).map(|i| sys.id[i]).collect();
    pool.sort_unstable();
    if count > pool.len() {
        return Err(MdError::Invalid(format!("{count} defects requested but only {} candidate atoms", pool.len())));
    }
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    pool.shuffle(&mut rng);
    pool.truncate(count);
    pool.sort_unstable();
    Ok(pool)
}

/// Applies a defect specification.
pub fn apply_defect(sys: &mut System, d: &DefectSpec) -> Result<Vec<u64>, MdError> {
    let of = d.of.as_deref().map(|n| type_index(sys, n)).transpose()?;
    let ids = if d.ids.is_empty() {
        random_ids(sys, of, d.count, d.seed)?
    } else {
        if let Some(t) = of {
            for &id in &d.ids {
                if let Some(i) = sys.id.iter().position(|&x| x == id) {
                    if sys.typ[i] != t {
                        return Err(MdError::Invalid(format!(
                            "atom {id} is a {}, not a {}",
                            sys.type_names[sys.typ[i] as usize], sys.type_names[t as usize]
                        )));
                    }
                }
            }
        }
        d.ids.clone()
    };
    match d.kind {
        DefectKind::Vacancy => make_vacancies(sys, &ids)?,
        DefectKind::Antisite => {
            let to = d.to.as_deref().ok_or_else(|| MdError::Invalid("an antisite needs `to` (the new species)".into()))?;
            let t = type_index(sys, to)?;
            make_antisites(sys, &ids, t)?
        }
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn b2_supercell_matches_the_reference_order() {
        // data.fixed_6x6x6: id i in loop order ix, iy, iz, basis (Ni, Al).
        let s = Lattice::new(LatticeKind::B2, 2.87).build([6, 6, 6], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        assert_eq!(s.len(), 432);
        assert_eq!(s.x[2], [0.0, 0.0, 2.87]);
        assert_eq!(s.typ[3], 1);
        assert!((s.x[3][2] - 1.5 * 2.87).abs() < 1e-15);
        assert_eq!(s.x[12], [0.0, 2.87, 0.0]);
    }

    #[test]
    fn random_defects_are_seeded_and_typed() {
        let mut s = Lattice::new(LatticeKind::B2, 2.87).build([4, 4, 4], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        let d = DefectSpec { kind: DefectKind::Vacancy, ids: vec![], count: 3, of: Some("Ni".into()), to: None, seed: 5 };
        let a = apply_defect(&mut s.clone(), &d).unwrap();
        let b = apply_defect(&mut s, &d).unwrap();
        assert_eq!(a, b);
        assert_eq!(s.len(), 125);
        assert_eq!(s.type_counts(), vec![61, 64]);
        let e = apply_defect(&mut s, &DefectSpec { of: Some("Cu".into()), ..d }).unwrap_err();
        assert!(e.to_string().contains("`Cu`"), "{e}");
    }
}
