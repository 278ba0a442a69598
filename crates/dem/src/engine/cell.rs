//! The periodic cell: a box [0, L_x) × [0, L_y) × [0, L_z) periodic in x, y and z, whose edge
//! lengths are degrees of freedom — a representative volume element (RVE) of the powder, with no
//! walls (issue 16; the paper's "averaging over representative volume elements").
//!
//! Kinematics (homogeneous deformation with fluctuating velocities): each axis a has a strain
//! rate D_a = L̇_a/L_a; a particle's velocity in the world is its stored (fluctuating) velocity
//! ṽ plus the affine D x. Every step the box moves and all centres are remapped affinely with it,
//! x_a ← x_a L_a(t + Δt)/L_a(t), so that the imposed strain reaches every particle at once (not
//! through the boundary alone). A pair's branch vector is the minimum image of x_j − x_i, and
//! its relative velocity includes the affine part, v_i − v_j' = ṽ_i − ṽ_j − D d (d the branch
//! vector from i to the image of j), which the dashpots and the sintering branch see as an
//! approach. (The −D ṽ term of the SLLOD equations is left out: D Δt ≲ 1e-4 in these runs.)
//!
//! Control, per axis, set by the process between `run` calls:
//! - [`AxisControl::StrainRate`]: D_a prescribed;
//! - [`AxisControl::Stress`]: σ_aa prescribed (tension positive). The edge is a rigid body of
//!   mass M_a (like the hot press's punch), pushed by the difference between the target and the
//!   averaged Love–Weber stress of the last force evaluation over the face area V/L_a:
//!   M_a L̈_a = (σ_target − σ_aa) V/L_a. The contacts' dashpots and viscous branches see the
//!   affine rate and damp the motion; in a steady state the averaged stress equals the target.
//!
//! The averaged stress σ = (1/V) Σ_pairs sym(d ⊗ f_i) is summed every step in the particle stage
//! over fixed blocks of particles (as the punch force), so the servo is bit-for-bit the same for
//! any number of threads.

use glam::DVec3;

/// How one axis of the cell is driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisControl {
    /// Prescribed strain rate D_a = L̇_a/L_a, 1/s (negative: shortening).
    StrainRate(f64),
    /// Prescribed averaged normal stress σ_aa, Pa (tension positive; −P for a pressure P).
    Stress(f64),
}

/// The box of a periodic world.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicCell {
    /// Edge lengths, m (the box is [0, L)).
    pub lengths: DVec3,
    /// Edge velocities L̇, m/s.
    pub velocity: DVec3,
    pub control: [AxisControl; 3],
    /// Inertia of each stress-controlled edge, kg.
    pub mass: DVec3,
    /// Averaged stress at the last force evaluation, Pa (tension positive); a
    /// [`crate::engine::averaging::Tensor`] (spelled out: the averaging reads the cell).
    pub stress: [[f64; 3]; 3],
    /// Edge lengths at the last neighbour-list build.
    pub ref_lengths: DVec3,
    /// The pair-list cutoff of the largest pair, 2 r_max + max_gap + skin, at that build.
    pub list_reach: f64,
}

impl PeriodicCell {
    /// A box of edge lengths `lengths` at rest, strain rate 0 on every axis.
    pub fn new(lengths: DVec3) -> Self {
        PeriodicCell {
            lengths,
            velocity: DVec3::ZERO,
            control: [AxisControl::StrainRate(0.0); 3],
            mass: DVec3::ONE,
            stress: [[0.0; 3]; 3],
            ref_lengths: lengths,
            list_reach: 0.0,
        }
    }

    pub fn volume(&self) -> f64 {
        self.lengths.x * self.lengths.y * self.lengths.z
    }

    /// Strain rates D_a = L̇_a/L_a, 1/s.
    pub fn strain_rate(&self) -> DVec3 {
        self.velocity / self.lengths
    }

    /// The minimum image of a separation (valid while every edge exceeds twice the reach of a
    /// pair; [`PeriodicCell::fits`]).
    #[inline(always)]
    pub fn minimum_image(&self, d: DVec3) -> DVec3 {
        minimum_image(d, self.lengths, self.lengths.recip())
    }

    /// Whether every edge is longer than twice `reach`, so that a pair has one image within it.
    pub fn fits(&self, reach: f64) -> bool {
        self.lengths.min_element() > 2.0 * reach
    }

