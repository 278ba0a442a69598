//! The EAM force kernel.
//!
//! (Over 600 lines on purpose: the scalar and the blocked kernels share the table layout and the
//! per-thread buffers defined here, and must change together.)
//!
//! Three passes over the half neighbour list, as LAMMPS's `PairEAM::compute`: densities ρ̄_i,
//! embedding F(ρ̄_i) and F'(ρ̄_i), then pair forces ψ' = F'_i ρ'_j + F'_j ρ'_i + φ'. Lookups are
//! LAMMPS's: p = r/dr + 1, m = min(trunc p, nr − 1), u = min(p − m, 1); F continues linearly
//! beyond ρ_max; pairs count iff r² < rc².
//!
//! Tables are by element (a simulation type maps to its element): the density pass reads, per
//! interval m, the value coefficients of every element's ρ from one shared record (one 64-byte
//! line for two elements); the force pass one 128-byte block per ordered element pair (e_i, e_j)
//! and interval (ρ'_{e_i}, ρ'_{e_j}, (rφ)' and rφ).
//!
//! Parallelism and determinism: the rows are split into a fixed set of blocks of whole chunks
//! (`row_blocks`, a function of the atom count and the list, never of the thread count),
//! shrinking towards the end and taken in order by whichever thread is free. A row adds its
//! pair's share into j directly when j lies in its own block, and into the block's spill segment
//! otherwise; a second pass adds the spill segments into the atoms in
//! block order. Every sum is thus formed in one order for any number of threads, and energies and
//! virials are summed per fixed chunk of atoms and then over chunks in order, so the results are
//! bit-for-bit identical for any number of threads.

use crate::eam::EamTables;
use crate::neighbor::NeighborList;
use crate::system::System;
use crate::MdError;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Atoms per chunk for partial sums (fixed: independent of the thread count).
pub const CHUNK: usize = 256;

/// Most blocks of rows a force pass is split into (see `row_blocks`).
const BLOCKS: usize = 24;

/// Pairs per block of a row's two-sweep evaluation.
const SWEEP: usize = 64;

#[inline(always)]
fn prefetch(p: *const i8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint; any address is allowed.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, Default)]
struct Line8([f64; 8]);

#[repr(C, align(128))]
#[derive(Clone, Copy, Debug, Default)]
struct Line16([f64; 16]);

/// An EAM potential bound to the simulation's types.
#[derive(Debug, Clone)]
pub struct Eam {
    pub tables: EamTables,
    /// Element index of each simulation type (private: the kernel indexes its tables with it
    /// unchecked, so it is fixed by `new`, which checked it).
    type_elem: Vec<usize>,
    /// Elements and their ordered pairs (the tables' index is by element).
    ne: usize,
    nee: usize,
    nr: usize,
    nrho: usize,
    rdr: f64,
    rdrho: f64,
    rhomax: f64,
    cutsq: f64,
    emb: Vec<Line8>,
    /// ρ_e's value coefficients, 4 per element and interval, all elements of an interval
    /// together (one 64-byte line for two elements, shared by every pair: 640 kB for the
    /// 10,000-point Ni–Al file, within L2, where the per-pair lines were 2.5 MB).
    rho_tab: Vec<Line8>,
    frc_tab: Vec<Line16>,
}

/// What a force evaluation returns besides the forces (written into `System::f`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ForceOutput {
    /// Potential energy, eV (when energy was requested).
    pub energy: f64,
    /// Virial Σ_pairs d_a d_b f/r, eV: xx, yy, zz, xy, xz, yz (when requested).
    pub virial: [f64; 6],
}

/// Scratch arrays reused between evaluations.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    pub rho: Vec<f64>,
    pub fp: Vec<f64>,
    /// Density and force contributions that rows write to atoms beyond their block.
    spill_rho: Vec<f64>,
    spill_f: Vec<[f64; 3]>,
    /// The pairs within the cutoff, found by the density pass for the force pass: row i's are
    /// `near_j/near_s[start_i .. start_i + near_len[i]]` (in list order, at the list's own row
    /// starts), so the force pass neither recomputes nor rejects the pairs in the skin (a third
    /// of the list), and its sums keep the list's order.
    near_j: Vec<u32>,
    near_s: Vec<u8>,
    near_len: Vec<u32>,
    /// Each atom's element (the tables are by element).
    elem: Vec<u32>,
}

