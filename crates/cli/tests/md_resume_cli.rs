//! `sinter md run` killed after a checkpoint and resumed writes the uninterrupted run's files,
//! byte for byte (thermo.csv, both dumps, final.data); a checkpoint of another config or a
//! damaged one is refused; blow-ups stop the run with a message and leave no NaN in any file.
//! The kill is the test hook of core's checkpoint writer: with
//! SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS=N the process aborts right after its N-th checkpoint.

use std::path::Path;
use std::process::Command;

fn shared() -> Option<std::path::PathBuf> {
    let p = std::env::var("SINTERSCALE_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let pot = p.join("potentials/Mishin-Ni-Al-2009.eam.alloy");
    if pot.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is missing (set SINTERSCALE_SHARED)", pot.display());
        None
    }
}

fn sinter(args: &[&str], dir: &Path, env: &[(&str, &str)]) -> (Option<i32>, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sinter"));
    c.args(args).current_dir(dir);
    if let Some(s) = shared() {
        c.env("SINTERSCALE_SHARED", s);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().expect("runs sinter");
    (o.status.code(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

const RUN: &str = r#"
[potential]
file = "Mishin-Ni-Al-2009.eam.alloy"
[system]
lattice = "b2"
a = 2.88
cells = [4, 4, 4]
[velocities]
temperature_k = 1400.0
seed = 3
[[stage]]
kind = "nvt"
steps = 400
dt_ps = 0.002
temperature_k = 1400.0
tdamp_ps = 0.1
thermo_every = 20
dump_every = 50
dump_file = "a.dump"
[[stage]]
kind = "npt"
steps = 300
dt_ps = 0.002
temperature_k = 1400.0
tdamp_ps = 0.1
pressure_bar = 0.0
pdamp_ps = 1.0
thermo_every = 20
dump_every = 50
dump_file = "b.xyz"
[output]
dir = "out"
checkpoint_every = 100
"#;

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join("out").join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))
}

#[test]
fn a_killed_md_run_resumes_to_the_uninterrupted_files() {
    if shared().is_none() {
        return;
    }
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [a.path(), b.path()] {
        std::fs::write(d.join("run.toml"), RUN).unwrap();
    }
    let (code, _, err) = sinter(&["md", "run", "run.toml", "--threads", "1"], a.path(), &[]);
    assert_eq!(code, Some(0), "{err}");
    // Killed after its 5th checkpoint (step 500, inside the second stage), then resumed.
    let (code, _, _) = sinter(&["md", "run", "run.toml", "--threads", "1"], b.path(), &[("SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS", "5")]);
    assert_ne!(code, Some(0), "the hook stops the run");
    assert!(read(b.path(), "thermo.csv").lines().count() > 10, "thermo.csv exists at the checkpoint");
    let (code, _, err) = sinter(&["md", "run", "run.toml", "--threads", "1", "--resume", "out/md.ckpt"], b.path(), &[]);
    assert_eq!(code, Some(0), "{err}");
    for f in ["thermo.csv", "a.dump", "b.xyz", "final.data"] {
        assert_eq!(read(a.path(), f), read(b.path(), f), "{f} differs after the resume");
    }
    let thermo = read(a.path(), "thermo.csv");
    assert_eq!(thermo.lines().count(), 1 + 1 + 400 / 20 + 1 + 300 / 20, "a row per 20 steps and one per stage start");
    assert_eq!(read(a.path(), "a.dump").matches("ITEM: TIMESTEP").count(), 1 + 400 / 50, "a frame at the stage start too");
    // Another config is refused; so is a damaged checkpoint.
    std::fs::write(b.path().join("run.toml"), RUN.replace("seed = 3", "seed = 4")).unwrap();
    let (code, _, err) = sinter(&["md", "run", "run.toml", "--resume", "out/md.ckpt"], b.path(), &[]);
    assert!(code != Some(0) && err.contains("another config") && err.lines().count() == 1, "{err}");
    std::fs::write(b.path().join("run.toml"), RUN).unwrap();
    let ck = b.path().join("out/md.ckpt");
    let mut bytes = std::fs::read(&ck).unwrap();
    let k = bytes.len() - 100;
    bytes[k] ^= 0x10;
    std::fs::write(&ck, bytes).unwrap();
    let (code, _, err) = sinter(&["md", "run", "run.toml", "--resume", "out/md.ckpt"], b.path(), &[]);
    assert!(code != Some(0) && err.contains("checksum"), "{err}");
}

/// Issue 13: NVE at 50 fs finished with T = 8e13 K; 1e300 K and coincident atoms wrote NaN.
#[test]
fn blow_ups_stop_with_the_cause_and_write_no_nan() {
    if shared().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let nve50 = RUN.replace("kind = \"nvt\"", "kind = \"nve\"").replace("dt_ps = 0.002", "dt_ps = 0.05");
    for (name, text, want) in [
        ("nve50.toml", nve50.as_str(), "the time step is too large"),
        ("hot.toml", &RUN.replace("temperature_k = 1400.0\nseed = 3", "temperature_k = 1e300\nseed = 3"), "velocities.temperature_k"),
    ] {
        std::fs::write(d.path().join(name), text).unwrap();
        let (code, _, err) = sinter(&["md", "run", name], d.path(), &[]);
        assert_eq!(code, Some(1), "{name}: {err}");
        assert!(err.contains(want) && err.lines().count() == 1, "{name}: {err}");
        for f in ["thermo.csv", "a.dump", "final.data"] {
            if let Ok(t) = std::fs::read_to_string(d.path().join("out").join(f)) {
                assert!(!t.to_lowercase().contains("nan") && !t.contains("inf"), "{name}: {f} holds a non-finite number");
            }
        }
    }
    // Two coincident atoms: md eval names them.
    let data = "coincident\n\n2 atoms\n2 atom types\n0 10 xlo xhi\n0 10 ylo yhi\n0 10 zlo zhi\n\nMasses\n\n1 58.69\n2 26.98\n\nAtoms # atomic\n\n1 1 1.0 1.0 1.0\n2 2 1.0 1.0 1.0\n";
    std::fs::write(d.path().join("two.data"), data).unwrap();
    let pot = shared().unwrap().join("potentials/Mishin-Ni-Al-2009.eam.alloy");
    let (code, out, err) = sinter(&["md", "eval", "--potential", pot.to_str().unwrap(), "--data", "two.data", "--json"], d.path(), &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("atoms 1 and 2 are 0") && !out.to_lowercase().contains("nan"), "{err}");
}

const STUDY: &str = r#"
output = "out"
systems = ["[100-110]"]
temperatures_k = [1623, 1673]
static_properties = false
[md]
equilibration_ps = 0.2
production_ps = 0.8
sample_every_ps = 0.02
checkpoints = 4
[bicrystal]
grain_thickness_a = 8
min_length_a = 10
max_length_a = 21
translation_grid = [2, 1]
scan_max_iter = 100
[analysis]
blocks = 2
origin_every_ps = 0.04
interior_distance_a = 3.0
window_ps = [0.05, 0.2]
"#;

/// JSON without the fields that may differ between an uninterrupted and a resumed run: wall
/// times, and how many runs were reused.
fn strip(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !(k == "wall_s" || k == "reused_runs" || k.ends_with("wall_s")));
            m.values_mut().for_each(strip);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

#[test]
fn a_killed_diffusion_study_resumes_to_the_uninterrupted_outputs() {
    if shared().is_none() {
        return;
    }
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [a.path(), b.path()] {
        std::fs::write(d.join("study.toml"), STUDY).unwrap();
    }
    let (code, _, err) = sinter(&["md", "diffusion", "study.toml", "--threads", "1"], a.path(), &[]);
    assert_eq!(code, Some(0), "{err}");
    // Killed in the second temperature's run, after its equilibration (checkpoints: the relaxed
    // structure, 4 + 4 of the first run, 4 of the second's NPT, then one into its production),
    // then resumed.
    let (code, _, _) =
        sinter(&["md", "diffusion", "study.toml", "--threads", "1"], b.path(), &[("SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS", "14")]);
    assert_ne!(code, Some(0));
    assert!(b.path().join("out/runs/100-110_1623K/result.json").exists() && !b.path().join("out/runs/100-110_1673K/result.json").exists());
    let (code, _, err) = sinter(&["md", "diffusion", "study.toml", "--threads", "1"], b.path(), &[]);
    assert_eq!(code, Some(0), "{err}");
    for f in ["d_per_t.csv", "msd_100-110_1623K.csv", "msd_100-110_1673K.csv", "NiAl-md.toml"] {
        let (x, y) = (
            std::fs::read_to_string(a.path().join("out").join(f)).unwrap(),
            std::fs::read_to_string(b.path().join("out").join(f)).unwrap(),
        );
        assert_eq!(x, y, "{f} differs after the resume");
    }
    let json = |d: &Path| {
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("out/summary.json")).unwrap()).unwrap();
        strip(&mut v);
        v
    };
    assert_eq!(json(a.path()), json(b.path()), "summary.json differs beyond wall times");
}

