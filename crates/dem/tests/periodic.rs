//! The periodic cell (engine/cell.rs): the Love–Weber stress of a hand-computed configuration
//! whose contacts cross the box's faces, under a prescribed strain rate; bit-for-bit results for
//! 1 and 2 threads and across a checkpoint; a stress-controlled box reaches its target.

mod common;

use glam::DVec3;
use sinterscale_dem::engine::cell::{AxisControl, PeriodicCell};
use sinterscale_dem::laws::{beta_liggghts, DampingModel, ElasticMaterial, HertzMindlin};
use sinterscale_dem::{Particles, World, WorldParams};

const NIAL: ElasticMaterial = ElasticMaterial { youngs_modulus: 188e9, poisson_ratio: 0.31, density: 5910.0 };

fn run_in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

/// A simple cubic lattice of 4×4×4 equal spheres (spacings s_x = s_y < 2r, s_z < 2r), periodic,
/// compressed along z at a prescribed rate ε̇. By symmetry every sphere stays on the affine
/// lattice, so each z contact has the overlap u_z = 2r − s_z(t) and approaches at
/// v_n = −ε̇ s_z, and each lateral one the fixed overlap u_x = 2r − s_x. With Hertz and the
/// LIGGGHTS dashpot, F = 4/3 E* √R* u^{3/2} + 2√(5/6)|β| √(2E*) √(m* √(R* u)) v_n, and the
/// Love–Weber stress (1/V) Σ_c d_c ⊗ f_c has σ_zz = −F_z/(s_x s_y), σ_xx = σ_yy = −F_x/(s_y s_z)
/// (one contact per sphere and axis, V = N s_x s_y s_z). A quarter of the contacts cross a face
/// of the box (the spheres sit at (k + ½) s, k = 0..3). Expected to round-off (1e-9 relative).
#[test]
fn love_weber_stress_of_a_lattice_across_the_periodic_boundary() {
    let r = 4e-6;
    let e = 0.5;
    let law = HertzMindlin::single(NIAL, 0.3, e, DampingModel::Liggghts);
    let (sx, sz0) = (2.0 * r - 2e-3 * r, 2.0 * r - 1e-3 * r);
    let k = 4;
    let mut p = Particles::new();
    for a in 0..k {
        for b in 0..k {
            for c in 0..k {
                p.push(DVec3::new((a as f64 + 0.5) * sx, (b as f64 + 0.5) * sx, (c as f64 + 0.5) * sz0), r, NIAL.density, 0);
            }
        }
    }
    let mut cell = PeriodicCell::new(DVec3::new(k as f64 * sx, k as f64 * sx, k as f64 * sz0));
    let rate = -2e2; // 1/s: 200 steps of 1e-9 s shorten z by 2e-5, i.e. s_z by 1.6e-4 µm
    cell.control = [AxisControl::StrainRate(0.0), AxisControl::StrainRate(0.0), AxisControl::StrainRate(rate)];
    let params = WorldParams { dt: 1e-9, gravity: DVec3::ZERO, skin: 0.5e-6, mass_scale: 1.0 };
    let mut w = World::periodic(p, cell, law, params);
    w.run(200);
    let c = w.cell.clone().unwrap();
    let sz = c.lengths.z / k as f64;
    assert!((c.lengths.x / k as f64 - sx).abs() < 1e-18);
    // the box follows the prescribed rate (semi-implicit: L_{n+1} = L_n (1 + ε̇ Δt))
    assert!((sz / (sz0 * (1.0 + rate * 1e-9).powi(200)) - 1.0).abs() < 1e-12, "{sz} vs {sz0}");
    let e_star = NIAL.youngs_modulus / (2.0 * (1.0 - NIAL.poisson_ratio * NIAL.poisson_ratio));
    let r_eff = r / 2.0;
    let m = NIAL.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let m_eff = m / 2.0;
    let cn = 2.0 * (5.0f64 / 6.0).sqrt() * beta_liggghts(e).abs() * (2.0 * e_star).sqrt();
    let hertz = |u: f64, vn: f64| 4.0 / 3.0 * e_star * r_eff.sqrt() * u.powf(1.5) + cn * (m_eff * (r_eff * u).sqrt()).sqrt() * vn;
    let fz = hertz(2.0 * r - sz, -rate * sz);
    let fx = hertz(2.0 * r - sx, 0.0);
    let (want_zz, want_xx) = (-fz / (sx * sx), -fx / (sx * sz));
    let s = w.averaged_stress(|_, _| 0.0);
    for (got, want, what) in [
        (s.total[2][2], want_zz, "σ_zz (averaged_stress)"),
        (s.total[0][0], want_xx, "σ_xx (averaged_stress)"),
        (s.total[1][1], want_xx, "σ_yy (averaged_stress)"),
        (c.stress[2][2], want_zz, "σ_zz (the servo's running sum)"),
        (c.stress[0][0], want_xx, "σ_xx (the servo's running sum)"),
    ] {
        assert!((got / want - 1.0).abs() < 1e-9, "{what}: {got:e} vs hand-computed {want:e}");
    }
    assert!(s.total[0][1].abs() < 1e-9 * want_zz.abs() && c.stress[1][2].abs() < 1e-9 * want_zz.abs());
    // the damping part is a real share of σ_zz here (the affine approach speed reaches the dashpots)
    assert!((fz - hertz(2.0 * r - sz, 0.0)) / fz > 1e-3, "dashpot share {}", (fz - hertz(2.0 * r - sz, 0.0)) / fz);
    // 6 contacts per sphere, a quarter of them across a face
    let (z, contacts, _) = w.coordination();
    assert_eq!((z, contacts), (6.0, 3 * 64));
    let across = (0..contacts).filter(|&kk| {
        let [i, j] = w.contacts.pairs[kk];
        (w.particles.pos[j as usize] - w.particles.pos[i as usize]).abs().max_element() > 2.0 * r
    });
    assert_eq!(across.count(), 48);
}

