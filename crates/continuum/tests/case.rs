//! The shipped examples run and give their closed-form densities; case files with a moduli
//! table work end to end; bad case files give errors naming the file and the key.

use sinterscale_continuum::case::Case;
use sinterscale_continuum::closed_form::SkorokhodConst;
use sinterscale_continuum::table::{ModuliTable, Provenance, SourceKind};
use sinterscale_continuum::{ModuliSample, ModuliSource, Skorokhod, TemperatureScaling};
use sinterscale_core::io::Table;
use std::path::{Path, PathBuf};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/macro").join(name)
}

fn run_example(name: &str) -> (Case, serde_json::Value, tempfile::TempDir) {
    let case = Case::load(&example(name)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let rec = case.run().unwrap();
    let summary = case.write_outputs(&rec, dir.path()).unwrap();
    (case, summary, dir)
}

/// die-30mpa: ρ 0.65 → 0.904705 by the closed form (computed independently, bisection on
/// I_d in double precision, see the example's header). The integrator differs by the elastic
/// lag τ ρ̇ (τ = η/E ≈ 0.1 s, ρ̇ ≈ 3e-4/s → ~3e-5) and the Δt² error (1 s steps, < 1e-7).
#[test]
fn die_example_densifies_as_the_closed_form() {
    let (_, s, dir) = run_example("die-30mpa.toml");
    let rho = s["relative_density"].as_f64().unwrap();
    assert!((rho - 0.904_705_2).abs() < 1e-4, "{rho}");
    assert!((s["closed_form_relative_density"].as_f64().unwrap() - 0.904_705_2).abs() < 1e-6);
    // H/H0 = ρ0/ρ up to the (tiny) elastic volume change.
    assert!((s["height_ratio"].as_f64().unwrap() - 0.65 / rho).abs() < 1e-3);
    let t = Table::read_csv(
        &dir.path().join("macro.csv"),
        &["time_s", "relative_density", "sigma_z_pa", "sigma_r_pa", "height_ratio"],
        &[
            "temperature_k",
            "sigma_theta_pa",
            "sigma_m_pa",
            "sigma_sint_pa",
            "eps_z",
            "eps_r",
            "eps_v_z",
            "eps_v_r",
            "eps_el_z",
            "eps_el_r",
            "eps_th",
            "eta_s_pa_s",
            "eta_v_pa_s",
            "densification_rate_per_s",
        ],
    )
    .unwrap();
    assert_eq!(t.rows.len(), 1801);
    assert_eq!(*t.column("relative_density").unwrap().last().unwrap(), rho);
    assert!(t.column("sigma_z_pa").unwrap().iter().all(|&v| v == -30e6));
    for stem in ["density", "stress"] {
        let png = std::fs::read(dir.path().join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(dir.path().join(format!("{stem}.svg")).exists());
    }
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(j["relative_density"], s["relative_density"]);
}

/// free-sintering: 1 − ρ = 0.35 exp(−2.8338e-5 · 36000) → ρ = 0.873811 (exact in stress
/// control, elasticity never loads); 30 s steps leave a Δt² error of ~1e-6.
#[test]
fn free_example_follows_the_exponential() {
    let (_, s, _dir) = run_example("free-sintering.toml");
    let rho = s["relative_density"].as_f64().unwrap();
    assert!((rho - 0.873_810_8).abs() < 1e-5, "{rho}");
    assert_eq!(s["sigma_z_pa"].as_f64().unwrap(), 0.0);
}

/// die-ramp: colder and unloaded at first, so less dense than 40 min isothermal at 30 MPa (the
/// closed form), denser than 30 min (the die example's 0.9047); the thermal strain is in
/// the punch travel: H/H0 = (ρ0/ρ) exp(tr ε_el + 3 α ΔT).
#[test]
fn ramp_example_runs_and_keeps_the_books() {
    let (case, s, dir) = run_example("die-ramp.toml");
    let rho = s["relative_density"].as_f64().unwrap();
    let iso_40min = SkorokhodConst { eta0_pa_s: 4e10, k_pa: 3.0 * 2.0 / 3.97e-6 }.die(0.65, 30e6, 2400.0);
    assert!(rho > 0.9047 && rho < iso_40min, "{rho} vs {iso_40min}");
    let t = Table::read_csv(
        &dir.path().join("macro.csv"),
        &["time_s", "temperature_k", "relative_density", "eps_el_z", "eps_el_r", "eps_th", "height_ratio"],
        &[
            "sigma_z_pa",
            "sigma_r_pa",
            "sigma_theta_pa",
            "sigma_m_pa",
            "sigma_sint_pa",
            "eps_z",
            "eps_r",
            "eps_v_z",
            "eps_v_r",
            "eta_s_pa_s",
            "eta_v_pa_s",
            "densification_rate_per_s",
        ],
    )
    .unwrap();
    assert_eq!(t.rows.len(), 241);
    let (ir, iz, ie, ith, ih) =
        ["relative_density", "eps_el_z", "eps_el_r", "eps_th", "height_ratio"].map(|c| t.column_index(c).unwrap()).into();
    for r in &t.rows {
        let tr_el = r[iz] + 2.0 * r[ie];
        let want = 0.65 / r[ir] * (tr_el + 3.0 * r[ith]).exp();
        assert!((r[ih] - want).abs() < 1e-12, "{r:?}");
    }
    let last = t.rows.last().unwrap();
    assert!((last[ith] - case.thermal_expansion_per_k * 400.0).abs() < 1e-15);
}

/// A moduli table made of Skorokhod samples, read back through the file format with the
/// fitted forms (exact for Skorokhod), gives the Skorokhod run's density to solver precision.
#[test]
fn table_case_matches_the_skorokhod_case() {
    let dir = tempfile::tempdir().unwrap();
    let sk = Skorokhod::new(4e10, 2.0, 3.97e-6, TemperatureScaling::None);
    let samples = (0..8)
        .map(|i| {
            let r = 0.6 + 0.04 * i as f64;
            let m = sk.moduli(r, 1673.0);
            ModuliSample { relative_density: r, eta_s_pa_s: m.eta_s_pa_s, eta_v_pa_s: m.eta_v_pa_s, sigma_sint_pa: m.sigma_sint_pa }
        })
        .collect();
    let prov = Provenance {
        source: SourceKind::ClosedForm,
        description: "Skorokhod samples, eta0 = 4e10 Pa s, gamma = 2 J/m2, r0 = 3.97 um".into(),
        created_by: "case.rs test".into(),
        material: "NiAl".into(),
        particle_radius_m: Some(3.97e-6),
        activation_energy_kj_mol: Some(213.0),
        runs: vec![],
        parameters: Default::default(),
    };
    ModuliTable::from_samples(1673.0, prov, samples).unwrap().write(&dir.path().join("moduli.csv")).unwrap();
    let text = std::fs::read_to_string(example("die-30mpa.toml")).unwrap();
    let start = text.find("[material]").unwrap();
    let end = text.find("[path]").unwrap();
    let case_text =
        format!("{}[material]\nmodel = \"table\"\ntable = \"moduli.csv\"\ninterpolation = \"fit\"\n\n{}", &text[..start], &text[end..]);
    let file = dir.path().join("table-die.toml");
    std::fs::write(&file, case_text).unwrap();
    let case = Case::load(&file).unwrap();
    let rho_table = case.run().unwrap().last().unwrap().relative_density;
    let rho_sk = Case::load(&example("die-30mpa.toml")).unwrap().run().unwrap().last().unwrap().relative_density;
    assert!((rho_table - rho_sk).abs() < 1e-9, "{rho_table} vs {rho_sk}");
    // PCHIP between the samples (and the scaled fit beyond 0.88) stays within 1e-3.
    std::fs::write(&file, std::fs::read_to_string(&file).unwrap().replace("\"fit\"", "\"pchip\"")).unwrap();
    let rho_pchip = Case::load(&file).unwrap().run().unwrap().last().unwrap().relative_density;
    assert!((rho_pchip - rho_sk).abs() < 1e-3, "{rho_pchip} vs {rho_sk}");
}

fn error_of(text: &str) -> sinterscale_core::InputError {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.toml");
    std::fs::write(&f, text).unwrap();
    match Case::load(&f) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e,
    }
}

const GOOD: &str = r#"
[material]
model = "skorokhod"
eta0_pa_s = 4.0e10
surface_energy_j_m2 = 2.0
particle_radius_m = 3.97e-6

[path]
kind = "die"
pressure_pa = 30e6
initial_relative_density = 0.65
end_time_s = 1800.0
temperature_k = 1673.0
"#;

/// Each bad input gives its own error naming bad.toml and the key, never a panic.
#[test]
fn bad_cases_name_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("good.toml");
    std::fs::write(&f, GOOD).unwrap();
    assert!(Case::load(&f).is_ok());
    let cases: Vec<(String, &str, &str)> = vec![
        (GOOD.replace("eta0_pa_s = 4.0e10", "eta0_pa = 4.0e10"), "unknown_key", "eta0_pa"),
        (GOOD.replace("eta0_pa_s = 4.0e10\n", ""), "missing_key", "material.eta0_pa_s"),
        (GOOD.replace("eta0_pa_s = 4.0e10", "eta0_pa_s = -4.0e10"), "out_of_range", "material.eta0_pa_s"),
        (GOOD.replace("= 0.65", "= 1.2"), "out_of_range", "path.initial_relative_density"),
        (GOOD.replace("end_time_s = 1800.0", "end_time_s = -5.0"), "out_of_range", "path.end_time_s"),
        (GOOD.replace("temperature_k = 1673.0", "temperature_k = -5.0"), "out_of_range", "path.temperature_k"),
        (GOOD.replace("temperature_k = 1673.0\n", ""), "missing_key", "path.temperature_k"),
        (GOOD.replace("pressure_pa = 30e6\n", ""), "missing_key", "path.pressure_pa"),
        (GOOD.replace("kind = \"die\"", "kind = \"free\""), "invalid", "path.pressure_pa"),
        (GOOD.replace("kind = \"die\"", "kind = \"squeeze\""), "invalid", "kind"),
        (GOOD.replace("pressure_pa = 30e6", "pressure_pa = 30e6\npressure_schedule = [[0.0, 1.0]]"), "invalid", "path.pressure_schedule"),
        (GOOD.replace("pressure_pa = 30e6", "pressure_schedule = [[0.0, 0.0], [0.0, 30e6]]"), "invalid", "path.pressure_schedule"),
        (
            GOOD.replace("temperature_k = 1673.0", "temperature_schedule = [[0.0, 1273.0], [60.0, -1.0]]"),
            "out_of_range",
            "path.temperature_schedule[1][1]",
        ),
        (GOOD.replace("model = \"skorokhod\"", "model = \"table\""), "invalid", "material.eta0_pa_s"),
        (format!("{GOOD}\n[solver]\ntheta = 0.3\n"), "out_of_range", "solver.theta"),
        (format!("{GOOD}\n[solver]\ntime_step_s = 0.0\n"), "out_of_range", "solver.time_step_s"),
        (format!("{GOOD}\n[output]\nevery = 0\n"), "invalid", "output.every"),
        (
            GOOD.replace("particle_radius_m = 3.97e-6", "particle_radius_m = 3.97e-6\nelasticity = \"rigid\"\npoisson_ratio = 0.3"),
            "invalid",
            "material.youngs_modulus_pa",
        ),
        (
            GOOD.replace("particle_radius_m = 3.97e-6", "particle_radius_m = 3.97e-6\npoisson_ratio = 0.6"),
            "out_of_range",
            "material.poisson_ratio",
        ),
        (
            GOOD.replace("particle_radius_m = 3.97e-6", "particle_radius_m = 3.97e-6\ntemperature_scaling = \"arrhenius\""),
            "missing_key",
            "material.reference_temperature_k",
        ),
        (GOOD.replace("kind = \"die\"", "kind = \"forging\"\naxial_control = \"strain_rate\""), "invalid", "path.axial_control"),
        (GOOD.replace("pressure_pa = 30e6", "axial_control = \"strain_rate\""), "missing_key", "path.axial_strain_rate_per_s"),
    ];
    for (text, kind, key) in cases {
        let e = error_of(&text);
        let m = e.to_string();
        assert_eq!(e.kind(), kind, "{m}");
        assert!(m.contains("bad.toml") && m.contains(key), "expected key {key}: {m}");
    }
    // A table file that does not exist is named.
    let text = GOOD.replace(
        "model = \"skorokhod\"\neta0_pa_s = 4.0e10\nsurface_energy_j_m2 = 2.0\nparticle_radius_m = 3.97e-6",
        "model = \"table\"\ntable = \"nope.csv\"",
    );
    let e = error_of(&text);
    assert!(e.to_string().contains("nope.csv"), "{e}");
}

