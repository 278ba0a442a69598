//! Spatial domain decomposition of a die world: the first pieces (issue 19; the plan is in
//! docs/mpi.md, "Scaling plan").
//!
//! The world is cut by a processor grid ([`Grid`]): into slabs along its longest axis, and, where
//! that leaves less surface between the pieces, each slab into slabs along a second axis and
//! those along the third (2 ranks: two slabs; 4 ranks of a flat compact: 2 × 2 bricks). A rank
//! owns the spheres whose centres lie in its brick. Its ghosts are the other ranks' spheres
//! within the halo of its brick:
//! every sphere that one of its own could be listed with (2 r_max + the law's gap + the skin).
//! The contact states that travel between ranks are keyed by the ids of the two spheres
//! ([`KeyedState`]), not by their indices, which change at every sort.
//!
//! A brick's world ([`World::sub_world`]: the owned spheres, the ghosts, and the contact and wall
//! states among them) gives each owned sphere the force and torque of the whole world. They agree
//! to round-off, because the pair sums run in another order (tests/domain.rs).
//!
//! The step across ranks (forward messages, migrations, the punch force and the box's stress
//! summed over the ranks) is engine/decomposed.rs.
//!
//! A periodic world (the RVE's box) is cut along its longest edge: the slabs then tile the box
//! [0, L) and the first and last are neighbours across the boundary; a ghost is the sphere
//! itself (not an image), and the rank world's minimum-image convention finds its pairs across
//! the boundary, as the whole world's does.

use crate::engine::walls::N_WALLS;
use crate::engine::world::World;
use crate::laws::{ContactLaw, ContactState};
use glam::DVec3;

/// A contact state with the ids of its two spheres, the lower id first, seen from that sphere
/// (the state of the pair evaluated with the lower id as i).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyedState<S> {
    pub ids: [u32; 2],
    pub state: S,
}

/// Slabs along one axis: rank k owns the centres in `[cuts[k-1], cuts[k])`; in a die the first
/// slab is open below and the last one open above; in a periodic box of edge `period` along the
/// axis the slabs tile [0, period) (centres wrapped into it) and distances wrap around.
#[derive(Debug, Clone, PartialEq)]
pub struct Slabs {
    /// 0, 1 or 2: x, y or z.
    pub axis: usize,
    /// Increasing; one fewer than the ranks.
    pub cuts: Vec<f64>,
    /// The box's edge along the axis in a periodic world (the cuts then lie in (0, period)).
    pub period: Option<f64>,
}

impl Slabs {
    /// `pieces` slabs along `axis` with cuts at the weighted quantiles of the (coordinate,
    /// weight) pairs `c` (sorted here by coordinate): cut k is the first coordinate past the
    /// largest prefix whose weight is at most k/pieces of the whole, so each slab's weight is its
    /// share to within one sphere's. Unit weights: the plain quantiles, at index k·n/pieces
    /// rounded down (exact: the prefix sums of ones are integers). No coordinates: every cut at 0.
    fn at_weighted_quantiles(axis: usize, mut c: Vec<(f64, f64)>, pieces: usize, period: Option<f64>) -> Slabs {
        c.sort_by(|a, b| a.0.total_cmp(&b.0));
        // prefix[j]: the weight of the first j coordinates
        let mut prefix = Vec::with_capacity(c.len() + 1);
        prefix.push(0.0);
        for &(_, w) in &c {
            prefix.push(prefix.last().copied().unwrap_or(0.0) + w);
        }
        let total = prefix.last().copied().unwrap_or(0.0);
        let cuts = (1..pieces)
            .map(|k| {
                let target = k as f64 * total / pieces as f64;
                let j = prefix.partition_point(|&p| p <= target).saturating_sub(1);
                c.get(j.min(c.len().saturating_sub(1))).map(|e| e.0).unwrap_or(0.0)
            })
            .collect();
        Slabs { axis, cuts, period }
    }

    /// `ranks` slabs along the axis on which the centres spread most, with cuts at the quantiles
    /// of the centres, so that each rank owns about as many spheres (a die compact: along z).
    pub fn even(pos: &[DVec3], ranks: usize) -> Slabs {
        Slabs::weighted(pos, None, ranks)
    }

