//! The chain through the real binary: the `--quick` chain end to end (every stage, report,
//! provenance, the calibrated D0b), stage reuse and `--from`, and input errors.

use std::path::Path;
use std::process::Command;

fn sinter(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs sinter");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn json(args: &[&str], dir: &Path) -> serde_json::Value {
    let (ok, out, err) = sinter(args, dir);
    assert!(ok, "sinter {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
}

const STAGES: [&str; 7] = ["atomistic", "pressing", "sintering", "calibration", "moduli", "macro", "part"];

#[test]
fn quick_chain_end_to_end_with_reuse() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let v = json(&["run", "--quick", "--out", "r", "--json"], d);
    let stages = v["stages"].as_array().unwrap();
    assert_eq!(stages.iter().map(|s| s["name"].as_str().unwrap()).collect::<Vec<_>>(), STAGES);
    assert!(stages.iter().all(|s| s["status"] == "ran"));
    // The calibration recovers the synthetic curve's D0b = 9e-5 m²/s (Q = 213 kJ/mol, as the DEM
    // uses here: the tiny MD study falls back to the card), made on another packing: the truth lies
    // in the reported 95 % interval, which holds the specimen spread of 4 packings (issue 15).
    let cal = &stages[3]["summary"];
    let d0 = cal["d0b_m2_s"].as_f64().unwrap();
    let ci = [cal["d0b_ci95_m2_s"][0].as_f64().unwrap(), cal["d0b_ci95_m2_s"][1].as_f64().unwrap()];
    assert!(ci[0] <= 9e-5 && 9e-5 <= ci[1] && ci[0] < d0 && d0 < ci[1], "calibrated D0b {d0} in {ci:?}");
    assert!(ci[1] / ci[0] < 2.5, "a meaningful interval: {ci:?}");
    assert_eq!(cal["specimens"]["seeds"].as_array().unwrap().len(), 4);
    assert_eq!(cal["q_j_mol"].as_f64().unwrap(), 213e3);
    assert!(cal["measured_label"].as_str().unwrap().contains("SYNTHETIC"));
    // the curve is a plain CSV (pandas reads it with its defaults); what it is, in its sidecar
    let synthetic = std::fs::read_to_string(d.join("r/04-calibration/measured-synthetic.csv")).unwrap();
    assert!(synthetic.starts_with("time_s,relative_density\n"));
    let side = std::fs::read_to_string(d.join("r/04-calibration/measured-synthetic.meta.toml")).unwrap();
    assert!(side.contains("SYNTHETIC") && side.contains("synthetic = true"), "{side}");
    // issue 20: every CSV of the run has a header row first (no comment lines) whose columns
    // follow the output convention, and the hot press's stage is a name
    let mut all_csvs = Vec::new();
    let mut stack = vec![d.join("r")];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap() {
            let e = e.unwrap().path();
            if e.is_dir() {
                stack.push(e);
            } else if e.extension().is_some_and(|x| x == "csv") {
                all_csvs.push(e);
            }
        }
    }
    assert!(all_csvs.len() >= 20, "{all_csvs:?}");
    for c in &all_csvs {
        let text = std::fs::read_to_string(c).unwrap();
        assert!(!text.lines().any(|l| l.starts_with('#')), "{}: a comment line", c.display());
        for col in text.lines().next().unwrap().split(',') {
            assert_eq!(sinterscale_core::io::column_name_problem(col), None, "{}", c.display());
        }
    }
    let sinter_csv = std::fs::read_to_string(d.join("r/03-sintering/sinter.csv")).unwrap();
    assert!(sinter_csv.lines().nth(1).unwrap().starts_with("heating,") && sinter_csv.contains("\nhold,"));
    // The moduli stage hands on the periodic cell's table (issue 16); its die runs densify faster
    // at a higher pressure.
    let moduli = &stages[4]["summary"];
    assert_eq!(moduli["source"], "rve", "{}", moduli["source"]);
    assert_eq!(moduli["table"], "rve/moduli-table-rve.csv");
    assert!(d.join("r/05-moduli/rve/moduli-table-rve.csv").exists() && d.join("r/05-moduli/moduli-table.csv").exists());
    // the cell's moduli plotted beside the die specimen's (issue 16's comparison figure)
    let svg = std::fs::read_to_string(d.join("r/05-moduli/rve/eta_v-rve.svg")).unwrap();
    assert!(svg.contains("die specimen 30 MPa") && svg.contains("RVE die-30MPa-s1") && svg.contains("Skorokhod"), "eta_v-rve.svg");
    let rve_runs = moduli["rve"]["runs"].as_array().unwrap();
    let finals: Vec<f64> = rve_runs.iter().map(|r| r["density_end_of_hold"].as_f64().unwrap()).collect();
    assert!(finals.len() == 3 && finals[0] < finals[1] && finals[1] < finals[2], "{finals:?}");
    // The cell's own closure (issue 16): the material point with the interpolated table from each
    // die run's state at its first window, within 0.01 of the run (measured ≤ 0.0018).
    for c in moduli["rve"]["closure"].as_array().unwrap() {
        assert!(c["max_abs_difference"].as_f64().unwrap() < 0.01, "{c}");
    }
    // The macro stage: the material point with the table's fitted form against each die run of
    // the cell over its hold, up to where the run stayed quasi-static, within 0.02 (the fit's
    // residuals; measured 0.0066, 0.0094, 0.0062).
    let macro_rows = stages[5]["summary"]["pressures"].as_array().unwrap();
    assert_eq!(macro_rows.len(), 3, "{macro_rows:?}");
    for r in macro_rows {
        assert!(r["max_abs_difference"].as_f64().unwrap() < 0.02, "{r}");
    }
    // The part (issue 17): without friction the FEM is the material point, a uniform field; from
    // the specimen's green density it ends where the cell's die run at the same pressure ends,
    // within 0.02 (measured 0.9194 against 0.9262: a looser start catches up, the densification
    // rate falls steeply with ρ), and well above the die specimen's overall 0.74, which includes
    // its looser layers at the cold walls (its inner cylinder: 0.891); with die-wall friction the
    // mean is lower, the densest element lies in the top half at the wall (under the moving
    // punch) and the least dense in the bottom half at the wall, as in single-action hot
    // pressing; the die conserves mass: ρ̄·H = ρ0·H0.
    let part = &stages[6]["summary"];
    let (nf, fr) = (&part["frictionless"], &part["with_friction"]);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    assert!(f(nf, "max_relative_density") - f(nf, "min_relative_density") < 1e-3, "{nf}");
    assert!((f(nf, "mean_relative_density") - f(part, "rve_final_relative_density")).abs() < 0.02, "{part}");
    assert!(f(nf, "mean_relative_density") > f(part, "dem_final_relative_density") + 0.1, "{part}");
    assert_eq!(part["table_source"], "rve");
    assert!(f(fr, "mean_relative_density") < f(nf, "mean_relative_density") - 1e-3, "{part}");
    let h = f(fr, "height_m");
    let (dense, loose) = (&fr["densest"], &fr["least_dense"]);
    assert!(dense[2].as_f64().unwrap() > h / 2.0 && loose[2].as_f64().unwrap() < h / 2.0, "{part}");
    assert!(dense[1].as_f64().unwrap() > 0.8 * 0.06 && loose[1].as_f64().unwrap() > 0.8 * 0.06, "{part}");
    for run in [fr, nf] {
        let mass =
            f(run, "mean_relative_density") * f(run, "height_m") / (f(part, "initial_relative_density") * f(part, "initial_height_m"));
        assert!((mass - 1.0).abs() < 1e-3, "mass ratio {mass}: {run}");
    }
    assert!(d.join("r/07-part/with-friction/density-map.png").exists() && d.join("r/07-part/with-friction/part.pvd").exists());
    // Report and provenance.
    let html = std::fs::read_to_string(d.join("r/report.html")).unwrap();
    for s in STAGES {
        assert!(html.contains(&format!("Stage: {s}")), "report lacks stage {s}");
    }
    assert!(html.matches("data:image/png;base64,").count() >= 6, "figures embedded");
    let md = std::fs::read_to_string(d.join("r/report.md")).unwrap();
    assert!(md.contains("Parameters and their sources"));
    let prov: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("r/provenance.json")).unwrap()).unwrap();
    assert!(prov["code_version"].as_str().unwrap().starts_with(env!("CARGO_PKG_VERSION")));
    assert_eq!(prov["profile"], "quick");
    assert_eq!(prov["stages"].as_array().unwrap().len(), 7);
    let values = prov["values"].as_array().unwrap();
    assert!(values.iter().any(|q| q["key"] == "D0b calibrated" && q["source"] == "fit"));
    assert!(values.iter().any(|q| q["key"] == "D0b, Q used before calibration"));
    // Unchanged inputs: everything is reused; --from macro reruns only the last stage.
    let v = json(&["run", "--quick", "--out", "r", "--json"], d);
    assert!(v["stages"].as_array().unwrap().iter().all(|s| s["status"] == "reused"));
    let v = json(&["run", "--quick", "--out", "r", "--from", "macro", "--json"], d);
    let st: Vec<&str> = v["stages"].as_array().unwrap().iter().map(|s| s["status"].as_str().unwrap()).collect();
    assert_eq!(st, ["reused", "reused", "reused", "reused", "reused", "ran", "ran"]);
    assert!(std::fs::read_dir(d.join("r")).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".partial")));
    assert!(!d.join("r/.lock").exists(), "the run directory's lock outlived the run");

    // Issue 13: the chain killed inside its first stage (right after the MD study's 3rd
    // checkpoint, through core's test hook) and run again resumes the MD run from its checkpoint
    // and ends the stage with the uninterrupted chain's results: every CSV byte for byte, the
    // summary but wall times and paths. (The stages after it are a fresh run of theirs, whose
    // sameness the reuse above shows; `--only atomistic` keeps this test to the MD stage.)
    // Without the EAM potential the atomistic stage runs no MD (it says so and uses the card's
    // values), so there is no checkpoint to be killed after: skipped with one line.
    if sinterscale_core::test_support::shared_file(sinterscale_core::test_support::NIAL_POTENTIAL).is_none() {
        return;
    }
    let k = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sinter"))
        .args(["run", "--quick", "--out", "r", "--only", "atomistic", "--json"])
        .current_dir(k.path())
        .env("SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS", "3")
        .output()
        .unwrap();
    assert!(!o.status.success() && k.path().join("r/01-atomistic.partial").exists(), "not killed in stage 1");
    let v2 = json(&["run", "--quick", "--out", "r", "--only", "atomistic", "--json"], k.path());
    assert_eq!(v2["stages"][0]["status"], "ran");
    let strip = |v: &serde_json::Value, root: &Path| -> String {
        fn walk(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Object(m) => {
                    m.retain(|k, _| !k.contains("wall") && !k.contains("per_s") && k != "stage_times" && k != "threads");
                    m.values_mut().for_each(walk);
                }
                serde_json::Value::Array(a) => a.iter_mut().for_each(walk),
                // a stage's text may give its wall time: "(wall 10.6 s)"
                serde_json::Value::String(s) => {
                    while let Some(i) = s.find("(wall ") {
                        let j = s[i..].find(')').map_or(s.len(), |j| i + j + 1);
                        s.replace_range(i..j, "");
                    }
                }
                _ => {}
            }
        }
        let mut v = v.clone();
        walk(&mut v);
        v.to_string().replace(&root.display().to_string(), "ROOT")
    };
    assert_eq!(strip(&v["stages"][0]["summary"], d), strip(&v2["stages"][0]["summary"], k.path()));
    fn csvs(root: &Path, dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                csvs(root, &p, out);
            } else if p.extension().is_some_and(|x| x == "csv") {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let (mut f1, mut f2) = (Vec::new(), Vec::new());
    let stage1 = |root: &Path| root.join("r/01-atomistic");
    csvs(&stage1(d), &stage1(d), &mut f1);
    csvs(&stage1(k.path()), &stage1(k.path()), &mut f2);
    f1.sort();
    f2.sort();
    assert_eq!(f1, f2);
    assert!(f1.len() >= 3, "{f1:?}");
    for f in &f1 {
        let (a, b) = (std::fs::read(stage1(d).join(f)).unwrap(), std::fs::read(stage1(k.path()).join(f)).unwrap());
        assert!(a == b, "{} differs after the kill and resume", f.display());
    }
}

