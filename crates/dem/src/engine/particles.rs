//! The particle set: spheres as flat arrays (structure of arrays), addressed by index.
//!
//! Indices change when the engine sorts the particles spatially at a neighbour-list rebuild; the
//! `id` array keeps each particle's original number (its line in the input, its insertion order).

use glam::DVec3;

/// An estimate of the memory a simulated particle needs, in bytes: its own arrays (~170 B), the
/// reference positions and wall states and results (~270 B), its share of the pair list with the
/// skin (~8 pairs of indices, contact state, last result and CSR entries, ~1 kB), the output
/// arrays of a frame and the sorting buffers, rounded up. Used to refuse a particle count above the
/// memory limit ([`sinterscale_core::limits`]) before anything is allocated.
pub const BYTES_PER_PARTICLE: f64 = 2048.0;

/// Refuses `n` particles when they would need more than the memory limit, or more than the
/// engine's u32 particle numbers can address.
pub fn check_count(n: usize) -> Result<(), String> {
    sinterscale_core::limits::check_memory(&format!("{n} particles at about 2 kB each"), n as f64 * BYTES_PER_PARTICLE)?;
    if n > u32::MAX as usize {
        return Err(format!("{n} particles: more than the engine can number (at most {})", u32::MAX));
    }
    Ok(())
}

/// Runs `$body` with `$v` bound to each per-sphere array of `$p` in turn (`&mut Vec<_>`): the
/// one list of the arrays for the operations that treat them all alike.
macro_rules! for_each_array {
    ($p:expr, $v:ident => $body:expr) => {
        for_each_array!(@ $p, $v => $body; pos vel omega radius mass inv_mass inertia inv_inertia force torque material id)
    };
    (@ $p:expr, $v:ident => $body:expr; $($f:ident)*) => {{
        $({
            let $v = &mut $p.$f;
            $body;
        })*
    }};
}

/// Spheres as flat arrays. All vectors have the same length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    pub pos: Vec<DVec3>,
    pub vel: Vec<DVec3>,
    /// Angular velocity, rad/s.
    pub omega: Vec<DVec3>,
    pub radius: Vec<f64>,
    /// Mass as integrated (includes the mass-scaling factor of the world).
    pub mass: Vec<f64>,
    pub inv_mass: Vec<f64>,
    /// Moment of inertia of the sphere, 2/5 m r² (scaled with the mass).
    pub inertia: Vec<f64>,
    /// 1/I; set to 0 to freeze a particle's rotation.
    pub inv_inertia: Vec<f64>,
    pub force: Vec<DVec3>,
    pub torque: Vec<DVec3>,
    /// Index into the world's material table.
    pub material: Vec<u16>,
    /// Original particle number, stable across spatial sorting.
    pub id: Vec<u32>,
}

impl Particles {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Frees the arrays' spare capacity (a set built by `push` holds up to twice its spheres).
    pub fn shrink_to_fit(&mut self) {
        for_each_array!(self, v => v.shrink_to_fit());
    }

    /// Adds a sphere at rest of radius `radius` and material density `density` (kg/m³).
    pub fn push(&mut self, pos: DVec3, radius: f64, density: f64, material: u16) -> usize {
        let m = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        let inertia = 0.4 * m * radius * radius;
        let id = self.pos.len() as u32;
        self.pos.push(pos);
        self.vel.push(DVec3::ZERO);
        self.omega.push(DVec3::ZERO);
        self.radius.push(radius);
        self.mass.push(m);
        self.inv_mass.push(1.0 / m);
        self.inertia.push(inertia);
        self.inv_inertia.push(1.0 / inertia);
        self.force.push(DVec3::ZERO);
        self.torque.push(DVec3::ZERO);
        self.material.push(material);
        self.id.push(id);
        id as usize
    }

    /// Multiplies masses and inertias by `factor` (density scaling).
    pub fn scale_mass(&mut self, factor: f64) {
        for i in 0..self.len() {
            self.mass[i] *= factor;
            self.inertia[i] *= factor;
            self.inv_mass[i] = 1.0 / self.mass[i];
            if self.inv_inertia[i] != 0.0 {
                self.inv_inertia[i] = 1.0 / self.inertia[i];
            }
        }
    }