    /// [`Slabs::even`] with each centre counted by its `work` (None: 1 each).
    fn weighted(pos: &[DVec3], work: Option<&[f64]>, ranks: usize) -> Slabs {
        assert!(ranks >= 1, "at least one rank");
        let (lo, hi) = pos.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(a, b), x| (a.min(*x), b.max(*x)));
        let span = (hi - lo).to_array();
        let axis = (0..3).max_by(|&a, &b| span[a].total_cmp(&span[b])).unwrap_or(2);
        Slabs::at_weighted_quantiles(axis, weigh(pos.iter().map(|x| x.to_array()[axis]), work), ranks, None)
    }

    /// `ranks` slabs of a periodic box of edges `lengths`, along its longest edge, with cuts at
    /// the quantiles of the wrapped centres. The affine remap of the box's strain keeps every
    /// centre's place between the cuts, so the cuts follow the strain ([`Slabs::fit_period`]).
    pub fn even_periodic(pos: &[DVec3], lengths: DVec3, ranks: usize) -> Slabs {
        Slabs::weighted_periodic(pos, None, lengths, ranks)
    }

    /// [`Slabs::even_periodic`] with each centre counted by its `work` (None: 1 each).
    fn weighted_periodic(pos: &[DVec3], work: Option<&[f64]>, lengths: DVec3, ranks: usize) -> Slabs {
        assert!(ranks >= 1, "at least one rank");
        let l = lengths.to_array();
        let axis = (0..3).max_by(|&a, &b| l[a].total_cmp(&l[b])).unwrap_or(2);
        let period = l[axis];
        let c = weigh(pos.iter().map(|x| wrap_along(x.to_array()[axis], period)), work);
        Slabs::at_weighted_quantiles(axis, c, ranks, Some(period))
    }

    /// A periodic box whose edge along the axis is now `edge` (its strain, an expansion): the cuts
    /// scale with it, as every centre is remapped with it. A die's slabs do not change.
    pub fn fit_period(&mut self, edge: f64) {
        if let Some(p) = self.period.filter(|&p| p != edge) {
            let q = edge / p;
            for c in self.cuts.iter_mut() {
                *c *= q;
            }
            self.period = Some(edge);
        }
    }

    /// The coordinate along the axis, wrapped into [0, period) in a periodic box.
    fn along(&self, x: DVec3) -> f64 {
        let c = x.to_array()[self.axis];
        match self.period {
            Some(p) => wrap_along(c, p),
            None => c,
        }
    }

    pub fn ranks(&self) -> usize {
        self.cuts.len() + 1
    }

    /// The rank that owns a centre at `x`.
    pub fn owner(&self, x: DVec3) -> usize {
        let c = self.along(x);
        self.cuts.partition_point(|&cut| cut <= c)
    }

    /// Whether a sphere at `x` of radius `r` is rank `d`'s: its owner (every sphere has one, a
    /// sphere gone non-finite too, so that nothing is lost), or within `reach + r` of d's slab,
    /// where `reach` ([`reach`]) covers every sphere d's own may be listed with.
    pub fn holds(&self, d: usize, reach: f64, x: DVec3, r: f64) -> bool {
        if self.owner(x) == d {
            return true;
        }
        let c = self.along(x);
        let h = reach + r;
        let within = |c: f64, lo: f64, hi: f64| c >= lo - h && c < hi + h;
        match self.period {
            None => {
                let lo = if d == 0 { f64::NEG_INFINITY } else { self.cuts[d - 1] };
                within(c, lo, self.cuts.get(d).copied().unwrap_or(f64::INFINITY))
            }
            Some(p) => {
                // the slab and its halo on the circle of length p
                let lo = if d == 0 { 0.0 } else { self.cuts[d - 1] };
                let hi = self.cuts.get(d).copied().unwrap_or(p);
                within(c, lo, hi) || within(c - p, lo, hi) || within(c + p, lo, hi)
            }
        }
    }

    /// Rank `rank`'s spheres (indices, increasing) and its ghosts ([`Slabs::holds`]): those of
    /// the one-level [`Grid`] of these slabs.
    pub fn members(&self, rank: usize, pos: &[DVec3], radius: &[f64], reach: f64) -> (Vec<usize>, Vec<usize>) {
        Grid::from(self.clone()).members(rank, pos, radius, reach)
    }
}