    /// Sets the edge velocities for the step from `time` to `time + dt` (from the stress of the
    /// last evaluation for stress-controlled axes) and moves the edges; returns the factor
    /// L_a(t + dt)/L_a(t) by which the centres are remapped.
    pub fn advance(&mut self, dt: f64) -> DVec3 {
        let v = self.volume();
        let old = self.lengths;
        let mut l = old.to_array();
        let mut vel = self.velocity.to_array();
        let m = self.mass.to_array();
        for a in 0..3 {
            match self.control[a] {
                AxisControl::StrainRate(d) => vel[a] = d * l[a],
                AxisControl::Stress(target) => {
                    // semi-implicit Euler of M L̈ = (σ_target − σ_aa) A, A = V/L
                    let area = v / l[a];
                    vel[a] += dt * (target - self.stress[a][a]) * area / m[a];
                }
            }
            l[a] += vel[a] * dt;
        }
        self.velocity = DVec3::from_array(vel);
        self.lengths = DVec3::from_array(l);
        self.lengths / old
    }

    /// Largest |L_a/L_a,ref − 1| since the last neighbour-list build.
    pub fn strain_since_build(&self) -> f64 {
        (self.lengths / self.ref_lengths - DVec3::ONE).abs().max_element()
    }
}

/// d − L round(d/L), componentwise, rounding half to even by adding and taking away 1.5·2^52:
/// exact for |d/L| < 2^51, and two additions where `f64::round` is a call into libm without
/// SSE4.1 (6 % of a periodic sintering step, perf). Only exact halves round differently from
/// `round` (away from zero), and for them both images are equally near.
#[inline(always)]
pub fn minimum_image(d: DVec3, l: DVec3, inv_l: DVec3) -> DVec3 {
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let round = |x: f64| (x + SHIFT) - SHIFT;
    DVec3::new(d.x - l.x * round(d.x * inv_l.x), d.y - l.y * round(d.y * inv_l.y), d.z - l.z * round(d.z * inv_l.z))
}

/// x wrapped into [0, L), componentwise.
#[inline(always)]
pub fn wrap(x: DVec3, l: DVec3) -> DVec3 {
    let w = |x: f64, l: f64| {
        let y = x - l * (x / l).floor();
        // rounding can give exactly l for x slightly below 0
        if y >= l {
            0.0
        } else {
            y
        }
    };
    DVec3::new(w(x.x, l.x), w(x.y, l.y), w(x.z, l.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_image_and_wrap() {
        let l = DVec3::new(10.0, 20.0, 30.0);
        let d = minimum_image(DVec3::new(9.0, -11.0, 14.0), l, l.recip());
        assert_eq!(d, DVec3::new(-1.0, 9.0, 14.0));
        assert_eq!(wrap(DVec3::new(-1.0, 41.0, 29.5), l), DVec3::new(9.0, 1.0, 29.5));
        assert_eq!(wrap(DVec3::new(-1e-17, 0.0, 0.0), l).x, 0.0);
    }

    /// A stress-controlled edge is a rigid body under the stress difference (semi-implicit
    /// Euler); a strain-rate-controlled one follows its rate.
    #[test]
    fn stress_controlled_edge_accelerates_under_the_difference() {
        let mut c = PeriodicCell::new(DVec3::new(1.0, 2.0, 4.0));
        c.control = [AxisControl::StrainRate(0.0), AxisControl::StrainRate(-1e-3), AxisControl::Stress(-5.0)];
        c.mass = DVec3::splat(100.0);
        c.stress[2][2] = -7.0; // more compressive than the target: the edge opens
        let dt = 0.01;
        for _ in 0..10 {
            let s = c.advance(dt);
            assert!(s.x == 1.0 && (s.y - (1.0 - 1e-3 * dt)).abs() < 1e-15);
        }
        assert!(c.velocity.z > 0.0 && c.lengths.z > 4.0);
        // the edge velocity: Σ Δt Δσ A_k/M with A_k = L_x L_y(t_k) (L_y shrinks at 1e-3 1/s)
        let v: f64 = (0..10).map(|k| dt * 2.0 * 2.0 * (1.0 - 1e-3 * dt).powi(k) / 100.0).sum();
        assert!((c.velocity.z / v - 1.0).abs() < 1e-12, "{} vs {v}", c.velocity.z);
    }
}