/// A table with a neck dependence (as an RVE study writes it): a point whose necks are those of
/// the table at its start density runs as the table alone; one whose necks are 10 % larger
/// densifies (1.1)^−3 as fast at first, with η_v and η_s ∝ (a/r)³ at fixed ρ; a table without a
/// neck dependence and a part case refuse the key, by name.
#[test]
fn a_tables_neck_dependence_scales_the_densification_rate_by_the_power_law() {
    let dir = tempfile::tempdir().unwrap();
    let sk = Skorokhod::new(4e10, 2.0, 3.97e-6, TemperatureScaling::None);
    let rows: Vec<f64> = (0..8).map(|i| 0.6 + 0.04 * i as f64).collect();
    let samples: Vec<ModuliSample> = rows
        .iter()
        .map(|&r| {
            let m = sk.moduli(r, 1673.0);
            ModuliSample { relative_density: r, eta_s_pa_s: m.eta_s_pa_s, eta_v_pa_s: m.eta_v_pa_s, sigma_sint_pa: m.sigma_sint_pa }
        })
        .collect();
    // ā(ρ) = 0.30 + 0.75 (ρ − 0.6): linear, which the monotone cubic reproduces exactly
    let abar = |r: f64| 0.30 + 0.75 * (r - 0.6);
    let mut parameters = std::collections::BTreeMap::new();
    parameters.insert("neck_radius_over_r".to_string(), toml::Value::Array(rows.iter().map(|&r| toml::Value::Float(abar(r))).collect()));
    parameters.insert("eta_v_neck_exponent".to_string(), toml::Value::Float(3.0));
    parameters.insert("eta_s_neck_exponent".to_string(), toml::Value::Float(3.0));
    let prov = |parameters| Provenance {
        source: SourceKind::ClosedForm,
        description: "Skorokhod samples with a neck dependence".into(),
        created_by: "case.rs test".into(),
        material: "NiAl".into(),
        particle_radius_m: Some(3.97e-6),
        activation_energy_kj_mol: Some(213.0),
        runs: vec![],
        parameters,
    };
    ModuliTable::from_samples(1673.0, prov(parameters), samples.clone()).unwrap().write(&dir.path().join("moduli.csv")).unwrap();
    ModuliTable::from_samples(1673.0, prov(Default::default()), samples).unwrap().write(&dir.path().join("plain.csv")).unwrap();
    let text = std::fs::read_to_string(example("die-30mpa.toml")).unwrap();
    let (start, end) = (text.find("[material]").unwrap(), text.find("[path]").unwrap());
    let run = |table: &str, neck: Option<f64>| {
        let key = neck.map_or(String::new(), |a| format!("initial_neck_radius_over_r = {a}\n"));
        let case_text = format!(
            "{}[material]\nmodel = \"table\"\ntable = \"{table}\"\ninterpolation = \"pchip\"\n{key}\n{}",
            &text[..start],
            &text[end..]
        );
        let file = dir.path().join("neck-die.toml");
        std::fs::write(&file, case_text).unwrap();
        Case::load(&file).map(|c| c.run().unwrap())
    };
    let rho0 = 0.65;
    let plain = run("moduli.csv", None).unwrap();
    let own = run("moduli.csv", Some(abar(rho0))).unwrap();
    let larger = run("moduli.csv", Some(1.1 * abar(rho0))).unwrap();
    assert_eq!(plain.len(), own.len());
    for (a, b) in plain.iter().zip(&own) {
        assert!((a.relative_density - b.relative_density).abs() < 1e-12, "{} vs {}", a.relative_density, b.relative_density);
    }
    // the rate between 10 and 20 s (past the elastic lag, ~0.1 s; ρ moves by ~3e-3, which
    // changes (1 + δ/ā(ρ))³ by < 0.3 %)
    let rate = |rec: &[sinterscale_continuum::point::Record]| {
        let at = |t: f64| rec.iter().find(|r| (r.time_s - t).abs() < 1e-9).unwrap().relative_density;
        at(20.0) - at(10.0)
    };
    let ratio = rate(&larger) / rate(&plain);
    assert!((ratio / 1.1f64.powi(-3) - 1.0).abs() < 0.01, "rate ratio {ratio}, expected {}", 1.1f64.powi(-3));
    let e = run("plain.csv", Some(0.4)).unwrap_err().to_string();
    assert!(e.contains("material.initial_neck_radius_over_r") && e.contains("no neck dependence"), "{e}");
    let e = run("moduli.csv", Some(1.5)).unwrap_err().to_string();
    assert!(e.contains("material.initial_neck_radius_over_r"), "{e}");
}
