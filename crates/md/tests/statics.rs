//! Static properties against LAMMPS (lammps-niAl.md §1, §3; bench/in.eam step 0).

use sinterscale_md::dynamics::Md;
use sinterscale_md::eam::EamTables;
use sinterscale_md::force::Eam;
use sinterscale_md::lattice::{make_antisites, make_vacancies, Lattice, LatticeKind};
use sinterscale_md::minimize::{minimize, BoxRelax, MinSettings};
use std::sync::Arc;

use sinterscale_core::test_support::shared_file as shared;

fn nial() -> Option<Arc<Eam>> {
    let p = shared("potentials/Mishin-Ni-Al-2009.eam.alloy")?;
    Some(Arc::new(Eam::new(EamTables::read(&p).unwrap(), vec![0, 1]).unwrap()))
}

fn names() -> (Vec<String>, Vec<f64>) {
    (vec!["Ni".into(), "Al".into()], vec![58.71, 26.982])
}

#[test]
fn funcfl_cu_matches_lammps_bench_eam_step0() {
    let Some(p) = shared("potentials/Cu_u3.eam") else { return };
    let t = EamTables::read(&p).unwrap();
    assert_eq!(t.format, sinterscale_md::eam::EamFormat::Funcfl);
    let mass = t.elements[0].mass;
    let eam = Arc::new(Eam::new(t, vec![0]).unwrap());
    let sys = Lattice::new(LatticeKind::Fcc, 3.615).build([20, 20, 20], &["Cu".into()], &[mass]);
    assert_eq!(sys.len(), 32000);
    let md = Md::new(sys, eam, 1.0).unwrap();
    // LAMMPS 22 Jul 2025, bench/in.eam (pair_style eam, Cu_u3.eam, fcc 3.615, 20^3 cells),
    // `thermo_modify format float %20.15g`, step 0: PotEng = -113280.000077752 (prints -113280).
    // LAMMPS sums 1.3 million terms into one accumulator; its own per-atom energy drifts with
    // size (1 cell: -14.1600000091192 = -3.5400000022798/atom, 4^3: -906.240000583541,
    // 10^3: -14160.0000090988, 20^3: -3.54000000242975/atom), i.e. its 32,000-atom total
    // carries ~5e-6 eV of round-off. We sum per chunk and agree with the small cells to 1e-15;
    // against the big one the tolerance is that round-off, 1e-10 relative.
    let e_ref = -113280.000077752;
    let e = md.potential_energy();
    eprintln!("E = {e:.9}");
    assert!(((e - e_ref) / e_ref).abs() < 1e-10, "E = {e:.9} vs {e_ref}");
    assert_eq!(format!("{e:.0}"), "-113280");
    // (cells, LAMMPS energy, tolerance: 15 printed digits, and LAMMPS's accumulated round-off)
    for (n, e_lmp, tol) in [(1usize, -14.1600000091192, 1e-14), (4, -906.240000583541, 5e-13)] {
        let sys = Lattice::new(LatticeKind::Fcc, 3.615).build([n, n, n], &["Cu".into()], &[mass]);
        let e = Md::new(sys, md.eam.clone(), 1.0).unwrap().potential_energy();
        assert!(((e - e_lmp) / e_lmp).abs() < tol, "{n}^3 cells: E = {e:.15} vs LAMMPS {e_lmp}");
    }
}

#[test]
fn b2_lattice_constant_and_cohesive_energy() {
    let Some(eam) = nial() else { return };
    let (n, m) = names();
    let sys = Lattice::new(LatticeKind::B2, 2.87).build([8, 8, 8], &n, &m);
    let mut md = Md::new(sys, eam, 1.0).unwrap();
    let s = MinSettings { box_relax: BoxRelax::Iso, ptol_bar: 1e-3, ..Default::default() };
    let r = minimize(&mut md, &s).unwrap();
    assert!(r.converged, "{r:?}");
    let a = md.sys.bx.len[0] / 8.0;
    let e = md.potential_energy() / md.sys.len() as f64;
    eprintln!("a0 = {a:.10} A, E_coh = {e:.10} eV/atom, P = {:?}, box iterations {}", r.pressure_bar, r.box_iterations);
    // lammps-niAl.md §1: 2.8319899 A, -4.5108710 eV/atom; LAMMPS box/relax printed with
    // %20.15g: a = 2.83198991763334, E = -4.51087101649812. 1e-3 bar of pressure is 6e-10 A.
    assert!((a - 2.8319899).abs() < 1e-6, "a0 = {a}");
    assert!((e - -4.51087101649812).abs() < 1e-8, "E_coh = {e}");
}

