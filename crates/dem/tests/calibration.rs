//! An uncertainty is a promise: a calibration against a curve made on another packing at a known
//! D0b must hold that D0b in its 95 % interval. The quick specimen (300 spheres), as issue 15
//! measured it before the specimen spread entered the interval: truth 3.1e-5 m²/s on packing seed
//! 4242 with 0.3 % noise, fit 2.37e-5 in [2.12e-5, 2.65e-5] — the truth outside.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use sinterscale_dem::process::calibrate::{self, Curve, CurveFit, Specimen};
use sinterscale_dem::process::config::DieConfig;
use sinterscale_dem::process::hot_press as sinter;
use std::path::Path;

#[test]
fn a_curve_from_another_packing_is_recovered_within_the_interval() {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/dem/sinter-quick.toml");
    let d = tempfile::tempdir().unwrap();
    let truth = 3.1e-5;
    // The "measured" specimen: packing seed 4242 at the true D0b, every 120 s, 0.3 % noise.
    let mut cfg = DieConfig::load(&config).unwrap();
    cfg.particles.seed = 4242;
    let mut m = sinter::setup(cfg, &config).unwrap();
    m.law.params.material.gb_diffusion.d0_m2_s = truth;
    m.press.out_dir = d.path().join("measured");
    let made = sinter::run(&m, &mut |_| {}).unwrap();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(15);
    let noise = Normal::new(0.0, 0.003).unwrap();
    let mut measured = Curve::default();
    for (t, y) in made.curve.time_s.iter().zip(&made.curve.relative_density).step_by(4) {
        measured.time_s.push(*t);
        measured.relative_density.push(y * (1.0 + noise.sample(&mut rng)));
    }
    // The calibration: the config's own packing (seed 2024) and five more.
    let die = DieConfig::load(&config).unwrap();
    let mut s = sinter::load(&config).unwrap();
    s.press.out_dir = d.path().join("press");
    let seeds = [2024, 3024, 4024, 5024, 6024, 7024];
    let first = sinter::press_stage(&s, &mut |_| {}).unwrap();
    let mut specimens = vec![Specimen { seed: seeds[0], pressed: first }];
    specimens.extend(calibrate::press_specimens(&die, &config, &seeds[1..], d.path(), &mut |_| {}).unwrap());
    let (c, _) = calibrate::calibrate_d0b(
        &s,
        &specimens,
        &measured,
        1.24e-5,
        (1e-6, 1e-3),
        0.05,
        CurveFit::Densification,
        d.path(),
        &sinterscale_core::ranks::Single,
        &mut |_| {},
    )
    .unwrap();
    let sp = c.specimens.as_ref().unwrap();
    println!(
        "D0b {:.4e} in [{:.4e}, {:.4e}] (upper/lower {:.3}); per specimen {:?}, sd {:.3}, residual se {:.3}, {} runs",
        c.d0_m2_s,
        c.d0_ci95_m2_s.0,
        c.d0_ci95_m2_s.1,
        c.d0_ci95_m2_s.1 / c.d0_ci95_m2_s.0,
        sp.ln_d0_per_specimen.iter().map(|x| format!("{:.3e}", x.exp())).collect::<Vec<_>>(),
        sp.ln_d0_sd,
        sp.ln_d0_se_residual,
        c.runs
    );
    assert!(c.d0_ci95_m2_s.0 <= truth && truth <= c.d0_ci95_m2_s.1, "{c:?}");
    assert!(c.d0_ci95_m2_s.1 / c.d0_ci95_m2_s.0 < 2.0, "{c:?}");
    // The optimiser resolves ln D0b well inside the interval.
    assert!(c.tolerance_ln < 0.25 * (c.d0_ci95_m2_s.1 / c.d0_ci95_m2_s.0).ln(), "{c:?}");
    assert_eq!(sp.seeds, seeds);
}
