//! The studies spread over MPI ranks (`sinter` built with `--features mpi`, docs/mpi.md), through
//! the real binary under `mpirun -np 2`: the MD study's temperatures, the die moduli study's
//! pressures and the RVE study's paths give the serial study's outputs byte for byte (each run is
//! deterministic and made by one rank; rank 0 reads them back), each rank makes its share, a
//! failing run fails the job on every rank without a hang, and the commands that do not spread
//! are refused. Run with
//!   cargo test --release -p sinterscale-cli --features mpi --test mpi_cli
//! (`.ci/run` does, after installing Open MPI). `$SINTERSCALE_MPIRUN` names the launcher
//! (default `mpirun`).
#![cfg(feature = "mpi")]

mod common;

use std::path::Path;
use std::process::Command;

/// `mpirun -np N sinter ARGS` in `dir` (under `timeout`, so a rank that never meets fails the
/// test instead of hanging it): (success, stdout, stderr).
fn mpirun(np: usize, args: &[&str], dir: &Path) -> (bool, String, String) {
    let launcher = std::env::var("SINTERSCALE_MPIRUN").unwrap_or_else(|_| "mpirun".into());
    let open_mpi = Command::new(&launcher).arg("--version").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("Open MPI"));
    let mut c = Command::new("timeout");
    c.arg("600").arg(&launcher);
    if open_mpi {
        // this machine has two cores; CI containers run as root
        c.arg("--oversubscribe").env("OMPI_ALLOW_RUN_AS_ROOT", "1").env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    }
    let o = c.arg("-np").arg(np.to_string()).arg(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs mpirun");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Asserts that the files `names` under `a` and `b` are byte for byte the same.
fn same_files(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (std::fs::read(a.join(n)), std::fs::read(b.join(n)));
        let (x, y) =
            (x.unwrap_or_else(|e| panic!("{}: {e}", a.join(n).display())), y.unwrap_or_else(|e| panic!("{}: {e}", b.join(n).display())));
        assert!(x == y, "{n} differs between the serial and the 2-rank study");
    }
}

/// Two directories with the same study files.
fn twins(files: &[(&str, &str)]) -> (tempfile::TempDir, tempfile::TempDir) {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [a.path(), b.path()] {
        for (name, text) in files {
            std::fs::write(d.join(name), text).unwrap();
        }
    }
    (a, b)
}

#[test]
fn two_ranks_make_the_md_study_of_one() {
    let Some(shared) = common::shared() else {
        eprintln!("skipped: the NiAl potential is not under $SINTERSCALE_SHARED");
        return;
    };
    let pot = shared.join("potentials/Mishin-Ni-Al-2009.eam.alloy");
    let study = common::tiny_study(&pot.display().to_string(), "1573, 1623, 1673", 4.0);
    let (a, b) = twins(&[("study.toml", &study)]);
    let (ok, _, err) = common::sinter(&["md", "diffusion", "study.toml", "--threads", "1"], a.path());
    assert!(ok, "serial study: {err}");
    let (ok, out, err) = mpirun(2, &["md", "diffusion", "study.toml", "--threads", "1", "--json"], b.path());
    assert!(ok, "2-rank study: {err}");
    // the summary once, from rank 0
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("not one JSON summary ({e}): {out}"));
    assert_eq!(v["runs"].as_array().map(Vec::len), Some(3));
    // round robin: rank 1 made the second temperature, rank 0 the first and the third
    assert!(err.contains("rank 1/2: [100-110] 1623 K: equilibration"), "{err}");
    assert!(err.contains("rank 0/2: [100-110] 1673 K: equilibration"), "{err}");
    assert!(!err.contains("rank 1/2: [100-110] 1573 K: equilibration"), "{err}");
    let (sa, sb) = (a.path().join("study"), b.path().join("study"));
    same_files(&sa, &sb, &["d_per_t.csv", "NiAl-md.toml", "msd_100-110_1573K.csv", "msd_100-110_1623K.csv", "msd_100-110_1673K.csv"]);
}

