//! The RVE process (process/rve): a small periodic cell through a short cycle (1 min ramp from
//! 293 K to 1673 K, 10 min hold): free sintering keeps the averaged stress at zero within the
//! servo's tolerance while it densifies; the hydrostatic path shrinks equally along the three
//! axes (a long test); the config's errors name the key. (`cargo test --release -p sinterscale-dem --test rve`)

mod common;

use sinterscale_core::io::Table;
use sinterscale_dem::process::rve::{cycle, pack, RveRunSpec, RveSection, RveSetup, StressPath, COLUMNS};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sinterscale-rve-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn setup(dir: &Path, particles: usize) -> RveSetup {
    let rve = RveSection { particles, packing_friction: 0.3, ..RveSection::default() };
    RveSetup::load(&common::rve_die_config(dir), rve, &dir.join("study.toml"), dir.to_path_buf()).unwrap()
}

fn rows(csv: &Path) -> Table {
    Table::read_csv(csv, &COLUMNS, &[]).unwrap()
}

/// Least-squares slope of y against t over the rows `k`.
fn slope(t: &[f64], y: &[f64], k: &[usize]) -> f64 {
    let n = k.len() as f64;
    let (tm, ym) = (k.iter().map(|&i| t[i]).sum::<f64>() / n, k.iter().map(|&i| y[i]).sum::<f64>() / n);
    let sxy: f64 = k.iter().map(|&i| (t[i] - tm) * (y[i] - ym)).sum();
    let sxx: f64 = k.iter().map(|&i| (t[i] - tm).powi(2)).sum();
    sxy / sxx
}

#[test]
fn free_sintering_keeps_zero_stress() {
    let dir = tmp("free");
    let s = setup(&dir, 400);
    let packed = pack(&s, 3, &mut |_| {}).unwrap();
    assert!(packed.reached_target && packed.coordination > 4.0, "jammed packing at ρ0: {} {}", packed.density, packed.coordination);
    // --- free sintering: σ = 0 on every axis ---
    let spec = RveRunSpec { path: StressPath::Free, pressure_pa: 0.0, seed: 3 };
    let sum = cycle(&s, packed.duplicate(s.source.law.clone()), spec, packed.density, &dir.join("free"), &mut |_| {}).unwrap();
    let t = rows(&sum.csv);
    let col = |n: &str| t.column(n).unwrap();
    let (time, rho, ss) = (col("time_s"), col("relative_density"), col("sigma_sint_pa"));
    let hold: Vec<usize> = (0..time.len()).filter(|&k| time[k] >= 60.0 + 120.0).collect();
    // The servo's tolerance: the averaged stress of a freely sintering cell is the sum of its
    // elastic forces and the sintering forces F_s, each of order σ_sint (here ~1 MPa); the servo
    // holds their sum at zero to a percent of σ_sint at every row of the hold (measured: 2e-4),
    // and on average over the hold to a thousandth.
    let mut mean = [0.0f64; 3];
    for &k in &hold {
        for (a, name) in ["sigma_xx_pa", "sigma_yy_pa", "sigma_zz_pa"].iter().enumerate() {
            let v = col(name)[k];
            assert!(v.abs() < 0.01 * ss[k], "row {k}: {name} = {v:e} Pa against σ_sint {:e} Pa", ss[k]);
            mean[a] += v / hold.len() as f64;
        }
    }
    let ss_mean = hold.iter().map(|&k| ss[k]).sum::<f64>() / hold.len() as f64;
    assert!(mean.iter().all(|m| m.abs() < 1e-3 * ss_mean), "mean stress over the hold {mean:?} vs σ_sint {ss_mean:e}");
    // and it does sinter: the density rises through the hold under its own sintering stress
    let (r0, r1) = (rho[hold[0]], rho[*hold.last().unwrap()]);
    assert!(ss_mean > 1e5 && r1 > r0 + 0.005, "free sintering densifies: ρ {r0} → {r1}, σ_sint {ss_mean:e}");
}

