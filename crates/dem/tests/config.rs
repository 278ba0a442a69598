//! Die-process configs: the shipped examples load with their command; bad input gives an error
//! naming the file, the key (or line) and what was expected.

use sinterscale_dem::process::{hot_press, press};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shared() -> Option<PathBuf> {
    sinterscale_core::test_support::shared_file("reference/dem-liggghts/particles.txt").map(|_| sinterscale_core::config::shared_dir())
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const GOOD: &str = r#"format_version = 1
[die]
radius_m = 40e-6
[particles]
count = 50
distribution = { kind = "uniform", min_m = 3.6e-6, max_m = 4.4e-6 }
[press]
pressure_pa = 10e6
steps = 10
"#;

#[test]
fn paper_example_loads() {
    let s = press::load(&root().join("examples/dem/press-paper-30mpa.toml")).unwrap();
    assert_eq!(s.packing.len(), 1751);
    let mean = s.packing.radii.iter().sum::<f64>() / 1751.0;
    // mean of 1751 draws with σ = 0.397 µm: standard error 9.5e-9 m
    assert!((mean - 3.97e-6).abs() < 4e-8, "{mean}");
    assert!(s.packing.max_overlap(100e-6) <= 0.0);
    assert_eq!(s.die_radius, 100e-6);
}

/// One schema for the die process: every shipped example loads with the command it is for
/// (`[sinter]` present: hot pressing, which also accepts a config without it), and `sinter dem
/// press` refuses a hot-pressing cycle instead of ignoring it.
#[test]
fn one_die_config_for_both_processes() {
    let mut n = 0;
    for e in std::fs::read_dir(root().join("examples/dem")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "toml") || p.file_name().unwrap() == "bench-liggghts.toml" {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        if text.lines().any(|l| l.trim() == "[sinter]") {
            let s = hot_press::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(s.duration > 0.0);
            let e = press::load(&p).unwrap_err().to_string();
            assert!(e.contains(&p.display().to_string()) && e.contains("sinter") && e.contains("sinter dem sinter"), "{e}");
        } else {
            press::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            // no [sinter]: the default cycle (20 K/min from 293 K to 1673 K, 30 min hold)
            let s = hot_press::load(&p).unwrap();
            assert_eq!(s.hold, ((1673.0 - 293.0) / 20.0 * 60.0, (1673.0 - 293.0) / 20.0 * 60.0 + 1800.0));
        }
        n += 1;
    }
    assert!(n >= 4, "{n} examples");
}

/// A die config written from the struct (as the chain records what it ran) reads back to the
/// same setup, bit for bit.
#[test]
fn die_config_round_trips_through_its_record() {
    for name in ["sinter-quick.toml", "sinter-paper-30mpa.toml", "press-paper-30mpa.toml", "sinter-pressure-study.toml"] {
        let p = root().join("examples/dem").join(name);
        let cfg = sinterscale_dem::process::config::DieConfig::load(&p).unwrap();
        let text = toml::to_string(&cfg).unwrap();
        let back: sinterscale_dem::process::config::DieConfig = sinterscale_core::config::parse_toml(&text, &p).unwrap();
        let (a, b) = (hot_press::setup(cfg, &p).unwrap(), hot_press::setup(back, &p).unwrap());
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{name}");
    }
}

#[test]
fn liggghts_example_matches_the_reference_problem() {
    let Some(sh) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("examples/dem/bench-liggghts.toml")).unwrap();
    let text = text.replace(
        "file = \"../../../shared/reference/dem-liggghts/particles.txt\"",
        &format!("file = \"{}\"", sh.join("reference/dem-liggghts/particles.txt").display()),
    );
    let s = press::load(&write(dir.path(), "b.toml", &text)).unwrap();
    // README.md / in.bench: 1900 spheres, dt 5e-10 s, 40k + 60k steps, 30 MPa servo, E, ν, ρ, g, skin
    assert_eq!(s.packing.len(), 1900);
    assert_eq!((s.settle_steps, s.press_steps), (40_000, 60_000));
    assert_eq!(s.params.dt, 5e-10);
    assert_eq!(s.params.skin, 1.6e-6);
    assert_eq!(s.params.gravity.z, -1e6);
    assert_eq!((s.material.youngs_modulus, s.material.poisson_ratio, s.material.density), (1.88e11, 0.31, 5900.0));
    assert_eq!(s.target_pressure, Some(30e6));
    assert!((s.params.dt / s.rayleigh_time - 0.143).abs() < 0.002, "README: ~14 % of the Rayleigh time");
}

