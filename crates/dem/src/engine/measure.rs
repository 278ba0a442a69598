//! Measurements of a world: punch and wall forces and stresses, relative density (overall and
//! in an inner measuring cylinder, docs/model.md §2.6), coordination, energies and the quasi-static
//! checks of docs/model.md §2.5.

use crate::engine::walls::WallId;
use crate::engine::world::World;
use crate::laws::{ContactGeometry, ContactLaw, Partner};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The additive parts of the quasi-static indicators ([`World::quasi_static_sums`]): over the
/// ranks of a decomposed run they add up to the whole world's.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct QuasiStaticSums {
    pub kinetic: f64,
    pub elastic: f64,
    /// Σ |F| over the contacts (pairs and walls).
    pub contact_force: f64,
    /// Σ |F_net| over the spheres.
    pub net_force: f64,
    pub contacts: f64,
    pub wall_contacts: f64,
}

impl QuasiStaticSums {
    pub fn to_words(self) -> Vec<f64> {
        vec![self.kinetic, self.elastic, self.contact_force, self.net_force, self.contacts, self.wall_contacts]
    }

    pub fn add_words(&mut self, w: &[f64]) {
        self.kinetic += w[0];
        self.elastic += w[1];
        self.contact_force += w[2];
        self.net_force += w[3];
        self.contacts += w[4];
        self.wall_contacts += w[5];
    }

    /// Kinetic energy, elastic energy and the unbalanced force ratio (mean |F_net| over the mean
    /// contact force) of `n` spheres.
    pub fn indicators(&self, n: usize) -> (f64, f64, f64) {
        let net = self.net_force / n.max(1) as f64;
        let mean_contact = self.contact_force / (self.contacts + self.wall_contacts).max(1.0);
        (self.kinetic, self.elastic, if mean_contact > 0.0 { net / mean_contact } else { f64::NAN })
    }
}

/// A measuring cylinder about the die axis: radius, and the axial margin kept from the bottom
/// plate and from the top of the powder column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnerCylinder {
    pub radius: f64,
    pub margin: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurements {
    pub step: u64,
    pub time_s: f64,
    /// Punch-to-bottom height, or the top of the highest particle above the bottom without punch.
    pub height_m: f64,
    pub punch_z_m: Option<f64>,
    pub punch_velocity_m_s: Option<f64>,
    /// Force of the powder on the punch (compressive positive), N.
    pub punch_force_n: f64,
    /// Punch force over the die cross-section, Pa.
    pub axial_stress_pa: f64,
    /// Force of the powder on the bottom plate, N.
    pub bottom_force_n: f64,
    pub bottom_stress_pa: f64,
    /// Σ radial normal forces on the die wall, N.
    pub wall_normal_force_n: f64,
    /// Axial friction force of the die wall on the powder (upward positive), N.
    pub wall_friction_up_n: f64,
    /// Mean radial stress on the die wall over the column height, Pa.
    pub wall_stress_pa: f64,
    pub relative_density: f64,
    pub relative_density_inner: f64,
    /// 2 × particle–particle contacts / particles.
    pub coordination: f64,
    pub contacts: usize,
    pub wall_contacts: usize,
    /// Kinetic energy with the integrated (scaled) masses, J.
    pub kinetic_energy_j: f64,
    pub elastic_energy_j: f64,
    /// Mean |net force| / mean |contact normal force| (≪ 1 when quasi-static).
    pub unbalanced_force_ratio: f64,
    /// Total weight (true masses), N.
    pub weight_n: f64,
}

