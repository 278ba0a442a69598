//! `sinter part` case files end to end: uniform states against the material point's closed
//! forms, the die-friction density gradient, the Gmsh mesh, outputs, and bad input.

use sinterscale_continuum::part::{run, write_outputs, PartCase};
use std::path::{Path, PathBuf};

const MATERIAL: &str = r#"
[material]
model = "skorokhod"
eta0_pa_s = 4.0e10
surface_energy_j_m2 = 2.0
particle_radius_m = 3.97e-6
"#;

fn case_in(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn die(mu: f64, nr: usize, nz: usize) -> String {
    format!(
        "{MATERIAL}
[geometry]
shape = \"cylinder\"
radius_m = 0.010
height_m = 0.015

[process]
kind = \"die\"
pressure_pa = 30e6
temperature_k = 1673.0
end_time_s = 1800.0
initial_relative_density = 0.65
wall_friction = {mu}

[mesh]
elements_radial = {nr}
elements_axial = {nz}
"
    )
}

/// Frictionless die, free sintering and HIP of a cylinder and free sintering of a ring, from
/// case files: the closed form of the uniform state within 2e-3 after 1800 s, a uniform field
/// (max − min < 1e-3), the die's punch travel H/H0 = ρ0/ρ, the ring's radii and height all
/// scaled by (ρ0/ρ)^(1/3).
#[test]
fn uniform_states_are_the_material_point() {
    let dir = tempfile::tempdir().unwrap();
    let cyl = "[geometry]\nshape = \"cylinder\"\nradius_m = 0.010\nheight_m = 0.015\n[mesh]\nelements_radial = 8\nelements_axial = 12\n";
    let ring = "[geometry]\nshape = \"ring\"\nradius_m = 0.010\ninner_radius_m = 0.004\nheight_m = 0.006\n[mesh]\nelements_radial = 6\nelements_axial = 4\n";
    let stepped = "[geometry]\nshape = \"stepped\"\nradius_m = 0.006\nheight_m = 0.012\nflange_radius_m = 0.010\nflange_height_m = 0.003\n[mesh]\nelements_radial = 6\nelements_axial = 12\n";
    let common = "temperature_k = 1673.0\nend_time_s = 1800.0\ninitial_relative_density = 0.65\n";
    for (name, geometry, process) in [
        ("die", cyl, "[process]\nkind = \"die\"\npressure_pa = 30e6\nwall_friction = 0.0\n"),
        ("free", cyl, "[process]\nkind = \"free\"\n"),
        ("hip", cyl, "[process]\nkind = \"hip\"\npressure_pa = 30e6\n"),
        ("ring", ring, "[process]\nkind = \"free\"\n"),
        ("stepped", stepped, "[process]\nkind = \"free\"\n"),
    ] {
        let text = format!("{MATERIAL}{geometry}{process}{common}");
        let case = PartCase::load(&case_in(dir.path(), &format!("{name}.toml"), &text)).unwrap();
        let r = run(&case).unwrap();
        let s = &r.summary;
        let cf = s.closed_form_relative_density.unwrap();
        println!(
            "{name}: mean {:.6} closed form {cf:.6} spread {:.1e} H {:.6} mm R {:.6} mm, {} steps, {:.2} s",
            s.mean_relative_density,
            s.max_relative_density - s.min_relative_density,
            s.height_m * 1e3,
            s.outer_radius_m * 1e3,
            s.steps,
            s.wall_s
        );
        assert!((s.mean_relative_density - cf).abs() < 2e-3, "{name}");
        assert!(s.max_relative_density - s.min_relative_density < 1e-3, "{name}");
        let shrink = (0.65 / s.mean_relative_density).powf(1.0 / 3.0);
        match name {
            "die" => {
                // Mass in a die of fixed cross-section: H/H0 = ρ0/ρ (1e-5: the time error of x and ρ).
                assert!((s.height_m / s.initial_height_m * s.mean_relative_density / 0.65 - 1.0).abs() < 1e-5);
                assert!((s.outer_radius_m - 0.010).abs() < 1e-15);
                // The punch reactions sum to P·A (equilibrium of the assembled system).
                assert!(s.punch_force_error.unwrap() < 1e-9, "{:?}", s.punch_force_error);
                // Stresses of the last frame: σ_zz = −P, and the wall stress of the closed form
                // σ_r − σ_sint = (η_v − 2η_s/3)/(η_v + 4η_s/3) (σ_z − σ_sint) at that density.
                let f = r.frames.last().unwrap();
                let rho = f.density[0];
                let want_r = sinterscale_continuum::closed_form::SkorokhodConst { eta0_pa_s: 4.0e10, k_pa: 3.0 * 2.0 / 3.97e-6 }
                    .die_wall_stress(rho, -30e6);
                for st in &f.stress {
                    assert!(
                        (st[1] / -30e6 - 1.0).abs() < 1e-9 && (st[0] / want_r - 1.0).abs() < 1e-9 && st[3].abs() < 1e-3,
                        "{st:?} vs {want_r}"
                    );
                }
            }
            "ring" => {
                let inner = s.inner_radius_m.unwrap();
                for (got, want) in [(inner, 0.004), (s.outer_radius_m, 0.010), (s.height_m, 0.006)] {
                    assert!((got / want / shrink - 1.0).abs() < 1e-5, "ring: {got} vs {want}·{shrink}");
                }
            }
            _ => {
                // Any shape free on a frictionless plate, or under HIP, shrinks uniformly.
                assert!((s.height_m / s.initial_height_m / shrink - 1.0).abs() < 1e-5, "{name}");
                assert!((s.outer_radius_m / s.initial_outer_radius_m / shrink - 1.0).abs() < 1e-5, "{name}");
            }
        }
    }
}

/// μ = 0.3 on the die wall and both punches (single action): the density is highest at the top
/// outer corner (under the moving punch at the wall) and lowest at the bottom outer corner (the
/// fixed punch at the wall), the classical single-action pattern (docs/part.md §5), and the
/// mean density is below the frictionless one, because the wall carries part of the load.
#[test]
fn die_wall_friction_gives_the_hot_pressing_gradient() {
    let dir = tempfile::tempdir().unwrap();
    let case = PartCase::load(&case_in(dir.path(), "mu.toml", &die(0.3, 10, 15))).unwrap();
    let s = run(&case).unwrap().summary;
    let free = case.closed_form_relative_density().unwrap();
    println!(
        "mu = 0.3: mean {:.5} (frictionless {:.5}), densest {:.4} at ({:.2}, {:.2}) mm, least {:.4} at ({:.2}, {:.2}) mm, corners {:.4} {:.4} {:.4} {:.4}",
        s.mean_relative_density,
        free,
        s.densest.relative_density,
        s.densest.r_m * 1e3,
        s.densest.z_m * 1e3,
        s.least_dense.relative_density,
        s.least_dense.r_m * 1e3,
        s.least_dense.z_m * 1e3,
        s.corner_top_outer.relative_density,
        s.corner_bottom_outer.relative_density,
        s.corner_top_inner.relative_density,
        s.corner_bottom_inner.relative_density,
    );
    assert_eq!(s.densest, s.corner_top_outer);
    assert_eq!(s.least_dense, s.corner_bottom_outer);
    // The mean is below the frictionless die by far more than the time error (~2e-5).
    assert!(s.mean_relative_density < free - 0.01, "{} vs {free}", s.mean_relative_density);
    // The axis is nearly uniform compared with the wall: the gradient is a wall effect.
    let axis = (s.corner_top_inner.relative_density - s.corner_bottom_inner.relative_density).abs();
    let wall = s.corner_top_outer.relative_density - s.corner_bottom_outer.relative_density;
    assert!(wall > 0.1 && axis < 0.1 * wall, "wall {wall} axis {axis}");
    // Every tool pushed at every level: the bilateral contact never held the part back.
    assert_eq!(s.max_tensile_contacts, 0);
}

/// A DEM-style moduli table (here: Skorokhod's moduli sampled every 0.02 in ρ and written as a
/// moduli-table file) drives the FEM through the same reader and interpolation as `sinter
/// macro`: the frictionless die matches Skorokhod's closed form to the PCHIP error.
#[test]
fn moduli_table_drives_the_fem() {
    use sinterscale_continuum::moduli::{ModuliSource, Skorokhod, TemperatureScaling};
    use sinterscale_continuum::table::{ModuliTable, Provenance, SourceKind};
    use sinterscale_continuum::ModuliSample;
    let dir = tempfile::tempdir().unwrap();
    let sk = Skorokhod::new(4.0e10, 2.0, 3.97e-6, TemperatureScaling::None);
    let samples = (0..21)
        .map(|i| {
            let r = 0.55 + 0.02 * i as f64;
            let m = sk.moduli(r, 1673.0);
            ModuliSample { relative_density: r, eta_s_pa_s: m.eta_s_pa_s, eta_v_pa_s: m.eta_v_pa_s, sigma_sint_pa: m.sigma_sint_pa }
        })
        .collect();
    let prov = Provenance {
        source: SourceKind::ClosedForm,
        description: "Skorokhod, eta0 = 4e10 Pa s, sampled for the test".into(),
        created_by: String::new(),
        material: String::new(),
        particle_radius_m: None,
        activation_energy_kj_mol: None,
        runs: vec![],
        parameters: Default::default(),
    };
    ModuliTable::from_samples(1673.0, prov, samples).unwrap().write(&dir.path().join("moduli.csv")).unwrap();
    let text =
        die(0.0, 6, 9).replace(MATERIAL, "\n[material]\nmodel = \"table\"\ntable = \"moduli.csv\"\ntemperature_scaling = \"none\"\n");
    let case = PartCase::load(&case_in(dir.path(), "table.toml", &text)).unwrap();
    assert!(case.moduli.describe().contains("moduli table"));
    let s = run(&case).unwrap().summary;
    let cf = sinterscale_continuum::closed_form::SkorokhodConst { eta0_pa_s: 4.0e10, k_pa: 3.0 * 2.0 / 3.97e-6 }.die(0.65, 30e6, 1800.0);
    println!("table: mean {} closed form {cf}", s.mean_relative_density);
    assert!((s.mean_relative_density - cf).abs() < 2e-3 && s.max_relative_density - s.min_relative_density < 1e-3);
}

/// The regularised Coulomb law: v_ε from 1e-2 to 1e-4 of the largest speed changes the density
/// field by less than the discretisation error (docs/part.md §3 has the measured numbers).
#[test]
fn friction_regularisation_does_not_matter() {
    let dir = tempfile::tempdir().unwrap();
    let mut out = Vec::new();
    for reg in [1e-2, 1e-3, 1e-4] {
        let text = die(0.3, 8, 12).replace("wall_friction = 0.3", &format!("wall_friction = 0.3\nfriction_regularisation = {reg}"));
        let case = PartCase::load(&case_in(dir.path(), "reg.toml", &text)).unwrap();
        let s = run(&case).unwrap().summary;
        println!("reg {reg:e}: mean {:.6} min {:.6} max {:.6}", s.mean_relative_density, s.min_relative_density, s.max_relative_density);
        out.push([s.mean_relative_density, s.min_relative_density, s.max_relative_density]);
    }
    for k in 0..3 {
        // 1e-3 vs 1e-4 (the default against a ten times sharper law): < 1e-3 in every measure.
        assert!((out[1][k] - out[2][k]).abs() < 1e-3, "{out:?}");
    }
}

/// The Gmsh mesh (quadrangles and triangles) reads, and HIP of that flanged part is uniform at
/// the hydrostatic closed form with every dimension scaled by (ρ0/ρ)^(1/3).
#[test]
fn gmsh_flanged_part_under_hip() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/part/hip-flanged.toml");
    let case = PartCase::load(&root).unwrap();
    // 129 triangles × 3 + 59 quadrangles × 4 (make-gmsh-part.py printed the counts).
    assert_eq!(case.mesh.quads.len(), 129 * 3 + 59 * 4);
    let r = run(&case).unwrap();
    let s = &r.summary;
    let cf = s.closed_form_relative_density.unwrap();
    let shrink = (0.65 / s.mean_relative_density).powf(1.0 / 3.0);
    println!("gmsh HIP: mean {} closed form {cf}, height {} outer {}", s.mean_relative_density, s.height_m, s.outer_radius_m);
    assert!((s.mean_relative_density - cf).abs() < 2e-3 && s.max_relative_density - s.min_relative_density < 1e-3);
    assert!((s.height_m / 0.014 / shrink - 1.0).abs() < 1e-5 && (s.outer_radius_m / 0.020 / shrink - 1.0).abs() < 1e-5);
}

