//! `sinter macro` through the real binary: the shipped examples run, write their files and
//! report the final relative density; a bad case file fails with an error naming file and key.

use std::path::Path;
use std::process::Command;

fn sinter(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs sinter");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/macro").join(name).to_string_lossy().into_owned()
}

/// The die example's density is the closed form's 0.904705 to the elastic lag (~1e-5; see
/// crates/continuum/tests/case.rs); free sintering's is 0.873811.
#[test]
fn examples_run_and_report_final_density() {
    let dir = tempfile::tempdir().unwrap();
    for (name, want, tol) in
        [("die-30mpa.toml", 0.904_705_2, 1e-4), ("free-sintering.toml", 0.873_810_8, 1e-5), ("die-ramp.toml", f64::NAN, 0.0)]
    {
        let (ok, out, err) = sinter(&["macro", &example(name), "--out", "o", "--json"], dir.path());
        assert!(ok, "{name}: {err}");
        let j: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"));
        let rho = j["relative_density"].as_f64().unwrap();
        if want.is_nan() {
            assert!(rho > 0.65 && rho < 1.0, "{name}: {rho}");
        } else {
            assert!((rho - want).abs() < tol, "{name}: {rho}");
        }
        for f in ["macro.csv", "density.png", "density.svg", "stress.png", "stress.svg", "summary.json"] {
            assert!(dir.path().join("o").join(f).exists(), "{name}: {f}");
        }
    }
    let (ok, out, _) = sinter(&["macro", &example("die-30mpa.toml"), "--out", "t"], dir.path());
    assert!(ok && out.contains("relative density 0.650000 -> 0.9046"), "{out}");
}

#[test]
fn bad_case_names_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(example("die-30mpa.toml"))
        .unwrap()
        .replace("initial_relative_density = 0.65", "initial_relative_density = 1.5");
    std::fs::write(dir.path().join("bad.toml"), text).unwrap();
    let (ok, out, err) = sinter(&["macro", "bad.toml", "--json"], dir.path());
    assert!(!ok);
    assert!(err.contains("bad.toml") && err.contains("path.initial_relative_density"), "{err}");
    let j: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(j["kind"], "out_of_range");
}
