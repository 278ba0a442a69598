//! The RVE's cold loading and thermal cycle spread over ranks (process/rve `cycle_on`: the
//! periodic cell decomposed, engine/decomposed.rs), with ranks that are threads of this process
//! (`sinterscale_core::ranks::Local`, the collectives MPI gives `sinter` under mpirun): the same
//! packed cell, the same path, on one rank and on several.

mod common;

use sinterscale_core::io::Table;
use sinterscale_core::ranks::{Local, Ranks};
use sinterscale_dem::process::rve::{cycle, cycle_on, pack, RveRunSpec, RveSection, RveSetup, RveSummary, StressPath, COLUMNS};
use std::path::Path;

/// The small cell of tests/rve.rs: 400 spheres of 4 µm, the die config's contact and a short
/// cycle (1 min ramp from 293 K to 1673 K, 10 min hold).
fn setup(dir: &Path) -> RveSetup {
    let die = common::rve_die_config(dir);
    let rve = RveSection { particles: 400, packing_friction: 0.3, ..RveSection::default() };
    RveSetup::load(&die, rve, &dir.join("study.toml"), dir.to_path_buf()).unwrap()
}

/// The largest difference of a column between two runs' rows (the same rows), relative to the
/// column's largest magnitude.
fn gap(a: &RveSummary, b: &RveSummary, column: &str) -> f64 {
    let read = |s: &RveSummary| Table::read_csv(&s.csv, &COLUMNS, &[]).unwrap().column(column).unwrap().to_vec();
    let (x, y) = (read(a), read(b));
    assert_eq!(x.len(), y.len(), "the same rows");
    let scale = x.iter().map(|v| v.abs()).fold(f64::MIN_POSITIVE, f64::max);
    x.iter().zip(&y).map(|(p, q)| (p - q).abs() / scale).fold(0.0, f64::max)
}

const COMPARED: [&str; 6] = ["relative_density", "lx_m", "lz_m", "sigma_zz_pa", "neck_radius_over_r", "coordination"];

/// The die path at 30 MPa (the lateral edges fixed, σ_zz servo-controlled): the cold loading and
/// the cycle on 2 and 3 ranks give one rank's rows (density, box height, stress, neck size,
/// coordination) within 100 times the drift of a one-ulp shift of one centre on one rank (the
/// control), the same final density and neck size to 1e-9, the same adaptive step changes, and
/// no lost contact state. Rank 0 writes; the rows exercise the gathers, the box masses from the
/// gathered contacts, the expansion made on every rank's world, and the box's stress summed over
/// the ranks at every step.
#[test]
fn the_rve_cycle_on_several_ranks_is_one_ranks_to_round_off() {
    let d = tempfile::tempdir().unwrap();
    let s = setup(d.path());
    let packed = pack(&s, 3, &mut |_| {}).unwrap();
    for spec in [
        RveRunSpec { path: StressPath::Die, pressure_pa: 30e6, seed: 3 },
        RveRunSpec { path: StressPath::Hydrostatic, pressure_pa: 15e6, seed: 3 },
    ] {
        println!("{:?} at {} MPa", spec.path, spec.pressure_pa / 1e6);
        check_path(&s, &packed, spec, d.path());
    }
}

fn check_path(s: &RveSetup, packed: &sinterscale_dem::process::rve::Packed, spec: RveRunSpec, d: &Path) {
    let s = s.clone();
    let d = d.join(format!("{:?}", spec.path));
    let one = cycle(&s, packed.duplicate(s.source.law.clone()), spec, packed.density, &d.join("one"), &mut |_| {}).unwrap();
    assert_eq!(one.ranks, 1);
    let mut shifted = packed.duplicate(s.source.law.clone());
    let x = &mut shifted.particles.pos[17].x;
    *x = f64::from_bits(x.to_bits() + 1);
    let ulp = cycle(&s, shifted, spec, packed.density, &d.join("ulp"), &mut |_| {}).unwrap();
    let control: Vec<f64> = COMPARED.iter().map(|c| gap(&ulp, &one, c)).collect();
    println!("one-ulp control: {:?}", COMPARED.iter().zip(&control).map(|(c, g)| format!("{c} {g:.1e}")).collect::<Vec<_>>());
    assert!(
        one.density_end_of_hold > one.density_cold_loaded + 0.005,
        "the cell densifies: {} → {}",
        one.density_cold_loaded,
        one.density_end_of_hold
    );
    for size in [2usize, 3] {
        let team = Local::team(size);
        let dir = d.join(format!("ranks-{size}"));
        let got: Vec<RveSummary> = std::thread::scope(|sc| {
            let hs: Vec<_> = team
                .iter()
                .map(|r| {
                    let (s, dir, w) = (&s, &dir, packed.duplicate(s.source.law.clone()));
                    sc.spawn(move || cycle_on(s, w, spec, packed.density, dir, r as &dyn Ranks, &mut |_| {}).unwrap())
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let g = &got[0];
        assert_eq!(g.ranks, size);
        let gaps: Vec<f64> = COMPARED.iter().map(|c| gap(g, &one, c)).collect();
        println!(
            "{size} ranks: {:?}; end of hold ρ {:.2e}, a/r {:.2e}",
            COMPARED.iter().zip(&gaps).map(|(c, g)| format!("{c} {g:.1e}")).collect::<Vec<_>>(),
            g.density_end_of_hold - one.density_end_of_hold,
            g.neck_radius_over_r_final / one.neck_radius_over_r_final - 1.0
        );
        for ((c, g), k) in COMPARED.iter().zip(&gaps).zip(&control) {
            assert!(*g <= 100.0 * k + 1e-13, "{size} ranks: {c} parts from one rank's by {g:e} (control {k:e})");
        }
        assert!((g.density_end_of_hold - one.density_end_of_hold).abs() < 1e-9);
        assert!((g.neck_radius_over_r_final / one.neck_radius_over_r_final - 1.0).abs() < 1e-9);
        assert_eq!(g.step_changes, one.step_changes, "the same adaptive step changes");
        assert_eq!(g.cycle_steps, one.cycle_steps);
        assert_eq!(g.lost_contact_states, 0);
        for other in &got[1..] {
            assert_eq!(other.density_end_of_hold, g.density_end_of_hold, "every rank gathers the same cell");
        }
    }
}