#[test]
fn a_study_resumes_on_another_rank_count() {
    let Some(shared) = common::shared() else {
        eprintln!("skipped: the NiAl potential is not under $SINTERSCALE_SHARED");
        return;
    };
    let pot = shared.join("potentials/Mishin-Ni-Al-2009.eam.alloy").display().to_string();
    let (a, b) = twins(&[("study.toml", &common::tiny_study(&pot, "1573, 1673", 4.0))]);
    let (ok, _, err) = common::sinter(&["md", "diffusion", "study.toml", "--threads", "1"], a.path());
    assert!(ok, "serial study: {err}");
    // one temperature on one rank, then both on two: the finished one is reused by its new owner
    std::fs::write(b.path().join("study.toml"), common::tiny_study(&pot, "1573", 4.0)).unwrap();
    let (ok, _, err) = common::sinter(&["md", "diffusion", "study.toml", "--threads", "1"], b.path());
    assert!(ok, "{err}");
    std::fs::write(b.path().join("study.toml"), common::tiny_study(&pot, "1573, 1673", 4.0)).unwrap();
    let (ok, out, err) = mpirun(2, &["md", "diffusion", "study.toml", "--threads", "1", "--json"], b.path());
    assert!(ok, "{err}");
    assert!(err.contains("rank 0/2: [100-110] 1573 K: finished earlier"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["reused_runs"].as_u64(), Some(1), "{out}");
    let (sa, sb) = (a.path().join("study"), b.path().join("study"));
    same_files(&sa, &sb, &["d_per_t.csv", "NiAl-md.toml"]);
}

/// An example of examples/mpi/ (the moduli studies of a 150-sphere hot-pressing sweep at three
/// pressures: run in place, their DEM runs go under the working directory, their outputs to
/// `--out`).
fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/mpi").join(name).display().to_string()
}

#[test]
fn two_ranks_make_the_die_moduli_study_of_one() {
    let (a, b) = twins(&[]);
    let study = example("moduli-die.toml");
    // (text reports: with --json the stage messages that name the ranks' runs are not printed)
    let (ok, sa, err) = common::sinter(&["moduli", &study, "--out", "out"], a.path());
    assert!(ok, "serial study: {err}");
    let (ok, sb, err) = mpirun(2, &["moduli", &study, "--out", "out"], b.path());
    assert!(ok, "2-rank study: {err}");
    assert!(err.contains("rank 1/2: moduli: running the DEM at 15.0 MPa"), "{err}");
    assert!(err.contains("rank 0/2: moduli: running the DEM at 30.0 MPa"), "{err}");
    // the reports are equal too (the die study's prints no wall times), and printed once
    assert_eq!(sa, sb);
    assert_eq!(std::fs::read(a.path().join("out/moduli.json")).unwrap(), std::fs::read(b.path().join("out/moduli.json")).unwrap());
    let (oa, ob) = (a.path().join("out"), b.path().join("out"));
    same_files(&oa, &ob, &["moduli-5MPa.csv", "moduli-15MPa.csv", "moduli-30MPa.csv", "moduli-table.csv"]);
}

