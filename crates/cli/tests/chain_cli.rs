//! The chain runner through the real binary: stage reuse, provenance, report, selection errors.

use std::path::Path;
use std::process::Command;

fn sinter(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs sinter");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn default_chain_writes_report_and_provenance_and_reuses_stages() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (ok, out, err) = sinter(&["run", "--out", "r", "--json"], d);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["stages"][0]["name"], "atomistic");
    assert_eq!(v["stages"][0]["status"], "ran");
    let html = std::fs::read_to_string(d.join("r/report.html")).unwrap();
    assert!(html.contains("data:image/png;base64,") && html.contains("[100-111]"), "self-contained report with Table 1");
    let prov: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("r/provenance.json")).unwrap()).unwrap();
    assert!(prov["code_version"].as_str().unwrap().starts_with(env!("CARGO_PKG_VERSION")));
    assert!(prov["values"].as_array().unwrap().iter().any(|q| q["key"] == "gb_diffusion.d0" && q["source"] == "fit"));
    // The same inputs again: the stage is reused.
    let (ok, out, _) = sinter(&["run", "--out", "r", "--json"], d);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["stages"][0]["status"], "reused");
    // A changed input reruns it.
    std::fs::write(d.join("case.toml"), "[atomistic]\ntemperatures_k = [1500, 1600]\n").unwrap();
    let (ok, out, err) = sinter(&["run", "case.toml", "--out", "r", "--json"], d);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["stages"][0]["status"], "ran");
    assert!(!d.join("r/01-atomistic.partial").exists(), "no partial stage left");
}

#[test]
fn chain_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (ok, _, err) = sinter(&["run", "--out", "r", "--only", "pressingg"], d);
    assert!(!ok && err.contains("unknown stage `pressingg`"), "{err}");
    std::fs::write(d.join("typo.toml"), "[atomistc]\ntemperatures_k = [1500, 1600]\n").unwrap();
    let (ok, _, err) = sinter(&["run", "typo.toml", "--out", "r"], d);
    assert!(!ok && err.contains("typo.toml") && err.contains("unknown key `atomistc`"), "{err}");
    std::fs::write(d.join("cold.toml"), "[atomistic]\ntemperatures_k = [1500, -3]\n").unwrap();
    let (ok, _, err) = sinter(&["run", "cold.toml", "--out", "r"], d);
    assert!(!ok && err.contains("atomistic.temperatures_k[1]"), "{err}");
}
