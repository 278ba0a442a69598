//! Outputs as observers of a run: the stepping loop of a process advances the world to the next
//! step where some output is due ([`steps_to_next`]), then shows every output the state there
//! ([`Observer::observe`]); an output decides from the step count and the process boundaries
//! that fall on this stop (end of settling, start of the hold, ...) whether it records.
//! Processes thus own their physics loop, outputs own their files and intervals, and a new
//! output (or a new process) needs no change to the other side.
//!
//! Here: the observer interface, VTK frame series ([`VtkFrames`]) and the frame contents of the
//! cold and the sintering contact ([`frame_cold`], [`frame_sintering`]). The CSV rows of each
//! process are observers in the process's module (`press`, `hot_press::rows`).

use crate::engine::world::World;
use crate::laws::{ContactLaw, SinteringLaw};
use crate::vtk::{Array, PolyData, Series};
use sinterscale_core::InputError;
use std::path::{Path, PathBuf};

/// A boundary of a process that falls on a stop of its loop: outputs may record there off their
/// interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    /// The end of a phase of steps (settling, pressing, the whole cycle).
    PhaseEnd,
    /// The bed has settled (the punch is placed next).
    Settled,
    /// The hold at the top temperature begins.
    HoldStart,
    /// The hold ends.
    HoldEnd,
}

/// An output watching a run. `C` is what the process shows at a stop (its world and clocks).
pub trait Observer<C: ?Sized> {
    /// Steps of the loop's count between this output's records (`u64::MAX`: none).
    fn interval(&self) -> u64;
    /// The loop stopped at `count` with the state `at`; `boundaries` are those that fall here.
    fn observe(&mut self, at: &C, count: u64, boundaries: &[Boundary]) -> Result<(), InputError>;
}

/// Whether `count` is a multiple of `interval` (never for `u64::MAX`, "no interval").
pub fn due(count: u64, interval: u64) -> bool {
    interval != u64::MAX && count.is_multiple_of(interval)
}

/// Steps from `count` to the next multiple of any of the intervals (`u64::MAX` if none).
pub fn steps_to_next(count: u64, intervals: impl IntoIterator<Item = u64>) -> u64 {
    intervals.into_iter().filter(|&e| e != u64::MAX).map(|e| e - count % e).min().unwrap_or(u64::MAX)
}

/// An interval in steps from a config's value where 0 means "none".
pub fn interval_or_none(every: u64) -> u64 {
    if every == 0 {
        u64::MAX
    } else {
        every
    }
}

/// The VTK series a frame adds to, each a `.pvd` over its `.vtp` files in the run directory:
/// `particles` (a vertex per sphere), `walls` (the die, the bottom and the punch as surfaces, or
/// the periodic cell's edges) and, for the sintering contact, `necks` (a line per sintering
/// contact between the two centres, with the neck radius as cell data).
pub struct FrameSet {
    pub particles: Series,
    pub walls: Series,
    pub necks: Series,
}

impl FrameSet {
    /// The three series in `dir`, with world time `time_origin` as their t = 0.
    pub fn new(dir: &Path, time_origin: f64) -> Self {
        FrameSet {
            particles: Series::new(dir, "particles").from_origin(time_origin),
            walls: Series::new(dir, "walls").from_origin(time_origin),
            necks: Series::new(dir, "necks").from_origin(time_origin),
        }
    }

    /// Continues the series on disk up to world time `time` (a resumed run).
    pub fn adopt_existing(&mut self, time: f64) {
        for s in [&mut self.particles, &mut self.walls, &mut self.necks] {
            s.adopt_existing(time);
        }
    }
}

/// A series of VTK frames ([`FrameSet`]): one at every interval, one at each of `boundaries`
/// when there is no interval, and one at the end unless the last interval frame fell there.
pub struct VtkFrames<C: ?Sized> {
    pub series: FrameSet,
    pub every: u64,
    /// Boundaries that get a frame when there is no interval.
    pub boundaries: &'static [Boundary],
    write: fn(&mut FrameSet, &C) -> Result<PathBuf, InputError>,
}

impl<C: ?Sized> VtkFrames<C> {
    pub fn new(
        series: FrameSet,
        every: u64,
        boundaries: &'static [Boundary],
        write: fn(&mut FrameSet, &C) -> Result<PathBuf, InputError>,
    ) -> Self {
        VtkFrames { series, every, boundaries, write }
    }

