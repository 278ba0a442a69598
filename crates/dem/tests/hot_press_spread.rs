//! The hot pressing's thermal cycle spread over ranks (engine/decomposed.rs `Spread`), with ranks
//! that are threads of this process (`sinterscale_core::ranks::Local`, the collectives MPI gives
//! `sinter` under mpirun): the same cold-pressed compact, the same cycle, on one rank and on
//! several.

use sinterscale_core::ranks::{Local, Ranks};
use sinterscale_dem::process::hot_press as sinter;
use std::path::Path;

/// The quick specimen (300 spheres, the paper's cycle: 20 K/min to 1673 K, 30 min at 30 MPa).
fn quick() -> sinter::SinterSetup {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/dem/sinter-quick.toml");
    sinter::load(&config).unwrap()
}

/// The largest difference between two densification curves (the same rows).
fn curve_gap(a: &sinter::SinterSummary, b: &sinter::SinterSummary) -> f64 {
    assert_eq!(a.curve.time_s, b.curve.time_s, "the same rows");
    a.curve.relative_density.iter().zip(&b.curve.relative_density).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The thermal cycle is dissipative: a one-ulp shift of one centre of the compact changes the
/// curve by 5e-15 over the whole cycle (measured here as the control). So the cycle on 2 and 3
/// ranks, whose sums run in other orders, must give one rank's curve, final density, shrinkage
/// and neck size to round-off too: measured 2e-15 to 5e-15, asserted 1e-12 (1e-11 relative on
/// the neck, whose control moved by 4e-14). The cycle exercises every path of the kept
/// decomposition: the expansion and the mass and step changes made on every rank's world between
/// the chunks, the forces evaluated again after an expansion, the migrations at the rebuilds, the
/// quasi-static checks summed over the ranks (the same 6 step changes), and the whole world
/// gathered for the rows. Before the ghosts' velocities went with the last step of every chunk,
/// the forces evaluated after an expansion damped the cross pairs with stale velocities, and the
/// curve drifted from one rank's by 2e-5: this test failed by seven orders of magnitude.
#[test]
fn the_thermal_cycle_on_several_ranks_is_one_ranks_to_round_off() {
    let d = tempfile::tempdir().unwrap();
    let mut s = quick();
    s.press.out_dir = d.path().join("press");
    let pressed = sinter::press_stage(&s, &mut |_| {}).unwrap();
    let cycle = |dir: &str| {
        let mut c = s.clone();
        c.press.out_dir = d.path().join(dir);
        c
    };
    let one = sinter::sinter_stage(&cycle("one"), pressed.duplicate(s.law.clone()), &mut |_| {}).unwrap();
    assert_eq!(one.ranks, 1);
    assert!(one.step_changes > 0, "the adaptive step acts: {}", one.step_changes);
    // the control: one ulp on one centre
    let mut shifted = pressed.duplicate(s.law.clone());
    let x = &mut shifted.world.particles.pos[17].x;
    *x = f64::from_bits(x.to_bits() + 1);
    let ulp = sinter::sinter_stage(&cycle("ulp"), shifted, &mut |_| {}).unwrap();
    println!(
        "one-ulp control: curve {:.2e}, final density {:.2e}, neck a/r {:.2e} (relative)",
        curve_gap(&ulp, &one),
        ulp.relative_density_final - one.relative_density_final,
        ulp.neck_radius_over_r_final / one.neck_radius_over_r_final - 1.0
    );
    assert!(curve_gap(&ulp, &one) < 1e-12, "the cycle damps a one-ulp shift");
    for size in [2usize, 3] {
        let team = Local::team(size);
        let many = cycle(&format!("ranks-{size}"));
        let got: Vec<sinter::SinterSummary> = std::thread::scope(|sc| {
            let hs: Vec<_> = team
                .iter()
                .map(|r| {
                    let (many, p) = (&many, pressed.duplicate(s.law.clone()));
                    sc.spawn(move || sinter::sinter_stage_on(many, p, r as &dyn Ranks, &mut |_| {}).unwrap())
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (rank, g) in got.iter().enumerate() {
            let gap = curve_gap(g, &one);
            println!(
                "{size} ranks, rank {rank}: curve {gap:.2e}, final density {:.2e}, neck a/r {:.2e} (relative)",
                g.relative_density_final - one.relative_density_final,
                g.neck_radius_over_r_final / one.neck_radius_over_r_final - 1.0
            );
            assert_eq!(g.ranks, size);
            assert!(gap < 1e-12, "{size} ranks, rank {rank}: the curve parts from one rank's by {gap:e}");
            assert!((g.relative_density_final - one.relative_density_final).abs() < 1e-12);
            assert!((g.shrinkage_final - one.shrinkage_final).abs() < 1e-12);
            assert!((g.neck_radius_over_r_final / one.neck_radius_over_r_final - 1.0).abs() < 1e-11);
            assert!((g.max_kinetic_to_elastic_energy / one.max_kinetic_to_elastic_energy - 1.0).abs() < 1e-9);
            assert_eq!((g.step_changes, g.lost_contact_states), (one.step_changes, 0));
        }
        // rank 0 wrote the outputs, as one rank does
        for n in ["sinter.csv", "summary.json", "checkpoint.bin", "density-profile-axial.csv"] {
            assert!(many.press.out_dir.join(n).exists(), "{size} ranks: {n}");
        }
    }
}
