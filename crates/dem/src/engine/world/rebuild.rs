//! The neighbour-list rebuild: particles sorted by cell (longest axis slowest), the Verlet pair
//! list from the 27 neighbouring cells, and the contact states merged into it.

use super::World;
use crate::engine::cell::{minimum_image, wrap};
use crate::engine::particles::permute_in_place;
use crate::engine::walls::N_WALLS;
use crate::laws::ContactLaw;
use glam::DVec3;
use std::time::Instant;

/// The new list's first capacity: the old list's length and a quarter (lists grow slowly
/// between builds; growing past it doubles the array, and the old list is still alive then),
/// or 8 pairs per particle for the first list. The list is shrunk to its pairs afterwards.
fn list_capacity(old: usize, n: usize) -> usize {
    if old > 0 {
        old + old / 4 + 16
    } else {
        8 * n
    }
}

/// Contact states carried across a rebuild, keyed by their (new) particle pair.
type CarriedStates<S> = Vec<([u32; 2], S)>;

impl<L: ContactLaw> World<L> {
    /// Sorts the particles by cell, rebuilds the pair list and merges the contact states.
    pub fn rebuild(&mut self) {
        let t0 = Instant::now();
        let n = self.particles.len();
        self.needs_rebuild = false;
        self.rebuilds += 1;
        self.ghosts.clear();
        if n == 0 {
            self.contacts.install(0, Vec::new(), &[]);
            self.ref_pos.clear();
            return;
        }
        let cut_extra = self.law.max_gap() + self.params.skin;
        if self.cell.is_some() {
            self.rebuild_periodic(cut_extra);
            self.times.neighbour += t0.elapsed();
            return;
        }
        let mut cell = 2.0 * self.particles.r_max() + cut_extra;
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for x in &self.particles.pos {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
        // a particle far away (an escaped or exploded one) must not make the grid huge: cells may
        // be larger than the cutoff, never smaller
        let span = (hi - lo).max(DVec3::ZERO);
        let count = |c: f64| ((span.x / c).floor() + 1.0) * ((span.y / c).floor() + 1.0) * ((span.z / c).floor() + 1.0);
        let max_cells = (8 * n).max(64) as f64;
        let too_many = |c: f64| {
            let k = count(c);
            k.is_nan() || k > max_cells
        };
        if too_many(cell) {
            cell = cell.max(span.max_element() / max_cells);
            while too_many(cell) && cell.is_finite() {
                cell *= 1.5;
            }
        }
        let dims = ((hi - lo) / cell).floor().as_uvec3() + glam::UVec3::ONE;
        let dims = [dims.x as usize, dims.y as usize, dims.z as usize];
        // cells numbered with the longest axis slowest: a cut through the particle order (the
        // threads' ranges) is then a plane across the short axes, with the fewest pairs across
        // it, and each particle's neighbours lie closest in index (a die: x, y, then z)
        let mut axes = [0usize, 1, 2];
        axes.sort_by_key(|&a| std::cmp::Reverse(dims[a]));
        let [a0, a1, a2] = axes;
        let (n0, n1, n2) = (dims[a0], dims[a1], dims[a2]);
        let ncell = n0 * n1 * n2;
        let coords = |x: DVec3| -> (usize, usize, usize) {
            let c = ((x - lo) / cell).floor().to_array();
            ((c[a0] as usize).min(n0 - 1), (c[a1] as usize).min(n1 - 1), (c[a2] as usize).min(n2 - 1))
        };
        let cell_of = |x: DVec3| -> usize {
            let (c0, c1, c2) = coords(x);
            (c0 * n1 + c1) * n2 + c2
        };
        let cells: Vec<usize> = self.particles.pos.iter().map(|&x| cell_of(x)).collect();
        let (start, carry) = self.sort_by_cell(&cells, ncell);
        // pairs from the 27 neighbouring cells, in increasing cell (hence particle) index
        let pos = &self.particles.pos;
        let rad = &self.particles.radius;
        let mut pairs: Vec<[u32; 2]> = Vec::with_capacity(list_capacity(self.contacts.pairs.len(), n));
        for i in 0..n {
            let (c0, c1, c2) = coords(pos[i]);
            let (xi, ri) = (pos[i], rad[i]);
            for u0 in c0.saturating_sub(1)..(c0 + 2).min(n0) {
                for u1 in c1.saturating_sub(1)..(c1 + 2).min(n1) {
                    let row = (u0 * n1 + u1) * n2;
                    let (u2a, u2b) = (c2.saturating_sub(1), (c2 + 2).min(n2));
                    let (a, b) = (start[row + u2a] as usize, start[row + u2b] as usize);
                    for j in a.max(i + 1)..b {
                        let reach = ri + rad[j] + cut_extra;
                        if (pos[j] - xi).length_squared() < reach * reach {
                            pairs.push([i as u32, j as u32]);
                        }
                    }
                }
            }
        }
        // the list keeps its capacity for the run: no slack beyond its pairs
        pairs.shrink_to_fit();
        self.lost_states += self.contacts.install(n, pairs, &carry) as u64;
        self.ref_pos.clone_from(&self.particles.pos);
        self.times.neighbour += t0.elapsed();
    }

    /// Sorts the particles by their cell (stable counting sort), permutes their arrays and wall
    /// histories, and returns the cells' start offsets and the contact states to carry.
    fn sort_by_cell(&mut self, cells: &[usize], ncell: usize) -> (Vec<u32>, CarriedStates<L::State>) {
        let n = cells.len();
        // counting sort by cell (stable)
        let mut start = vec![0u32; ncell + 1];
        for &c in cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; n];
        for (i, &c) in cells.iter().enumerate() {
            order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        let identity = order.iter().enumerate().all(|(k, &o)| k as u32 == o);
        let carry = if identity {
            self.contacts.carry(None)
        } else {
            let mut new_of_old = vec![0u32; n];
            for (k, &o) in order.iter().enumerate() {
                new_of_old[o as usize] = k as u32;
            }
            let carry = self.contacts.carry(Some(&new_of_old));
            self.particles.permute(&order);
            let mut seen = Vec::new();
            permute_in_place(&mut self.wall_state, N_WALLS, &order, &mut seen);
            permute_in_place(&mut self.wall_out, 1, &order, &mut seen);
            carry
        };
        (start, carry)
    }

    /// The periodic box's rebuild: centres wrapped into the box, a grid of at least the pair
    /// cutoff per cell on each axis (longest axis slowest, as in the die), and the 27 neighbouring
    /// cells taken across the faces, with minimum-image distances. The box must be longer than
    /// twice the cutoff on every axis (one image per pair).
    fn rebuild_periodic(&mut self, cut_extra: f64) {
        let n = self.particles.len();
        let reach_max = 2.0 * self.particles.r_max() + cut_extra;
        let c = self.cell.as_mut().expect("periodic world");
        c.list_reach = reach_max;
        assert!(
            c.fits(reach_max),
            "periodic box {:?} m is not longer than twice the pair cutoff {reach_max:e} m on every axis (too few particles for the box)",
            c.lengths
        );
        c.ref_lengths = c.lengths;
        let l = c.lengths;
        for x in self.particles.pos.iter_mut() {
            *x = wrap(*x, l);
        }
        let la = l.to_array();
        let dims: [usize; 3] = std::array::from_fn(|a| ((la[a] / reach_max).floor() as usize).max(1));
        let mut axes = [0usize, 1, 2];
        axes.sort_by_key(|&a| std::cmp::Reverse(dims[a]));
        let [a0, a1, a2] = axes;
        let (n0, n1, n2) = (dims[a0], dims[a1], dims[a2]);
        let ncell = n0 * n1 * n2;
        let h = [la[a0] / n0 as f64, la[a1] / n1 as f64, la[a2] / n2 as f64];
        let coords = |x: DVec3| -> [usize; 3] {
            let x = x.to_array();
            [((x[a0] / h[0]) as usize).min(n0 - 1), ((x[a1] / h[1]) as usize).min(n1 - 1), ((x[a2] / h[2]) as usize).min(n2 - 1)]
        };
        let cells: Vec<usize> = self
            .particles
            .pos
            .iter()
            .map(|&x| {
                let [c0, c1, c2] = coords(x);
                (c0 * n1 + c1) * n2 + c2
            })
            .collect();
        let (start, carry) = self.sort_by_cell(&cells, ncell);
        // the neighbouring cells of a cell along one axis, wrapped and without repeats
        let around = |c: usize, m: usize| -> Vec<usize> {
            let mut v: Vec<usize> = [c + m - 1, c, c + 1].iter().map(|&k| k % m).collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let pos = &self.particles.pos;
        let rad = &self.particles.radius;
        let inv = l.recip();
        let mut pairs: Vec<[u32; 2]> = Vec::with_capacity(list_capacity(self.contacts.pairs.len(), n));
        let mut js: Vec<u32> = Vec::new();
        for i in 0..n {
            let [c0, c1, c2] = coords(pos[i]);
            let (xi, ri) = (pos[i], rad[i]);
            js.clear();
            for &u0 in &around(c0, n0) {
                for &u1 in &around(c1, n1) {
                    for &u2 in &around(c2, n2) {
                        let cc = (u0 * n1 + u1) * n2 + u2;
                        for j in (start[cc] as usize).max(i + 1)..start[cc + 1] as usize {
                            let reach = ri + rad[j] + cut_extra;
                            if minimum_image(pos[j] - xi, l, inv).length_squared() < reach * reach {
                                js.push(j as u32);
                            }
                        }
                    }
                }
            }
            js.sort_unstable();
            pairs.extend(js.iter().map(|&j| [i as u32, j]));
        }
        // the list keeps its capacity for the run: no slack beyond its pairs
        pairs.shrink_to_fit();
        self.lost_states += self.contacts.install(n, pairs, &carry) as u64;
        self.ref_pos.clone_from(&self.particles.pos);
        self.branch = vec![DVec3::ZERO; self.contacts.len()];
    }
}
