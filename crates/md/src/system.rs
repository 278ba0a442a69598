//! Atoms as flat arrays, and the simulation box.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The fewest atoms a thread takes in the per-atom parallel loops (integration, wrapping,
/// reordering): below that the hand-off costs more than the loop.
pub const PER_ATOM_MIN: usize = 4096;

/// A periodic simulation box. Today orthogonal: the cell is diag(len) with origin `lo`. The
/// fields that a triclinic cell adds (tilt factors xy, xz, yz) would join here; all geometry goes
/// through the methods below (wrap, minimum-image shifts, volume, fractional coordinates) so the
/// rest of the engine does not look at the representation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimBox {
    pub lo: [f64; 3],
    pub len: [f64; 3],
}

impl SimBox {
    pub fn orthogonal(lo: [f64; 3], hi: [f64; 3]) -> SimBox {
        SimBox { lo, len: [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]] }
    }
    pub fn cube(l: f64) -> SimBox {
        SimBox { lo: [0.0; 3], len: [l; 3] }
    }
    pub fn hi(&self) -> [f64; 3] {
        [self.lo[0] + self.len[0], self.lo[1] + self.len[1], self.lo[2] + self.len[2]]
    }
    pub fn volume(&self) -> f64 {
        self.len[0] * self.len[1] * self.len[2]
    }
    /// The lattice translation for integer image (a, b, c).
    #[inline]
    pub fn shift(&self, img: [i32; 3]) -> [f64; 3] {
        [img[0] as f64 * self.len[0], img[1] as f64 * self.len[1], img[2] as f64 * self.len[2]]
    }
    /// Fractional coordinates of x.
    pub fn to_frac(&self, x: [f64; 3]) -> [f64; 3] {
        [(x[0] - self.lo[0]) / self.len[0], (x[1] - self.lo[1]) / self.len[1], (x[2] - self.lo[2]) / self.len[2]]
    }
    pub fn from_frac(&self, s: [f64; 3]) -> [f64; 3] {
        [self.lo[0] + s[0] * self.len[0], self.lo[1] + s[1] * self.len[1], self.lo[2] + s[2] * self.len[2]]
    }
    /// Wraps x into [lo, hi) and counts the images crossed.
    pub fn wrap(&self, x: &mut [f64; 3], img: &mut [i32; 3]) {
        for d in 0..3 {
            let (lo, l) = (self.lo[d], self.len[d]);
            let hi = lo + l;
            if x[d] < lo || x[d] >= hi {
                let k = ((x[d] - lo) / l).floor();
                x[d] -= k * l;
                img[d] += k as i32;
                if x[d] >= hi {
                    x[d] -= l;
                    img[d] += 1;
                }
                if x[d] < lo {
                    x[d] += l;
                    img[d] -= 1;
                    if x[d] >= hi {
                        // -tiny + l rounds to l: put the atom on the lower face (an error of
                        // one ulp of l in its unwrapped position).
                        x[d] = lo;
                    }
                }
            }
        }
    }
    /// Minimum-image separation a − b.
    pub fn min_image(&self, a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        let mut d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        for k in 0..3 {
            d[k] -= self.len[k] * (d[k] / self.len[k]).round();
        }
        d
    }
    /// Perpendicular widths of the cell (the lengths for an orthogonal box).
    pub fn widths(&self) -> [f64; 3] {
        self.len
    }
}

/// The atoms: one array per property, all in the same (spatially sorted) order. `id` is the
/// stable identity (1-based as in LAMMPS); `typ` is 0-based (LAMMPS type − 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct System {
    pub bx: SimBox,
    /// Positions, Å; wrapped into the box whenever the neighbour list is rebuilt.
    pub x: Vec<[f64; 3]>,
    /// Image counts: unwrapped position = x + image·len.
    pub image: Vec<[i32; 3]>,
    /// Velocities, Å/ps.
    pub v: Vec<[f64; 3]>,
    /// Forces, eV/Å (those of the last force evaluation).
    pub f: Vec<[f64; 3]>,
    pub typ: Vec<u32>,
    pub id: Vec<u64>,
    /// Species names per type (e.g. ["Ni", "Al"]).
    pub type_names: Vec<String>,
    /// Mass per type, amu.
    pub type_mass: Vec<f64>,
}