/// The run directory: part.csv rows for every level, a PVD naming every VTU frame with its
/// time, VTU files whose counts match the mesh, a PNG, summary.json with the required keys.
#[test]
fn outputs_are_complete() {
    let dir = tempfile::tempdir().unwrap();
    let text = die(0.3, 4, 6) + "\n[output]\nframes = 5\n";
    let case = PartCase::load(&case_in(dir.path(), "out.toml", &text)).unwrap();
    let r = run(&case).unwrap();
    let out = dir.path().join("run");
    let v = write_outputs(&case, &r, &out).unwrap();
    for key in [
        "mean_relative_density",
        "min_relative_density",
        "max_relative_density",
        "height_m",
        "outer_radius_m",
        "inner_radius_m",
        "elements",
        "steps",
        "wall_s",
    ] {
        assert!(v.get(key).is_some(), "summary lacks {key}");
    }
    let csv = std::fs::read_to_string(out.join("part.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + r.history.len());
    assert_eq!(r.history.len(), r.summary.steps + 1);
    let pvd = std::fs::read_to_string(out.join("part.pvd")).unwrap();
    let times: Vec<f64> =
        pvd.lines().filter_map(|l| l.split("timestep=\"").nth(1)).map(|t| t.split('"').next().unwrap().parse().unwrap()).collect();
    assert_eq!(times, vec![0.0, 360.0, 720.0, 1080.0, 1440.0, 1800.0]);
    for k in 0..6 {
        let vtu = std::fs::read_to_string(out.join(format!("frames/part_{k:04}.vtu"))).unwrap();
        assert!(vtu.contains(&format!("NumberOfPoints=\"{}\" NumberOfCells=\"{}\"", 5 * 7, 24)), "frame {k}");
        for name in ["relative_density", "stress_pa", "strain_rate_per_s", "velocity_m_per_s"] {
            assert!(vtu.contains(&format!("Name=\"{name}\"")), "{name}");
        }
    }
    let png = std::fs::read(out.join("density-map.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

/// Bad input: one clear error naming the file and key, before any mesh is built.
#[test]
fn bad_cases_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let good = die(0.3, 4, 6);
    for (edit, key, what) in [
        (good.replace("wall_friction = 0.3", "wall_friction = 0.3\nwall_fricton = 1"), "wall_fricton", "unknown"),
        (good.replace("kind = \"die\"\npressure_pa = 30e6", "kind = \"free\""), "process.wall_friction", "only a die"),
        (good.replace("[material]", "[material]\nelasticity = \"elastic\""), "material.elasticity", "viscous-only"),
        (good.replace("[material]", "[material]\nthermal_expansion_per_k = 1e-5"), "material.thermal_expansion_per_k", "no thermal strain"),
        (good.replace("shape = \"cylinder\"", "shape = \"ring\""), "geometry.inner_radius_m", "required"),
        (good.replace("elements_radial = 4", "elements_radial = 0"), "mesh.elements_radial", "at least 1"),
        (good.replace("elements_radial = 4", "elements_radial = 100000"), "mesh.elements_radial", "at most"),
        (good.replace("pressure_pa = 30e6", ""), "process.pressure_pa", "required"),
        (good.replace("initial_relative_density = 0.65", "initial_relative_density = 1.2"), "process.initial_relative_density", "range"),
        (good.replace("eta0_pa_s = 4.0e10", "eta0_pa_s = -1.0"), "material.eta0_pa_s", "range"),
        (good.replace("[geometry]", "[geometry]\nmesh = \"nope.msh\""), "geometry.mesh", "not both"),
    ] {
        let e = PartCase::load(&case_in(dir.path(), "bad.toml", &edit)).err().unwrap_or_else(|| panic!("{key} accepted"));
        let m = e.to_string();
        println!("{m}");
        assert!(m.contains("bad.toml") && m.contains(key) && m.contains(what), "{key}: {m}");
    }
    // A mesh file that is not there: the error names that file.
    let text = good
        .replace("shape = \"cylinder\"\nradius_m = 0.010\nheight_m = 0.015", "mesh = \"missing.msh\"")
        .replace("[mesh]\nelements_radial = 4\nelements_axial = 6\n", "");
    let e = PartCase::load(&case_in(dir.path(), "m.toml", &text)).err().unwrap();
    assert!(e.to_string().contains("missing.msh"), "{e}");
    // A file that is not MSH 4.1.
    std::fs::write(dir.path().join("missing.msh"), "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n").unwrap();
    let e = PartCase::load(&case_in(dir.path(), "m.toml", &text)).err().unwrap();
    assert!(e.to_string().contains("missing.msh") && e.to_string().contains("MSH 4.1"), "{e}");
}

/// Gravity: a slender cylinder (R = 5 mm, H = 40 mm) sintering freely on a frictionless plate.
/// Away from its ends a free column under its own weight has σ_zz = −ρ ρ_s g (H − z) and no
/// other stress (the exact self-weight solution; the plate's v_z = 0 disturbs it within about
/// a radius of the bottom), so σ_m = σ_zz/3 and, with Skorokhod's free-sintering law
/// ρ̇ = c k (1 − ρ) + ρ (−σ_m)/η_v, the density difference δ between two material points Δz
/// apart obeys δ̇ = ρ² ρ_s g Δz /(3 η_v) − c k δ (c = 3/(4η0); the second term: a denser point
/// sinters more slowly). That ODE integrated along the run's history (trapezoidal) against the
/// FEM's difference between the axis elements of rows 8 and 24 of 32 after 1 h: within 1 %.
#[test]
fn gravity_compresses_the_bottom() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "{MATERIAL}[geometry]\nshape = \"cylinder\"\nradius_m = 0.005\nheight_m = 0.040\n[mesh]\nelements_radial = 4\nelements_axial = 32\n\
         [process]\nkind = \"free\"\ntemperature_k = 1673.0\nend_time_s = 3600.0\ninitial_relative_density = 0.65\ngravity_m_s2 = 9.81\nsolid_density_kg_m3 = 5910.0\n"
    );
    let case = PartCase::load(&case_in(dir.path(), "g.toml", &text)).unwrap();
    let r = run(&case).unwrap();
    let st = r.final_state.as_ref().unwrap();
    let (eta0, g, rho_s, k) = (4.0e10, 9.81, 5910.0, 3.0 * 2.0 / 3.97e-6);
    let ck = 3.0 / (4.0 * eta0) * k;
    for (lo, hi) in [(8, 24), (1, 30)] {
        let fem = st.rho[lo * 4][0] - st.rho[hi * 4][0];
        let forcing = |h: &sinterscale_continuum::part::HistoryRow| {
            let rho = h.mean_relative_density;
            let eta_v = 4.0 / 3.0 * eta0 * rho.powi(3) / (1.0 - rho);
            rho * rho * rho_s * g * (h.height_m * (hi - lo) as f64 / 32.0) / (3.0 * eta_v)
        };
        let mut delta = 0.0;
        for w in r.history.windows(2) {
            let dt = w[1].time_s - w[0].time_s;
            // Trapezoidal step of δ̇ = F(t) − ck δ (linear in δ: solved exactly for δ_n+1).
            delta = (delta * (1.0 - 0.5 * ck * dt) + 0.5 * dt * (forcing(&w[0]) + forcing(&w[1]))) / (1.0 + 0.5 * ck * dt);
        }
        println!("gravity, rows {lo}/{hi}: δρ FEM {fem:.4e}, estimate {delta:.4e} ({:+.2} %)", 100.0 * (fem / delta - 1.0));
        if lo == 8 {
            assert!((fem / delta - 1.0).abs() < 0.01, "{fem} vs {delta}");
        }
    }
}

/// Unilateral contact: in a die with no punch pressure the sintering stress pulls the powder off
/// the die wall. With unilateral contact every wall node opens at the start and the cylinder
/// sinters freely between the plate and the idle punch (Skorokhod's free closed form, radius
/// shrinking with the height); held on the wall (bilateral) it follows the constrained-film
/// closed form (ε̇_r = 0, σ_z = 0) at constant radius.
#[test]
fn die_without_pressure_leaves_the_wall() {
    let dir = tempfile::tempdir().unwrap();
    let c = sinterscale_continuum::closed_form::SkorokhodConst { eta0_pa_s: 4.0e10, k_pa: 3.0 * 2.0 / 3.97e-6 };
    for (contact, want) in [("unilateral", c.free(0.65, 1800.0)), ("bilateral", c.film(0.65, 1800.0))] {
        let text = die(0.0, 4, 6).replace("pressure_pa = 30e6", "pressure_pa = 0.0") + &format!("\n[solver]\ncontact = \"{contact}\"\n");
        let case = PartCase::load(&case_in(dir.path(), "p0.toml", &text)).unwrap();
        let s = run(&case).unwrap().summary;
        println!(
            "{contact}: mean {:.6} (closed form {want:.6}), R {:.5} mm, openings {}, open {}, pulling {}",
            s.mean_relative_density,
            s.outer_radius_m * 1e3,
            s.contact_openings,
            s.open_contacts,
            s.max_tensile_contacts
        );
        assert!((s.mean_relative_density - want).abs() < 2e-3 && s.max_relative_density - s.min_relative_density < 1e-3, "{contact}");
        if contact == "unilateral" {
            // All 7 wall nodes open and stay open; the radius shrinks like the height.
            assert_eq!((s.contact_openings, s.open_contacts), (7, 7));
            let shrink = (0.65 / s.mean_relative_density).powf(1.0 / 3.0);
            assert!((s.outer_radius_m / 0.010 / shrink - 1.0).abs() < 1e-5 && (s.height_m / 0.015 / shrink - 1.0).abs() < 1e-5);
        } else {
            assert!(s.outer_radius_m == 0.010 && s.max_tensile_contacts > 0);
        }
    }
}

/// Re-contact: 10 min free in the die (no pressure: the powder leaves the wall), then 30 MPa
/// from 10 to 11 min on. Pressed, the cylinder widens again until it meets the wall: the
/// released nodes go back on it (none ends beyond it), and from then on it is pressed in the
/// die, i.e. lies between the free run's and the die's closed forms at the end.
#[test]
fn pressed_powder_meets_the_wall_again() {
    let dir = tempfile::tempdir().unwrap();
    let text = die(0.0, 4, 6).replace("pressure_pa = 30e6", "pressure_schedule = [[0.0, 0.0], [600.0, 0.0], [660.0, 30e6]]");
    let case = PartCase::load(&case_in(dir.path(), "re.toml", &text)).unwrap();
    let s = run(&case).unwrap().summary;
    let c = sinterscale_continuum::closed_form::SkorokhodConst { eta0_pa_s: 4.0e10, k_pa: 3.0 * 2.0 / 3.97e-6 };
    println!(
        "re-contact: mean {:.6} (free {:.6}, die {:.6}), R {:.6} mm, openings {}, closings {}, open {}",
        s.mean_relative_density,
        c.free(0.65, 1800.0),
        c.die(0.65, 30e6, 1800.0),
        s.outer_radius_m * 1e3,
        s.contact_openings,
        s.contact_closings,
        s.open_contacts
    );
    assert_eq!(s.contact_openings, 7);
    assert!(s.contact_closings >= 1 && s.open_contacts < 7);
    assert!(s.outer_radius_m <= 0.010 + 1e-12, "{}", s.outer_radius_m);
    assert!(s.mean_relative_density > c.free(0.65, 1800.0) + 0.05 && s.mean_relative_density < c.die(0.65, 30e6, 1800.0));
}