#[test]
fn two_ranks_make_the_rve_moduli_study_of_one() {
    // the periodic cell: 300 spheres, five runs
    let (a, b) = twins(&[]);
    let study = example("moduli-rve.toml");
    let (ok, sa, err) = common::sinter(&["moduli", &study, "--out", "out", "--json"], a.path());
    assert!(ok, "serial study: {err}");
    let (ok, sb, err) = mpirun(2, &["moduli", &study, "--out", "out", "--json"], b.path());
    assert!(ok, "2-rank study: {err}");
    let (va, vb): (serde_json::Value, serde_json::Value) = (serde_json::from_str(&sa).unwrap(), serde_json::from_str(&sb).unwrap());
    let names =
        |v: &serde_json::Value| v["runs"].as_array().unwrap().iter().map(|r| r["name"].as_str().unwrap().to_string()).collect::<Vec<_>>();
    assert_eq!(names(&va).len(), 5, "{sa}");
    assert_eq!(names(&va), names(&vb));
    assert_eq!(va["die_eta_v_spread_median"], vb["die_eta_v_spread_median"]);
    let mut files = vec!["moduli-table-rve.csv".to_string()];
    files.extend(names(&va).iter().map(|n| format!("moduli-{n}.csv")));
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    same_files(&a.path().join("out"), &b.path().join("out"), &files);
    // --decompose: each run spread over both ranks (the periodic cell cut in two slabs), one run
    // after the other. The sums run in another order, so the runs part from the serial ones at
    // round-off, and this cycle amplifies that: its hold's start is an event where a one-ulp
    // shift of one centre jumps from a 4e-11 to a 4e-8 difference in density, and the 2-rank
    // layout from 3e-11 to 5e-7 (measured on the hydrostatic 15 MPa cell; tests/rve_spread.rs
    // shows round-off, 4e-15, on a cycle without such an event); since the cuts follow the
    // modelled work (2026-12-24), the layout's 9e-13 before the event becomes 1.0e-5 after it.
    // So every row's density and box edges must be the serial run's within 1e-4 relative: ten
    // times the largest measured, and a hundredth of what another seed changes (seeds 1 and 2
    // of this study: 1.1e-2 to 1.3e-2 in the final density of every path)
    let c = tempfile::tempdir().unwrap();
    let (ok, sc, err) = mpirun(2, &["moduli", &study, "--out", "out", "--json", "--decompose"], c.path());
    assert!(ok, "2-rank decomposed study: {err}");
    let vc: serde_json::Value = serde_json::from_str(&sc).unwrap();
    assert_eq!(names(&va), names(&vc));
    let columns = |d: &Path, name: &str| -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(d.join("out").join(name).join("rve.csv")).unwrap();
        let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        ["relative_density", "lx_m", "ly_m", "lz_m"]
            .iter()
            .map(|c| {
                let k = head.iter().position(|h| h == c).unwrap();
                text.lines().skip(1).map(|l| l.split(',').nth(k).unwrap().parse().unwrap()).collect()
            })
            .collect()
    };
    let mut worst = 0.0f64;
    for n in names(&va) {
        let (x, y) = (columns(a.path(), &n), columns(c.path(), &n));
        for (p, q) in x.iter().zip(&y) {
            assert_eq!(p.len(), q.len(), "{n}: the same rows");
            let gap = p.iter().zip(q).map(|(u, v)| ((u - v) / u).abs()).fold(0.0, f64::max);
            assert!(gap < 1e-4, "{n}: a row of rve.csv parts from the serial run's by {gap:e}");
            worst = worst.max(gap);
        }
        let summary = |d: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(d.join("out").join(&n).join("summary.json")).unwrap()).unwrap()
        };
        assert_eq!(summary(c.path())["ranks"], 2, "{n}");
        assert_eq!(summary(c.path())["lost_contact_states"], 0, "{n}");
    }
    println!("decomposed against serial: density and box edges within {worst:.1e} relative");
}

/// A sweep whose hot pressing stops on its quasi-static check (the RVE test's die, 100 pressing
/// steps, a 30 s ramp from 293 K): each pressure's run fails within a second.
const FAILING_SWEEP: &str = r#"format_version = 1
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
pressures_pa = [5e6, 15e6, 30e6]
temperature_schedule = [[0.0, 293.0], [30.0, 1073.0], [330.0, 1673.0], [930.0, 1673.0]]
"#;

const STUDY: &str = "format_version = 1\nsinter = \"die.toml\"\nwindow_s = 120.0\noutput = \"out\"\n";

#[test]
fn a_failed_run_fails_every_rank_and_other_commands_are_refused() {
    let (a, b) = twins(&[("die.toml", FAILING_SWEEP), ("study.toml", STUDY)]);
    let (ok, _, err) = common::sinter(&["moduli", "study.toml"], a.path());
    assert!(!ok && err.contains("not quasi-static"), "the serial study should fail: {err}");
    let (ok, _, err) = mpirun(2, &["moduli", "study.toml"], b.path());
    assert!(!ok, "the 2-rank study succeeded where the serial one failed");
    assert!(err.contains("rank 0/2: error:") && err.contains("rank 1/2: error:") && err.contains("not quasi-static"), "{err}");
    assert!(!b.path().join("out/moduli.json").exists());
    let (ok, out, err) = mpirun(2, &["material", "show", "NiAl"], b.path());
    assert!(!ok, "{out}");
    assert!(err.contains("only `sinter md diffusion`, `sinter moduli` and `sinter dem calibrate` spread their runs"), "{err}");
}