/// 16-point Gauss–Legendre nodes and weights on [−1, 1].
fn gauss_legendre() -> &'static [(f64, f64)] {
    static GL: std::sync::OnceLock<Vec<(f64, f64)>> = std::sync::OnceLock::new();
    GL.get_or_init(|| {
        let n = 16;
        let mut v = Vec::with_capacity(n);
        for k in 0..n {
            let mut x = (std::f64::consts::PI * (k as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 0.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for m in 2..=n {
                    let p2 = ((2 * m - 1) as f64 * x * p1 - (m - 1) as f64 * p0) / m as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            v.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
        }
        v
    })
}

/// Area of the intersection of a disc of radius `a` at distance `d` from the centre of a disc of
/// radius `r`.
pub fn disc_overlap_area(a: f64, d: f64, r: f64) -> f64 {
    use std::f64::consts::PI;
    if a <= 0.0 || r <= 0.0 || d >= a + r {
        return 0.0;
    }
    if d + a <= r {
        return PI * a * a;
    }
    if d + r <= a {
        return PI * r * r;
    }
    let c1 = ((d * d + a * a - r * r) / (2.0 * d * a)).clamp(-1.0, 1.0);
    let c2 = ((d * d + r * r - a * a) / (2.0 * d * r)).clamp(-1.0, 1.0);
    let k = ((-d + a + r) * (d + a - r) * (d - a + r) * (d + a + r)).max(0.0);
    a * a * c1.acos() + r * r * c2.acos() - 0.5 * k.sqrt()
}

/// Volume of a sphere (centre `c`, radius `rs`) inside the cylinder ρ < `rc`, z0 < z < z1.
pub fn sphere_in_cylinder_volume(c: DVec3, rs: f64, rc: f64, z0: f64, z1: f64) -> f64 {
    use std::f64::consts::PI;
    let (za, zb) = ((c.z - rs).max(z0), (c.z + rs).min(z1));
    if zb <= za {
        return 0.0;
    }
    let d = (c.x * c.x + c.y * c.y).sqrt();
    if d >= rs + rc {
        return 0.0;
    }
    if d + rs <= rc {
        // full discs: V = π ∫ (rs² − (z − c)²) dz
        let f = |z: f64| rs * rs * (z - c.z) - (z - c.z).powi(3) / 3.0;
        return PI * (f(zb) - f(za));
    }
    // z = c + rs sin θ: the slice radius is rs cos θ and dz = rs cos θ dθ (smooth integrand)
    let ta = ((za - c.z) / rs).clamp(-1.0, 1.0).asin();
    let tb = ((zb - c.z) / rs).clamp(-1.0, 1.0).asin();
    let (m, h) = (0.5 * (ta + tb), 0.5 * (tb - ta));
    // two panels for accuracy near the boundary crossing
    let mut v = 0.0;
    for (lo, hi) in [(m - h, m), (m, m + h)] {
        let (mm, hh) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        for &(x, w) in gauss_legendre() {
            let t = mm + hh * x;
            let ct = t.cos();
            v += w * hh * disc_overlap_area(rs * ct, d, rc) * rs * ct;
        }
    }
    v
}

/// The solid fraction of a die specimen in rings × slices: `n_r` rings of equal width from the
/// axis to the die wall and `n_z` slices of equal height from the bottom to the top of the
/// column; `solid[k * n_r + i]` is the solid volume in ring i of slice k (exact sphere–cylinder
/// intersections, [`sphere_in_cylinder_volume`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DensityMap {
    pub radius: f64,
    pub bottom: f64,
    pub height: f64,
    pub n_r: usize,
    pub n_z: usize,
    pub solid: Vec<f64>,
}

impl DensityMap {
    fn ring_area(&self, i: usize) -> f64 {
        let dr = self.radius / self.n_r as f64;
        std::f64::consts::PI * dr * dr * (((i + 1) * (i + 1)) as f64 - (i * i) as f64)
    }

    /// (ring mid radius, relative density) over the column's whole height.
    pub fn radial(&self) -> Vec<(f64, f64)> {
        let dr = self.radius / self.n_r as f64;
        (0..self.n_r)
            .map(|i| {
                let v: f64 = (0..self.n_z).map(|k| self.solid[k * self.n_r + i]).sum();
                ((i as f64 + 0.5) * dr, v / (self.ring_area(i) * self.height))
            })
            .collect()
    }

    /// (slice mid height above the bottom, relative density) over the whole die section.
    pub fn axial(&self) -> Vec<(f64, f64)> {
        let dz = self.height / self.n_z as f64;
        let area = std::f64::consts::PI * self.radius * self.radius;
        (0..self.n_z)
            .map(|k| {
                let v: f64 = self.solid[k * self.n_r..(k + 1) * self.n_r].iter().sum();
                ((k as f64 + 0.5) * dz, v / (area * dz))
            })
            .collect()
    }
}

impl<L: ContactLaw> World<L> {
    /// The solid fraction in `n_r` rings × `n_z` slices of the die column ([`DensityMap`]).
    pub fn density_map(&self, n_r: usize, n_z: usize) -> DensityMap {
        self.density_map_within(0.0, n_r, n_z)
    }

    /// [`Self::density_map`] of the column less a layer `margin` thick at the die wall, the
    /// bottom and the top: the bulk, where a continuum's density can be compared (a packing
    /// against a flat wall is looser within about one diameter of it, a geometric layer a
    /// continuum does not have). The map's `radius`, `bottom` and `height` are the region's.
    pub fn density_map_within(&self, margin: f64, n_r: usize, n_z: usize) -> DensityMap {
        let (n_r, n_z) = (n_r.max(1), n_z.max(1));
        let margin = margin.max(0.0);
        let (radius, bottom, height) =
            (self.die.radius - margin, self.die.bottom_z + margin, (self.column_height() - 2.0 * margin).max(0.0));
        let (dr, dz) = (radius / n_r as f64, height / n_z as f64);
        let mut solid = vec![0.0; n_r * n_z];
        let p = &self.particles;
        for i in 0..p.len() {
            let (c, rs) = (p.pos[i], p.radius[i]);
            let d = (c.x * c.x + c.y * c.y).sqrt();
            let (i0, i1) = ((((d - rs) / dr).floor().max(0.0)) as usize, (((d + rs) / dr).ceil() as usize).min(n_r));
            let (k0, k1) =
                ((((c.z - rs - bottom) / dz).floor().max(0.0)) as usize, (((c.z + rs - bottom) / dz).ceil().max(0.0) as usize).min(n_z));
            for k in k0..k1 {
                let (z0, z1) = (bottom + k as f64 * dz, bottom + (k + 1) as f64 * dz);
                let mut inside = if i0 == 0 { 0.0 } else { sphere_in_cylinder_volume(c, rs, i0 as f64 * dr, z0, z1) };
                for ring in i0..i1 {
                    let outer = sphere_in_cylinder_volume(c, rs, (ring + 1) as f64 * dr, z0, z1);
                    solid[k * n_r + ring] += outer - inside;
                    inside = outer;
                }
            }
        }
        DensityMap { radius, bottom, height, n_r, n_z, solid }
    }

    /// Top of the powder column above the bottom plate (punch height when there is a punch).
    pub fn column_height(&self) -> f64 {
        match self.die.height() {
            Some(h) => h,
            None => {
                let p = &self.particles;
                (0..p.len()).map(|i| p.pos[i].z + p.radius[i]).fold(self.die.bottom_z, f64::max) - self.die.bottom_z
            }
        }
    }

    /// Solid volume over the cylinder volume of the column, docs/model.md §2.6 (over the box volume
    /// in a periodic world).
    pub fn relative_density(&self) -> f64 {
        match &self.cell {
            Some(c) => self.particles.solid_volume() / c.volume(),
            None => self.particles.solid_volume() / (self.die.area() * self.column_height()),
        }
    }

    /// Relative density inside `inner` (exact sphere–cylinder intersection volumes).
    pub fn relative_density_inner(&self, inner: InnerCylinder) -> f64 {
        let z0 = self.die.bottom_z + inner.margin;
        let z1 = self.die.bottom_z + self.column_height() - inner.margin;
        if z1 <= z0 || inner.radius <= 0.0 {
            return f64::NAN;
        }
        let p = &self.particles;
        let v: f64 = (0..p.len()).map(|i| sphere_in_cylinder_volume(p.pos[i], p.radius[i], inner.radius, z0, z1)).sum();
        v / (std::f64::consts::PI * inner.radius * inner.radius * (z1 - z0))
    }

    /// Particle–particle contacts per particle (touching pairs counted twice), the number of
    /// touching pairs, and the contacts each particle has (with walls) for output.
    pub fn coordination(&self) -> (f64, usize, Vec<u32>) {
        let n = self.particles.len();
        let mut per = vec![0u32; n];
        let mut c = 0usize;
        for (k, o) in self.contacts.out.iter().enumerate() {
            if o.h > 0.0 {
                let [i, j] = self.contacts.pairs[k];
                per[i as usize] += 1;
                per[j as usize] += 1;
                c += 1;
            }
        }
        let z = if n > 0 { 2.0 * c as f64 / n as f64 } else { 0.0 };
        for (i, w) in self.wall_out.iter().enumerate() {
            per[i] += w.touching.count_ones();
        }
        (z, c, per)
    }

    /// x_j − x_i, the minimum image in a periodic world.
    pub fn branch_vector(&self, i: usize, j: usize) -> DVec3 {
        let d = self.particles.pos[j] - self.particles.pos[i];
        match &self.cell {
            Some(c) => c.minimum_image(d),
            None => d,
        }
    }

    /// Geometry of pair k as the engine saw it (for energies and output).
    pub fn pair_geometry(&self, k: usize) -> ContactGeometry {
        let p = &self.particles;
        let [i, j] = self.contacts.pairs[k];
        let (i, j) = (i as usize, j as usize);
        let d = self.branch_vector(i, j);
        let dist = d.length();
        let u = p.radius[i] + p.radius[j] - dist;
        let n = d / dist;
        let (ai, aj) = (p.radius[i] - 0.5 * u, p.radius[j] - 0.5 * u);
        let affine = self.cell.as_ref().map_or(DVec3::ZERO, |c| c.strain_rate() * d);
        ContactGeometry {
            overlap: u,
            normal: n,
            v_rel: p.vel[i] - p.vel[j] - affine + (ai * p.omega[i] + aj * p.omega[j]).cross(n),
            r_eff: p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]),
            m_eff: p.mass[i] * p.mass[j] / (p.mass[i] + p.mass[j]),
            r_i: p.radius[i],
            r_j: p.radius[j],
            mat_i: p.material[i],
            mat_j: p.material[j],
            partner: Partner::Particle,
        }
    }

    /// The sums behind the quasi-static indicators of [`World::measure`] over the spheres
    /// `sphere(i)` keeps and the pairs `pair(k)` keeps (all of them in `measure`; a rank's share
    /// in a decomposed run: its own spheres, the pairs whose lower id it owns).
    pub(crate) fn quasi_static_sums(&self, sphere: impl Fn(usize) -> bool, pair: impl Fn(usize) -> bool) -> QuasiStaticSums {
        let p = &self.particles;
        let mut q = QuasiStaticSums::default();
        for (_, w) in self.wall_out.iter().enumerate().filter(|(i, _)| sphere(*i)) {
            q.wall_contacts += w.touching.count_ones() as f64;
            q.contact_force += w.bottom.length() + w.cylinder.length() + w.punch.length();
        }
        for (k, o) in self.contacts.out.iter().enumerate() {
            if o.h > 0.0 && pair(k) {
                let g = self.pair_geometry(k);
                q.elastic += self.law.elastic_energy(&g, &self.contacts.state[k]);
                q.contact_force += o.f.length();
                q.contacts += 1.0;
            }
        }
        // wall contacts' elastic energy (normal part only needs the overlap)
        for i in (0..p.len()).filter(|&i| sphere(i)) {
            let w = self.wall_out[i];
            let x = p.pos[i];
            let r = p.radius[i];
            let mut add = |id: WallId, u: f64, n: DVec3| {
                let g = ContactGeometry {
                    overlap: u,
                    normal: n,
                    v_rel: DVec3::ZERO,
                    r_eff: r,
                    m_eff: p.mass[i],
                    r_i: r,
                    r_j: f64::INFINITY,
                    mat_i: p.material[i],
                    mat_j: self.die.material,
                    partner: Partner::Wall(id),
                };
                q.elastic += self.law.elastic_energy(&g, &self.wall_state[3 * i + id as usize]);
            };
            if w.touching & 1 != 0 {
                add(WallId::Bottom, r - (x.z - self.die.bottom_z), DVec3::NEG_Z);
            }
            if w.touching & 2 != 0 {
                let rho = (x.x * x.x + x.y * x.y).sqrt();
                add(WallId::Cylinder, r + rho - self.die.radius, DVec3::new(x.x / rho, x.y / rho, 0.0));
            }
            if let (true, Some(pu)) = (w.touching & 4 != 0, self.die.punch.as_ref()) {
                add(WallId::Punch, r - (pu.z - x.z), DVec3::Z);
            }
        }
        for i in (0..p.len()).filter(|&i| sphere(i)) {
            q.kinetic += 0.5 * p.mass[i] * p.vel[i].length_squared() + 0.5 * p.inertia[i] * p.omega[i].length_squared();
            q.net_force += p.force[i].length();
        }
        q
    }

    pub fn measure(&self, inner: Option<InnerCylinder>) -> Measurements {
        let area = self.die.area();
        let (mut fb, mut fwn, mut fwz, mut fp) = (0.0, 0.0, 0.0, 0.0);
        for w in &self.wall_out {
            fb += w.bottom.z;
            fwn += w.cylinder_normal;
            fwz += w.cylinder.z;
            fp -= w.punch.z;
        }
        let (z, contacts, _) = self.coordination();
        let p = &self.particles;
        let q = self.quasi_static_sums(|_| true, |_| true);
        let (ke, eel, ub) = q.indicators(p.len());
        let wc = q.wall_contacts as usize;
        let weight = p.mass.iter().sum::<f64>() / self.params.mass_scale * self.params.gravity.length();
        let h = self.column_height();
        Measurements {
            step: self.step,
            time_s: self.time,
            height_m: h,
            punch_z_m: self.die.punch.as_ref().map(|p| p.z),
            punch_velocity_m_s: self.die.punch.as_ref().map(|p| p.v),
            punch_force_n: fp,
            axial_stress_pa: fp / area,
            bottom_force_n: fb,
            bottom_stress_pa: fb / area,
            wall_normal_force_n: fwn,
            wall_friction_up_n: fwz,
            wall_stress_pa: if h > 0.0 { fwn / (2.0 * std::f64::consts::PI * self.die.radius * h) } else { 0.0 },
            relative_density: self.relative_density(),
            relative_density_inner: inner.map_or(f64::NAN, |c| self.relative_density_inner(c)),
            coordination: z,
            contacts,
            wall_contacts: wc,
            kinetic_energy_j: ke,
            elastic_energy_j: eel,
            unbalanced_force_ratio: ub,
            weight_n: weight,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn sphere_cylinder_volumes() {
        let r = 1.0;
        let full = 4.0 / 3.0 * PI;
        // fully inside
        assert!((sphere_in_cylinder_volume(DVec3::ZERO, r, 5.0, -5.0, 5.0) - full).abs() < 1e-12);
        // half space z > 0: half the sphere
        assert!((sphere_in_cylinder_volume(DVec3::ZERO, r, 5.0, 0.0, 5.0) - full / 2.0).abs() < 1e-12);
        // centred on the cylinder surface of a very large cylinder: half, by symmetry
        let v = sphere_in_cylinder_volume(DVec3::new(1000.0, 0.0, 0.0), r, 1000.0, -5.0, 5.0);
        assert!((v / (full / 2.0) - 1.0).abs() < 2e-3, "{v}");
        // a sphere through the axis of a thin cylinder of radius a: ≈ 2 π a² r for a ≪ r
        // (exact: the volume of the cylinder inside the sphere, 4π/3 (r³ − (r² − a²)^{3/2}))
        let a = 0.1;
        let v = sphere_in_cylinder_volume(DVec3::ZERO, r, a, -5.0, 5.0);
        let exact = 4.0 * PI / 3.0 * (r.powi(3) - (r * r - a * a).powf(1.5));
        assert!((v / exact - 1.0).abs() < 1e-3, "{v} vs {exact}");
        assert_eq!(disc_overlap_area(1.0, 3.0, 1.0), 0.0);
        assert!((disc_overlap_area(1.0, 0.0, 1.0) - PI).abs() < 1e-12);
    }
}