#[test]
fn bad_inputs_name_key_and_expectation() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert!(press::load(&write(d, "good.toml", GOOD)).is_ok());
    let cases: &[(&str, &str, &[&str])] = &[
        ("unknown.toml", &GOOD.replace("steps = 10", "steps = 10\nstpes = 3"), &["unknown.toml:10", "stpes"]),
        ("range.toml", &GOOD.replace("radius_m = 40e-6", "radius_m = -1"), &["die.radius_m", "> 0"]),
        ("kind.toml", &GOOD.replace("\"uniform\"", "\"gaussian\""), &["gaussian"]),
        ("both.toml", &GOOD.replace("count = 50", "count = 50\nfile = \"x.txt\""), &["particles", "either"]),
        ("fit.toml", &GOOD.replace("radius_m = 40e-6", "radius_m = 3e-6"), &["particles"]),
        ("e.toml", &format!("{GOOD}[contact]\nrestitution = 1.5\n"), &["contact.restitution", "<= 1"]),
        ("sched.toml", &GOOD.replace("pressure_pa = 10e6", "schedule = [[1.0, 0.0], [0.5, 1e6]]"), &["press.schedule", "point 2"]),
        ("vel.toml", &GOOD.replace("pressure_pa = 10e6", "control = \"velocity\""), &["press.velocity_m_s", "required"]),
        ("ver.toml", &GOOD.replace("format_version = 1", "format_version = 7"), &["format_version", "expected 1"]),
        ("missing.toml", &GOOD.replace("[die]\nradius_m = 40e-6\n", ""), &["die"]),
    ];
    for (name, text, needles) in cases {
        let e = press::load(&write(d, name, text)).err().unwrap_or_else(|| panic!("{name} should fail"));
        let m = e.to_string();
        for n in *needles {
            assert!(m.contains(n), "{name}: `{m}` lacks `{n}`");
        }
    }
    // a bad packing file names its line
    write(d, "p.txt", "1e-6 0 5e-6 4e-6\n2e-6 0 oops 4e-6\n");
    let e = press::load(&write(
        d,
        "pf.toml",
        &GOOD
            .replace("count = 50\n", "file = \"p.txt\"\n")
            .replace("distribution = { kind = \"uniform\", min_m = 3.6e-6, max_m = 4.4e-6 }\n", ""),
    ))
    .err()
    .unwrap();
    assert!(e.to_string().contains("p.txt:2") && e.to_string().contains("oops"), "{e}");
}

/// Issue 13: counts and fractions that crashed or ran out of memory are refused at load time,
/// before any allocation, with the key, the estimate, the limit and how to raise it.
#[test]
fn huge_counts_and_tiny_fractions_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: &[(&str, String, &[&str])] = &[
        // index out of bounds in packing.rs
        (
            "fill.toml",
            GOOD.replace("[press]", "insertion_solid_fraction = 1e-300\n[press]"),
            &["particles.insertion_solid_fraction", "1e-300", ">= 0.001"],
        ),
        // capacity overflow / abort
        (
            "max.toml",
            GOOD.replace("count = 50", "count = 9223372036854775807"),
            &["particles.count", "SINTERSCALE_MEMORY_LIMIT", "above the limit of"],
        ),
        // 1e9 particles: 49 GB in the issue's run
        ("1e9.toml", GOOD.replace("count = 50", "count = 1000000000"), &["particles.count", "1000000000 particles", "1.863 TiB"]),
        // TOML's float is not a count
        ("float.toml", GOOD.replace("count = 50", "count = 1e9"), &["particles.count", "wrong type"]),
    ];
    for (name, text, needles) in cases {
        let e = press::load(&write(d, name, text)).err().unwrap_or_else(|| panic!("{name} should fail"));
        let m = e.to_string();
        assert!(!m.contains('\n'), "{name}: one line: {m}");
        for n in *needles {
            assert!(m.contains(n), "{name}: `{m}` lacks `{n}`");
        }
    }
}