/// A calibration on 2 ranks is the serial one bit for bit: its two specimens pressed one by each
/// rank and handed to the other (the checkpoint format through MPI), and its independent runs
/// (the first two points of the bracket and of the golden section, the last four runs) spread.
/// The quick specimen (300 spheres) against the synthetic NiAl curve, a wide tolerance so that it
/// stays short (12 DEM runs).
#[test]
fn two_ranks_calibrate_as_one_does() {
    let (a, b) = twins(&[]);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = root.join("examples/dem/sinter-quick.toml").display().to_string();
    let curve = root.join("examples/data/nial-synthetic-curve.csv").display().to_string();
    let args = [
        "dem",
        "calibrate",
        &cfg,
        "--measured",
        &curve,
        "--specimens",
        "2",
        "--tol",
        "1.0",
        "--d0-start",
        "9e-5",
        "--threads",
        "1",
        "--out",
        "out",
        "--json",
    ];
    let (ok, sa, err) = common::sinter(&args, a.path());
    assert!(ok, "one rank: {err}");
    let (ok, sb, err) = mpirun(2, &args, b.path());
    assert!(ok, "2 ranks: {err}");
    assert!(err.contains("rank 1/2: calibration: run 2,") && err.contains("rank 1/2: calibration: specimen 3024"), "{err}");
    let json = |s: &str| -> serde_json::Value { serde_json::from_str(s).unwrap_or_else(|e| panic!("not one JSON summary ({e}): {s}")) };
    let (mut one, mut two) = (json(&sa), json(&sb));
    for v in [&mut one, &mut two] {
        let o = v.as_object_mut().unwrap();
        for k in ["wall_s", "plot", "out_dir", "measured"] {
            o.remove(k);
        }
    }
    assert_eq!(one, two);
    assert!(one["history_ln_d0_ssr"].as_array().unwrap().len() >= 6, "{one}");
    same_files(&a.path().join("out"), &b.path().join("out"), &["run-01/sinter.csv", "specimen-3024/sinter.csv"]);
}

/// The quick hot pressing (examples/dem/sinter-quick.toml: 300 spheres, the paper's cycle) with
/// a checkpoint every 1200 s of its cycle.
fn quick_sinter_with_checkpoints() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("examples/dem/sinter-quick.toml")).unwrap();
    assert!(text.contains("\n[sinter]\n"), "examples/dem/sinter-quick.toml has a [sinter] table");
    text.replace("\n[sinter]\n", "\n[sinter]\ncheckpoint_every_s = 1200.0\n")
}

/// The thermal cycle cut into slabs: a hot pressing killed in its cycle on one rank (after its
/// second checkpoint, 2400 s into the heating) and resumed under `mpirun -np 2` ends where the
/// uninterrupted run on one rank ends, to round-off (the cycle is dissipative: a one-ulp shift
/// of one centre moves its curve by 5e-15, tests/hot_press_spread.rs in crates/dem), and rank 0
/// writes the rows. From another cold pressing (a whole run on 2 ranks) the results would only
/// agree within the seed-to-seed scatter, as the pressings' do.
#[test]
fn a_hot_pressing_resumes_on_two_ranks_to_one_ranks_run() {
    let (a, b) = twins(&[("sinter.toml", &quick_sinter_with_checkpoints())]);
    let args = ["dem", "sinter", "sinter.toml", "--threads", "1", "--out", "out", "--json"];
    let (ok, sa, err) = common::sinter(&args, a.path());
    assert!(ok, "one rank: {err}");
    let killed = std::process::Command::new(env!("CARGO_BIN_EXE_sinter"))
        .args(args)
        .current_dir(b.path())
        .env("SINTERSCALE_TEST_ABORT_AFTER_CHECKPOINTS", "2")
        .output()
        .unwrap();
    assert!(!killed.status.success(), "the run was not cut short");
    let mut resume = args.to_vec();
    resume.extend(["--resume", "out/checkpoint.bin"]);
    let (ok, sb, err) = mpirun(2, &resume, b.path());
    assert!(ok, "resumed on 2 ranks: {err}");
    let json = |s: &str| -> serde_json::Value { serde_json::from_str(s).unwrap_or_else(|e| panic!("not one JSON summary ({e}): {s}")) };
    let (one, two) = (json(&sa), json(&sb));
    assert_eq!((one["ranks"].as_u64(), two["ranks"].as_u64()), (Some(1), Some(2)));
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    for k in ["relative_density_final", "shrinkage_final", "neck_radius_over_r_final", "relative_density_hold_start"] {
        let (x, y) = (f(&one, k), f(&two, k));
        assert!(((x - y) / x).abs() < 1e-11, "{k}: {x} on one rank, {y} resumed on two");
    }
    assert_eq!(two["lost_contact_states"].as_u64(), Some(0));
    // every row, the ones before the checkpoint and the ones rank 0 wrote after it, to 1e-7
    // (the unbalanced force ratio, a small difference of large sums, moves by 1.2e-9)
    let rows = |d: &Path| -> Vec<Vec<f64>> {
        let t = std::fs::read_to_string(d.join("out/sinter.csv")).unwrap();
        t.lines().skip(1).map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect()
    };
    let (ra, rb) = (rows(a.path()), rows(b.path()));
    assert_eq!(ra.len(), rb.len());
    for (x, y) in ra.iter().zip(&rb) {
        for (u, v) in x.iter().zip(y) {
            assert!(u == v || (u - v).abs() <= 1e-7 * u.abs().max(v.abs()) || (u.is_nan() && v.is_nan()), "row {x:?} against {y:?}");
        }
    }
}