/// A processor grid: the world cut into `dims[0]` slabs along one axis (the centres' quantiles),
/// each of them into `dims[1]` slabs along a second axis (the quantiles of its own centres), and
/// each of those into `dims[2]` along the third; so every rank owns as many spheres, to one. The
/// counts per axis minimise the faces between the pieces (as LAMMPS' `processors *` does for its
/// box): Σ (n_a − 1) × the compact's section across axis a. Rank k is the pieces' row-major
/// index. One axis cut: the [`Slabs`] of before, exactly (so 2 ranks are the slabs they were).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Pieces per level, the product being the ranks.
    pub dims: Vec<usize>,
    /// Level l's slabs, one per piece of the levels before it (row-major).
    pub levels: Vec<Vec<Slabs>>,
}

impl From<Slabs> for Grid {
    /// The grid of one level: the slabs themselves.
    fn from(s: Slabs) -> Grid {
        Grid { dims: vec![s.ranks()], levels: vec![vec![s]] }
    }
}

impl Grid {
    /// The grid of `ranks` pieces of a die world's centres (their bounding box sets the counts).
    pub fn even(pos: &[DVec3], ranks: usize) -> Grid {
        Grid::weighted(pos, None, ranks)
    }

    /// The grid of `ranks` pieces of a die world's centres, each centre counted by its `work`
    /// (a model of what its sphere costs a step; engine/decomposed.rs), so that every rank has
    /// as much work, to one sphere's.
    pub fn by_work(pos: &[DVec3], work: &[f64], ranks: usize) -> Grid {
        assert_eq!(pos.len(), work.len(), "one work per centre");
        Grid::weighted(pos, Some(work), ranks)
    }

    /// The grid of a periodic box's centres, each counted by its `work` ([`Grid::by_work`]).
    pub fn by_work_periodic(pos: &[DVec3], work: &[f64], lengths: DVec3, ranks: usize) -> Grid {
        assert_eq!(pos.len(), work.len(), "one work per centre");
        Grid::weighted_periodic(pos, Some(work), lengths, ranks)
    }

