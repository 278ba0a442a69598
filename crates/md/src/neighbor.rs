//! Cell lists and Verlet neighbour lists.
//!
//! A half list: every pair (i, j, image) with |r| < cutoff + skin appears once, in the list of
//! the lower index i (j > i; a self-image pair j = i is kept for one of its two image signs).
//! The list is flat (CSR: `start`, `j`, `s`); `s` is an image code whose lattice translation is
//! looked up in a 27-entry (or, for boxes thinner than cutoff + skin, larger) table, so the
//! separation is d = x_i − x_j − S[s]. Building wraps the atoms into the box and sorts them by
//! cell (a stable counting sort), so neighbours are near in memory. The list is rebuilt when an
//! atom has moved more than half the skin since the last build (or the box has changed by as
//! much). Since j > i in every pair, the writes a row makes go to atoms at or after it; the
//! largest j of each row (`row_max_j`) bounds them, which the threaded force kernel uses to size
//! the buffers of the writes that leave a block of rows.

use crate::memory::check_memory;
use crate::system::{SimBox, System};
use crate::MdError;
use rayon::prelude::*;

const BUILD_CHUNK: usize = 512;

#[derive(Debug, Clone, Default)]
pub struct NeighborList {
    pub cutoff: f64,
    pub skin: f64,
    /// CSR row starts, length N + 1.
    pub start: Vec<u32>,
    pub j: Vec<u32>,
    pub s: Vec<u8>,
    /// Image (in box lengths) of each code.
    pub images: Vec<[i32; 3]>,
    /// Wrapped positions and box at the last build.
    pub x_ref: Vec<[f64; 3]>,
    pub box_ref: Option<SimBox>,
    /// Largest j in each row (i itself for a row without pairs).
    pub row_max_j: Vec<u32>,
    /// Number of builds so far.
    pub builds: u64,
    /// Whether the last build sorted the atoms.
    pub sort: bool,
    max_image: i32,
}

impl NeighborList {
    pub fn new(cutoff: f64, skin: f64) -> Self {
        NeighborList { cutoff, skin, sort: true, ..Default::default() }
    }

    pub fn pairs(&self) -> usize {
        self.j.len()
    }

    /// Wraps and (if `sort`) spatially sorts the atoms, then builds the list.
    pub fn build(&mut self, sys: &mut System) -> Result<(), MdError> {
        sys.wrap_all();
        if self.sort {
            let (nc, _) = self.grid(&sys.bx, sys.len())?;
            if nc.iter().any(|&n| n >= 3) {
                let cell = cell_indices(&sys.bx, &sys.x, nc);
                let order = counting_sort(&cell, nc[0] * nc[1] * nc[2]);
                sys.permute(&order);
            }
        }
        self.x_ref = sys.x.clone();
        self.box_ref = Some(sys.bx);
        self.make_pairs()?;
        self.builds += 1;
        Ok(())
    }

    /// Rebuilds the pairs from the stored reference positions and box (used on restart from a
    /// checkpoint, so that the list, and hence the summation order, is exactly the original).
    pub fn restore(&mut self, x_ref: Vec<[f64; 3]>, box_ref: SimBox) -> Result<(), MdError> {
        self.x_ref = x_ref;
        self.box_ref = Some(box_ref);
        self.make_pairs()
    }

    /// Cells per dimension (each at least cutoff + skin wide) for `n` atoms in `bx`.
    fn grid(&self, bx: &SimBox, n: usize) -> Result<([usize; 3], f64), MdError> {
        let rcs = self.cutoff + self.skin;
        if rcs.is_nan() || rcs <= 0.0 {
            return Err(MdError::Invalid(format!("neighbour cutoff {rcs} must be positive")));
        }
        let w = bx.widths();
        let mut nc = [1usize; 3];
        for d in 0..3 {
            if w[d].is_nan() || w[d] <= 0.0 {
                return Err(MdError::Invalid(format!("box length {} along {} must be positive", w[d], "xyz".as_bytes()[d] as char)));
            }
            nc[d] = ((w[d] / rcs).floor() as usize).clamp(1, 1 << 10);
            // fewer than 3 cells cannot use the ±1 stencil with wrap-around: one cell, and the
            // neighbours along d come from the periodic images instead
            if nc[d] < 3 {
                nc[d] = 1;
            }
        }
        // A sparse box (a huge lattice constant, a blown-up NPT box) would get more cells than
        // atoms, up to 2^30 of them: wider cells find the same pairs, so the grid is coarsened to
        // at most 4 cells per atom (dense systems hold ~20 atoms per cell and are not touched).
        let max_cells = (4 * n).max(27);
        while nc.iter().product::<usize>() > max_cells {
            let d = (0..3).max_by_key(|&d| nc[d]).expect("three dimensions");
            nc[d] = if nc[d] / 2 >= 3 { nc[d] / 2 } else { 1 };
        }
        Ok((nc, rcs))
    }