/// The summary of a `sinter dem press --json` run.
fn press_summary(out: &str) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_str(out).unwrap_or_else(|e| panic!("not one JSON summary ({e}): {out}"));
    v.get("summary").cloned().unwrap_or(v)
}

/// The domain decomposition through the command line: examples/mpi/press.toml (800 spheres,
/// 30,000 settling and 30,000 servo steps to 30 MPa) on 2 ranks presses as on one, within three
/// seed-to-seed standard deviations of this specimen: the layouts part at round-off and the
/// settling's chaos grows that, so a layout is another member of the ensemble. One rank over the
/// seeds 3-7: punch 35.41-36.17 µm (σ 0.85 %), ρ 0.5340-0.5409 (σ 0.52 %), coordination
/// 4.12-4.28 (σ 0.06); hence 2.5 %, 1.6 % and 0.18. Measured on 2 ranks: 1.08 %, 1.07 %, 0.095.
/// Rank 0 writes the outputs and prints the summary once.
#[test]
fn two_ranks_press_as_one_does() {
    let (a, b) = twins(&[]);
    let cfg = example("press.toml");
    let (ok, sa, err) = common::sinter(&["dem", "press", &cfg, "--threads", "1", "--out", "out", "--json"], a.path());
    assert!(ok, "one rank: {err}");
    let (ok, sb, err) = mpirun(2, &["dem", "press", &cfg, "--threads", "1", "--out", "out", "--json"], b.path());
    assert!(ok, "2 ranks: {err}");
    let (one, two) = (press_summary(&sa), press_summary(&sb));
    assert_eq!((one["ranks"].as_u64(), two["ranks"].as_u64()), (Some(1), Some(2)));
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    for (k, tol) in [("final_punch_height_m", 0.025), ("relative_density", 0.016)] {
        let (x, y) = (f(&one, k), f(&two, k));
        assert!(((x - y) / x).abs() < tol, "{k}: {x} on one rank, {y} on two");
    }
    assert!((f(&one, "coordination") - f(&two, "coordination")).abs() < 0.18);
    assert_eq!(two["lost_contact_states"].as_u64(), Some(0));
    assert!((f(&two, "axial_stress_pa") / 30e6 - 1.0).abs() < 0.01, "the servo holds 30 MPa: {two}");
    for n in ["press.csv", "checkpoint.bin", "summary.json", "particles.pvd"] {
        assert!(b.path().join("out").join(n).exists(), "{n}");
    }
    // as many rows and frames as one rank writes
    let rows = |d: &Path| std::fs::read_to_string(d.join("out/press.csv")).unwrap().lines().count();
    assert_eq!(rows(a.path()), rows(b.path()));
}