/// Rows per block (whole chunks): the unit of parallel work of a force pass.
#[derive(Debug, Clone, Copy)]
struct RowBlock {
    /// The block's atoms (and rows) lo..hi.
    lo: usize,
    hi: usize,
    /// The atoms hi..end that its rows may write (j of any pair of its rows <= end − 1).
    end: usize,
    /// Offset of its spill segment (length end − hi).
    off: usize,
}

/// Chunk boundaries of the blocks: at most `BLOCKS` blocks of whole chunks, shrinking towards the
/// end (block b ends at the fraction 1 − (1 − (b+1)/nb)² of the chunks, the last ones a chunk
/// each). The threads take the blocks in order (`for_each_block`), so the last to finish are the
/// shortest and a thread that runs out of work waits at most a short block for the other. A
/// function of the chunk count only, never of the thread count.
fn block_bounds(nchunks: usize) -> Vec<usize> {
    let nb = nchunks.min(BLOCKS);
    let mut out = vec![0];
    // b = nb gives u = 0, so the last bound is nchunks; rounding merges blocks of under a chunk
    for b in 1..=nb {
        let u = 1.0 - b as f64 / nb as f64;
        let c = (nchunks as f64 * (1.0 - u * u)).round() as usize;
        if c > *out.last().expect("starts at 0") {
            out.push(c);
        }
    }
    out
}

/// The fixed partition of the rows into blocks (`block_bounds`), a function of the atom count
/// and the list only, never of the thread count.
fn row_blocks(n: usize, nl: &NeighborList) -> Vec<RowBlock> {
    let bounds = block_bounds(n.div_ceil(CHUNK));
    let mut out = Vec::with_capacity(bounds.len());
    let mut off = 0;
    for w in bounds.windows(2) {
        let (lo, hi) = ((w[0] * CHUNK).min(n), (w[1] * CHUNK).min(n));
        let end = nl.row_max_j[lo..hi].iter().map(|&j| j as usize + 1).max().unwrap_or(hi).max(hi);
        out.push(RowBlock { lo, hi, end, off });
        off += end - hi;
    }
    out
}

/// Runs `f` on every block, each taken in index order by whichever thread is free next (a shared
/// counter): the blocks shrink towards the end, so the pass ends on short blocks. (A `par_iter`
/// hands out halves of the range first, and its last blocks to finish could be long ones.)
/// Which thread runs a block changes no sum: each block writes only its own rows and spill.
fn for_each_block(blocks: &[RowBlock], f: impl Fn(&RowBlock) + Sync) {
    let next = AtomicUsize::new(0);
    let run = || loop {
        let k = next.fetch_add(1, Ordering::Relaxed);
        let Some(b) = blocks.get(k) else { break };
        f(b);
    };
    let workers = rayon::current_num_threads().min(blocks.len());
    if workers <= 1 {
        run();
    } else {
        (0..workers).into_par_iter().with_max_len(1).for_each(|_| run());
    }
}

/// Adds every block's spill segment into the atoms it covers, chunk by chunk in parallel and, for
/// each atom, in block order (so the sums do not depend on the thread count).
fn add_spills<T: Copy + Send + Sync>(dst: &mut [T], spill: &[T], blocks: &[RowBlock], add: impl Fn(&mut T, T) + Sync) {
    dst.par_chunks_mut(CHUNK).enumerate().for_each(|(c, d)| {
        let (c0, c1) = (c * CHUNK, c * CHUNK + d.len());
        for b in blocks {
            let (s0, s1) = (b.hi.max(c0), b.end.min(c1));
            for j in s0..s1 {
                add(&mut d[j - c0], spill[b.off + j - b.hi]);
            }
        }
    });
}

/// A row's run of pairs between its two sweeps: distances and table indices, then lookups. One
/// per block of rows, not per row (zeroing these 3 kB for every row cost 4 % of a step).
struct Sweep {
    j: [u32; SWEEP],
    t: [u32; SWEEP],
    u: [u32; SWEEP],
    p: [f64; SWEEP],
    r: [f64; SWEEP],
    d: [[f64; 3]; SWEEP],
}

impl Sweep {
    fn new() -> Sweep {
        Sweep { j: [0; SWEEP], t: [0; SWEEP], u: [0; SWEEP], p: [0.0; SWEEP], r: [0.0; SWEEP], d: [[0.0; 3]; SWEEP] }
    }
}