    fn make_pairs(&mut self) -> Result<(), MdError> {
        let bx = self.box_ref.expect("box set before make_pairs");
        let n = self.x_ref.len();
        let (nc, rcs) = self.grid(&bx, n)?;
        check_memory(n, bx.len.iter().product(), rcs).map_err(MdError::Invalid)?;
        let rcs2 = rcs * rcs;
        let x = &self.x_ref;
        // Image table: ±1 along a dimension with a cell stencil, ±ceil(rcs/L) along a dimension
        // of one cell.
        let nimg: [i32; 3] = std::array::from_fn(|d| if nc[d] >= 3 { 1 } else { (rcs / bx.len[d]).ceil() as i32 });
        let count = nimg.iter().map(|&m| 2 * m as usize + 1).product::<usize>();
        if count > 255 {
            return Err(MdError::Invalid(format!(
                "box {:?} is too small for cutoff + skin = {rcs} Å (needs more than 255 periodic images)",
                bx.len
            )));
        }
        self.max_image = *nimg.iter().max().unwrap();
        let mut images = Vec::with_capacity(count);
        for c in -nimg[2]..=nimg[2] {
            for b in -nimg[1]..=nimg[1] {
                for a in -nimg[0]..=nimg[0] {
                    images.push([a, b, c]);
                }
            }
        }
        let code_of = |im: [i32; 3]| -> u8 {
            let w = [2 * nimg[0] + 1, 2 * nimg[1] + 1];
            ((im[0] + nimg[0]) + w[0] * ((im[1] + nimg[1]) + w[1] * (im[2] + nimg[2]))) as u8
        };
        let shifts: Vec<[f64; 3]> = images.iter().map(|&im| bx.shift(im)).collect();
        let cell = cell_indices(&bx, x, nc);
        let ncell = nc[0] * nc[1] * nc[2];
        let order = counting_sort(&cell, ncell);
        let mut cstart = vec![0u32; ncell + 1];
        for &c in &cell {
            cstart[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            cstart[c + 1] += cstart[c];
        }
        let idx = |c: [usize; 3]| c[0] + nc[0] * (c[1] + nc[1] * c[2]);
        // Per dimension, the (cell offset or image) steps to visit: a stencil dimension steps
        // over the neighbouring cells (wrapping with image ±1); a one-cell dimension over its
        // images. Every (i, j, image) within reach is then met once from each side, and the
        // half list keeps j > i (and, for j = i, the lexicographically positive image).
        let steps: [Vec<i32>; 3] = std::array::from_fn(|d| (-nimg[d]..=nimg[d]).collect());
        let chunks: Vec<(Vec<u32>, Vec<u32>, Vec<u8>)> = (0..n.div_ceil(BUILD_CHUNK))
            .into_par_iter()
            .map(|ch| {
                let (lo, hi) = (ch * BUILD_CHUNK, ((ch + 1) * BUILD_CHUNK).min(n));
                let mut cnt = Vec::with_capacity(hi - lo);
                let mut js = Vec::new();
                let mut ss = Vec::new();
                for i in lo..hi {
                    let before = js.len();
                    let ci = cell[i] as usize;
                    let c3 = [ci % nc[0], (ci / nc[0]) % nc[1], ci / (nc[0] * nc[1])];
                    let xi = x[i];
                    for &sz in &steps[2] {
                        for &sy in &steps[1] {
                            for &sx in &steps[0] {
                                let off = [sx, sy, sz];
                                let mut cc = [0usize; 3];
                                let mut im = [0i32; 3];
                                for d in 0..3 {
                                    if nc[d] >= 3 {
                                        let v = c3[d] as i32 + off[d];
                                        if v < 0 {
                                            cc[d] = (v + nc[d] as i32) as usize;
                                            im[d] = -1;
                                        } else if v >= nc[d] as i32 {
                                            cc[d] = (v - nc[d] as i32) as usize;
                                            im[d] = 1;
                                        } else {
                                            cc[d] = v as usize;
                                        }
                                    } else {
                                        cc[d] = 0;
                                        im[d] = off[d];
                                    }
                                }
                                let code = code_of(im);
                                let sh = shifts[code as usize];
                                let self_image_kept = (im[2], im[1], im[0]) > (0, 0, 0);
                                let c = idx(cc);
                                for &j in &order[cstart[c] as usize..cstart[c + 1] as usize] {
                                    if j < i || (j == i && !self_image_kept) {
                                        continue;
                                    }
                                    let d0 = xi[0] - x[j][0] - sh[0];
                                    let d1 = xi[1] - x[j][1] - sh[1];
                                    let d2 = xi[2] - x[j][2] - sh[2];
                                    if d0 * d0 + d1 * d1 + d2 * d2 < rcs2 {
                                        js.push(j as u32);
                                        ss.push(code);
                                    }
                                }
                            }
                        }
                    }
                    cnt.push((js.len() - before) as u32);
                }
                (cnt, js, ss)
            })
            .collect();
        let total: usize = chunks.iter().map(|c| c.1.len()).sum();
        if total >= u32::MAX as usize {
            return Err(MdError::Invalid(format!("{total} neighbour pairs: more than the list can index")));
        }
        self.start.clear();
        self.start.reserve(n + 1);
        self.start.push(0);
        self.j.clear();
        self.j.reserve(total);
        self.s.clear();
        self.s.reserve(total);
        let mut acc = 0u32;
        for (cnt, js, ss) in chunks {
            for c in cnt {
                acc += c;
                self.start.push(acc);
            }
            self.j.extend_from_slice(&js);
            self.s.extend_from_slice(&ss);
        }
        self.images = images;
        self.row_max_j = (0..n)
            .into_par_iter()
            .map(|i| self.j[self.start[i] as usize..self.start[i + 1] as usize].iter().copied().max().unwrap_or(i as u32).max(i as u32))
            .collect();
        Ok(())
    }

    /// Lattice translations of the image codes for the current box.
    pub fn shift_table(&self, bx: &SimBox) -> Vec<[f64; 3]> {
        self.images.iter().map(|&im| bx.shift(im)).collect()
    }

    /// True when an atom has moved more than half the skin since the last build, or the box has
    /// changed enough to bring an unlisted image within the cutoff.
    pub fn needs_rebuild(&self, sys: &System) -> bool {
        let Some(bref) = self.box_ref else { return true };
        if self.x_ref.len() != sys.len() {
            return true;
        }
        let maxd2 = sys
            .x
            .par_iter()
            .with_min_len(4096)
            .zip(self.x_ref.par_iter())
            .map(|(a, b)| {
                let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            })
            .reduce(|| 0.0, f64::max);
        let mut dl2 = 0.0;
        for d in 0..3 {
            let dl = (sys.bx.len[d] - bref.len[d]) * self.max_image as f64;
            dl2 += dl * dl;
        }
        2.0 * maxd2.sqrt() + dl2.sqrt() > self.skin
    }
}

fn cell_indices(bx: &SimBox, x: &[[f64; 3]], nc: [usize; 3]) -> Vec<u32> {
    x.iter()
        .map(|p| {
            let s = bx.to_frac(*p);
            let mut c = [0usize; 3];
            for d in 0..3 {
                let v = (s[d] * nc[d] as f64).floor();
                c[d] = (v.max(0.0) as usize).min(nc[d] - 1);
            }
            (c[0] + nc[0] * (c[1] + nc[1] * c[2])) as u32
        })
        .collect()
}

/// Stable counting sort: the atom indices in order of increasing key.
fn counting_sort(key: &[u32], nkeys: usize) -> Vec<usize> {
    let mut start = vec![0usize; nkeys + 1];
    for &k in key {
        start[k as usize + 1] += 1;
    }
    for c in 0..nkeys {
        start[c + 1] += start[c];
    }
    let mut out = vec![0usize; key.len()];
    for (i, &k) in key.iter().enumerate() {
        out[start[k as usize]] = i;
        start[k as usize] += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::{Lattice, LatticeKind};
    use crate::memory::memory_estimate;

    fn brute_count(sys: &System, rc: f64) -> usize {
        // All pairs (i<j) and self images within rc, over enough images.
        let n = sys.len();
        let m = [(rc / sys.bx.len[0]).ceil() as i32, (rc / sys.bx.len[1]).ceil() as i32, (rc / sys.bx.len[2]).ceil() as i32];
        let mut c = 0;
        for i in 0..n {
            for j in i..n {
                for a in -m[0]..=m[0] {
                    for b in -m[1]..=m[1] {
                        for k in -m[2]..=m[2] {
                            if j == i && (k, b, a) <= (0, 0, 0) {
                                continue;
                            }
                            let s = sys.bx.shift([a, b, k]);
                            let d = [sys.x[i][0] - sys.x[j][0] - s[0], sys.x[i][1] - sys.x[j][1] - s[1], sys.x[i][2] - sys.x[j][2] - s[2]];
                            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < rc * rc {
                                c += 1;
                            }
                        }
                    }
                }
            }
        }
        c
    }

    #[test]
    fn cell_list_finds_every_pair() {
        let mut sys = Lattice::new(LatticeKind::B2, 2.87).build([5, 5, 5], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        // jitter
        for (k, x) in sys.x.iter_mut().enumerate() {
            x[0] += 0.1 * (k as f64).sin();
            x[1] += 0.1 * (2.0 * k as f64).cos();
        }
        let mut nl = NeighborList::new(3.5, 1.0);
        nl.build(&mut sys).unwrap();
        assert_eq!(nl.pairs(), brute_count(&sys, 4.5));
        // small box: brute-force path with several images
        let mut small = Lattice::new(LatticeKind::Fcc, 3.615).build([1, 1, 2], &["Cu".into()], &[63.55]);
        let mut nl = NeighborList::new(4.95, 1.0);
        nl.build(&mut small).unwrap();
        assert_eq!(nl.pairs(), brute_count(&small, 5.95));
    }

    /// Issue 13: a huge box (lattice constant 1e5 Å) asked for 1024³ cells (4 GB of cell starts);
    /// the grid is now bounded by the atoms, and the pairs are still exactly the brute-force ones.
    #[test]
    fn sparse_huge_box_gets_a_grid_bounded_by_its_atoms() {
        let mut sys = Lattice::new(LatticeKind::B2, 1e5).build([2, 2, 2], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        let mut nl = NeighborList::new(4.5, 1.0);
        let (nc, _) = nl.grid(&sys.bx, sys.len()).unwrap();
        assert!(nc.iter().product::<usize>() <= 4 * 16, "{nc:?}");
        nl.build(&mut sys).unwrap();
        assert_eq!(nl.pairs(), 0);
        // and a dense crystal keeps its grid (8 cells of 2.87·20/6.5 Å along each axis)
        let dense = Lattice::new(LatticeKind::B2, 2.87).build([20, 20, 20], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        assert_eq!(nl.grid(&dense.bx, dense.len()).unwrap().0, [10, 10, 10]);
    }

    /// A tiny lattice constant puts thousands of atoms inside one cutoff sphere: the pair list
    /// would need terabytes; it is refused with the estimate instead of aborting.
    #[test]
    fn overlapping_atoms_are_refused_by_the_memory_estimate() {
        let mut sys = Lattice::new(LatticeKind::B2, 0.01).build([20, 20, 20], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        let e = NeighborList::new(4.5, 1.0).build(&mut sys).unwrap_err().to_string();
        assert!(e.contains("16000 atoms") && e.contains("SINTERSCALE_MEMORY_LIMIT"), "{e}");
        // the estimate of the 16k-atom benchmark: 68.3 pairs per atom (0.0845 Å⁻³ · (4/3)π 7.28³ / 2)
        // at 15 B each, plus 512 B: ~1.54 kB per atom
        let (a, p) = memory_estimate(16000, 16000.0 / 0.0845, 7.28);
        assert!(((a + p) / 16000.0 - 1536.0).abs() < 10.0, "{}", (a + p) / 16000.0);
    }

    /// A slab (a bicrystal's shape): too thin for a cell stencil along x and y, long along z.
    /// The list must hold exactly the brute-force pairs with their images, each once, j >= i.
    #[test]
    fn thin_box_uses_images_and_finds_every_pair() {
        let mut sys = Lattice::new(LatticeKind::B2, 2.87).build([2, 3, 9], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        for (k, x) in sys.x.iter_mut().enumerate() {
            x[0] += 0.15 * (k as f64).sin();
            x[2] += 0.15 * (3.0 * k as f64).cos();
        }
        let mut nl = NeighborList::new(4.5, 1.0);
        nl.build(&mut sys).unwrap();
        assert_eq!(nl.grid(&sys.bx, sys.len()).unwrap().0, [1, 1, 4]);
        assert_eq!(nl.pairs(), brute_count(&sys, 5.5));
        let shifts = nl.shift_table(&sys.bx);
        let mut seen = std::collections::HashSet::new();
        for i in 0..sys.len() {
            for k in nl.start[i] as usize..nl.start[i + 1] as usize {
                let (j, sh) = (nl.j[k] as usize, shifts[nl.s[k] as usize]);
                assert!(j >= i);
                let d: [f64; 3] = std::array::from_fn(|a| sys.x[i][a] - sys.x[j][a] - sh[a]);
                assert!(d.iter().map(|v| v * v).sum::<f64>() < 5.5 * 5.5);
                assert!(seen.insert((i, j, nl.s[k])), "pair ({i}, {j}) image {} listed twice", nl.s[k]);
            }
        }
    }
}