/// Three slabs of `examples/mpi/press.toml` (800 spheres, a 120 µm die cut across its diameter:
/// the middle slab is 32 µm wide, three times the halo, so the first and the last slabs do not
/// touch): each step's kinematics go point to point to the touching slab only (MPI_Isend and
/// MPI_Irecv, `Ranks::exchange_among_into`) and the heads by an all-gather. The same three
/// ranks as threads of one process (`sinterscale_core::ranks::Local`: one shared mailbox, every
/// message to every rank) add the same sums in the same order, so the MPI run's `press.csv` must
/// be theirs byte for byte.
#[test]
fn three_slabs_message_only_the_slabs_they_touch() {
    mpi_ranks_press_as_thread_ranks_do(3);
}

/// Two slabs of the same pressing, where each brick touches the other: each step's heads and
/// kinematics go in one MPI_Alltoallv. The thread ranks add the same sums in the same order, so
/// `press.csv` must be theirs byte for byte here too.
#[test]
fn two_slabs_press_as_two_thread_ranks_do() {
    mpi_ranks_press_as_thread_ranks_do(2);
}

/// `examples/mpi/press.toml` under `mpirun -np N` and on N ranks that are threads of this
/// process: the same `press.csv`, byte for byte.
fn mpi_ranks_press_as_thread_ranks_do(np: usize) {
    use sinterscale_core::ranks::{Local, Ranks};
    use sinterscale_dem::process::press;
    let (a, b) = twins(&[]);
    let cfg = example("press.toml");
    let (ok, _, err) = mpirun(np, &["dem", "press", &cfg, "--threads", "1", "--out", "out", "--json"], a.path());
    assert!(ok, "{np} ranks: {err}");
    let team = Local::team(np);
    let out = b.path().join("out");
    std::thread::scope(|sc| {
        let hs: Vec<_> = team
            .iter()
            .map(|r| {
                let mut s = press::load(Path::new(&cfg)).unwrap();
                s.out_dir = out.clone();
                sc.spawn(move || {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
                    pool.install(|| press::run_on(&s, r as &dyn Ranks, &mut |_| {})).unwrap()
                })
            })
            .collect();
        for h in hs {
            assert_eq!(h.join().unwrap().lost_contact_states, 0);
        }
    });
    same_files(&a.path().join("out"), &out, &["press.csv"]);
}

/// A pressing interrupted on 2 ranks (its checkpoint: one file, the whole world, written by rank
/// 0) resumes on 2 ranks to the uninterrupted 2-rank run bit for bit, and on 1 rank to a run
/// within the tolerance above (2.5 % on the punch height).
#[test]
fn a_pressing_resumes_on_another_rank_count() {
    let (a, b) = twins(&[]);
    let cfg = example("press.toml");
    let args = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["dem", "press", &cfg, "--threads", "1", "--out", "out", "--json"].iter().map(|s| s.to_string()).collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let run = |np: usize, args: Vec<String>, dir: &Path| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (ok, out, err) = mpirun(np, &a, dir);
        assert!(ok, "{np} ranks, {a:?}: {err}");
        press_summary(&out)
    };
    let straight = run(2, args(&[]), a.path());
    run(2, args(&["--press-steps", "10000"]), b.path());
    let ck = b.path().join("out/checkpoint.bin").display().to_string();
    let copy = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(copy.path().join("out")).unwrap();
    for n in ["checkpoint.bin", "press.csv"] {
        std::fs::copy(b.path().join("out").join(n), copy.path().join("out").join(n)).unwrap();
    }
    let ck_copy = copy.path().join("out/checkpoint.bin").display().to_string();
    let resumed = run(2, args(&["--resume", &ck]), b.path());
    assert_eq!(straight["final_punch_height_m"], resumed["final_punch_height_m"]);
    same_files(&a.path().join("out"), &b.path().join("out"), &["press.csv"]);
    let on_one = run(1, args(&["--resume", &ck_copy]), copy.path());
    assert_eq!(on_one["ranks"].as_u64(), Some(1));
    let f = |v: &serde_json::Value| v["final_punch_height_m"].as_f64().unwrap();
    assert!(((f(&straight) - f(&on_one)) / f(&straight)).abs() < 0.025, "{} against {}", f(&on_one), f(&straight));
}