impl System {
    pub fn new(bx: SimBox, type_names: Vec<String>, type_mass: Vec<f64>) -> System {
        assert_eq!(type_names.len(), type_mass.len());
        System { bx, x: vec![], image: vec![], v: vec![], f: vec![], typ: vec![], id: vec![], type_names, type_mass }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    pub fn ntypes(&self) -> usize {
        self.type_names.len()
    }

    /// Appends an atom with the next free id.
    pub fn push(&mut self, typ: u32, x: [f64; 3]) {
        let id = self.id.iter().copied().max().unwrap_or(0) + 1;
        self.push_with_id(id, typ, x);
    }

    pub fn push_with_id(&mut self, id: u64, typ: u32, x: [f64; 3]) {
        assert!((typ as usize) < self.ntypes());
        self.x.push(x);
        self.image.push([0; 3]);
        self.v.push([0.0; 3]);
        self.f.push([0.0; 3]);
        self.typ.push(typ);
        self.id.push(id);
    }

    #[inline]
    pub fn mass(&self, i: usize) -> f64 {
        self.type_mass[self.typ[i] as usize]
    }

    /// Unwrapped position of atom i.
    pub fn unwrapped(&self, i: usize) -> [f64; 3] {
        let s = self.bx.shift(self.image[i]);
        [self.x[i][0] + s[0], self.x[i][1] + s[1], self.x[i][2] + s[2]]
    }

    /// Wraps every atom into the box.
    pub fn wrap_all(&mut self) {
        let bx = self.bx;
        self.x.par_iter_mut().with_min_len(PER_ATOM_MIN).zip(self.image.par_iter_mut()).for_each(|(x, im)| bx.wrap(x, im));
    }

    /// Removes the atoms at the given indices.
    pub fn remove(&mut self, indices: &[usize]) {
        let mut kill = vec![false; self.len()];
        for &i in indices {
            kill[i] = true;
        }
        let keep: Vec<usize> = (0..self.len()).filter(|&i| !kill[i]).collect();
        self.permute(&keep);
    }

    /// Reorders (or subsets) every per-atom array: new atom k is old atom order[k].
    pub fn permute(&mut self, order: &[usize]) {
        fn p<T: Copy + Send + Sync>(v: &[T], o: &[usize]) -> Vec<T> {
            o.par_iter().with_min_len(PER_ATOM_MIN).map(|&i| v[i]).collect()
        }
        self.x = p(&self.x, order);
        self.image = p(&self.image, order);
        self.v = p(&self.v, order);
        self.f = p(&self.f, order);
        self.typ = p(&self.typ, order);
        self.id = p(&self.id, order);
    }

    /// Indices in id order.
    pub fn id_order(&self) -> Vec<usize> {
        let mut o: Vec<usize> = (0..self.len()).collect();
        o.sort_by_key(|&i| self.id[i]);
        o
    }

    /// Renumbers ids 1..N in the current id order.
    pub fn renumber(&mut self) {
        let o = self.id_order();
        for (k, &i) in o.iter().enumerate() {
            self.id[i] = k as u64 + 1;
        }
    }

    /// Kinetic energy, eV.
    pub fn kinetic_energy(&self) -> f64 {
        let mut s = 0.0;
        for i in 0..self.len() {
            let v = self.v[i];
            s += self.mass(i) * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        }
        0.5 * s * sinterscale_core::constants::lammps_metal::MVV2E
    }

    /// Kinetic tensor Σ m v_a v_b (eV), order xx, yy, zz, xy, xz, yz.
    pub fn kinetic_tensor(&self) -> [f64; 6] {
        let mut t = [0.0; 6];
        for i in 0..self.len() {
            let (m, v) = (self.mass(i), self.v[i]);
            t[0] += m * v[0] * v[0];
            t[1] += m * v[1] * v[1];
            t[2] += m * v[2] * v[2];
            t[3] += m * v[0] * v[1];
            t[4] += m * v[0] * v[2];
            t[5] += m * v[1] * v[2];
        }
        t.map(|x| x * sinterscale_core::constants::lammps_metal::MVV2E)
    }

    /// Degrees of freedom as LAMMPS's `compute temp` counts them: 3N − 3.
    pub fn dof(&self) -> f64 {
        (3 * self.len()) as f64 - 3.0
    }

    /// Temperature, K (3N − 3 degrees of freedom).
    pub fn temperature(&self) -> f64 {
        let dof = self.dof();
        if dof <= 0.0 {
            return 0.0;
        }
        2.0 * self.kinetic_energy() / (dof * sinterscale_core::constants::lammps_metal::BOLTZ)
    }

    /// Total mass, amu.
    pub fn total_mass(&self) -> f64 {
        (0..self.len()).map(|i| self.mass(i)).sum()
    }

    /// Removes the centre-of-mass velocity.
    pub fn zero_momentum(&mut self) {
        let mut p = [0.0; 3];
        for i in 0..self.len() {
            let m = self.mass(i);
            for d in 0..3 {
                p[d] += m * self.v[i][d];
            }
        }
        let mt = self.total_mass();
        for v in self.v.iter_mut() {
            for d in 0..3 {
                v[d] -= p[d] / mt;
            }
        }
    }

    /// Maxwell–Boltzmann velocities at temperature `t` from `seed`: Gaussian components with
    /// variance k_B T / m, the centre-of-mass motion removed, then scaled to exactly `t` (3N − 3
    /// degrees of freedom).
    pub fn maxwell_boltzmann(&mut self, t: f64, seed: u64) {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        // Draw in id order so the velocities do not depend on the storage order.
        let order = self.id_order();
        let kt = sinterscale_core::constants::lammps_metal::BOLTZ * t;
        for &i in &order {
            let s = (kt / (self.mass(i) * sinterscale_core::constants::lammps_metal::MVV2E)).sqrt();
            for d in 0..3 {
                let g: f64 = StandardNormal.sample(&mut rng);
                self.v[i][d] = g * s;
            }
        }
        self.zero_momentum();
        let t_now = self.temperature();
        if t_now > 0.0 {
            let f = (t / t_now).sqrt();
            for v in self.v.iter_mut() {
                for c in v.iter_mut() {
                    *c *= f;
                }
            }
        }
    }

    /// Velocities as LAMMPS's `velocity create` draws them by default (`dist uniform`): each
    /// component uniform in [−½, ½) scaled by 1/√m, centre-of-mass motion removed, then scaled to
    /// exactly `t`. (The same physics after a few hundred fs; no Gaussian tail at the start.)
    pub fn uniform_velocities(&mut self, t: f64, seed: u64) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        for &i in &self.id_order() {
            let s = 1.0 / self.mass(i).sqrt();
            for d in 0..3 {
                self.v[i][d] = (rng.gen::<f64>() - 0.5) * s;
            }
        }
        self.zero_momentum();
        let t_now = self.temperature();
        if t_now > 0.0 {
            let f = (t / t_now).sqrt();
            for v in self.v.iter_mut() {
                for c in v.iter_mut() {
                    *c *= f;
                }
            }
        }
    }