    fn weighted(pos: &[DVec3], work: Option<&[f64]>, ranks: usize) -> Grid {
        assert!(ranks >= 1, "at least one rank");
        let (lo, hi) = pos.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(a, b), x| (a.min(*x), b.max(*x)));
        let span = (hi - lo).max(DVec3::ZERO).to_array();
        match Self::counts(span, ranks) {
            None => Slabs::weighted(pos, work, ranks).into(),
            Some(axes) => Self::nested(pos, work, &axes, None),
        }
    }

    /// The grid of `ranks` pieces of a periodic box of edges `lengths` (centres wrapped into it).
    pub fn even_periodic(pos: &[DVec3], lengths: DVec3, ranks: usize) -> Grid {
        Grid::weighted_periodic(pos, None, lengths, ranks)
    }

    fn weighted_periodic(pos: &[DVec3], work: Option<&[f64]>, lengths: DVec3, ranks: usize) -> Grid {
        assert!(ranks >= 1, "at least one rank");
        match Self::counts(lengths.to_array(), ranks) {
            None => Slabs::weighted_periodic(pos, work, lengths, ranks).into(),
            Some(axes) => Self::nested(pos, work, &axes, Some(lengths)),
        }
    }

    /// The pieces per axis of least face area for a compact of extents `span`, as (axis, pieces)
    /// from the longest axis cut down; None when one axis takes them all (the plain slabs).
    fn counts(span: [f64; 3], ranks: usize) -> Option<Vec<(usize, usize)>> {
        let section = |a: usize| span[(a + 1) % 3] * span[(a + 2) % 3];
        let mut best: Option<(f64, [usize; 3])> = None;
        for nx in (1..=ranks).filter(|&n| ranks.is_multiple_of(n)) {
            for ny in (1..=ranks / nx).filter(|&n| (ranks / nx).is_multiple_of(n)) {
                let n = [nx, ny, ranks / nx / ny];
                let cost: f64 = (0..3).map(|a| (n[a] - 1) as f64 * section(a)).sum();
                if best.is_none_or(|(c, _)| cost < c) {
                    best = Some((cost, n));
                }
            }
        }
        let (_, n) = best?;
        let mut axes: Vec<(usize, usize)> = (0..3).filter(|&a| n[a] > 1).map(|a| (a, n[a])).collect();
        if axes.len() <= 1 {
            return None;
        }
        axes.sort_by(|p, q| span[q.0].total_cmp(&span[p.0]).then(p.0.cmp(&q.0)));
        Some(axes)
    }

    /// The nested (weighted) quantile cuts along `axes` ((axis, pieces), the first cut first).
    fn nested(pos: &[DVec3], work: Option<&[f64]>, axes: &[(usize, usize)], lengths: Option<DVec3>) -> Grid {
        let coord = |x: DVec3, a: usize| match lengths {
            Some(l) => wrap_along(x.to_array()[a], l.to_array()[a]),
            None => x.to_array()[a],
        };
        let mut grid = Grid { dims: Vec::new(), levels: Vec::new() };
        for &(axis, pieces) in axes {
            // the centres of each piece of the levels so far
            let mut groups: Vec<Vec<(f64, f64)>> = vec![Vec::new(); grid.ranks()];
            for (i, &x) in pos.iter().enumerate() {
                groups[grid.owner(x)].push((coord(x, axis), work.map_or(1.0, |w| w[i])));
            }
            let period = lengths.map(|l| l.to_array()[axis]);
            grid.levels.push(groups.into_iter().map(|c| Slabs::at_weighted_quantiles(axis, c, pieces, period)).collect());
            grid.dims.push(pieces);
        }
        grid
    }

    pub fn ranks(&self) -> usize {
        self.dims.iter().product()
    }

    /// The rank that owns a centre at `x` (every centre has one, a non-finite one too: rank 0).
    pub fn owner(&self, x: DVec3) -> usize {
        let mut piece = 0;
        for (level, &n) in self.levels.iter().zip(&self.dims) {
            piece = piece * n + level[piece].owner(x);
        }
        piece
    }

    /// Whether a sphere at `x` of radius `r` is rank `d`'s: its owner, or within `reach + r` of
    /// d's brick along every cut axis ([`Slabs::holds`] at each level; the brick's edges and
    /// corners included, so a ghost across two cuts is there too).
    pub fn holds(&self, d: usize, reach: f64, x: DVec3, r: f64) -> bool {
        if self.owner(x) == d {
            return true;
        }
        let mut index = vec![0; self.dims.len()];
        let mut rest = d;
        for (k, &n) in index.iter_mut().zip(&self.dims).rev() {
            *k = rest % n;
            rest /= n;
        }
        let mut piece = 0;
        for ((level, &n), &k) in self.levels.iter().zip(&self.dims).zip(&index) {
            if !level[piece].holds(k, reach, x, r) {
                return false;
            }
            piece = piece * n + k;
        }
        true
    }

    /// A periodic box whose edges are now `lengths`: every cut scales with its axis's edge
    /// ([`Slabs::fit_period`]). A die's grid does not change.
    pub fn fit_box(&mut self, lengths: DVec3) {
        let l = lengths.to_array();
        for s in self.levels.iter_mut().flatten() {
            s.fit_period(l[s.axis]);
        }
    }

    /// Rank `rank`'s spheres (indices, increasing) and its ghosts ([`Grid::holds`]).
    pub fn members(&self, rank: usize, pos: &[DVec3], radius: &[f64], reach: f64) -> (Vec<usize>, Vec<usize>) {
        let (mut owned, mut ghosts) = (Vec::new(), Vec::new());
        for (i, (x, &r)) in pos.iter().zip(radius).enumerate() {
            if self.owner(*x) == rank {
                owned.push(i);
            } else if self.holds(rank, reach, *x, r) {
                ghosts.push(i);
            }
        }
        (owned, ghosts)
    }
}

/// The coordinates `c` with the works `work` (None: 1 each), as (coordinate, weight).
fn weigh(c: impl Iterator<Item = f64>, work: Option<&[f64]>) -> Vec<(f64, f64)> {
    match work {
        Some(w) => c.zip(w.iter().copied()).collect(),
        None => c.map(|x| (x, 1.0)).collect(),
    }
}

