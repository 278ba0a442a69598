//! The sintering contact through the engine (two spheres in a World), the hot-pressing process
//! (mass-scaling check, config errors, a tiny end-to-end run) and a tiny calibration.

use glam::DVec3;
use sinterscale_core::arrhenius::Arrhenius;
use sinterscale_dem::laws::sintering::{neck_growth_ode, SinterMaterial, SinterParams, SinteringLaw};
use sinterscale_dem::laws::{DampingModel, ElasticMaterial};
use sinterscale_dem::process::{calibrate, hot_press as sinter};
use sinterscale_dem::{Die, HertzMindlin, Particles, World, WorldParams};
use std::path::PathBuf;

const R: f64 = 4e-6;
const RHO: f64 = 5910.0;
const T_K: f64 = 1673.0;

fn law() -> SinteringLaw {
    let m = ElasticMaterial { youngs_modulus: 188e9, poisson_ratio: 0.31, density: RHO };
    let p = SinterParams::new(SinterMaterial {
        gb_diffusion: Arrhenius::from_kj_mol(9e-5, 213.0),
        gb_width: 0.5e-9,
        atomic_volume: 1.1357e-29,
        surface_energy: 2.0,
        dihedral_angle: 150f64.to_radians(),
    });
    SinteringLaw::new(HertzMindlin::single(m, 0.3, 0.5, DampingModel::Liggghts), p)
}

/// Overlap of a Hertz contact carrying force f: f = 4/3 E* sqrt(R*) u^{3/2}.
fn hertz_overlap(law: &SinteringLaw, f: f64, r_eff: f64) -> f64 {
    let e = law.cold.pair(0, 0).e_star;
    (3.0 * f / (4.0 * e * r_eff.sqrt())).powf(2.0 / 3.0)
}

/// Runs a pair in a World and compares its approach u(t) − u0 with the ODE
/// du/dt = (F_ext + F_s)/η_n integrated independently (RK4, to 1e-6).
fn pair_through_engine(f_ext: f64) {
    let law = law();
    let p = law.params;
    let r_eff = R / 2.0;
    let fs0 = p.driving_force(R, 0.0);
    // start at the overlap whose Hertz force balances F_ext + F_s: the law starts its Maxwell
    // branch from that force, so the pair is in equilibrium and only flows
    let u0 = hertz_overlap(&law, f_ext + fs0, r_eff);
    let m_true = RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let mut parts = Particles::new();
    let (z1, g) = if f_ext == 0.0 {
        // free pair, far from every wall
        (100e-6, 0.0)
    } else {
        // the lower sphere rests on the plate; gravity on the upper one is the external force
        let g = f_ext / m_true;
        let uw = {
            let e = law.cold.pair(0, 0).e_star;
            (3.0 * 2.0 * f_ext / (4.0 * e * R.sqrt())).powf(2.0 / 3.0)
        };
        (R - uw, g)
    };
    let horizontal = f_ext == 0.0;
    let d = 2.0 * R - u0;
    if horizontal {
        parts.push(DVec3::new(-0.5 * d, 0.0, z1), R, RHO, 0);
        parts.push(DVec3::new(0.5 * d, 0.0, z1), R, RHO, 0);
    } else {
        parts.push(DVec3::new(0.0, 0.0, z1), R, RHO, 0);
        parts.push(DVec3::new(0.0, 0.0, z1 + d), R, RHO, 0);
    }
    let params = WorldParams { dt: 2e-5, gravity: DVec3::new(0.0, 0.0, -g), skin: 0.5e-6, mass_scale: 1e9 };
    let mut w = World::new(parts, Die::new(1e-3), law.clone(), params);
    w.temperature = T_K;
    let times = [0.1, 0.3, 1.0, 3.0, 10.0];
    let ode = neck_growth_ode(&p, r_eff, T_K, f_ext, u0, &times, 1e-4);
    let mut t_done = 0.0;
    for (k, &t) in times.iter().enumerate() {
        let n = ((t - t_done) / w.params.dt).round() as u64;
        w.run(n);
        t_done += n as f64 * w.params.dt;
        let u = 2.0 * R - (w.particles.pos[1] - w.particles.pos[0]).length();
        let (dem, exact) = (u - u0, ode[k] - u0);
        println!("F_ext = {f_ext:e} N, t = {t} s: DEM Δu = {dem:.6e} m, ODE {exact:.6e} m, ratio {:.5}", dem / exact);
        assert!((dem / exact - 1.0).abs() < 0.02, "F_ext = {f_ext}, t = {t}: DEM Δu = {dem:e}, ODE {exact:e}");
    }
    // momentum bookkeeping of the free pair: no external force, so the centre of mass stays
    if f_ext == 0.0 {
        let c = 0.5 * (w.particles.pos[0] + w.particles.pos[1]);
        assert!((c - DVec3::new(0.0, 0.0, z1)).length() < 1e-12 * R, "centre of mass moved to {c:?}");
        let pm = w.particles.vel[0] * w.particles.mass[0] + w.particles.vel[1] * w.particles.mass[1];
        assert!(pm.length() < 1e-9 * w.particles.mass[0] * 1e-6, "momentum {pm:?}");
    }
}

