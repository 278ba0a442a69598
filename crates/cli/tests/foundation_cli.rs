//! End-to-end checks of the foundation commands through the real `sinter` binary.

use std::path::Path;
use std::process::Command;

fn sinter(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs sinter");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn json(args: &[&str], dir: &Path) -> serde_json::Value {
    let mut a = args.to_vec();
    a.push("--json");
    let (ok, out, err) = sinter(&a, dir);
    assert!(ok, "sinter {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
}

/// Each Table 1 row, evaluated at 1573, 1623, 1673 K by `arrhenius eval` and fitted back by
/// `arrhenius fit`, returns its D0 and Q to 0.1 % (the CSV keeps every digit, so the fit is
/// exact to round-off), and the plot is a real PNG.
#[test]
fn table1_rows_round_trip_through_eval_and_fit() {
    let dir = tempfile::tempdir().unwrap();
    for (d0, q) in [(3.66e-7, 208.0), (1.94e-5, 214.0), (1.73e-5, 218.0)] {
        let (d0s, qs) = (d0.to_string(), q.to_string());
        json(&["arrhenius", "eval", "--d0", &d0s, "--q-kj-mol", &qs, "--t-k", "1573,1623,1673", "--csv", "row.csv"], dir.path());
        let fit = json(&["arrhenius", "fit", "row.csv", "--out", "fit"], dir.path());
        let (fd0, fq) = (fit["d0_m2_s"].as_f64().unwrap(), fit["q_kj_mol"].as_f64().unwrap());
        assert!((fd0 / d0 - 1.0).abs() < 1e-3, "D0 {fd0} vs {d0}");
        assert!((fq / q - 1.0).abs() < 1e-3, "Q {fq} vs {q}");
        let png = std::fs::read(dir.path().join("fit/arrhenius.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(png.len() > 10_000, "a drawn plot, not an empty image");
    }
}

#[test]
fn eval_matches_the_law() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(&["arrhenius", "eval", "--d0", "1.24e-5", "--q-kj-mol", "213", "--t-k", "1673"], dir.path());
    let d = v["values"][0]["d_m2_s"].as_f64().unwrap();
    // D = 1.24e-5 exp(-213000 / (R 1673)), R = k_B N_A = 8.31446261815324 J/(mol K) (exact SI).
    let expect = 1.24e-5 * (-213000.0f64 / (8.314_462_618_153_24 * 1673.0)).exp();
    assert!((d / expect - 1.0).abs() < 1e-12);
}

#[test]
fn material_show_lists_every_value_with_source() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(&["material", "show", "NiAl"], dir.path());
    let q = v["quantities"].as_array().unwrap();
    assert!(q.len() >= 15);
    for item in q {
        assert!(!item["unit"].as_str().unwrap().is_empty() && !item["source"].as_str().unwrap().is_empty(), "{item}");
    }
    // --toml gives a card that loads back.
    let (ok, text, _) = sinter(&["material", "show", "NiAl", "--toml"], dir.path());
    assert!(ok);
    std::fs::write(dir.path().join("copy.toml"), text).unwrap();
    let v2 = json(&["material", "show", "copy.toml"], dir.path());
    assert_eq!(v2["quantities"], v["quantities"]);
}

/// Every class of bad input gives its own clear message, exit code 1, and no panic.
#[test]
fn bad_inputs_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let card = sinterscale_core::material::MaterialCard::builtin_text("NiAl").unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        ("unknown.toml", card.replacen("poisson_ratio", "poison_ratio", 1), "unknown key `poison_ratio`"),
        ("unit.toml", card.replacen("unit = \"kg/m3\"", "unit = \"kg\"", 1), "unit \"kg\" is not a unit of massdensity"),
        ("type.toml", card.replacen("value = 2.0,", "value = \"two\",", 1), "wrong type"),
        ("negtemp.toml", card.replacen("value = 293.0", "value = -1.0", 1), "an absolute temperature in (0, 100000] K"),
        ("syntax.toml", card.replacen("[gb_diffusion]", "[gb_diffusion", 1), "unclosed table"),
    ];
    for (name, text, expect) in cases {
        std::fs::write(d.join(name), text).unwrap();
        let (ok, out, err) = sinter(&["material", "show", name], d);
        assert!(!ok, "{name} should fail");
        assert!(err.contains(name) && err.contains(expect), "{name}: expected `{expect}` in: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(out.is_empty());
    }
    let tables = [
        ("nocol.csv", "T_K\n1573\n", "missing column `d_m2_per_s` (or `D_m2_s`)"),
        ("nan.csv", "T_K,D_m2_s\n1573,x\n", "nan.csv:2"),
        ("neg.csv", "T_K,D_m2_s\n-1573,1e-13\n1623,2e-13\n", "not a positive absolute temperature"),
        ("one.csv", "T_K,D_m2_s\n1573,1e-13\n", "at least 2 points"),
        // issue 13: these gave D0 = inf with exit 0
        ("sub.csv", "T_K,D_m2_s\n1573,1e-320\n1623,2e-13\n", "sub.csv:2: D_m2_s = 1e-320"),
        ("zero.csv", "T_K,D_m2_s\n1573,1e-13\n1623,0\n", "zero.csv:3: D_m2_s = 0"),
        ("span.csv", "T_K,D_m2_s\n1573,1e-300\n1574,1e-13\n", "span.csv: fitting data set `data`: the fit gives D0 = inf"),
    ];
    for (name, text, expect) in tables {
        std::fs::write(d.join(name), text).unwrap();
        let (ok, _, err) = sinter(&["arrhenius", "fit", name], d);
        assert!(!ok && err.contains(expect), "{name}: expected `{expect}` in: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    }
    let (ok, out, _) = sinter(&["arrhenius", "eval", "--d0", "1e-5", "--q-kj-mol", "200", "--t-k=-5", "--json"], d);
    assert!(!ok);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["error"].as_str().unwrap().contains("> 0 K"));
    // No partial outputs were left behind by the failures.
    assert!(!d.join("arrhenius-fit").exists());
}

#[test]
fn every_command_has_help_with_an_example() {
    let dir = tempfile::tempdir().unwrap();
    for cmd in [vec!["run"], vec!["arrhenius", "fit"], vec!["arrhenius", "eval"], vec!["material", "show"], vec!["material", "list"]] {
        let mut a = cmd.clone();
        a.push("--help");
        let (ok, out, _) = sinter(&a, dir.path());
        assert!(ok && out.contains("Example") && out.contains("--json"), "{cmd:?}: {out}");
    }
}

/// Issue 20: `sinter --version` names the commit the report records, and every command has a
/// description in `sinter help` (arrhenius and material had none).
#[test]
fn version_has_the_commit_and_help_describes_every_command() {
    let d = tempfile::tempdir().unwrap();
    let (ok, out, _) = sinter(&["--version"], d.path());
    assert!(ok && out.starts_with(&format!("sinter {} (", env!("CARGO_PKG_VERSION"))) && out.trim_end().ends_with(')'), "{out}");
    let (ok, out, _) = sinter(&["help"], d.path());
    assert!(ok, "{out}");
    let commands: Vec<&str> = out.lines().skip_while(|l| !l.starts_with("Commands:")).skip(1).take_while(|l| l.starts_with("  ")).collect();
    assert!(commands.len() >= 8, "{out}");
    for l in commands {
        assert!(l.split_whitespace().count() > 1, "no description: `{l}`");
    }
}