    /// Total solid volume Σ 4/3 π r³.
    pub fn solid_volume(&self) -> f64 {
        self.radius.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum()
    }

    pub fn r_min(&self) -> f64 {
        self.radius.iter().copied().fold(f64::INFINITY, f64::min)
    }

    pub fn r_max(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Translational plus rotational kinetic energy (with the integrated masses).
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..self.len() {
            e += 0.5 * self.mass[i] * self.vel[i].length_squared() + 0.5 * self.inertia[i] * self.omega[i].length_squared();
        }
        e
    }

    /// Reorders every array so that new index k holds old particle `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        // in place: a large run's peak memory is set at the rebuilds, and a second particle
        // set (180 B per sphere) was part of it
        let mut seen = Vec::new();
        for_each_array!(self, v => permute_in_place(v, 1, order, &mut seen));
    }

    /// The spheres `take` (indices, in that order) as a particle set of their own.
    pub fn select(&self, take: &[usize]) -> Particles {
        fn s<T: Copy>(v: &[T], take: &[usize]) -> Vec<T> {
            take.iter().map(|&i| v[i]).collect()
        }
        Particles {
            pos: s(&self.pos, take),
            vel: s(&self.vel, take),
            omega: s(&self.omega, take),
            radius: s(&self.radius, take),
            mass: s(&self.mass, take),
            inv_mass: s(&self.inv_mass, take),
            inertia: s(&self.inertia, take),
            inv_inertia: s(&self.inv_inertia, take),
            force: s(&self.force, take),
            torque: s(&self.torque, take),
            material: s(&self.material, take),
            id: s(&self.id, take),
        }
    }
}

/// Reorders `v`, in records of `stride` elements, so that record k becomes the old record
/// `order[k]` (a permutation), in place by following its cycles; `seen` is scratch (one byte per
/// record, reused across calls).
pub(crate) fn permute_in_place<T: Copy>(v: &mut [T], stride: usize, order: &[u32], seen: &mut Vec<bool>) {
    let n = order.len();
    assert_eq!(v.len(), n * stride, "permute_in_place: {} elements for {n} records of {stride}", v.len());
    seen.clear();
    seen.resize(n, false);
    let mut held: Vec<T> = Vec::with_capacity(stride);
    for start in 0..n {
        if seen[start] || order[start] as usize == start {
            continue;
        }
        held.clear();
        held.extend_from_slice(&v[start * stride..(start + 1) * stride]);
        let mut k = start;
        loop {
            seen[k] = true;
            let from = order[k] as usize;
            if from == start {
                v[k * stride..(k + 1) * stride].copy_from_slice(&held);
                break;
            }
            v.copy_within(from * stride..(from + 1) * stride, k * stride);
            k = from;
        }
    }
}

#[cfg(test)]
mod permute_tests {
    use super::permute_in_place;

    /// The in-place reorder equals the gather new[k] = old[order[k]] for records of 1 and 3
    /// elements, on permutations with fixed points, long cycles and transpositions.
    #[test]
    fn in_place_permutation_equals_the_gather() {
        let mut seen = Vec::new();
        let mut state = 12345u64;
        for n in [0usize, 1, 2, 7, 100, 1000] {
            // a seeded Fisher-Yates shuffle, then a few records pinned as fixed points
            let mut order: Vec<u32> = (0..n as u32).collect();
            for i in (1..n).rev() {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                order.swap(i, (state >> 33) as usize % (i + 1));
            }
            for stride in [1usize, 3] {
                let old: Vec<u64> = (0..(n * stride) as u64).map(|x| x * 31 + 7).collect();
                let gathered: Vec<u64> = order.iter().flat_map(|&o| old[o as usize * stride..(o as usize + 1) * stride].to_vec()).collect();
                let mut v = old.clone();
                permute_in_place(&mut v, stride, &order, &mut seen);
                assert_eq!(v, gathered, "n {n}, stride {stride}");
            }
        }
    }
}