/// Hydrostatic pressing of a cell of `n` spheres (packing seed `seed`): the largest deviation of
/// a principal viscous strain rate from their mean, over 120 s windows of the hold.
fn hydrostatic_anisotropy(n: usize, seed: u64) -> f64 {
    let dir = tmp(&format!("hyd-{n}-{seed}"));
    let s = setup(&dir, n);
    let packed = pack(&s, seed, &mut |_| {}).unwrap();
    let spec = RveRunSpec { path: StressPath::Hydrostatic, pressure_pa: 10e6, seed };
    let sum = cycle(&s, packed.duplicate(s.source.law.clone()), spec, packed.density, &dir.join("hyd"), &mut |_| {}).unwrap();
    let t = rows(&sum.csv);
    let col = |n: &str| t.column(n).unwrap();
    let time = col("time_s");
    let th = col("thermal_strain");
    // windows of 120 s over the hold: ε̇_a = d ln L_a/dt − d ε_th/dt against their mean
    let mut w0 = 180.0;
    let mut windows = 0;
    let mut worst: f64 = 0.0;
    while w0 + 120.0 <= 660.0 + 1e-9 {
        let k: Vec<usize> = (0..time.len()).filter(|&i| time[i] >= w0 && time[i] <= w0 + 120.0).collect();
        let eth = slope(&time, &th, &k);
        let r: Vec<f64> =
            ["lx_m", "ly_m", "lz_m"].iter().map(|n| slope(&time, &col(n).iter().map(|l| l.ln()).collect::<Vec<_>>(), &k) - eth).collect();
        let m = r.iter().sum::<f64>() / 3.0;
        assert!(m < 0.0, "the cell shrinks under 10 MPa: {r:?}");
        for x in &r {
            worst = worst.max((x / m - 1.0).abs());
        }
        windows += 1;
        w0 += 120.0;
    }
    assert!(windows >= 3);
    assert_eq!(sum.lost_contact_states, 0);
    worst
}

/// The hydrostatic path gives equal principal strain rates within 2 % (issue 16): an isotropic
/// stress on a statistically isotropic packing. A finite cell's fabric is not isotropic; its
/// anisotropy falls with the number of contacts (~1/√N). Measured at 400 spheres, 10 MPa, the
/// short cycle, μ_pack 0.1: 2.7 %, 9.5 %, 9.1 % for seeds 4, 3, 5, with σ_xx = σ_yy = σ_zz to
/// 0.1 % and the fast axis a different one for each seed (fabric, not a bias of an axis), steady
/// through the whole hold. With this test's μ_pack 0.3, seed 3: 3.0 % at 4000 spheres (fails),
/// 0.29 % at 10,000 (measured); so this is a long test at 10,000 spheres (~55 s):
/// `cargo test --release -p sinterscale-dem --test rve -- --ignored hydrostatic`
#[test]
#[ignore]
fn hydrostatic_path_shrinks_isotropically() {
    let worst = hydrostatic_anisotropy(10_000, 3);
    eprintln!("largest deviation of a principal rate from the mean: {worst:.4}");
    assert!(worst < 0.02, "largest deviation of a principal rate from the mean: {worst:.4}");
}

#[test]
fn bad_rve_settings_name_the_key() {
    let dir = tmp("errors");
    let cfg = common::rve_die_config(&dir);
    for (rve, key) in [
        (RveSection { particles: 20, ..RveSection::default() }, "rve.particles"),
        (RveSection { initial_density: 0.75, ..RveSection::default() }, "rve.initial_density"),
        (RveSection { pressures_pa: vec![-1.0], ..RveSection::default() }, "rve.pressures_pa[0]"),
        (RveSection { seeds: vec![], ..RveSection::default() }, "rve.seeds"),
        (RveSection { dt_max_s: 0.0, ..RveSection::default() }, "rve.dt_max_s"),
    ] {
        let e = RveSetup::load(&cfg, rve, &dir.join("study.toml"), dir.clone()).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains("study.toml"), "{key}: {e}");
    }
    // unknown keys in [rve] are refused by the study file's parser
    let e = toml::from_str::<RveSection>("particels = 100").unwrap_err().to_string();
    assert!(e.contains("particels"), "{e}");
}