#[test]
fn chain_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (ok, _, err) = sinter(&["run", "--out", "r", "--only", "pressingg"], d);
    assert!(!ok && err.contains("unknown stage `pressingg`"), "{err}");
    std::fs::write(d.join("typo.toml"), "[atomistc]\nstudy = \"none\"\n").unwrap();
    let (ok, _, err) = sinter(&["run", "typo.toml", "--out", "r"], d);
    assert!(!ok && err.contains("typo.toml") && err.contains("unknown key `atomistc`"), "{err}");
    std::fs::write(d.join("one.toml"), "[moduli]\npressures_pa = [5e6]\n").unwrap();
    let (ok, _, err) = sinter(&["run", "one.toml", "--out", "r"], d);
    assert!(!ok && err.contains("moduli.pressures_pa"), "{err}");
    std::fs::write(d.join("neg.toml"), "[moduli]\npressures_pa = [5e6, -1e6]\n").unwrap();
    let (ok, _, err) = sinter(&["run", "neg.toml", "--out", "r"], d);
    assert!(!ok && err.contains("moduli.pressures_pa[1]"), "{err}");
    let (ok, _, err) = sinter(&["run", "--out", "r", "--only", "macro"], d);
    assert!(!ok && err.contains("has not run"), "{err}");
    // Issue 13: each refused before any stage runs (no stage directory is made), in one line.
    std::fs::write(
        d.join("pct.csv"),
        "time_s,relative_density
0,62
60,70
",
    )
    .unwrap();
    for (name, text, args, want) in [
        (
            "bracket.toml",
            "[calibration]
d0_min_m2_s = 1e-3
d0_max_m2_s = 1e-6
",
            vec![],
            "calibration.d0_min_m2_s",
        ),
        (
            "tol.toml",
            "[calibration]
tolerance_ln = 0
",
            vec![],
            "calibration.tolerance_ln",
        ),
        (
            "dup.toml",
            "[moduli]
pressures_pa = [5e6, 15e6, 5e6]
",
            vec![],
            "listed twice",
        ),
        ("missing.toml", "", vec!["--measured", "no-such-curve.csv"], "no-such-curve.csv"),
        ("percent.toml", "", vec!["--measured", "pct.csv"], "pct.csv:2: relative_density = 62"),
    ] {
        std::fs::write(d.join(name), text).unwrap();
        let out = format!("r-{name}");
        let mut a = vec!["run", name, "--out", out.as_str()];
        a.extend(args);
        let (ok, _, err) = sinter(&a, d);
        assert!(!ok && err.contains(want) && err.lines().count() == 1, "{name}: {err}");
        assert!(!d.join(&out).join("01-atomistic").exists() && !d.join(&out).join("01-atomistic.partial").exists(), "{name}: a stage ran");
    }
    // a run directory held by a live process (this test) is refused, naming the process
    std::fs::create_dir_all(d.join("busy")).unwrap();
    std::fs::write(d.join("busy/.lock"), format!("{}\n", std::process::id())).unwrap();
    let (ok, _, err) = sinter(&["run", "--out", "busy", "--only", "macro"], d);
    assert!(!ok && err.contains("in use by another sinter run") && err.contains(&std::process::id().to_string()), "{err}");
}