/// `c` wrapped into [0, p), as [`crate::engine::cell::wrap`] wraps a centre.
fn wrap_along(c: f64, p: f64) -> f64 {
    crate::engine::cell::wrap(DVec3::new(c, 0.0, 0.0), DVec3::new(p, 1.0, 1.0)).x
}

/// How far beyond its slab, plus its own radius r, a sphere is a ghost of the slab: r_max + the
/// law's gap + the skin, so that every pair one of the slab's spheres may be listed with until
/// the next rebuild (centre distance below r_i + r_j + gap + skin) is there.
pub fn reach<L: ContactLaw>(w: &World<L>) -> f64 {
    w.particles.r_max() + w.law.max_gap() + w.params.skin
}

impl<L: ContactLaw + Clone> World<L> {
    /// Every contact state worth keeping, keyed by the spheres' ids, sorted by them.
    pub fn states_by_id(&self) -> Vec<KeyedState<L::State>> {
        let id = &self.particles.id;
        let mut v: Vec<KeyedState<L::State>> = self
            .contacts
            .pairs
            .iter()
            .zip(&self.contacts.state)
            .filter(|(_, s)| !s.is_fresh())
            .map(|(&[a, b], &state)| {
                let (p, q) = (id[a as usize], id[b as usize]);
                if p < q {
                    KeyedState { ids: [p, q], state }
                } else {
                    KeyedState { ids: [q, p], state: state.mirrored() }
                }
            })
            .collect();
        v.sort_unstable_by_key(|k| k.ids);
        v
    }

    /// A world of the spheres `take` (indices into this world), with their wall states and the
    /// contact states of the pairs among them (`states`, keyed by ids: this world's
    /// [`World::states_by_id`], or what the ranks sent), at this world's time, temperature,
    /// walls and punch, or in this world's periodic box. Its pair list is built at its first
    /// force evaluation.
    pub fn sub_world(&self, take: &[usize], states: &[KeyedState<L::State>]) -> World<L> {
        let particles = self.particles.select(take);
        // the masses are copied as integrated: no second scaling
        let mut w =
            World::new(particles, self.die.clone(), self.law.clone(), crate::WorldParams { mass_scale: 1.0, ..self.params.clone() });
        w.cell = self.cell.clone();
        w.params = self.params.clone();
        w.time = self.time;
        w.step = self.step;
        w.temperature = self.temperature;
        w.dtemperature_dt = self.dtemperature_dt;
        for (k, &i) in take.iter().enumerate() {
            w.wall_state[N_WALLS * k..N_WALLS * (k + 1)].copy_from_slice(&self.wall_state[N_WALLS * i..N_WALLS * (i + 1)]);
        }
        // installed as the current list; the first rebuild carries them into the real one
        w.install_keyed(states);
        w
    }
}

impl<L: ContactLaw> World<L> {
    /// Installs the contact states `states` (keyed by ids) whose two spheres are both here as the
    /// current pair list, on local indices, each seen from its lower index (mirrored where the
    /// lower id is the higher index). Returns the states that found no pair (0: every kept state
    /// makes its own pair).
    pub(crate) fn install_keyed(&mut self, states: &[KeyedState<L::State>]) -> usize {
        let mut local: Vec<(u32, u32)> = self.particles.id.iter().enumerate().map(|(k, &id)| (id, k as u32)).collect();
        local.sort_unstable();
        let index_of = |id: u32| local.binary_search_by_key(&id, |e| e.0).ok().map(|k| local[k].1);
        let mut carry: Vec<([u32; 2], L::State)> = states
            .iter()
            .filter_map(|k| {
                let (a, b) = (index_of(k.ids[0])?, index_of(k.ids[1])?);
                Some(if a < b { ([a, b], k.state) } else { ([b, a], k.state.mirrored()) })
            })
            .collect();
        carry.sort_unstable_by_key(|e| e.0);
        let pairs: Vec<[u32; 2]> = carry.iter().map(|e| e.0).collect();
        self.contacts.install(self.particles.len(), pairs, &carry)
    }
}