/// docs/model.md §2.4: two free equal spheres in the engine follow du/dt = F_s(a)/η_n(a) within 2 %
/// over two decades of time (measured: see the printed ratios).
#[test]
fn two_free_spheres_in_the_engine_follow_the_neck_growth_ode() {
    pair_through_engine(0.0);
}

/// A pressure-assisted pair (gravity on the upper sphere, the lower one on the plate, whose cold
/// contact stays elastic): du/dt = (F_ext + F_s)/η_n.
#[test]
fn pressure_assisted_pair_in_the_engine_follows_the_ode() {
    pair_through_engine(2e-3);
}

fn tiny_config(dir: &std::path::Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"format_version = 1
title = "tiny hot press"
[die]
radius_m = 25e-6
[particles]
count = 150
seed = 5
insertion_solid_fraction = 0.3
distribution = {{ kind = "normal", mean_m = 4e-6, std_m = 0.4e-6 }}
[time]
mass_scale = 100.0
gravity_m_s2 = 1e6
skin_m = 1.6e-6
[settle]
steps = 4000
[press]
pressure_pa = 30e6
steps = 4000
[output]
dir = "{out}"
csv_every = 1000
[sinter]
initial_temperature_k = 1000.0
heating_rate_k_min = 20.0
hold_temperature_k = 1673.0
hold_min = 10.0
settle_gravity_m_s2 = 1e8
{extra}
"#,
        out = dir.join("out").display()
    );
    let path = dir.join("sinter.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sinterscale-sinter-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// docs/model.md §2.5: halving the automatic mass-scaling factor changes the density curve by less
/// than 0.5 % (the same pressed compact, the same cycle).
#[test]
fn halving_the_mass_scale_changes_the_density_curve_by_less_than_half_a_percent() {
    let d = tmp("halving");
    let s = sinter::load(&tiny_config(&d, "")).unwrap();
    let pressed = sinter::press_stage(&s, &mut |_| {}).unwrap();
    let a = sinter::sinter_stage(&s, pressed.duplicate(s.law.clone()), &mut |_| {}).unwrap();
    let mut s2 = s.clone();
    s2.mass_scale = Some(0.5 * a.sinter_mass_scale);
    s2.press.out_dir = d.join("out-half");
    let b = sinter::sinter_stage(&s2, pressed, &mut |_| {}).unwrap();
    let rise = a.relative_density_final - a.curve.relative_density[0];
    assert!(rise > 0.02, "the tiny specimen must densify: {rise}");
    let worst = a.curve.relative_density.iter().zip(&b.curve.relative_density).map(|(x, y)| (x / y - 1.0).abs()).fold(0.0, f64::max);
    println!(
        "mass scale {:.3e} vs {:.3e}: ρ {:.5} → {:.5} vs {:.5}, worst relative difference {worst:.2e}; max KE/elastic {:.3e}, unbalanced {:.3e}",
        a.sinter_mass_scale,
        0.5 * a.sinter_mass_scale,
        a.curve.relative_density[0],
        a.relative_density_final,
        b.relative_density_final,
        a.max_kinetic_to_elastic_energy,
        a.max_unbalanced_force_ratio
    );
    let (k, _) = a
        .curve
        .relative_density
        .iter()
        .zip(&b.curve.relative_density)
        .enumerate()
        .map(|(k, (x, y))| (k, (x / y - 1.0).abs()))
        .fold((0, 0.0), |m, v| if v.1 > m.1 { v } else { m });
    println!("worst at t = {} s: {} vs {}", a.curve.time_s[k], a.curve.relative_density[k], b.curve.relative_density[k]);
    assert!(worst < 0.005, "worst relative density difference {worst}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A tiny end-to-end run writes every output and densifies monotonically in the hold.
#[test]
fn tiny_end_to_end_run_writes_outputs_and_densifies() {
    let d = tmp("e2e");
    let s = sinter::load(&tiny_config(&d, "")).unwrap();
    let th = (1673.0 - 1000.0) / 20.0 * 60.0;
    assert!((s.hold.0 - th).abs() < 1e-9 && (s.hold.1 - th - 600.0).abs() < 1e-9, "{:?}", s.hold);
    let r = sinter::run(&s, &mut |_| {}).unwrap();
    for f in [&r.csv, &r.press_csv, &r.pvd, &r.checkpoint, &r.out_dir.join("summary.json")] {
        assert!(f.exists(), "{} missing", f.display());
    }
    for p in &r.plots {
        assert!(p.exists(), "{} missing", p.display());
    }
    let t = sinterscale_core::io::Table::read_csv(&r.csv, &sinter::COLUMNS, &[]).unwrap();
    assert_eq!(t.column("time_s").unwrap().last().copied(), Some(th + 600.0));
    assert_eq!(r.hold_max_density_drop, 0.0, "densifies monotonically in the hold");
    assert!(r.relative_density_end_of_hold > r.relative_density_hold_start + 0.01, "{r:?}");
    assert!(r.neck_radius_over_r_final > 0.1 && r.neck_radius_over_r_final < (75f64).to_radians().sin() + 1e-9, "{r:?}");
    assert!(r.max_pressure_error_hold < 0.05, "punch pressure error {}", r.max_pressure_error_hold);
    // σ_sint > 0 once the contacts sinter
    let ss = t.column("sigma_sint_pa").unwrap();
    assert!(*ss.last().unwrap() > 0.0);
    // the volume average of σ_zz is the mean axial force over the height per area: between the
    // bottom stress and the punch stress (wall friction carries the difference), at their mean
    // for a near-linear (Janssen, here P_b/P ≈ 0.8) profile
    let last = |c: &str| *t.column(c).unwrap().last().unwrap();
    let (szz, pt, pb) = (last("sigma_zz_pa"), last("punch_stress_pa"), last("bottom_stress_pa"));
    assert!((pt / 30e6 - 1.0).abs() < 0.01, "punch stress {pt}");
    assert!(pb < pt && pb > 0.5 * pt, "bottom stress {pb} vs punch {pt}");
    assert!((-szz / (0.5 * (pt + pb)) - 1.0).abs() < 0.05, "σ_zz {szz} vs −(P_punch + P_bottom)/2 = {}", -0.5 * (pt + pb));
    assert_eq!(r.lost_contact_states, 0);
    // issue 20: ParaView's series start at the start of heating (t = 0, not the cold pressing's
    // end) and end at the cycle's end, with 50 frames over the cycle by default; the walls and
    // the necks have a frame beside every particle frame, and the last necks frame has a line
    // per sintering contact of the last row
    let times = |stem: &str| -> Vec<f64> {
        let pvd = std::fs::read_to_string(r.out_dir.join(format!("{stem}.pvd"))).unwrap();
        pvd.lines().filter_map(|l| l.split("timestep=\"").nth(1)?.split('"').next()?.parse().ok()).collect()
    };
    let tp = times("particles");
    assert_eq!(tp[0], 0.0);
    assert!((tp.last().unwrap() - (th + 600.0)).abs() < 1e-6, "{tp:?}");
    assert!((50..=52).contains(&tp.len()), "{} frames", tp.len());
    assert_eq!(times("walls"), tp);
    assert_eq!(times("necks"), tp);
    let last_necks = std::fs::read_to_string(r.out_dir.join(format!("necks_{:05}.vtp", tp.len() - 1))).unwrap();
    assert!(last_necks.contains(&format!("NumberOfLines=\"{}\"", last("sintering_contacts") as usize)), "necks");
    assert!(last_necks.contains("Name=\"neck_radius_m\""));
    // the density profiles hold all the solid: their volume-weighted means are the overall
    // relative density of the end state (to the Gauss–Legendre quadrature of the partial
    // sphere–ring volumes, 1e-4 here)
    let (rad, ax) = (&r.density_profile_radial, &r.density_profile_axial);
    assert!(rad.len() >= 2 && ax.len() >= 2);
    let n = rad.len() as f64;
    let mean_r: f64 = rad.iter().enumerate().map(|(i, p)| p[1] * ((i + 1).pow(2) - i.pow(2)) as f64 / (n * n)).sum();
    let mean_z: f64 = ax.iter().map(|p| p[1]).sum::<f64>() / ax.len() as f64;
    for m in [mean_r, mean_z] {
        assert!((m - r.relative_density_final).abs() < 1e-4, "{m} vs {}", r.relative_density_final);
    }
    assert!(r.out_dir.join("density-profile-radial.csv").exists() && r.out_dir.join("density-profile-axial.csv").exists());
    // the bulk profiles (a layer of one mean diameter left out at every wall) lie inside the
    // column less that layer
    // (written only when the column is taller than four mean diameters: this one ends about four
    // tall, its punch at 32.09 µm against 4 d ≈ 32 µm, and since the tangential springs'
    // orientation fix without them; each case is checked by its rule)
    let (rb, ab, layer) = (&r.density_profile_radial_bulk, &r.density_profile_axial_bulk, r.wall_layer_m);
    let h_end = *t.column("punch_height_m").unwrap().last().unwrap();
    if rb.is_empty() {
        assert!(layer == 0.0 && ab.is_empty(), "{layer} {ab:?}");
        assert!(h_end < 4.0 * 8.2e-6, "a {h_end} m column has no bulk profiles");
    } else {
        assert!((layer - 8e-6).abs() < 0.5e-6 && rb.len() >= 2 && ab.len() >= 2, "{layer} {rb:?} {ab:?}");
        assert!(rb.iter().all(|p| p[0] < 25e-6 - layer) && ab.iter().all(|p| p[0] > layer && p[0] < h_end - layer), "{rb:?} {ab:?}");
        assert!(r.out_dir.join("density-profile-radial-bulk.csv").exists() && r.out_dir.join("density-profile-axial-bulk.csv").exists());
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn config_errors_name_file_and_key() {
    let d = tmp("errors");
    let check = |extra: &str, want: &[&str]| {
        let p = tiny_config(&d, extra);
        let e = sinter::load(&p).unwrap_err().to_string();
        assert!(e.contains("sinter.toml"), "{e}");
        for w in want {
            assert!(e.contains(w), "`{extra}`: {e} should mention {w}");
        }
    };
    check("hold_temperature_c = 5.0", &["unknown key", "hold_temperature_c"]);
    check("t_start_k = -5.0", &["sinter.t_start_k"]);
    check("dt_s = 0.0", &["sinter.dt_s"]);
    check("pressure_pa = -1e6", &["sinter.pressure_pa"]);
    check("temperature_schedule = [[0, 1000], [60, 1673]]", &["sinter.temperature_schedule"]);
    check("pressures_pa = []", &["sinter.pressures_pa"]);
    check("kinetic_to_elastic_max = 0.0", &["sinter.kinetic_to_elastic_max"]);
    check("unbalanced_force_max = 2.0", &["sinter.unbalanced_force_max"]);
    check("adaptive_step = false\nquasi_static_from_k = 1500.0", &["sinter.quasi_static_from_k", "adaptive_step = false"]);
    // a schedule that goes back in time, and one with a negative temperature
    for bad in ["[[0, 1000], [60, 1200], [30, 1673]]", "[[0, 1000], [60, -3]]"] {
        let p = tiny_config(&d, "");
        let text = std::fs::read_to_string(&p).unwrap();
        let text = text.replace(
            "heating_rate_k_min = 20.0\nhold_temperature_k = 1673.0\nhold_min = 10.0\n",
            &format!("temperature_schedule = {bad}\n"),
        );
        std::fs::write(&p, text).unwrap();
        let e = sinter::load(&p).unwrap_err().to_string();
        assert!(e.contains("sinter.temperature_schedule"), "{bad}: {e}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Calibration with the DEM in the loop on the tiny specimen: a curve simulated at D0b = 9e-5
/// m²/s on the same compact (with 0.5 % noise) is fitted from 1.24e-5: the point estimate only.
/// The residual-only interval of one specimen is not a 95 % interval here: over the noise seeds
/// 11–15 (tolerance 0.002 on ln D0b) the fits were 9.20, 8.86, 9.13, 9.19, 8.76e-5 (sd of ln D0b
/// 2.2 %) against a residual standard error of ~1 %, and 2 of the 5 intervals held 9e-5. The
/// fitted ρ(t; D0b) is rough in D0b (each D0b is another trajectory of the same packing, as
/// another packing is), which the residuals do not see; `calibrate_d0b`'s specimen ensemble
/// carries that spread (tests/calibration.rs: the truth of another packing inside its interval).
#[test]
#[ignore = "about 30 s: cargo test --release -p sinterscale-dem --test sinter -- --ignored --nocapture"]
fn calibration_recovers_d0_on_a_tiny_specimen() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let d = tmp("calib");
    let s = sinter::load(&tiny_config(&d, "")).unwrap();
    let pressed = sinter::press_stage(&s, &mut |_| {}).unwrap();
    let sim = |d0: f64, k: usize| {
        let mut q = s.clone();
        q.law.params.material.gb_diffusion.d0_m2_s = d0;
        q.press.out_dir = d.join(format!("run-{k}"));
        sinter::sinter_stage(&q, pressed.duplicate(q.law.clone()), &mut |_| {}).map(|r| r.curve).map_err(|e| e.to_string())
    };
    let mut measured = sim(9e-5, 0).unwrap();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let noise = Normal::new(0.0, 0.005).unwrap();
    for y in measured.relative_density.iter_mut() {
        *y *= 1.0 + noise.sample(&mut rng);
    }
    let mut k = 1;
    let c = calibrate::calibrate_d0(&[measured], 1.24e-5, (1e-6, 1e-3), 0.002, |d0| {
        k += 1;
        Ok(vec![sim(d0, k)?])
    })
    .unwrap();
    println!(
        "fitted D0b {:.4e}, 95 % [{:.4e}, {:.4e}], {} runs, rms {:.3e}",
        c.d0_m2_s, c.d0_ci95_m2_s.0, c.d0_ci95_m2_s.1, c.runs, c.rms_residual
    );
    // the fits' scatter over noise seeds is 2.2 % in ln D0b (above): 10 % is ~4.5 σ
    assert!((c.d0_m2_s / 9e-5 - 1.0).abs() < 0.1, "{c:?}");
    // the optimiser's bracket is well inside the fits' scatter
    assert!(c.tolerance_ln < 0.005, "{c:?}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 13: a sintering step too large for the scaled masses finished with exit 0 (dt_s = 1e6:
/// one step, no densification, 562 lost contact states; dt_s = 3: kinetic/elastic energy 29, a
/// dynamic compact). A cycle of fewer than 1000 steps is refused at load; a run that stops
/// being quasi-static stops with the cause and the key, and writes no sinter.csv.
#[test]
fn a_time_step_too_large_for_the_cycle_is_stopped() {
    let d = tmp("watchdog");
    // the tiny cycle is 2619 s: 1000 steps need dt_s <= 2.6 s
    let e = sinter::load(&tiny_config(&d, "dt_s = 1e6")).unwrap_err().to_string();
    assert!(e.contains("sinter.dt_s") && e.contains("at least 1000"), "{e}");
    // with the step fixed (the adaptive step would take 2.5 s as 16 substeps of 0.16 s)
    let s = sinter::load(&tiny_config(&d, "dt_s = 2.5\nadaptive_step = false")).unwrap();
    let e = sinter::run(&s, &mut |_| {}).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.contains("sinter.dt_s") && (e.contains("not quasi-static") || e.contains("contact states lost")), "{e}");
    assert!(!d.join("out/sinter.csv").exists(), "a stopped run wrote its time series");
    let _ = std::fs::remove_dir_all(&d);
}

/// The VTK interval is an output, not physics: the cycle's rows are the same bit for bit with 50
/// frames (the default, 52.4 s: 524 steps, not a multiple of the 10-step cold step before it was
/// rounded up), with frames every 131 steps (rounded up to 140), and with none.
#[test]
fn the_frame_interval_does_not_change_the_run() {
    let d = tmp("frames");
    let rows = |name: &str, extra: &str| {
        let dd = d.join(name);
        std::fs::create_dir_all(&dd).unwrap();
        let s = sinter::load(&tiny_config(&dd, extra)).unwrap();
        let r = sinter::run(&s, &mut |_| {}).unwrap();
        std::fs::read_to_string(&r.csv).unwrap()
    };
    let none = rows("none", "vtk_every_s = 0.0");
    assert_eq!(rows("default", ""), none);
    assert_eq!(rows("odd", "vtk_every_s = 13.1"), none);
    let _ = std::fs::remove_dir_all(&d);
}

/// The tangential Maxwell element of a sintering neck (spring k_t = 8 G* a, dashpot
/// η = η_t π a² R*²/(2 D_eff)) under a constant sliding rate v_t relaxes as
/// F_t(t) = −η v_t (1 − e^{−t/τ}), τ = η/k_t: monotonically, whatever the step. With Δt = 20 τ
/// each step's force lies between the last one and −η v_t, and after 10 steps it is −η v_t to
/// 1e-6. (The trapezoidal rule used before multiplies the distance to −η v_t by
/// (1 − Δt/2τ)/(1 + Δt/2τ) = −0.82 per step here: the force flipped about its limit every step,
/// and that ringing drove the periodic cells' pressed runs out of equilibrium, docs/dem.md.)
#[test]
fn a_neck_sliding_at_a_constant_rate_relaxes_to_its_viscous_force_without_ringing() {
    use sinterscale_dem::laws::{ContactGeometry, ContactLaw, Partner, StepContext};
    let law = law();
    let r_eff = 0.5 * R;
    let u = 0.05 * R;
    let a = (4.0 * r_eff * u).sqrt();
    let k_t = 8.0 * law.cold.pair(0, 0).g_star * a;
    let eta = law.params.eta_t * std::f64::consts::PI * a * a * r_eff * r_eff / (2.0 * law.params.d_eff(T_K));
    let tau = eta / k_t;
    let v_t = 1e-9;
    let g = ContactGeometry {
        overlap: u,
        normal: DVec3::Z,
        v_rel: DVec3::new(v_t, 0.0, 0.0),
        r_eff,
        m_eff: 1.0,
        r_i: R,
        r_j: R,
        mat_i: 0,
        mat_j: 0,
        partner: Partner::Particle,
    };
    let ctx = StepContext { dt: 20.0 * tau, time: 0.0, temperature: T_K, dtemperature_dt: 0.0, law_constant: StepContext::NO_CONSTANT };
    let mut s = Default::default();
    let limit = -eta * v_t;
    let mut last = 0.0f64;
    for k in 0..10 {
        let f = law.force(&g, &mut s, &ctx).tangential.x;
        assert!(f <= last + 1e-18 * eta && f >= limit * (1.0 + 1e-12), "step {k}: {f} after {last}, limit {limit}");
        last = f;
    }
    assert!((last / limit - 1.0).abs() < 1e-6, "{last} vs {limit}");
}

/// Issue 15, item 3: a die run used for moduli is quasi-static. The quick specimen (300 spheres,
/// the paper's cycle) at 5 MPa with the step fixed at 0.1 s is not: over the moduli windows
/// (T ≥ 1523 K, the hold less 150 K, to the end of the hold) its kinetic/elastic energy reaches
/// 0.21 and its unbalanced force 0.017 (measured) — the elastic energy of a 5 MPa compact is
/// small, the flow's kinetic energy at the scaled masses is not. With the adaptive step (the
/// default) every row there is under docs/model.md §2.5's limits, 0.05 and 0.01 (measured 0.015
/// and 0.005), and the densification is the fixed step's to 1e-3 (the flow is viscous: the
/// inertia the adaptive step removes does not move it; measured 1.5e-4 relative).
#[test]
fn the_adaptive_step_keeps_a_low_pressure_die_run_quasi_static() {
    let d = tmp("adaptive");
    let cfg = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/dem/sinter-quick.toml");
    let mut s = sinter::load(&cfg).unwrap();
    s.with_pressure(5e6);
    s.vtk_every_s = 0.0;
    let from = s.hold_temperature() - 150.0;
    let window_max = |r: &sinter::SinterSummary| {
        let t = sinterscale_core::io::Table::read_csv(&r.csv, &sinter::COLUMNS, &[]).unwrap();
        let (temp, time) = (t.column("temperature_k").unwrap(), t.column("time_s").unwrap());
        let (ke, ub) = (t.column("kinetic_to_elastic_energy").unwrap(), t.column("unbalanced_force_ratio").unwrap());
        let rows: Vec<usize> = (0..temp.len()).filter(|&k| temp[k] >= from && time[k] <= s.hold.1 + 1e-6).collect();
        assert!(rows.len() > 60, "{} rows in the windows", rows.len());
        (rows.iter().map(|&k| ke[k]).fold(0.0, f64::max), rows.iter().map(|&k| ub[k]).fold(0.0, f64::max))
    };
    let mut fixed = s.clone();
    fixed.adaptive = None;
    fixed.press.out_dir = d.join("fixed");
    let a = sinter::run(&fixed, &mut |_| {}).unwrap();
    let (ke_a, ub_a) = window_max(&a);
    s.press.out_dir = d.join("adaptive");
    let b = sinter::run(&s, &mut |_| {}).unwrap();
    let (ke_b, ub_b) = window_max(&b);
    println!(
        "5 MPa, T ≥ {from} K: fixed step KE/elastic ≤ {ke_a:.4}, unbalanced ≤ {ub_a:.4}; adaptive {ke_b:.4}, {ub_b:.4} \
         (substep ≥ {} s, {} changes); ρ end of hold {:.5} vs {:.5}",
        b.sinter_dt_min_s, b.step_changes, a.relative_density_end_of_hold, b.relative_density_end_of_hold
    );
    assert!(ke_a > 0.05, "the premise: the fixed step is not quasi-static at 5 MPa ({ke_a})");
    assert!(ke_b < 0.05 && ub_b < 0.01, "adaptive: KE/elastic {ke_b}, unbalanced {ub_b}");
    assert!(b.max_kinetic_to_elastic_energy_controlled < 0.05, "{}", b.max_kinetic_to_elastic_energy_controlled);
    assert!(b.sinter_dt_min_s < s.dt && b.step_changes > 0);
    assert!((b.relative_density_end_of_hold / a.relative_density_end_of_hold - 1.0).abs() < 1e-3);
    assert_eq!(b.lost_contact_states, 0);
    let _ = std::fs::remove_dir_all(&d);
}