/// The study's card carries Ω at its highest bulk NPT temperature (issue 15, item 5), not a³/2
/// at 0 K: the value of the summary's lattice at that temperature, with its source `md`, and
/// larger than the 0 K one by the thermal expansion (EAM2009 from 0 to 1673 K: a few % in
/// volume; a 128-atom box after 0.4 ps of NPT is within a fraction of that).
#[test]
fn the_studys_card_has_the_atomic_volume_at_its_hottest_bulk_run() {
    if shared().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let study = "output = \"out\"\nsystems = [\"bulk\"]\ntemperatures_k = [1373, 1673]\nstatic_properties = false\n\
                 [md]\nequilibration_ps = 0.4\nproduction_ps = 0.4\nsample_every_ps = 0.02\n\
                 [bulk]\ncells = [4, 4, 4]\nvacancies = 1\n[analysis]\nblocks = 2\norigin_every_ps = 0.04\nwindow_ps = [0.05, 0.1]\n";
    std::fs::write(d.path().join("study.toml"), study).unwrap();
    let (code, _, err) = sinter(&["md", "diffusion", "study.toml", "--threads", "1"], d.path(), &[]);
    assert_eq!(code, Some(0), "{err}");
    let sum: serde_json::Value = serde_json::from_str(&read(d.path(), "summary.json")).unwrap();
    let rows = sum["lattice_vs_t"].as_array().unwrap();
    let hot = rows.iter().max_by(|a, b| a[0].as_f64().unwrap().total_cmp(&b[0].as_f64().unwrap())).unwrap();
    assert_eq!(hot[0].as_f64().unwrap(), 1673.0);
    let card = sinterscale_core::material::MaterialCard::from_file(&d.path().join("out/NiAl-md.toml")).unwrap();
    let omega = &card.properties.atomic_volume;
    assert_eq!(omega.source, sinterscale_core::material::SourceKind::Md);
    assert!(omega.reference.contains("1673 K"), "{}", omega.reference);
    assert!((omega.value / hot[2].as_f64().unwrap() - 1.0).abs() < 1e-12, "{} vs {}", omega.value, hot[2]);
    let a0 = sum["a0_a"].as_f64().unwrap();
    let omega_0k = a0.powi(3) / 2.0;
    assert!(omega.value > 1.01 * omega_0k, "Ω {} Å³ at 1673 K against {omega_0k} Å³ at 0 K", omega.value);
}
