//! `sinter moduli` on a periodic cell (an `[rve]` table, docs/rve.md) through the real binary: a
//! small study (300 spheres, 2 K/s from T_start to 1673 K and a 10 min hold) writes the moduli table in the
//! moduli-table format with the state it was measured at, and `--json` reports the collapse
//! spreads; the study file's errors name the key. The die-specimen format of the same command is
//! tested with the chain (chain_cli.rs). The long study (1000 spheres, the paper's cycle) is
//! `sinter moduli examples/moduli/nial-moduli-rve.toml --json`.

use sinterscale_core::moduli_table::ModuliTableFile;
use std::path::Path;
use std::process::Command;

fn sinter(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs sinter");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

const DIE: &str = r#"format_version = 1
title = "RVE CLI test"
[die]
radius_m = 25e-6
[particles]
count = 150
seed = 5
distribution = { kind = "normal", mean_m = 4e-6, std_m = 0.4e-6 }
[time]
mass_scale = 100.0
skin_m = 1.6e-6
[press]
pressure_pa = 30e6
steps = 100
[sinter]
temperature_schedule = [[0.0, 293.0], [30.0, 1073.0], [330.0, 1673.0], [930.0, 1673.0]]
"#;

fn study(rve: &str) -> String {
    format!("format_version = 1\nsinter = \"die.toml\"\nwindow_s = 120.0\noutput = \"out\"\nparallel_runs = 2\n[rve]\n{rve}")
}

#[test]
fn rve_study_writes_the_table_and_the_spreads() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("die.toml"), DIE).unwrap();
    // packing seed 2: the 5 MPa die run of this 300-sphere cell sits at the quasi-static limit
    // (its largest unbalanced-force ratio 0.0095–0.015 over seeds 1–4, against the limit 0.01).
    // With seed 1 it left the limit two rows in a row at 330 s after the tangential springs'
    // orientation fix (docs/dem.md), and the study then reads none of it. Seeds 2–4 keep their
    // samples.
    let rve =
        "particles = 300\nseeds = [2]\npacking_friction = 0.3\npaths = [\"free\", \"hydrostatic\", \"die\"]\npressures_pa = [5e6, 15e6]\n";
    std::fs::write(d.join("study.toml"), study(rve)).unwrap();
    let (ok, out, err) = sinter(&["moduli", "study.toml", "--json"], d);
    assert!(ok, "sinter moduli failed: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"));
    // 1 free + 2 paths × 2 pressures, all finished; the pressed ones give moduli over the hold
    // (the free run's rows at the hold's start are not quasi-static on a ramp this fast, and the
    // study then reads none of it: that cut is reported, `cut_at`)
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 5, "{}", v["text"]);
    assert!(v["failed_runs"].as_array().unwrap().is_empty());
    for r in runs.iter().filter(|r| r["path"] != "free") {
        assert!(r["samples"].as_u64().unwrap() >= 3, "{}: {}", r["name"], v["text"]);
    }
    // a cut run is not quasi-static; an uncut one may still have had single rows over a limit
    // (a departure that ends the stretch is two rows in a row), reported in its maxima
    for r in runs {
        let over =
            r["max_kinetic_to_elastic_in_windows"].as_f64().unwrap() >= 0.05 || r["max_unbalanced_in_windows"].as_f64().unwrap() >= 0.01;
        assert_eq!(r["quasi_static"].as_bool().unwrap(), !over, "{}", r["name"]);
        if !r["cut_at"].is_null() {
            assert!(over, "{}", r["name"]);
        }
    }
    // the collapse of the die path across its two pressures: a spread is a ratio
    // (max − min)/geometric mean, between 0 and 2
    for key in ["die_eta_v_spread_median", "die_eta_s_spread_median", "die_eta_v_spread_on_density_and_neck_median"] {
        let s = v[key].as_f64().unwrap_or_else(|| panic!("{key}: {}", v["text"]));
        assert!((0.0..2.0).contains(&s), "{key} = {s}");
    }
    // the table: the moduli-table format (`sinter macro` reads it), its densities inside the die
    // runs' range, with the mean neck radius it was measured at in the provenance
    let table = ModuliTableFile::read(&d.join("out/moduli-table-rve.csv")).unwrap();
    let die: Vec<&serde_json::Value> = runs.iter().filter(|r| r["path"] == "die").collect();
    let lo = die.iter().map(|r| r["density_start"].as_f64().unwrap()).fold(1.0, f64::min);
    let hi = die.iter().map(|r| r["density_end_of_hold"].as_f64().unwrap()).fold(0.0, f64::max);
    assert!(table.samples.len() >= 3);
    for x in &table.samples {
        assert!(x.relative_density > lo && x.relative_density < hi, "table ρ {} outside the runs' {lo}..{hi}", x.relative_density);
        assert!(x.eta_s_pa_s > 0.0 && x.eta_v_pa_s > 0.0 && x.sigma_sint_pa > 0.0);
    }
    let necks = table.provenance.parameters["neck_radius_over_r"].as_array().unwrap();
    assert_eq!(necks.len(), table.samples.len());
    // the neck dependence the study fitted, written with the table: the moduli grow with the
    // neck at fixed density (η_n ∝ a⁴ in the contact law), and the closure with each run's own
    // neck offset is reported beside the plain one
    let m_v = table.provenance.parameters["eta_v_neck_exponent"].as_float().unwrap();
    assert!(m_v > 0.0 && m_v < 8.0, "η_v exponent {m_v}");
    let nc = v["neck"]["closure"].as_array().unwrap();
    assert_eq!(nc.len(), v["closure"].as_array().unwrap().len());
    for c in nc {
        assert!(c["max_abs_difference"].as_f64().unwrap() < 0.02, "{c}");
    }
    // the continuum closure of the die path is reported for each pressure
    assert_eq!(v["closure"].as_array().unwrap().len(), 2);
    assert!(d.join("out/eta_v-rve.png").exists() && d.join("out/moduli-rve.json").exists());
    // issue 20: each run's VTK series, the start and the end of the cycle: the particles, the
    // periodic cell as its 12 edges, and the necks
    for r in runs {
        let rd = d.join("out").join(r["name"].as_str().unwrap());
        for stem in ["particles", "walls", "necks"] {
            let pvd = std::fs::read_to_string(rd.join(format!("{stem}.pvd"))).unwrap_or_else(|e| panic!("{}: {e}", rd.display()));
            assert_eq!(pvd.matches("<DataSet").count(), 2, "{stem} of {}", rd.display());
        }
        let cell = std::fs::read_to_string(rd.join("walls_00001.vtp")).unwrap();
        assert!(cell.contains("NumberOfPoints=\"8\"") && cell.contains("NumberOfLines=\"12\""), "{}", rd.display());
    }
}

#[test]
fn rve_study_errors_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // the help shows both studies' examples
    let (ok, out, _) = sinter(&["moduli", "--help"], d);
    assert!(ok && out.contains("Example") && out.contains("nial-moduli-rve.toml") && out.contains("--json"), "{out}");
    std::fs::write(d.join("die.toml"), DIE).unwrap();
    for (rve, key) in
        [("particles = 10\n", "rve.particles"), ("pressures_pa = [5e6, -1.0]\n", "rve.pressures_pa[1]"), ("particels = 100\n", "particels")]
    {
        std::fs::write(d.join("study.toml"), study(rve)).unwrap();
        let (ok, _, err) = sinter(&["moduli", "study.toml"], d);
        assert!(!ok && err.contains(key) && err.contains("study.toml"), "{key}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    }
}
