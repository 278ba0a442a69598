//! What the engine tests share: a settled column of spheres in the die, and a servo punch on it;
//! a periodic gas; the small die config whose particles, contact and cycle the RVE tests take.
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

/// A periodic gas of 400 spheres of 3–5 µm at solid fraction 0.43, in a box whose x edge is
/// `stretch_x` times the others, at rest (`mass_scale`: the world's), compressed by its
/// stress-controlled edges (σ = −2 MPa on x and y) and the strain rate `rate_z` on z.
pub fn periodic_gas(seed: u64, stretch_x: f64, rate_z: f64, mass_scale: f64) -> World<HertzMindlin> {
    use sinterscale_dem::engine::cell::{AxisControl, PeriodicCell};
    let dist = SizeDistribution::Normal { mean: 4e-6, std: 0.4e-6, min: 3e-6, max: 5e-6 };
    let n = 400;
    let edge = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI * 4e-6f64.powi(3) * 1.05 / 0.45).cbrt();
    let pk = packing::random_periodic(n, &dist, edge, seed).unwrap();
    let mut p = Particles::new();
    for (x, r) in pk.centres.iter().zip(&pk.radii) {
        p.push(DVec3::new(x.x * stretch_x, x.y, x.z), *r, NIAL.density, 0);
    }
    let mut cell = PeriodicCell::new(DVec3::new(stretch_x * edge, edge, edge));
    cell.control = [AxisControl::Stress(-2e6), AxisControl::Stress(-2e6), AxisControl::StrainRate(rate_z)];
    cell.mass = DVec3::splat(1e-9);
    let law = HertzMindlin::single(NIAL, 0.3, 0.5, DampingModel::ExactRestitution);
    World::periodic(p, cell, law, WorldParams { dt: 2e-10, gravity: DVec3::ZERO, skin: 0.8e-6, mass_scale })
}

/// The die config whose particles, contact and cycle the RVE tests take (the die itself is not
/// used): spheres of 4 µm ± 10 %, a 1-minute ramp from 293 K to 1673 K and a 10-minute hold.
pub fn rve_die_config(dir: &std::path::Path) -> std::path::PathBuf {
    let text = r#"format_version = 1
title = "RVE test"
[die]
radius_m = 25e-6
[particles]
count = 150
seed = 5
distribution = { kind = "normal", mean_m = 4e-6, std_m = 0.4e-6 }
[time]
mass_scale = 100.0
skin_m = 1.6e-6
[press]
pressure_pa = 30e6
steps = 100
[sinter]
temperature_schedule = [[0.0, 293.0], [60.0, 1673.0], [660.0, 1673.0]]
"#;
    let p = dir.join("die.toml");
    std::fs::write(&p, text).unwrap();
    p
}