    /// A frame now, whatever the interval (the initial state).
    pub fn frame(&mut self, at: &C) -> Result<PathBuf, InputError> {
        (self.write)(&mut self.series, at)
    }

    /// A frame at a boundary that falls between the loop's stops (when there is no interval).
    pub fn at_boundary(&mut self, at: &C, b: Boundary) -> Result<(), InputError> {
        if self.every == u64::MAX && self.boundaries.contains(&b) {
            self.frame(at)?;
        }
        Ok(())
    }

    /// The last frame of a run that stopped at `count`.
    pub fn finish(&mut self, at: &C, count: u64) -> Result<(), InputError> {
        if !due(count, self.every) {
            self.frame(at)?;
        }
        Ok(())
    }
}

impl<C: ?Sized> Observer<C> for VtkFrames<C> {
    fn interval(&self) -> u64 {
        self.every
    }
    fn observe(&mut self, at: &C, count: u64, boundaries: &[Boundary]) -> Result<(), InputError> {
        let at_boundary = self.every == u64::MAX && boundaries.iter().any(|b| self.boundaries.contains(b));
        if due(count, self.every) || at_boundary {
            self.frame(at)?;
        }
        Ok(())
    }
}

/// Per-particle arrays every frame has: radius, velocity, force, coordination. The names are
/// OVITO's standard properties (`Velocity`, `Force`, `Coordination`; `radius` and `id` it maps
/// to Radius and Particle Identifier), so OVITO colours and filters by them without a mapping;
/// ParaView takes any name.
fn common_arrays<L: ContactLaw>(w: &World<L>) -> (Vec<f64>, Vec<Array<'static>>) {
    let p = &w.particles;
    let xyz: Vec<f64> = p.pos.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    let (_, _, per) = w.coordination();
    let arrays = vec![
        Array::F64 { name: "radius", components: 1, values: p.radius.clone() },
        Array::F64 { name: "Velocity", components: 3, values: p.vel.iter().flat_map(|v| [v.x, v.y, v.z]).collect() },
        Array::F64 { name: "Force", components: 3, values: p.force.iter().flat_map(|v| [v.x, v.y, v.z]).collect() },
        Array::I32 { name: "Coordination", components: 1, values: per.iter().map(|&c| c as i32).collect() },
    ];
    (xyz, arrays)
}

fn ids<L: ContactLaw>(w: &World<L>) -> Array<'static> {
    Array::I32 { name: "id", components: 1, values: w.particles.id.iter().map(|&c| c as i32).collect() }
}

/// Segments of the die's circles: the wall is a 64-sided prism inscribed in the cylinder (its
/// perimeter 0.04 % and its section 0.16 % below the circle's: sin(π/64)/(π/64), sin(2π/64)/(2π/64)).
const DIE_SEGMENTS: usize = 64;

/// The walls of a world as a piece: for a die, the cylinder from the bottom to the punch (or to
/// the top of the column without one), the bottom disc and the punch disc, with the cell array
/// `wall` (0 die wall, 1 bottom, 2 punch); for a periodic world, the cell's 12 edges.
pub fn walls<L: ContactLaw>(w: &World<L>) -> PolyData<'static> {
    if let Some(cell) = &w.cell {
        let l = cell.lengths;
        let mut points = Vec::with_capacity(24);
        for k in 0..8 {
            points.extend([(k & 1) as f64 * l.x, ((k >> 1) & 1) as f64 * l.y, ((k >> 2) & 1) as f64 * l.z]);
        }
        // the 12 edges of the box: corners differing in one bit
        let lines: Vec<[i32; 2]> =
            (0..8).flat_map(|a: i32| [1, 2, 4].into_iter().filter(move |b| a & b == 0).map(move |b| [a, a | b])).collect();
        return PolyData { points, lines, ..Default::default() };
    }
    let d = &w.die;
    let top = d.punch.as_ref().map_or_else(|| w.column_height() + d.bottom_z, |p| p.z);
    let ring = |z: f64| {
        (0..DIE_SEGMENTS).flat_map(move |k| {
            let a = std::f64::consts::TAU * k as f64 / DIE_SEGMENTS as f64;
            [d.radius * a.cos(), d.radius * a.sin(), z]
        })
    };
    let mut points: Vec<f64> = ring(d.bottom_z).collect();
    points.extend(ring(top));
    let n = DIE_SEGMENTS as i32;
    let mut polys: Vec<Vec<i32>> = (0..n).map(|k| vec![k, (k + 1) % n, n + (k + 1) % n, n + k]).collect();
    let mut wall = vec![0; DIE_SEGMENTS];
    polys.push((0..n).rev().collect());
    wall.push(1);
    if d.punch.is_some() {
        polys.push((n..2 * n).collect());
        wall.push(2);
    }
    PolyData { points, polys, cell_data: vec![Array::I32 { name: "wall", components: 1, values: wall }], ..Default::default() }
}