#[derive(Clone, Copy)]
struct SyncPtr<T>(*mut T);
unsafe impl<T> Send for SyncPtr<T> {}
unsafe impl<T> Sync for SyncPtr<T> {}
impl<T> SyncPtr<T> {
    #[inline(always)]
    fn get(self) -> *mut T {
        self.0
    }
}

impl Eam {
    /// The element index of each simulation type.
    pub fn type_elem(&self) -> &[usize] {
        &self.type_elem
    }

    /// Binds the tables to simulation types: `type_elem[t]` is the element of type t.
    pub fn new(tables: EamTables, type_elem: Vec<usize>) -> Result<Eam, MdError> {
        let ne = tables.elements.len();
        if let Some(&bad) = type_elem.iter().find(|&&e| e >= ne) {
            return Err(MdError::Invalid(format!("element index {bad} out of range ({ne} elements)")));
        }
        let nt = type_elem.len();
        let ne = tables.elements.len();
        let (nr, nrho) = (tables.nr, tables.nrho);
        let intervals = tables.cut / tables.dr + 2.0;
        if intervals.is_nan() || intervals >= i32::MAX as f64 || nr >= i32::MAX as usize {
            return Err(MdError::Invalid(format!(
                "potential tables too fine: cutoff {} Å over dr = {} Å is more than 2^31 intervals",
                tables.cut, tables.dr
            )));
        }
        let mut emb = vec![Line8::default(); nt * (nrho + 1)];
        for (t, &e) in type_elem.iter().enumerate() {
            for m in 1..=nrho {
                let c = tables.frho[e][m];
                emb[t * (nrho + 1) + m].0[..7].copy_from_slice(&c);
            }
        }
        // Tables by element, not by simulation type: a bicrystal's grain B has its own types for
        // the same two elements, and per type pair its tables were 4x larger (30 MB for Ni–Al).
        if (nr + 1).checked_mul(16 * ne * ne).is_none_or(|w| w >= u32::MAX as usize) {
            return Err(MdError::Invalid(format!("potential tables too large: {nr} points for {ne} elements")));
        }
        let nee = ne * ne;
        let mut rho_tab = vec![Line8::default(); ((nr + 1) * ne).div_ceil(2)];
        {
            // SAFETY (of the view): Line8 is 8 f64s, repr(C); the view covers the Vec exactly.
            let flat = unsafe { std::slice::from_raw_parts_mut(rho_tab.as_mut_ptr() as *mut f64, rho_tab.len() * 8) };
            for e in 0..ne {
                for m in 1..=nr {
                    let o = (m * ne + e) * 4;
                    flat[o..o + 4].copy_from_slice(&tables.rhor[e][m][3..7]);
                }
            }
        }
        let mut frc_tab = vec![Line16::default(); nee * (nr + 1)];
        for ei in 0..ne {
            for ej in 0..ne {
                let tt = ei * ne + ej;
                let z = EamTables::z2r_index(ei, ej);
                for m in 1..=nr {
                    let (ri, rj, zc) = (tables.rhor[ei][m], tables.rhor[ej][m], tables.z2r[z][m]);
                    let f = &mut frc_tab[m * nee + tt].0;
                    f[0..3].copy_from_slice(&ri[0..3]); // rhoip
                    f[3..6].copy_from_slice(&rj[0..3]); // rhojp
                    f[6..9].copy_from_slice(&zc[0..3]); // z2p
                    f[9..13].copy_from_slice(&zc[3..7]); // z2
                }
            }
        }
        Ok(Eam {
            ne,
            nee,
            nr,
            nrho,
            rdr: 1.0 / tables.dr,
            rdrho: 1.0 / tables.drho,
            rhomax: tables.rhomax,
            cutsq: tables.cut * tables.cut,
            tables,
            type_elem,
            emb,
            rho_tab,
            frc_tab,
        })
    }

    /// Binds by element names (simulation type t has species `names[t]`).
    pub fn for_species(tables: EamTables, names: &[String]) -> Result<Eam, MdError> {
        let map = tables.map_elements(names)?;
        Eam::new(tables, map)
    }

    pub fn cutoff(&self) -> f64 {
        self.tables.cut
    }