/// A pressed cell through the paper's cycle stays quasi-static to the end of the hold: the die
/// path at 30 MPa, 300 spheres (the quick chain's cell; ~7 s), every row from T_start on with an
/// unbalanced force ratio under issue 15's 0.01 and KE/elastic under 0.05, the axial stress at its
/// target within 1 %. Before the tangential Maxwell element was integrated by backward Euler
/// (docs/dem.md) this cell left that state at t = 4320 s (ρ 0.787): the unbalanced ratio jumped to
/// 2.2 and stayed, with the servo error above 1.
#[test]
fn a_pressed_cell_stays_quasi_static_through_the_papers_hold() {
    let d = tmp("quasi-static");
    let die = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/dem/sinter-quick.toml");
    let rve = RveSection { particles: 300, packing_friction: 0.3, ..RveSection::default() };
    let s = RveSetup::load(&die, rve, &d.join("study.toml"), d.clone()).unwrap();
    let packed = pack(&s, 1, &mut |_| {}).unwrap();
    let spec = RveRunSpec { path: StressPath::Die, pressure_pa: 30e6, seed: 1 };
    let sum = cycle(&s, packed.duplicate(s.source.law.clone()), spec, packed.density, &d.join(spec.name()), &mut |_| {}).unwrap();
    let t = rows(&d.join(spec.name()).join("rve.csv"));
    let col = |c: &str| t.column(c).unwrap();
    let (temp, ub, ke, szz) = (col("temperature_k"), col("unbalanced_force_ratio"), col("kinetic_to_elastic_energy"), col("sigma_zz_pa"));
    let t_start = s.source.law.params.t_start;
    let hot: Vec<usize> = (0..temp.len()).filter(|&i| temp[i] >= t_start + 50.0).collect();
    assert!(hot.len() > 100, "{} rows", hot.len());
    for &i in &hot {
        assert!(ub[i] < 0.01 && ke[i] < 0.05, "row {i} at {} K: unbalanced {}, KE/elastic {}", temp[i], ub[i], ke[i]);
    }
    let hold: Vec<usize> = hot.iter().copied().filter(|&i| temp[i] > 1672.0).collect();
    for &i in &hold {
        assert!((szz[i] / -30e6 - 1.0).abs() < 0.01, "row {i}: σ_zz {}", szz[i]);
    }
    assert!(sum.density_end_of_hold > sum.density_hold_start + 0.1, "{sum:?}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A uniaxial cell released too early fails under its load, and the run says so instead of
/// erroring: 300 spheres at 30 MPa released at a/r 0.3 (docs/rve.md: the 1000-sphere cells at 15
/// and 30 MPa failed so). The observable of the failure is the density falling under the load
/// (the compact dilates as it spreads), and the run ends where the box is too thin, with its rows
/// up to there and finite densities in the summary.
#[test]
fn a_uniaxial_cell_that_fails_under_its_load_ends_with_its_rows() {
    let d = tmp("uniaxial-fails");
    let die = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/dem/sinter-quick.toml");
    let rve = RveSection { particles: 300, packing_friction: 0.3, uniaxial_release_neck: 0.3, ..RveSection::default() };
    let s = RveSetup::load(&die, rve, &d.join("study.toml"), d.clone()).unwrap();
    let packed = pack(&s, 1, &mut |_| {}).unwrap();
    let spec = RveRunSpec { path: StressPath::Uniaxial, pressure_pa: 30e6, seed: 1 };
    let sum = cycle(&s, packed.duplicate(s.source.law.clone()), spec, packed.density, &d.join(spec.name()), &mut |_| {}).unwrap();
    let t_end = sum.ended_early_s.unwrap_or_else(|| panic!("the cell did not fail: {sum:?}"));
    assert!(sum.ended_early.as_deref().unwrap().contains("twice the pair cutoff"), "{sum:?}");
    let t = rows(&d.join(spec.name()).join("rve.csv"));
    let (time, rho) = (t.column("time_s").unwrap(), t.column("relative_density").unwrap());
    assert!((time[time.len() - 1] - t_end).abs() < 1e-6, "last row at {} s, ended at {t_end} s", time[time.len() - 1]);
    let peak = rho.iter().cloned().fold(0.0, f64::max);
    assert!(rho[rho.len() - 1] < peak - 0.05, "ρ peak {peak}, at the end {}", rho[rho.len() - 1]);
    assert!(sum.density_hold_start.is_finite() && sum.density_end_of_hold.is_finite(), "{sum:?}");
    assert!(serde_json::to_string(&sum).is_ok());
    let _ = std::fs::remove_dir_all(&d);
}