#[test]
fn raw_point_defect_energies() {
    let Some(eam) = nial() else { return };
    let (n, m) = names();
    let a0 = 2.83198991763334;
    let perfect = Lattice::new(LatticeKind::B2, a0).build([10, 10, 10], &n, &m);
    let e0 = Md::new(perfect.clone(), eam.clone(), 1.0).unwrap().potential_energy();
    let relax = |sys| {
        let mut md = Md::new(sys, eam.clone(), 1.0).unwrap();
        let r = minimize(&mut md, &MinSettings { ftol: 1e-6, ..Default::default() }).unwrap();
        assert!(r.converged, "{r:?}");
        md.potential_energy() - e0
    };
    // Atom ids: id 1 is Ni at the origin, id 2 Al at the cube centre (loop order ix, iy, iz, basis).
    let mut v_ni = perfect.clone();
    make_vacancies(&mut v_ni, &[1]).unwrap();
    let mut v_al = perfect.clone();
    make_vacancies(&mut v_al, &[2]).unwrap();
    let mut ni_al = perfect.clone();
    make_antisites(&mut ni_al, &[2], 0).unwrap();
    let mut al_ni = perfect.clone();
    make_antisites(&mut al_ni, &[1], 1).unwrap();
    // lammps-niAl.md §3 (raw energies, constant volume, eV).
    for (name, sys, e_ref) in [("V_Ni", v_ni, 6.20418), ("V_Al", v_al, 5.38767), ("Ni_Al", ni_al, -0.57931), ("Al_Ni", al_ni, 2.65589)] {
        let e = relax(sys);
        eprintln!("{name}: {e:.6} eV (reference {e_ref})");
        assert!((e - e_ref).abs() < 1e-3, "{name}: {e} vs {e_ref}");
    }
}

/// The tables are by element: a crystal whose upper half is labelled with types of its own (as a
/// bicrystal's grain B is), mapped to the same two elements, has the energy, forces and virial of
/// the two-type crystal bit for bit; the labels are not physics.
#[test]
fn types_of_the_same_element_share_its_tables() {
    let Some(eam2) = nial() else { return };
    let (names, masses) = names();
    let mut sys = Lattice::new(LatticeKind::B2, 2.8319899).build([6, 6, 6], &names, &masses);
    for (k, x) in sys.x.iter_mut().enumerate() {
        // off the lattice, so that many table intervals are used
        x[0] += 0.11 * (k as f64 * 0.7).sin();
        x[1] += 0.09 * (k as f64 * 1.3).cos();
        x[2] += 0.07 * (k as f64 * 2.1).sin();
    }
    let base = sinterscale_md::force::evaluate(&sys, &eam2).unwrap();
    let mut four = sys.clone();
    let half = four.bx.len[2] / 2.0;
    for i in 0..four.len() {
        if four.x[i][2] > half {
            four.typ[i] += 2;
        }
    }
    four.type_names.extend(names.clone());
    four.type_mass.extend(masses.clone());
    let eam4 = Eam::new(eam2.tables.clone(), vec![0, 1, 0, 1]).unwrap();
    let split = sinterscale_md::force::evaluate(&four, &eam4).unwrap();
    assert!(split.types.iter().any(|&t| t >= 2), "the relabelling took");
    assert_eq!(split.energy.to_bits(), base.energy.to_bits(), "{} vs {}", split.energy, base.energy);
    assert_eq!(split.forces, base.forces);
    assert_eq!(split.virial, base.virial);
    assert_eq!(split.per_atom_energy, base.per_atom_energy);
}