    /// Embedding energy and derivative at density rho for type t.
    #[inline(always)]
    fn embed(&self, t: usize, rho: f64) -> (f64, f64) {
        let mut p = rho * self.rdrho + 1.0;
        let m = (p as usize).clamp(1, self.nrho - 1);
        p -= m as f64;
        p = p.min(1.0);
        // SAFETY: t < nt and 1 <= m <= nrho - 1 index inside emb.
        let c = unsafe { &self.emb.get_unchecked(t * (self.nrho + 1) + m).0 };
        let fp = (c[0] * p + c[1]) * p + c[2];
        let mut phi = ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
        if rho > self.rhomax {
            phi += fp * (rho - self.rhomax);
        }
        (phi, fp)
    }

    /// Table interval m and fraction p of a distance (LAMMPS's lookup, with the same values).
    ///
    /// # Safety
    /// 0 <= r < cutoff: the callers test rsq < cutsq first (false for NaN), and `new` checked
    /// that cutoff/dr + 1 fits an i32. The plain truncating conversion and the comparison (in
    /// place of `as usize` and `f64::min`, which handle NaN and overflow) save ~10 % of a step.
    #[inline(always)]
    unsafe fn lookup(&self, r: f64) -> (usize, f64) {
        let mut p = r * self.rdr + 1.0;
        // SAFETY: 1 <= p <= cutoff/dr + 1 < i32::MAX (the caller's contract).
        let m = unsafe { p.to_int_unchecked::<i32>() }.min(self.nr as i32 - 1);
        p -= m as f64;
        (m as usize, if p < 1.0 { p } else { 1.0 })
    }

    /// Forces into `sys.f`; energy and virial when `ev`. The list must be current.
    pub fn compute(&self, sys: &mut System, nl: &mut NeighborList, ws: &mut Workspace, ev: bool) -> ForceOutput {
        if ev {
            self.compute_impl::<true>(sys, nl, ws)
        } else {
            self.compute_impl::<false>(sys, nl, ws)
        }
    }

