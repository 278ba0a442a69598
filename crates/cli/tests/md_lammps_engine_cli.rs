//! `sinter md diffusion --engine lammps` (issue 18) against sinterscale's own engine on the same
//! study: one [100-110] run at 1573 K on each engine, the LAMMPS one from the exported deck and
//! analysed by the study's own code. Both start from the same relaxed bicrystal and initial
//! velocities and integrate the same equations (Nosé–Hoover NPT, then NVT), so what a user reads
//! off the two must agree as thermodynamics: the NPT box (the thermal expansion of this potential)
//! and the production temperature. The slab's short-lag MSD and its fitted plateau are not such
//! observables at this size: two 4 ps runs of the ~130 slab atoms gave plateaus 0.23 and 0.33 Å²
//! (and 0.265 against 0.279 in another pair). D itself, at 4 ps of production, is a plateau-regime
//! number; the agreement of D within errors is a physics run of docs/diffusion.md, not a unit test.
//!
//! LAMMPS: `$SINTERSCALE_LAMMPS`, `lmp` on the PATH or the wrapper of
//! `../shared/tools/install-lammps.sh` (which `.ci/run` installs when the shared directory is
//! there and then sets `SINTERSCALE_REQUIRE_LAMMPS=1`, so that a missing LAMMPS fails instead of
//! skipping).

mod common;
use common::{shared, sinter, tiny_study};

fn gb_series(run: &serde_json::Value) -> &serde_json::Value {
    run["series"].as_array().unwrap().iter().find(|s| s["species"] == "all" && s["region"] == "gb").expect("the slab's series")
}

#[test]
fn lammps_and_sinterscale_runs_of_one_study_agree() {
    let Some(sh) = shared() else { return };
    let lammps = sinterscale_md::study::LammpsCommand::find(None);
    let lammps = match lammps {
        Ok(l) => l,
        Err(e) if std::env::var("SINTERSCALE_REQUIRE_LAMMPS").is_err() => {
            eprintln!("skipped: {e}");
            return;
        }
        Err(e) => panic!("SINTERSCALE_REQUIRE_LAMMPS is set: {e}"),
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let pot = sh.join("potentials/Mishin-Ni-Al-2009.eam.alloy");
    std::fs::write(d.join("study.toml"), tiny_study(&pot.display().to_string(), "1573", 4.0)).unwrap();
    let (ok, native, err) = sinter(&["md", "diffusion", "study.toml", "--json"], d);
    assert!(ok, "{err}");
    let cmd = lammps.argv.join(" ");
    let (ok, lmp, err) = sinter(&["md", "diffusion", "study.toml", "--engine", "lammps", "--lammps", &cmd, "--json"], d);
    assert!(ok, "{err}");
    let native: serde_json::Value = serde_json::from_str(&native).unwrap();
    let lmp: serde_json::Value = serde_json::from_str(&lmp).unwrap();
    // The LAMMPS study's own outputs, beside the native ones; its run says which engine ran it.
    for f in ["d_per_t.csv", "summary.json", "NiAl-md.toml", "runs/100-110_1573K/lammps.log", "runs/100-110_1573K/result.json"] {
        assert!(d.join("study/lammps").join(f).is_file(), "study/lammps/{f} missing");
    }
    let (rn, rl) = (&native["runs"][0], &lmp["runs"][0]);
    assert!(rn["engine"].is_null() && rl["engine"].as_str().unwrap().starts_with("lammps"), "{}", rl["engine"]);
    assert_eq!(rn["frames"], 41);
    assert_eq!(rl["frames"], 41);
    // NPT box over the second half of the 2 ps: the same 912-atom trajectory until round-off
    // grows (measured 6e-5 relative); 0.1 % is 1/10 of the box's thermal expansion from 1573 to
    // 1673 K (0.2 %, this potential), so a wrong pressure or temperature in the deck fails it.
    for k in 0..3 {
        let (a, b) = (rn["npt_mean_box_a"][k].as_f64().unwrap(), rl["npt_mean_box_a"][k].as_f64().unwrap());
        assert!((a / b - 1.0).abs() < 1e-3, "box {k}: sinterscale {a} Å, LAMMPS {b} Å");
    }
    assert!(rl["npt_box_samples"].as_u64().unwrap() >= 40, "{}", rl["npt_box_samples"]);
    // Production T over 40 frames of 912 atoms: one frame scatters by T·√(2/3N) = 2.7 %, the mean
    // of 40 correlated frames by under 1 %; 1.5 % is ≥ 3 σ for either engine.
    for r in [rn, rl] {
        let t = r["mean_temperature_k"].as_f64().unwrap();
        assert!((t / 1573.0 - 1.0).abs() < 0.015, "{}: mean T {t}", r["engine"]);
    }
    // Both engines' D are numbers with an error (at 4 ps a slope of the plateau's noise, of either
    // sign), and the window is flagged as short of the diffusive regime.
    for r in [rn, rl] {
        let dd = &gb_series(r)["d_inst_m2_s"];
        assert!(dd["value"].as_f64().unwrap().is_finite() && dd["std_error"].as_f64().unwrap() > 0.0, "{dd}");
        assert_eq!(r["window"]["regime"], "not_reached", "{}", r["window"]);
    }
    // With another [analysis], a second call finds the finished LAMMPS run and only re-analyses
    // its dump (the log is the first one's).
    let log = d.join("study/lammps/runs/100-110_1573K/lammps.log");
    let before = std::fs::metadata(&log).unwrap().modified().unwrap();
    let text = std::fs::read_to_string(d.join("study.toml")).unwrap().replace("slab_width_nm = 0.5", "slab_width_nm = 0.6");
    std::fs::write(d.join("study.toml"), text).unwrap();
    let (ok, again, err) = sinter(&["md", "diffusion", "study.toml", "--engine", "lammps", "--lammps", &cmd, "--json"], d);
    assert!(ok, "{err}");
    assert!(err.contains("analysing its dump"), "{err}");
    let again: serde_json::Value = serde_json::from_str(&again).unwrap();
    assert_eq!(again["runs"][0]["analysis"]["slab_width_nm"], 0.6);
    assert_eq!(std::fs::metadata(&log).unwrap().modified().unwrap(), before);
    // A LAMMPS that is not there is refused before any work, naming the command.
    let (ok, _, err) = sinter(&["md", "diffusion", "study.toml", "--engine", "lammps", "--lammps", "/nonexistent/lmp"], d);
    assert!(!ok && err.contains("/nonexistent/lmp") && err.contains("does not start"), "{err}");
}