#[test]
fn short_press_run_writes_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = format!(
        "{}[settle]\nsteps = 200\n[time]\ngravity_m_s2 = 1e6\n[output]\ndir = \"{}\"\ncsv_every = 50\nvtk_every = 100\n",
        GOOD,
        d.join("out").display()
    );
    let s = press::load(&write(d, "run.toml", &text)).unwrap();
    let sum = press::run(&s, &mut |_| {}).unwrap();
    assert_eq!(sum.steps, 210);
    for f in ["press.csv", "particles.pvd", "particles_00000.vtp", "checkpoint.bin", "summary.json"] {
        assert!(d.join("out").join(f).exists(), "{f}");
    }
    let csv = std::fs::read_to_string(d.join("out/press.csv")).unwrap();
    assert!(csv.starts_with("step,phase,time_s,punch_height_m"));
    let vtp = std::fs::read_to_string(d.join("out/particles_00000.vtp")).unwrap();
    // OVITO's standard names (issue 20)
    for name in ["Points", "radius", "Velocity", "Force", "Coordination", "id"] {
        assert!(vtp.contains(&format!("Name=\"{name}\"")), "{name}");
    }
    assert!(vtp.contains("NumberOfPoints=\"50\""));
    // the die beside every particle frame: 64 wall facets and the bottom, and the punch once placed
    let frames = |stem: &str| std::fs::read_to_string(d.join("out").join(format!("{stem}.pvd"))).unwrap().matches("<DataSet").count();
    assert!(frames("particles") >= 2 && frames("walls") == frames("particles"));
    let first = std::fs::read_to_string(d.join("out/walls_00000.vtp")).unwrap();
    assert!(
        first.contains("NumberOfPolys=\"65\"") && first.contains("NumberOfPoints=\"128\"") && first.contains("Name=\"wall\""),
        "{first}"
    );
    let last = std::fs::read_to_string(d.join(format!("out/walls_{:05}.vtp", frames("walls") - 1))).unwrap();
    assert!(last.contains("NumberOfPolys=\"66\""), "the punch is a wall once placed");
}

#[test]
fn resume_from_checkpoint_is_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = |out: &str| {
        format!("{GOOD}[settle]\nsteps = 300\n[time]\ngravity_m_s2 = 1e7\n[output]\ndir = \"{}\"\ncsv_every = 50\n", d.join(out).display())
    };
    let cfg = write(d, "a.toml", &text("a"));
    // straight: 300 settle + 200 press steps
    let mut s = press::load(&cfg).unwrap();
    s.press_steps = 200;
    let straight = press::run(&s, &mut |_| {}).unwrap();
    // interrupted after 80 press steps, then resumed from its checkpoint to 200
    let cfg_b = write(d, "b.toml", &text("b"));
    let mut s = press::load(&cfg_b).unwrap();
    s.press_steps = 80;
    press::run(&s, &mut |_| {}).unwrap();
    s.press_steps = 200;
    let resumed = press::resume(&s, &d.join("b/checkpoint.bin"), &mut |_| {}).unwrap();
    assert_eq!(resumed.steps, straight.steps);
    let law = s.law.clone();
    let (wa, _) = sinterscale_dem::engine::checkpoint::load(&d.join("a/checkpoint.bin"), law.clone()).unwrap();
    let (wb, _) = sinterscale_dem::engine::checkpoint::load(&d.join("b/checkpoint.bin"), law).unwrap();
    assert!(
        sinterscale_dem::engine::checkpoint::to_bytes(&wa, &serde_json::Value::Null)
            == sinterscale_dem::engine::checkpoint::to_bytes(&wb, &serde_json::Value::Null)
    );
    assert_eq!(straight.final_punch_height_m.to_bits(), resumed.final_punch_height_m.to_bits());
    // the time series continues: same rows as the straight run
    let ca = std::fs::read_to_string(d.join("a/press.csv")).unwrap();
    let cb = std::fs::read_to_string(d.join("b/press.csv")).unwrap();
    assert_eq!(ca.lines().count(), cb.lines().count());
    assert_eq!(ca.lines().last(), cb.lines().last());
}

#[test]
fn unstable_time_step_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // dt = 30 Rayleigh times: the contacts explode
    let text =
        format!("{GOOD}[settle]\nsteps = 3000\n[time]\ndt_s = 1e-7\ngravity_m_s2 = 1e7\n[output]\ndir = \"{}\"\n", d.join("out").display());
    let s = press::load(&write(d, "unstable.toml", &text)).unwrap();
    let e = press::run(&s, &mut |_| {}).expect_err("must fail");
    assert!(e.to_string().contains("time.dt_s") && e.to_string().contains("unstable"), "{e}");
}