    fn compute_impl<const EV: bool>(&self, sys: &mut System, nl: &NeighborList, ws: &mut Workspace) -> ForceOutput {
        let n = sys.len();
        assert_eq!(nl.start.len(), n + 1, "neighbour list does not match the system");
        assert_eq!(nl.row_max_j.len(), n, "neighbour list does not match the system");
        let shifts = nl.shift_table(&sys.bx);
        let blocks = row_blocks(n, nl);
        let spill = blocks.last().map_or(0, |b| b.off + b.end - b.hi);
        ws.rho.resize(n, 0.0);
        ws.fp.resize(n, 0.0);
        ws.spill_rho.resize(spill, 0.0);
        ws.spill_f.resize(spill, [0.0; 3]);
        ws.near_j.resize(nl.j.len(), 0);
        ws.near_s.resize(nl.j.len(), 0);
        ws.near_len.resize(n, 0);
        let nchunks = n.div_ceil(CHUNK);
        let x = &sys.x;
        let typ = &sys.typ;
        // each atom's element, the tables' index (made per evaluation: no lookup per pair)
        ws.elem.clear();
        ws.elem.extend(typ.iter().map(|&t| self.type_elem[t as usize] as u32));
        let el = &ws.elem[..];
        // ---- density: rows by block, in parallel; then the spilled parts added in block order ----
        {
            let rho = SyncPtr(ws.rho.as_mut_ptr());
            let spill = SyncPtr(ws.spill_rho.as_mut_ptr());
            let near = (SyncPtr(ws.near_j.as_mut_ptr()), SyncPtr(ws.near_s.as_mut_ptr()), SyncPtr(ws.near_len.as_mut_ptr()));
            // the blocks taken in order by whichever thread is free (docs/md.md, "Blocks one at a
            // time" and "Shrinking blocks"); which thread runs a block changes no sum
            for_each_block(&blocks, |b| {
                // SAFETY: block b writes rho[lo..hi] and its own spill segment only; the blocks
                // and segments are disjoint (row_blocks), and every j of its rows is >= lo. Its
                // rows' near pairs lie within their own list rows.
                unsafe {
                    let (rho, sp) = (rho.get(), spill.get().add(b.off));
                    std::ptr::write_bytes(rho.add(b.lo), 0, b.hi - b.lo);
                    std::ptr::write_bytes(sp, 0, b.end - b.hi);
                    let mut sw = Sweep::new();
                    for i in b.lo..b.hi {
                        let (own, kept) = self.rho_row(i, x, el, nl, &shifts, rho, sp, b.hi, near.0.get(), near.1.get(), &mut sw);
                        *rho.add(i) += own;
                        *near.2.get().add(i) = kept;
                    }
                }
            });
            add_spills(&mut ws.rho, &ws.spill_rho, &blocks, |a, b| *a += b);
        }
        // ---- embedding ----
        let mut e_embed = vec![0.0f64; nchunks];
        {
            let rho = &ws.rho;
            ws.fp.par_chunks_mut(CHUNK).zip(e_embed.par_iter_mut()).enumerate().for_each(|(c, (fp_c, e))| {
                let mut acc = 0.0;
                for (o, fpv) in fp_c.iter_mut().enumerate() {
                    let i = c * CHUNK + o;
                    let (phi, fp) = self.embed(typ[i] as usize, rho[i]);
                    *fpv = fp;
                    if EV {
                        acc += phi;
                    }
                }
                *e = acc;
            });
        }
        // ---- forces: as the density ----
        let mut partial = vec![(0.0f64, [0.0f64; 6]); nchunks];
        {
            let fp = &ws.fp;
            let near = (&ws.near_j[..], &ws.near_s[..], &ws.near_len[..]);
            let f = SyncPtr(sys.f.as_mut_ptr());
            let spill = SyncPtr(ws.spill_f.as_mut_ptr());
            let part = SyncPtr(partial.as_mut_ptr());
            // the blocks in order, as for the density
            for_each_block(&blocks, |b| {
                // SAFETY: as for the density; block b also owns the chunk partials of its rows
                // (blocks are whole chunks).
                unsafe {
                    let (f, sp) = (f.get(), spill.get().add(b.off));
                    std::ptr::write_bytes(f.add(b.lo), 0, b.hi - b.lo);
                    std::ptr::write_bytes(sp, 0, b.end - b.hi);
                    let mut sw = Sweep::new();
                    let mut c = b.lo / CHUNK;
                    while c * CHUNK < b.hi {
                        let mut e = 0.0;
                        let mut w = [0.0; 6];
                        for i in c * CHUNK..((c + 1) * CHUNK).min(b.hi) {
                            let own = self.force_row::<EV>(i, x, el, fp, nl, near, &shifts, f, sp, b.hi, &mut e, &mut w, &mut sw);
                            let fi = &mut *f.add(i);
                            *fi = [fi[0] + own[0], fi[1] + own[1], fi[2] + own[2]];
                        }
                        *part.get().add(c) = (e, w);
                        c += 1;
                    }
                }
            });
            add_spills(&mut sys.f, &ws.spill_f, &blocks, |a, b| *a = [a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
        }
        let mut out = ForceOutput::default();
        if EV {
            let mut e = 0.0;
            for v in &e_embed {
                e += v;
            }
            let mut w = [0.0; 6];
            for (pe, pw) in &partial {
                e += pe;
                for a in 0..6 {
                    w[a] += pw[a];
                }
            }
            out.energy = e;
            out.virial = w;
        }
        out
    }

    /// Density row of atom i: returns Σ_j ρ_{t_j}(r) over its own pairs (from zero) and adds
    /// ρ_{t_i}(r) to atom j: into rho[j] when j < hi (j is in i's block), else into spill[j − hi].
    /// Writes the row's pairs within the cutoff to `near_j/near_s` from the row's list start and
    /// returns their count with the sum.
    ///
    /// The row is done in two sweeps over runs of `SWEEP` pairs: distances and table indices first,
    /// then the table lookups (prefetched a few pairs ahead), so that the cache misses on the
    /// tables of independent pairs overlap. The summation order is the pair order either way.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn rho_row(
        &self,
        i: usize,
        x: &[[f64; 3]],
        el: &[u32],
        nl: &NeighborList,
        shifts: &[[f64; 3]],
        rho: *mut f64,
        spill: *mut f64,
        hi: usize,
        near_j: *mut u32,
        near_s: *mut u8,
        sw: &mut Sweep,
    ) -> (f64, u32) {
        // SAFETY (the caller's and this function's): the neighbour list was built for this system:
        // every j < n, every code indexes `shifts`; j < hi lands in the caller's block and
        // j − hi in its spill segment (j <= row_max_j); table indices are in range because
        // 1 <= m <= nr − 1 and the type pair index is < nt².
        unsafe {
            let xi = *x.get_unchecked(i);
            let ei = *el.get_unchecked(i) as usize;
            let tab = self.rho_tab.as_ptr() as *const f64;
            let (k0, k1) = (*nl.start.get_unchecked(i) as usize, *nl.start.get_unchecked(i + 1) as usize);
            let mut own = 0.0;
            let mut kept = 0;
            let mut kb = k0;
            while kb < k1 {
                let ke = (kb + SWEEP).min(k1);
                let mut nb = 0;
                // Branch-free compaction of the pairs within the cutoff (about 40 % of a list
                // row is skin, and which pairs are is a coin toss the predictor loses): every
                // pair is written at the kept count, which advances over those within.
                for k in kb..ke {
                    let j = *nl.j.get_unchecked(k);
                    let code = *nl.s.get_unchecked(k);
                    let sh = shifts.get_unchecked(code as usize);
                    let xj = x.get_unchecked(j as usize);
                    let d0 = xi[0] - xj[0] - sh[0];
                    let d1 = xi[1] - xj[1] - sh[1];
                    let d2 = xi[2] - xj[2] - sh[2];
                    let rsq = d0 * d0 + d1 * d1 + d2 * d2;
                    *near_j.add(k0 + kept) = j;
                    *near_s.add(k0 + kept) = code;
                    *sw.j.get_unchecked_mut(nb) = j;
                    *sw.r.get_unchecked_mut(nb) = rsq;
                    let within = (rsq < self.cutsq) as usize;
                    kept += within;
                    nb += within;
                }
                for e in 0..nb {
                    let (m, p) = self.lookup(sw.r.get_unchecked(e).sqrt());
                    let ej = *el.get_unchecked(*sw.j.get_unchecked(e) as usize) as usize;
                    let at = m * self.ne;
                    prefetch(tab.add(at * 4) as *const i8);
                    *sw.t.get_unchecked_mut(e) = ((at + ej) * 4) as u32;
                    *sw.u.get_unchecked_mut(e) = ((at + ei) * 4) as u32;
                    *sw.p.get_unchecked_mut(e) = p;
                }
                for e in 0..nb {
                    let p = *sw.p.get_unchecked(e);
                    // ρ_{e_j} at i, ρ_{e_i} at j
                    let c = tab.add(*sw.t.get_unchecked(e) as usize);
                    own += ((*c * p + *c.add(1)) * p + *c.add(2)) * p + *c.add(3);
                    let c = tab.add(*sw.u.get_unchecked(e) as usize);
                    let b = ((*c * p + *c.add(1)) * p + *c.add(2)) * p + *c.add(3);
                    let j = *sw.j.get_unchecked(e) as usize;
                    let dst = if j < hi { rho.add(j) } else { spill.add(j - hi) };
                    *dst += b;
                }
                kb = ke;
            }
            (own, kept as u32)
        }
    }

    /// Force row of atom i: returns its own force sum (from zero) and subtracts the pair force
    /// from atom j (in f[j] or spill[j − hi], as in `rho_row`). Two sweeps per run of the row's
    /// pairs within the cutoff (as the density pass found them: the same distances, bit for bit).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn force_row<const EV: bool>(
        &self,
        i: usize,
        x: &[[f64; 3]],
        el: &[u32],
        fp: &[f64],
        nl: &NeighborList,
        (near_j, near_s, near_len): (&[u32], &[u8], &[u32]),
        shifts: &[[f64; 3]],
        f: *mut [f64; 3],
        spill: *mut [f64; 3],
        hi: usize,
        e: &mut f64,
        w: &mut [f64; 6],
        sw: &mut Sweep,
    ) -> [f64; 3] {
        // SAFETY: as in rho_row.
        unsafe {
            let xi = *x.get_unchecked(i);
            let fpi = *fp.get_unchecked(i);
            let row = *el.get_unchecked(i) as usize * self.ne;
            let k0 = *nl.start.get_unchecked(i) as usize;
            let k1 = k0 + *near_len.get_unchecked(i) as usize;
            let mut own = [0.0f64; 3];
            let mut kb = k0;
            while kb < k1 {
                let ke = (kb + SWEEP).min(k1);
                let mut nb = 0;
                for k in kb..ke {
                    let j = *near_j.get_unchecked(k) as usize;
                    let sh = shifts.get_unchecked(*near_s.get_unchecked(k) as usize);
                    let xj = x.get_unchecked(j);
                    let d0 = xi[0] - xj[0] - sh[0];
                    let d1 = xi[1] - xj[1] - sh[1];
                    let d2 = xi[2] - xj[2] - sh[2];
                    let r = (d0 * d0 + d1 * d1 + d2 * d2).sqrt();
                    // within the cutoff: the density pass tested this very distance
                    let (m, p) = self.lookup(r);
                    let idx = m * self.nee + row + *el.get_unchecked(j) as usize;
                    prefetch(self.frc_tab.as_ptr().add(idx) as *const i8);
                    prefetch((self.frc_tab.as_ptr().add(idx) as *const i8).add(64));
                    *sw.j.get_unchecked_mut(nb) = j as u32;
                    *sw.t.get_unchecked_mut(nb) = idx as u32;
                    *sw.p.get_unchecked_mut(nb) = p;
                    *sw.r.get_unchecked_mut(nb) = r;
                    *sw.d.get_unchecked_mut(nb) = [d0, d1, d2];
                    nb += 1;
                }
                for q in 0..nb {
                    let p = *sw.p.get_unchecked(q);
                    let r = *sw.r.get_unchecked(q);
                    let [d0, d1, d2] = *sw.d.get_unchecked(q);
                    let j = *sw.j.get_unchecked(q) as usize;
                    let c = &self.frc_tab.get_unchecked(*sw.t.get_unchecked(q) as usize).0;
                    let rhoip = (c[0] * p + c[1]) * p + c[2];
                    let rhojp = (c[3] * p + c[4]) * p + c[5];
                    let z2p = (c[6] * p + c[7]) * p + c[8];
                    let z2 = ((c[9] * p + c[10]) * p + c[11]) * p + c[12];
                    let recip = 1.0 / r;
                    let phi = z2 * recip;
                    let phip = z2p * recip - phi * recip;
                    let psip = fpi * rhojp + *fp.get_unchecked(j) * rhoip + phip;
                    let fpair = -psip * recip;
                    own[0] += d0 * fpair;
                    own[1] += d1 * fpair;
                    own[2] += d2 * fpair;
                    let fj = &mut *(if j < hi { f.add(j) } else { spill.add(j - hi) });
                    fj[0] -= d0 * fpair;
                    fj[1] -= d1 * fpair;
                    fj[2] -= d2 * fpair;
                    if EV {
                        *e += phi;
                        w[0] += d0 * d0 * fpair;
                        w[1] += d1 * d1 * fpair;
                        w[2] += d2 * d2 * fpair;
                        w[3] += d0 * d1 * fpair;
                        w[4] += d0 * d2 * fpair;
                        w[5] += d1 * d2 * fpair;
                    }
                }
                kb = ke;
            }
            own
        }
    }

