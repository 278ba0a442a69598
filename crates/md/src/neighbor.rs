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

/// The binning of a list build: bins per dimension, their widths, and the stencil's reach in bins
/// (or, along a dimension of one bin, in periodic images).
struct Grid {
    nb: [usize; 3],
    reach: [i32; 3],
    width: [f64; 3],
    rcs: f64,
}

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
            let nb = self.grid(&sys.bx, sys.len())?.nb;
            if nb.iter().any(|&n| n >= 3) {
                let cell = cell_indices(&sys.bx, &sys.x, nb);
                let (order, _) = counting_sort(&cell, nb[0] * nb[1] * nb[2]);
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

    /// The bins for `n` atoms in `bx`: per dimension, bins at least half of cutoff + skin wide
    /// (as LAMMPS bins), visited ±2 around an atom's own; a dimension too short for five bins
    /// takes bins a whole cutoff + skin wide (±1, at least three), and one shorter still a single
    /// bin whose neighbours come from the periodic images.
    fn grid(&self, bx: &SimBox, n: usize) -> Result<Grid, MdError> {
        let rcs = self.cutoff + self.skin;
        if rcs.is_nan() || rcs <= 0.0 {
            return Err(MdError::Invalid(format!("neighbour cutoff {rcs} must be positive")));
        }
        let w = bx.widths();
        let mut nb = [1usize; 3];
        for d in 0..3 {
            if w[d].is_nan() || w[d] <= 0.0 {
                return Err(MdError::Invalid(format!("box length {} along {} must be positive", w[d], "xyz".as_bytes()[d] as char)));
            }
            nb[d] = ((2.0 * w[d] / rcs).floor() as usize).clamp(1, 1 << 11);
        }
        // A sparse box (a huge lattice constant, a blown-up NPT box) would get more bins than
        // atoms, up to 2^33 of them: wider bins find the same pairs, so the grid is coarsened to
        // at most 4 bins per atom (dense systems hold ~2 atoms per bin and are not touched).
        let max_bins = (4 * n).max(27);
        while nb.iter().product::<usize>() > max_bins {
            let d = (0..3).max_by_key(|&d| nb[d]).expect("three dimensions");
            nb[d] /= 2;
        }
        let mut reach = [1i32; 3];
        for d in 0..3 {
            // the stencil ±m must not wrap onto itself: 2m + 1 distinct bins, else a wider bin
            let m = |bins: usize| (rcs * bins as f64 / w[d]).ceil() as usize;
            if nb[d] < 2 * m(nb[d]) + 1 {
                nb[d] = ((w[d] / rcs).floor() as usize).min(nb[d]);
            }
            if nb[d] >= 3 && nb[d] > 2 * m(nb[d]) {
                reach[d] = m(nb[d]) as i32;
            } else {
                nb[d] = 1;
                reach[d] = (rcs / bx.len[d]).ceil() as i32;
            }
        }
        Ok(Grid { nb, reach, width: std::array::from_fn(|d| w[d] / nb[d] as f64), rcs })
    }

    fn make_pairs(&mut self) -> Result<(), MdError> {
        let bx = self.box_ref.expect("box set before make_pairs");
        let n = self.x_ref.len();
        let g = self.grid(&bx, n)?;
        let (nb, rcs) = (g.nb, g.rcs);
        check_memory(n, bx.len.iter().product(), rcs).map_err(MdError::Invalid)?;
        let rcs2 = rcs * rcs;
        let x = &self.x_ref;
        // Image table: ±1 along a dimension of bins, ±ceil(rcs/L) along a dimension of one bin.
        let nimg: [i32; 3] = std::array::from_fn(|d| if nb[d] > 1 { 1 } else { g.reach[d] });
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
        let cell = cell_indices(&bx, x, nb);
        let nbins = nb[0] * nb[1] * nb[2];
        let (order, bstart) = counting_sort(&cell, nbins);
        // The stencil, as rows along x: for each (y, z) offset, the x offsets ±kx whose nearest
        // points are within cutoff + skin (the corners of the ±2 cube drop out when bins are wider
        // than half of it). Along x a row's bins are consecutive, so their atoms are one range of
        // the bin-sorted order (or two or three where the row wraps). Every (i, j, image) within
        // reach is then met once from each side, and the half list keeps j > i (and, for j = i,
        // the lexicographically positive image).
        let gap2 = |d: usize, o: i32| {
            let w = if nb[d] > 1 { g.width[d] } else { bx.len[d] };
            let gap = (o.abs() - 1).max(0) as f64 * w;
            gap * gap
        };
        let mut rows: Vec<(i32, i32, i32)> = Vec::new();
        for sz in -g.reach[2]..=g.reach[2] {
            for sy in -g.reach[1]..=g.reach[1] {
                let kx = (0..=g.reach[0]).rev().find(|&ox| gap2(0, ox) + gap2(1, sy) + gap2(2, sz) < rcs2);
                if let Some(kx) = kx {
                    rows.push((sy, sz, kx));
                }
            }
        }
        let wrap = |d: usize, v: i32| -> (usize, i32) {
            let m = nb[d] as i32;
            if v < 0 {
                ((v + m) as usize, -1)
            } else if v >= m {
                ((v - m) as usize, 1)
            } else {
                (v as usize, 0)
            }
        };
        // The stencil of bin `ci` as runs of bins (first, past the last, image code).
        let runs_of = |ci: usize, out: &mut Vec<(u32, u32, u8)>| {
            out.clear();
            let c3 = [ci % nb[0], (ci / nb[0]) % nb[1], ci / (nb[0] * nb[1])];
            for &(sy, sz, kx) in &rows {
                let (cy, iy) = if nb[1] > 1 { wrap(1, c3[1] as i32 + sy) } else { (0, sy) };
                let (cz, iz) = if nb[2] > 1 { wrap(2, c3[2] as i32 + sz) } else { (0, sz) };
                let base = (nb[0] * (cy + nb[1] * cz)) as u32;
                if nb[0] > 1 {
                    let (lo, hi) = (c3[0] as i32 - kx, c3[0] as i32 + kx);
                    let m = nb[0] as i32;
                    for (a, b, ix) in [(lo, hi.min(-1), -1), (lo.max(0), hi.min(m - 1), 0), (lo.max(m), hi, 1)] {
                        if a <= b {
                            // the bins past either end are the first or last ones of the next image
                            let off = -ix * m;
                            out.push((base + (a + off) as u32, base + (b + off) as u32 + 1, code_of([ix, iy, iz])));
                        }
                    }
                } else {
                    for ix in -kx..=kx {
                        out.push((base, base + 1, code_of([ix, iy, iz])));
                    }
                }
            }
        };
        // whether the atoms are in bin order (as `build` leaves them): then a run's atoms ascend
        let sorted = order.iter().enumerate().all(|(k, &j)| k == j);
        let chunks: Vec<(Vec<u32>, Vec<u32>, Vec<u8>)> = (0..n.div_ceil(BUILD_CHUNK))
            .into_par_iter()
            // one chunk per task, so that an idle thread can take any chunk not yet started (the
            // chunks are of equal size, so rayon's order of handing them out matters little here,
            // unlike for the force passes' shrinking blocks)
            .with_max_len(1)
            .map(|ch| {
                let (lo, hi) = (ch * BUILD_CHUNK, ((ch + 1) * BUILD_CHUNK).min(n));
                let mut cnt = Vec::with_capacity(hi - lo);
                let mut js = Vec::new();
                let mut ss = Vec::new();
                let mut runs = Vec::with_capacity(3 * rows.len());
                let mut runs_bin = usize::MAX;
                for i in lo..hi {
                    let before = js.len();
                    let ci = cell[i] as usize;
                    // the atoms are sorted by bin, so consecutive rows share their stencil
                    if ci != runs_bin {
                        runs_of(ci, &mut runs);
                        runs_bin = ci;
                    }
                    let xi = x[i];
                    for &(b0, b1, code) in &runs {
                        let atoms = &order[bstart[b0 as usize]..bstart[b1 as usize]];
                        let (Some(&first), Some(&last)) = (atoms.first(), atoms.last()) else { continue };
                        // a run's atoms ascend when the atoms are sorted by bin: a run wholly
                        // below i holds no pair of row i
                        if sorted && last < i {
                            continue;
                        }
                        let sh = shifts[code as usize];
                        let im = images[code as usize];
                        let self_image_kept = (im[2], im[1], im[0]) > (0, 0, 0);
                        // candidates below i are skipped: all of them where the run starts past
                        // i, by a binary search where the atoms are sorted, else one by one
                        let from = if first > i || !sorted { 0 } else { atoms.partition_point(|&j| j < i) };
                        let atoms = &atoms[from..];
                        // Branch-free: every candidate is written, and the count advances over
                        // those within reach (a branch on the distance mispredicts for ~40 % of
                        // them, which was a third of the build).
                        js.reserve(atoms.len());
                        ss.reserve(atoms.len());
                        let (sj, sc) = (&mut js.spare_capacity_mut()[..atoms.len()], &mut ss.spare_capacity_mut()[..atoms.len()]);
                        let mut kept = 0;
                        for &j in atoms {
                            let d0 = xi[0] - x[j][0] - sh[0];
                            let d1 = xi[1] - x[j][1] - sh[1];
                            let d2 = xi[2] - x[j][2] - sh[2];
                            let within = d0 * d0 + d1 * d1 + d2 * d2 < rcs2;
                            sj[kept].write(j as u32);
                            sc[kept].write(code);
                            kept += (within & ((j > i) | ((j == i) & self_image_kept))) as usize;
                        }
                        // SAFETY: the first `kept` spare slots of both were written just above.
                        unsafe {
                            js.set_len(js.len() + kept);
                            ss.set_len(ss.len() + kept);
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
        let mut acc = 0u32;
        for (cnt, _, _) in &chunks {
            for &c in cnt {
                acc += c;
                self.start.push(acc);
            }
        }
        // the chunks' pairs copied into place in parallel (serial, the copy idled a thread)
        self.j.resize(total, 0);
        self.s.resize(total, 0);
        let mut rest = (&mut self.j[..], &mut self.s[..]);
        let mut parts = Vec::with_capacity(chunks.len());
        for (_, js, ss) in &chunks {
            let (j_here, j_rest) = std::mem::take(&mut rest.0).split_at_mut(js.len());
            let (s_here, s_rest) = std::mem::take(&mut rest.1).split_at_mut(ss.len());
            parts.push((j_here, s_here, js, ss));
            rest = (j_rest, s_rest);
        }
        parts.into_par_iter().for_each(|(jd, sd, js, ss)| {
            jd.copy_from_slice(js);
            sd.copy_from_slice(ss);
        });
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
    x.par_iter()
        .with_min_len(crate::system::PER_ATOM_MIN)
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

/// Stable counting sort: the atom indices in order of increasing key, and where each key's
/// indices start in that order (`nkeys + 1` entries, the last one the length).
fn counting_sort(key: &[u32], nkeys: usize) -> (Vec<usize>, Vec<usize>) {
    let mut start = vec![0usize; nkeys + 1];
    for &k in key {
        start[k as usize + 1] += 1;
    }
    for c in 0..nkeys {
        start[c + 1] += start[c];
    }
    let starts = start.clone();
    let mut out = vec![0usize; key.len()];
    for (i, &k) in key.iter().enumerate() {
        out[start[k as usize]] = i;
        start[k as usize] += 1;
    }
    (out, starts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::{Lattice, LatticeKind};
    use crate::memory::memory_estimate;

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
        assert_eq!(nl.pairs(), brute_pairs(&sys, 4.5).len());
        // small box: brute-force path with several images
        let mut small = Lattice::new(LatticeKind::Fcc, 3.615).build([1, 1, 2], &["Cu".into()], &[63.55]);
        let mut nl = NeighborList::new(4.95, 1.0);
        nl.build(&mut small).unwrap();
        assert_eq!(nl.pairs(), brute_pairs(&small, 5.95).len());
    }

    /// Issue 13: a huge box (lattice constant 1e5 Å) asked for 1024³ cells (4 GB of cell starts);
    /// the grid is now bounded by the atoms, and the pairs are still exactly the brute-force ones.
    #[test]
    fn sparse_huge_box_gets_a_grid_bounded_by_its_atoms() {
        let mut sys = Lattice::new(LatticeKind::B2, 1e5).build([2, 2, 2], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        let mut nl = NeighborList::new(4.5, 1.0);
        let nb = nl.grid(&sys.bx, sys.len()).unwrap().nb;
        assert!(nb.iter().product::<usize>() <= 4 * 16, "{nb:?}");
        nl.build(&mut sys).unwrap();
        assert_eq!(nl.pairs(), 0);
        // and a dense crystal keeps its grid (bins of at least half of 5.5 Å: 57.4 Å / 2.75 Å)
        let dense = Lattice::new(LatticeKind::B2, 2.87).build([20, 20, 20], &["Ni".into(), "Al".into()], &[58.71, 26.982]);
        assert_eq!(nl.grid(&dense.bx, dense.len()).unwrap().nb, [20, 20, 20]);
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

    /// The pairs (i, j, image) within `rc`, i <= j, by brute force over enough images.
    fn brute_pairs(sys: &System, rc: f64) -> std::collections::BTreeSet<(usize, usize, [i32; 3])> {
        let m: [i32; 3] = std::array::from_fn(|d| (rc / sys.bx.len[d]).ceil() as i32);
        let mut set = std::collections::BTreeSet::new();
        for i in 0..sys.len() {
            for j in i..sys.len() {
                for c in -m[2]..=m[2] {
                    for b in -m[1]..=m[1] {
                        for a in -m[0]..=m[0] {
                            if j == i && (c, b, a) <= (0, 0, 0) {
                                continue;
                            }
                            let sh = sys.bx.shift([a, b, c]);
                            let d: [f64; 3] = std::array::from_fn(|k| sys.x[i][k] - sys.x[j][k] - sh[k]);
                            if d.iter().map(|v| v * v).sum::<f64>() < rc * rc {
                                set.insert((i, j, [a, b, c]));
                            }
                        }
                    }
                }
            }
        }
        set
    }

    /// Random atoms in boxes from 0.6 to 6 times cutoff + skin along each axis: every binning
    /// (one bin with several images, bins of a whole cutoff + skin visited ±1, bins of half of it
    /// visited ±2 with the far corners dropped), atoms sorted by bin or left in their order. The
    /// list must be exactly the brute-force set of (i, j, image), each once with j >= i.
    #[test]
    fn every_binning_lists_exactly_the_brute_force_pairs() {
        let rcs = 5.5;
        let mut seed = 7u64;
        let mut uniform = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        // (box / (cutoff + skin), most atoms): the grids are [1, 1, 1] (images ±2, ±1, ±1),
        // [5, 6, 1], [9, 1, 12], [1, 5, 7], [12, 10, 8], and for the sparse box (40 atoms, at
        // most 160 bins) [6, 6, 3], with bins of a whole cutoff + skin and a ±1 stencil
        let shapes = [
            ([0.6, 1.5, 2.3], 400),
            ([2.6, 3.1, 1.2], 400),
            ([4.7, 0.8, 6.0], 400),
            ([2.05, 2.55, 3.9], 400),
            ([6.0, 5.2, 4.4], 400),
            ([6.0, 6.0, 6.0], 40),
        ];
        for (k, &(f, most)) in shapes.iter().enumerate() {
            for sort in [true, false] {
                let len: [f64; 3] = std::array::from_fn(|d| f[d] * rcs);
                let vol: f64 = len.iter().product();
                // a solid's density (0.085 Å⁻³) where the brute force stays small, else sparser
                let n = ((0.085 * vol) as usize).clamp(2, most);
                let mut sys = System::new(SimBox::orthogonal([0.0; 3], len), vec!["Ni".into()], vec![58.71]);
                for _ in 0..n {
                    let p = [uniform() * len[0], uniform() * len[1], uniform() * len[2]];
                    sys.push(0, p);
                }
                let mut nl = NeighborList::new(rcs - 1.0, 1.0);
                nl.sort = sort;
                nl.build(&mut sys).unwrap();
                let mut got = std::collections::BTreeSet::new();
                for i in 0..sys.len() {
                    for p in nl.start[i] as usize..nl.start[i + 1] as usize {
                        let j = nl.j[p] as usize;
                        assert!(j >= i, "shape {k}: pair ({i}, {j}) in the lower row");
                        assert!(got.insert((i, j, nl.images[nl.s[p] as usize])), "shape {k}: pair ({i}, {j}) listed twice");
                    }
                }
                let want = brute_pairs(&sys, rcs);
                assert!(!want.is_empty(), "shape {k}: no pairs to test");
                assert_eq!(got, want, "shape {k} (grid {:?}, sorted {sort})", nl.grid(&sys.bx, n).unwrap().nb);
            }
        }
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
        // x (5.74 Å) and y (8.61 Å) are too short for three bins of 5.5 Å; z has nine of 2.87 Å
        assert_eq!(nl.grid(&sys.bx, sys.len()).unwrap().nb, [1, 1, 9]);
        assert_eq!(nl.pairs(), brute_pairs(&sys, 5.5).len());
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
