//! Engine properties: results identical across thread counts, checkpoint/restart bit for bit,
//! contact history kept across neighbour-list rebuilds, and the static force balance of a
//! pressed column in the die (punch = bottom + wall friction, Janssen).

use glam::DVec3;
use sinterscale_dem::engine::checkpoint;
use sinterscale_dem::{Punch, PunchControl, Schedule};

mod common;
use common::{add_servo, column};

fn run_in_pool(threads: usize, f: impl FnOnce() -> Vec<u8> + Send) -> Vec<u8> {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

#[test]
fn identical_results_for_1_and_2_threads() {
    let go = || {
        let mut w = column(400, 60e-6, 0.3, 0.3, 11);
        w.run(6000);
        add_servo(&mut w, 20e6);
        w.run(6000);
        assert!(w.rebuilds > 2, "the test must cross neighbour-list rebuilds");
        assert!(w.contacts.out.iter().filter(|o| o.h > 0.0).count() > 100);
        checkpoint::to_bytes(&w, &serde_json::Value::Null)
    };
    let a = run_in_pool(1, go);
    let b = run_in_pool(2, go);
    assert!(a == b, "1 and 2 threads differ");
}

/// Found by the domain-decomposition tests: `compute_forces` on a world whose forces were valid
/// (after `run`) also gave the velocities a half-kick, so every extra evaluation moved the
/// spheres' velocities by F dt/2m. An evaluation now leaves the state of the spheres as it is.
/// (Its forces are not a fixed point: a sliding contact's spring is capped at the Coulomb limit
/// by the evaluation, and the next one finds it sticking, with its damping back, as in LIGGGHTS.)
#[test]
fn computing_forces_leaves_the_velocities_alone() {
    let mut w = column(200, 30e-6, 0.3, 0.3, 15);
    w.run(8000);
    let (pos, vel, omega) = (w.particles.pos.clone(), w.particles.vel.clone(), w.particles.omega.clone());
    w.compute_forces();
    w.compute_forces();
    assert!(w.particles.vel == vel && w.particles.omega == omega, "an evaluation moved the velocities");
    assert!(w.particles.pos == pos);
    assert!(w.particles.force.iter().any(|f| f.length() > 0.0));
}

/// Found by the fuzz harness: a checkpoint of a world written before its first step (no pair
/// list built yet) was refused on reading ("contact list size mismatch"). It now loads, and the
/// resumed world runs exactly as the original.
#[test]
fn checkpoint_of_an_unstepped_world_resumes_bit_for_bit() {
    let mut w = column(60, 25e-6, 0.3, 0.3, 13);
    let bytes = checkpoint::to_bytes(&w, &serde_json::Value::Null);
    let (mut r, _) = checkpoint::from_bytes(&bytes, w.law.clone()).unwrap();
    w.run(4000);
    r.run(4000);
    assert!(w.contacts.out.iter().any(|o| o.h > 0.0), "contacts formed in the 4000 steps");
    assert!(checkpoint::to_bytes(&w, &serde_json::Value::Null) == checkpoint::to_bytes(&r, &serde_json::Value::Null));
}

#[test]
fn checkpoint_restart_is_bit_for_bit() {
    let mut w = column(300, 35e-6, 0.3, 0.3, 12);
    w.run(4000);
    add_servo(&mut w, 10e6);
    w.run(1000);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ck.bin");
    checkpoint::save(&path, &w, &serde_json::json!({"note": "mid-press"}), sinterscale_core::checkpoint::ConfigHash::NONE).unwrap();
    w.run(3000);
    let straight = checkpoint::to_bytes(&w, &serde_json::Value::Null);
    let (mut r, extra) = checkpoint::load(&path, w.law.clone()).unwrap();
    assert_eq!(extra["note"], "mid-press");
    r.run(3000);
    let resumed = checkpoint::to_bytes(&r, &serde_json::Value::Null);
    assert!(straight == resumed, "resumed run differs");
    // the file carries the hash of the config it was made with, and a flipped byte of the state
    // is refused by the checksum
    let h = sinterscale_core::checkpoint::ConfigHash::of_bytes(b"format_version = 1\n");
    checkpoint::save(&path, &r, &serde_json::Value::Null, h).unwrap();
    assert_eq!(checkpoint::load_with_config(&path, w.law.clone()).unwrap().2, h);
    let mut b = std::fs::read(&path).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0x10;
    std::fs::write(&path, &b).unwrap();
    let e = checkpoint::load(&path, w.law.clone()).err().unwrap();
    assert!(e.to_string().contains("checksum"), "{e}");
    // a damaged file is a clear error, not a panic
    std::fs::write(&path, b"SINTERSCALE-DEM2garbage").unwrap();
    let e = checkpoint::load(&path, w.law.clone()).err().unwrap();
    assert!(e.to_string().contains("checkpoint"), "{e}");
}

#[test]
fn history_survives_rebuilds() {
    // a sphere sliding slowly on the plate in stick: its wall spring must not reset when the
    // list is rebuilt (spatial sort and renumbering happen at every rebuild)
    let mut w = column(200, 30e-6, 0.3, 0.3, 13);
    w.run(8000);
    let before: Vec<(u32, DVec3)> = (0..w.particles.len()).map(|i| (w.particles.id[i], w.particles.pos[i])).collect();
    let states_before = w.contacts.state.iter().filter(|s| s.xi != DVec3::ZERO).count();
    w.rebuild();
    w.run(1);
    let states_after = w.contacts.state.iter().filter(|s| s.xi != DVec3::ZERO).count();
    assert!(states_before > 50);
    assert_eq!(w.lost_states, 0);
    // every touching pair kept a spring (new contacts may add a few)
    assert!(states_after + 2 >= states_before, "{states_before} -> {states_after}");
    // ids follow the particles
    for (id, x) in before {
        let k = w.particles.id.iter().position(|&j| j == id).unwrap();
        assert!((w.particles.pos[k] - x).length() < 1e-7);
    }
}

#[test]
fn pressed_column_force_balance_janssen() {
    let mu_w = 0.3;
    let mut w = column(300, 30e-6, 0.3, mu_w, 14);
    w.run(15_000);
    let p_target = 30e6;
    add_servo(&mut w, p_target);
    w.run(30_000);
    let m = w.measure(None);
    eprintln!(
        "column: punch {:.6e} N, bottom {:.6e} N, wall friction up {:.6e} N, weight {:.3e} N, wall normal {:.6e} N, h {:.4e} m, K = {:.4}, KE {:.3e} J",
        m.punch_force_n,
        m.bottom_force_n,
        m.wall_friction_up_n,
        m.weight_n,
        m.wall_normal_force_n,
        m.height_m,
        m.wall_stress_pa / m.axial_stress_pa,
        m.kinetic_energy_j
    );
    // the servo holds the target (within its proportional band)
    assert!((m.axial_stress_pa / p_target - 1.0).abs() < 0.01, "{}", m.axial_stress_pa);
    // static equilibrium of the column: punch + weight = bottom + wall friction, to the residual
    // inertia (the unbalanced force is < 1e-4 of the contact forces at rest)
    let residual = m.punch_force_n + m.weight_n - m.bottom_force_n - m.wall_friction_up_n;
    assert!(residual.abs() < 2e-3 * m.punch_force_n, "balance residual {residual:e} N");
    // the wall carries load upward, never more than Coulomb allows
    assert!(m.wall_friction_up_n > 0.0);
    assert!(m.wall_friction_up_n <= mu_w * m.wall_normal_force_n * (1.0 + 1e-9));
    // Janssen: with the mean wall stress ratio K = σ_r/σ_p over the column height h, Coulomb
    // bounds the transmitted load, F_b/F_p ≥ 1 − 4 μ_w K h/D (+ W/F_p, the weight); Janssen's
    // exponential exp(−4 μ_w K h/D) (friction fully mobilised, K uniform) is printed for comparison
    let k = m.wall_stress_pa / m.axial_stress_pa;
    let x = 4.0 * mu_w * k * m.height_m / (2.0 * w.die.radius);
    let ratio = m.bottom_force_n / m.punch_force_n;
    eprintln!("column: F_b/F_p = {ratio:.4}, Coulomb bound {:.4}, Janssen exp {:.4}", 1.0 - x, (-x).exp());
    let wr = m.weight_n / m.punch_force_n;
    assert!(ratio >= 1.0 - x - 1e-3 && ratio < 1.0 + wr, "F_b/F_p = {ratio}, bound {}", 1.0 - x);
}

#[test]
fn force_and_velocity_controlled_punch() {
    // force control: a punch of mass M pushed with F settles where the powder pushes back with F
    let mut w = column(250, 35e-6, 0.3, 0.3, 15);
    w.run(12_000);
    let top = (0..w.particles.len()).map(|i| w.particles.pos[i].z + w.particles.radius[i]).fold(0.0, f64::max);
    let f_applied = 0.05;
    let m_punch = 50.0 * w.particles.mass[0];
    w.die.punch = Some(Punch::new(top + 0.1e-6, PunchControl::Force { force: Schedule::constant(f_applied), mass: m_punch }));
    w.invalidate();
    w.run(20_000);
    let mut mean = 0.0;
    for _ in 0..100 {
        w.run(50);
        mean += w.die.punch.as_ref().unwrap().force / 100.0;
    }
    eprintln!("force control: mean punch force {mean:.6e} N for {f_applied} N applied");
    assert!((mean / f_applied - 1.0).abs() < 0.01, "{mean}");
    // velocity control: the punch moves exactly v dt per step
    let z0 = w.die.punch.as_ref().unwrap().z;
    w.die.punch.as_mut().unwrap().control = PunchControl::Velocity { v: 0.01 };
    w.run(1000);
    let dz = w.die.punch.as_ref().unwrap().z - z0;
    assert!((dz / (0.01 * 1000.0 * 5e-10) - 1.0).abs() < 1e-9, "{dz}");
}

#[test]
fn mass_scaling_keeps_a_quasi_static_press_unchanged() {
    // docs/model.md §2.5: from one pressed state (20 MPa), raise the pressure to 30 MPa with true
    // masses and with masses ×4 (step ×2): the density increments must agree and the reported
    // checks (kinetic/elastic energy, unbalanced force) stay small. (Comparing two whole presses
    // from the loose state instead compares two chaotic realisations: they differed by 0.4-0.6 %.)
    let mut w = column(250, 35e-6, 0.3, 0.3, 16);
    w.run(12_000);
    let top = (0..w.particles.len()).map(|i| w.particles.pos[i].z + w.particles.radius[i]).fold(0.0, f64::max);
    w.die.punch = Some(Punch::new(top + 0.1e-6, PunchControl::Servo { pressure: Schedule::constant(20e6), kp: 3.0, v_max: 0.5 }));
    w.invalidate();
    w.run(40_000);
    let rho0 = w.relative_density();
    let bytes = checkpoint::to_bytes(&w, &serde_json::Value::Null);
    let branch = |scale: f64| {
        let (mut w, _) = checkpoint::from_bytes(&bytes, w.law.clone()).unwrap();
        w.params.dt *= scale.sqrt();
        w.particles.scale_mass(scale);
        w.params.mass_scale = scale;
        w.die.punch.as_mut().unwrap().control = PunchControl::Servo { pressure: Schedule::constant(30e6), kp: 3.0, v_max: 0.1 };
        w.run((30_000.0 / scale.sqrt()) as u64);
        w.measure(None)
    };
    let a = branch(1.0);
    let b = branch(4.0);
    let (da, db) = (a.relative_density - rho0, b.relative_density - rho0);
    eprintln!(
        "mass scaling: Δρ {da:.6} vs {db:.6} (from {rho0:.5}); KE/E_el {:.2e} vs {:.2e}; unbalanced {:.2e} vs {:.2e}",
        a.kinetic_energy_j / a.elastic_energy_j,
        b.kinetic_energy_j / b.elastic_energy_j,
        a.unbalanced_force_ratio,
        b.unbalanced_force_ratio
    );
    assert!((a.axial_stress_pa / 30e6 - 1.0).abs() < 0.01 && (b.axial_stress_pa / 30e6 - 1.0).abs() < 0.01, "target not reached");
    assert!(da > 0.0 && (db / da - 1.0).abs() < 0.05, "increments {da} vs {db}");
    assert!((b.relative_density / a.relative_density - 1.0).abs() < 5e-4);
    assert!(b.kinetic_energy_j / b.elastic_energy_j < 1e-2 && b.unbalanced_force_ratio < 1e-2);
}

/// The density map of the column's bulk (the column less a layer at the die wall, the bottom and
/// the top) holds the solid of that region: its volume-weighted mean is the relative density of
/// the same cylinder computed in one piece (`relative_density_inner`, a single sphere–cylinder
/// integral per sphere instead of differences of ring cylinders), to the Gauss–Legendre
/// quadrature (1e-4); with no layer it is the column's relative density.
#[test]
fn the_bulk_density_map_holds_the_bulk_solid() {
    use sinterscale_dem::engine::measure::InnerCylinder;
    let w = column(400, 30e-6, 0.3, 0.3, 7);
    let layer = 8e-6;
    for (margin, n_r, n_z) in [(0.0, 4, 6), (layer, 3, 5)] {
        let m = w.density_map_within(margin, n_r, n_z);
        let n = m.n_r as f64;
        let mean_r: f64 = m.radial().iter().enumerate().map(|(i, p)| p.1 * ((i + 1).pow(2) - i.pow(2)) as f64 / (n * n)).sum();
        let mean_z: f64 = m.axial().iter().map(|p| p.1).sum::<f64>() / m.n_z as f64;
        let whole =
            if margin == 0.0 { w.relative_density() } else { w.relative_density_inner(InnerCylinder { radius: 30e-6 - margin, margin }) };
        assert!(whole > 0.1, "{whole}");
        for got in [mean_r, mean_z] {
            assert!((got - whole).abs() < 1e-4, "margin {margin}: {got} vs {whole}");
        }
        assert!((m.radius - (30e-6 - margin)).abs() < 1e-15 && (m.height - (w.column_height() - 2.0 * margin)).abs() < 1e-15);
    }
}