    /// Per-atom energies e_i = F_i(ρ̄_i) + ½ Σ_j φ_ij (LAMMPS `compute pe/atom`), after a
    /// `compute` on the same configuration (it reuses the densities in `ws`).
    pub fn per_atom_energy(&self, sys: &System, nl: &NeighborList, ws: &Workspace) -> Vec<f64> {
        let n = sys.len();
        let shifts = nl.shift_table(&sys.bx);
        let mut e: Vec<f64> = (0..n).map(|i| self.embed(sys.typ[i] as usize, ws.rho[i]).0).collect();
        for i in 0..n {
            let row = self.type_elem[sys.typ[i] as usize] * self.ne;
            for k in nl.start[i] as usize..nl.start[i + 1] as usize {
                let j = nl.j[k] as usize;
                let sh = shifts[nl.s[k] as usize];
                let d = [sys.x[i][0] - sys.x[j][0] - sh[0], sys.x[i][1] - sys.x[j][1] - sh[1], sys.x[i][2] - sys.x[j][2] - sh[2]];
                let rsq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if rsq < self.cutsq {
                    let r = rsq.sqrt();
                    let (m, p) = unsafe { self.lookup(r) }; // SAFETY: rsq < cutsq
                    let c = &self.frc_tab[m * self.nee + row + self.type_elem[sys.typ[j] as usize]].0;
                    let phi = (((c[9] * p + c[10]) * p + c[11]) * p + c[12]) / r;
                    e[i] += 0.5 * phi;
                    e[j] += 0.5 * phi;
                }
            }
        }
        e
    }
}

