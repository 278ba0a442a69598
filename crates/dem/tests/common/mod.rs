//! What the engine tests share: a settled column of spheres in the die, and a servo punch on it.
#![allow(dead_code)] // each test file uses its own part

use glam::DVec3;
use sinterscale_dem::distribution::SizeDistribution;
use sinterscale_dem::laws::{DampingModel, ElasticMaterial};
use sinterscale_dem::{packing, Die, HertzMindlin, Particles, Punch, PunchControl, Schedule, World, WorldParams};

pub const NIAL: ElasticMaterial = ElasticMaterial { youngs_modulus: 188e9, poisson_ratio: 0.31, density: 5910.0 };

/// A loose packing of `n` spheres (r = 4 µm ± 10 %) in a die of radius `rc`, settled under
/// strongly amplified gravity (1e7 m/s², so the bed falls and settles in a few thousand steps),
/// with wall friction `mu_w`.
pub fn column(n: usize, rc: f64, mu: f64, mu_w: f64, seed: u64) -> World<HertzMindlin> {
    let d = SizeDistribution::Uniform { min: 3.6e-6, max: 4.4e-6 };
    let vol = n as f64 * 4.0 / 3.0 * std::f64::consts::PI * 4e-6f64.powi(3) * 1.03;
    let h = vol / (0.3 * std::f64::consts::PI * (rc - 4e-6).powi(2));
    let pk = packing::random_loose(n, &d, rc, h, seed).unwrap();
    let mut p = Particles::new();
    for (x, r) in pk.centres.iter().zip(&pk.radii) {
        p.push(*x, *r, NIAL.density, 0);
    }
    let law = HertzMindlin::new(
        &[NIAL, NIAL],
        &[vec![mu, mu_w], vec![mu_w, mu_w]],
        &[vec![0.5, 0.5], vec![0.5, 0.5]],
        DampingModel::ExactRestitution,
    );
    let mut die = Die::new(rc);
    die.material = 1;
    World::new(p, die, law, WorldParams { dt: 5e-10, gravity: DVec3::new(0.0, 0.0, -1e7), skin: 1.6e-6, mass_scale: 1.0 })
}

pub fn add_servo(w: &mut World<HertzMindlin>, pressure: f64) {
    let top = (0..w.particles.len()).map(|i| w.particles.pos[i].z + w.particles.radius[i]).fold(0.0, f64::max);
    w.die.punch = Some(Punch::new(top + 0.2e-6, PunchControl::Servo { pressure: Schedule::constant(pressure), kp: 3.0, v_max: 0.5 }));
    w.invalidate();
}