    /// Count of atoms per type.
    pub fn type_counts(&self) -> Vec<usize> {
        let mut c = vec![0; self.ntypes()];
        for &t in &self.typ {
            c[t as usize] += 1;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_counts_images_and_is_idempotent() {
        let b = SimBox::cube(10.0);
        let mut x = [10.0, -0.5, 25.0];
        let mut im = [0; 3];
        b.wrap(&mut x, &mut im);
        assert_eq!(im, [1, -1, 2]);
        assert!((x[0] - 0.0).abs() < 1e-12 && (x[1] - 9.5).abs() < 1e-12 && (x[2] - 5.0).abs() < 1e-12);
        let (x0, im0) = (x, im);
        b.wrap(&mut x, &mut im);
        assert_eq!((x, im), (x0, im0));
        let mut x = [-1e-17, 0.0, 0.0];
        let mut im = [0; 3];
        b.wrap(&mut x, &mut im);
        assert!(x[0] >= 0.0 && x[0] < 10.0, "{x:?}");
    }

    #[test]
    fn maxwell_boltzmann_temperature_and_momentum() {
        let mut s = System::new(SimBox::cube(10.0), vec!["A".into(), "B".into()], vec![58.71, 26.982]);
        for i in 0..500 {
            s.push((i % 2) as u32, [i as f64 * 0.01, 0.0, 0.0]);
        }
        s.maxwell_boltzmann(1000.0, 7);
        assert!((s.temperature() - 1000.0).abs() < 1e-9);
        let mut p = [0.0; 3];
        for i in 0..s.len() {
            for d in 0..3 {
                p[d] += s.mass(i) * s.v[i][d];
            }
        }
        assert!(p.iter().all(|c| c.abs() < 1e-9), "{p:?}");
    }
}