/// A one-off evaluation of a configuration, in atom-id order (for `sinter md eval`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Evaluation {
    pub atoms: usize,
    /// Total potential energy, eV.
    pub energy: f64,
    pub ids: Vec<u64>,
    pub types: Vec<u32>,
    /// Per-atom energies, eV.
    pub per_atom_energy: Vec<f64>,
    /// Forces, eV/Å.
    pub forces: Vec<[f64; 3]>,
    /// Virial Σ d_a d_b f/r, eV (xx, yy, zz, xy, xz, yz).
    pub virial: [f64; 6],
    /// Pressure tensor including the kinetic part, bar (xx, yy, zz, xy, xz, yz).
    pub pressure_tensor_bar: [f64; 6],
    /// Scalar pressure, bar.
    pub pressure_bar: f64,
    pub volume: f64,
}

/// Energy, per-atom energies, forces and pressure of a configuration (the system is wrapped and
/// reordered internally; results are in id order).
/// Why an evaluation is not finite: the closest pair of atoms when it is closer than 0.5 Å
/// (searched pair by pair up to 20,000 atoms), else a generic reason.
fn non_finite_reason(s: &System) -> String {
    let n = s.len();
    if n <= 20_000 {
        let mut best = (f64::INFINITY, 0, 0);
        for i in 0..n {
            for j in i + 1..n {
                let d = s.bx.min_image(s.x[i], s.x[j]);
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if r < best.0 {
                    best = (r, i, j);
                }
            }
        }
        if best.0 < 0.5 {
            return format!(
                "the energy is not finite: atoms {} and {} are {:.3e} Å apart (coincident or overlapping atoms in the configuration)",
                s.id[best.1], s.id[best.2], best.0
            );
        }
    }
    "the energy or the forces are not finite (a position outside the potential's tables, or overlapping atoms)".into()
}