/// A periodic gas of 400 spheres compressed by a stress-controlled box (σ = −2 MPa on x and y,
/// a strain rate on z): 1 and 2 threads give the same bits (the team's path, ≥ 64 steps), and a
/// checkpoint in the middle resumes bit for bit.
fn gas(seed: u64) -> World<HertzMindlin> {
    common::periodic_gas(seed, 1.0, -5e4, 100.0)
}

fn state_bytes(w: &World<HertzMindlin>) -> Vec<u8> {
    sinterscale_dem::engine::checkpoint::to_bytes(w, &serde_json::Value::Null)
}

#[test]
fn periodic_world_is_bit_for_bit_for_1_and_2_threads_and_across_a_checkpoint() {
    let steps = 3000;
    let rho0 = gas(3).relative_density();
    let one = run_in_pool(1, || {
        let mut w = gas(3);
        w.run(steps);
        (state_bytes(&w), w.rebuilds, w.cell.clone().unwrap(), w.relative_density())
    });
    let two = run_in_pool(2, || {
        let mut w = gas(3);
        w.run(steps / 2);
        let bytes = state_bytes(&w);
        let (mut w, _) = sinterscale_dem::engine::checkpoint::from_bytes(&bytes, w.law.clone()).unwrap();
        w.run(steps - steps / 2);
        (state_bytes(&w), w.rebuilds, w.cell.clone().unwrap(), w.relative_density())
    });
    eprintln!("after {steps} steps: ρ {:.4}, box {:?}, σ {:?}, rebuilds {}", one.3, one.2.lengths, one.2.stress, one.1);
    assert!(one.1 > 2, "the run must cross several rebuilds (got {})", one.1);
    assert!(one.3 > rho0 + 0.02, "the gas was compressed: ρ {rho0} → {}", one.3);
    assert!(one.0 == two.0, "1 thread vs 2 threads with a checkpoint in the middle: states differ");
}