/// A VTK frame of a world of any law: the particles (radius, velocity, force, coordination, id)
/// and the walls.
pub fn frame_cold<L: ContactLaw>(set: &mut FrameSet, w: &World<L>) -> Result<PathBuf, InputError> {
    let (xyz, mut arrays) = common_arrays(w);
    arrays.push(ids(w));
    set.walls.write_polydata(w.time, &walls(w))?;
    set.particles.write(w.time, &xyz, &arrays)
}

/// A VTK frame of a sintering world: the cold arrays, then the mean neck radius a/r of each
/// particle's sintering contacts and their number; the walls; and the necks, a line per
/// sintering contact between the centres (in a periodic cell, the pairs that do not cross its
/// boundary) with its neck radius `neck_radius_m` and `a/r` (r the
/// pair's reduced radius 2 r_i r_j / (r_i + r_j)) as cell data (ParaView: Cell Data to Point
/// Data, then Tube with the radius by the scalar draws them).
pub fn frame_sintering(set: &mut FrameSet, w: &World<SinteringLaw>) -> Result<PathBuf, InputError> {
    let p = &w.particles;
    let n = p.len();
    let (mut sum, mut cnt) = (vec![0.0; n], vec![0u32; n]);
    let (mut lines, mut neck_m, mut neck_r) = (Vec::new(), Vec::new(), Vec::new());
    for (k, st) in w.contacts.state.iter().enumerate() {
        if st.sintering != 0.0 && w.contacts.out[k].h > 0.0 {
            let [i, j] = w.contacts.pairs[k];
            let (i, j) = (i as usize, j as usize);
            let r = 2.0 * p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
            for q in [i, j] {
                sum[q] += st.neck / r;
                cnt[q] += 1;
            }
            // in a periodic cell a pair across the boundary would be a line through the box
            let across = w.cell.as_ref().is_some_and(|c| (p.pos[i] - p.pos[j]).length() > 0.5 * c.lengths.min_element());
            if !across {
                lines.push([i as i32, j as i32]);
                neck_m.push(st.neck);
                neck_r.push(st.neck / r);
            }
        }
    }
    let neck: Vec<f64> = sum.iter().zip(&cnt).map(|(s, &c)| if c > 0 { s / c as f64 } else { 0.0 }).collect();
    let (xyz, mut arrays) = common_arrays(w);
    arrays.push(Array::F64 { name: "neck_radius_over_r", components: 1, values: neck });
    arrays.push(Array::I32 { name: "sintering_contacts", components: 1, values: cnt.iter().map(|&c| c as i32).collect() });
    arrays.push(ids(w));
    let necks = PolyData {
        points: xyz.clone(),
        lines,
        cell_data: vec![
            Array::F64 { name: "neck_radius_m", components: 1, values: neck_m },
            Array::F64 { name: "neck_radius_over_r", components: 1, values: neck_r },
        ],
        ..Default::default()
    };
    set.necks.write_polydata(w.time, &necks)?;
    set.walls.write_polydata(w.time, &walls(w))?;
    set.particles.write(w.time, &xyz, &arrays)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_next_stop_is_the_nearest_multiple() {
        assert_eq!(steps_to_next(0, [1000, u64::MAX, 300]), 300);
        assert_eq!(steps_to_next(299, [1000, 300]), 1);
        assert_eq!(steps_to_next(300, [1000, 300]), 300);
        assert_eq!(steps_to_next(7, [u64::MAX]), u64::MAX);
        assert!(due(600, 300) && !due(601, 300) && !due(0, u64::MAX));
        assert_eq!(interval_or_none(0), u64::MAX);
    }
}