pub fn evaluate(sys: &System, eam: &Eam) -> Result<Evaluation, MdError> {
    let mut s = sys.clone();
    let mut nl = NeighborList::new(eam.cutoff(), 1.0);
    nl.build(&mut s)?;
    let mut ws = Workspace::default();
    let out = eam.compute(&mut s, &mut nl, &mut ws, true);
    if !out.energy.is_finite() || s.f.iter().any(|f| !f.iter().all(|c| c.is_finite())) {
        return Err(MdError::Unstable(non_finite_reason(&s)));
    }
    let pe = eam.per_atom_energy(&s, &nl, &ws);
    let order = s.id_order();
    let vol = s.bx.volume();
    let kt = s.kinetic_tensor();
    let nktv2p = sinterscale_core::constants::lammps_metal::NKTV2P;
    let p: [f64; 6] = std::array::from_fn(|a| (kt[a] + out.virial[a]) / vol * nktv2p);
    Ok(Evaluation {
        atoms: s.len(),
        energy: out.energy,
        ids: order.iter().map(|&i| s.id[i]).collect(),
        types: order.iter().map(|&i| s.typ[i]).collect(),
        per_atom_energy: order.iter().map(|&i| pe[i]).collect(),
        forces: order.iter().map(|&i| s.f[i]).collect(),
        virial: out.virial,
        pressure_tensor_bar: p,
        pressure_bar: (p[0] + p[1] + p[2]) / 3.0,
        volume: vol,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocks cover every chunk once, in order, at most `BLOCKS` of them, and shrink: the
    /// last is at most a quarter of the first wherever there are enough chunks for it (the
    /// point of the schedule: a pass ends on short blocks).
    #[test]
    fn blocks_cover_the_chunks_and_shrink_towards_the_end() {
        for nchunks in [1, 2, 5, 23, 24, 25, 63, 125, 1000, 4001] {
            let b = block_bounds(nchunks);
            assert_eq!((b[0], *b.last().unwrap()), (0, nchunks), "{nchunks} chunks: {b:?}");
            assert!(b.windows(2).all(|w| w[0] < w[1]), "{nchunks} chunks: empty or reversed blocks {b:?}");
            assert!(b.len() - 1 <= BLOCKS.min(nchunks), "{nchunks} chunks: {} blocks", b.len() - 1);
            let sizes: Vec<usize> = b.windows(2).map(|w| w[1] - w[0]).collect();
            if nchunks >= 4 * BLOCKS {
                assert!(4 * sizes[sizes.len() - 1] <= sizes[0], "{nchunks} chunks: sizes {sizes:?}");
            }
        }
    }
}
