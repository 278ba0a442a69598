//! `sinter md diffusion --export-lammps DIR` (issue 18): every run of a study gets a LAMMPS data
//! file, an input deck and the `sinter md msd` command of its analysis, and what they hold is the
//! study's own set-up: the relaxed bicrystal of the study's cache (same atoms, box and boundary
//! planes), grain B as types 3 and 4, initial velocities at exactly the run's temperature, and the
//! study's step, ensembles, damping times and lengths in steps.

use sinterscale_md::gb::planes_from_grains;
use sinterscale_md::io::read_lammps_data;
use std::path::Path;
use std::process::Command;

mod common;
use common::{shared, tiny_study};

#[test]
fn the_exported_lammps_decks_hold_the_studys_runs() {
    let Some(sh) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let study = tiny_study("Mishin-Ni-Al-2009.eam.alloy", "1573, 1673", 6.0);
    std::fs::write(d.join("study.toml"), &study).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sinter"))
        .args(["md", "diffusion", "study.toml", "--export-lammps", "lmp", "--json"])
        .current_dir(d)
        .env("SINTERSCALE_SHARED", &sh)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["runs"].as_array().unwrap().len(), 2, "{j}");
    // nothing was run: no MD output, only the cached relaxed structure
    assert!(!d.join("study/runs").exists() || std::fs::read_dir(d.join("study/runs")).unwrap().next().is_none());
    let info: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("study/structures/100-110.json")).unwrap()).unwrap();
    let grain: Vec<u64> = info["grain_of_id"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    let box_a: Vec<f64> = info["box_a"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let planes: Vec<f64> = info["boundary_z_a"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    for t in [1573.0, 1673.0] {
        let run = d.join(format!("lmp/100-110_{t:.0}K"));
        let sys = read_lammps_data(&run.join("system.data")).unwrap();
        assert_eq!(sys.len(), grain.len());
        assert_eq!(sys.type_mass.len(), 4);
        for k in 0..3 {
            assert!((sys.bx.len[k] - box_a[k]).abs() < 1e-9, "box {:?} vs {box_a:?}", sys.bx.len);
        }
        // types 3, 4 are exactly grain B's atoms; 1, 3 are Ni (58.71 amu) and 2, 4 Al
        for i in 0..sys.len() {
            let g = grain[(sys.id[i] - 1) as usize];
            assert_eq!(sys.typ[i] >= 2, g == 1, "atom {}", sys.id[i]);
        }
        assert!((sys.type_mass[0] - sys.type_mass[2]).abs() < 1e-12 && (sys.type_mass[1] - sys.type_mass[3]).abs() < 1e-12);
        // what `sinter md msd --grain-b-types 3,4` locates in this structure are the study's planes
        let z: Vec<f64> = sys.x.iter().map(|p| p[2]).collect();
        let is_b: Vec<bool> = sys.typ.iter().map(|&t| t >= 2).collect();
        let found = planes_from_grains(&z, &is_b, sys.bx.lo[2], sys.bx.len[2]).unwrap();
        let mut want: Vec<f64> = planes.iter().map(|z| z.rem_euclid(box_a[2])).collect();
        want.sort_by(f64::total_cmp);
        assert!(found.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-6), "planes {found:?} vs the study's {want:?}");
        // the study's Maxwell–Boltzmann draw, rescaled to T exactly (3N − 3 degrees of freedom)
        assert!((sys.temperature() / t - 1.0).abs() < 1e-9, "T {} vs {t}", sys.temperature());
        let deck = std::fs::read_to_string(run.join("in.lammps")).unwrap();
        for line in [
            "read_data       system.data".to_string(),
            "pair_style      eam/alloy".to_string(),
            format!("fix             eq all npt temp {t} {t} 0.1 aniso 0.0 0.0 1"),
            // 2 ps and 6 ps at 2 fs; the dump every 0.1 ps
            "run             1000".to_string(),
            format!("fix             prod all nvt temp {t} {t} 0.1"),
            "dump            traj all custom 50 traj.dump.gz id type element xu yu zu".to_string(),
            "dump_modify     traj element Ni Al Ni Al sort id".to_string(),
            "run             3000".to_string(),
            "timestep        0.002".to_string(),
        ] {
            assert!(deck.lines().any(|l| l == line), "{t} K: `{line}` missing from\n{deck}");
        }
        let pc = deck.lines().find(|l| l.starts_with("pair_coeff")).unwrap();
        assert!(
            pc.ends_with("Mishin-Ni-Al-2009.eam.alloy Ni Al Ni Al") && Path::new(pc.split_whitespace().nth(3).unwrap()).exists(),
            "{pc}"
        );
        let script = std::fs::read_to_string(run.join("analyse.sh")).unwrap();
        // The planes are located from the grain types in the dump (NPT moves them), not given.
        assert!(!script.contains("--plane-z") && script.contains("--grain-b-types 3,4") && script.contains("--blocks 3"), "{script}");
    }
    // a study config error is reported as for a run
    std::fs::write(d.join("bad.toml"), study.replace("blocks = 3", "blocks = 3\ncolour = 1")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sinter"))
        .args(["md", "diffusion", "bad.toml", "--export-lammps", "lmp2"])
        .current_dir(d)
        .env("SINTERSCALE_SHARED", &sh)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bad.toml") && err.contains("colour"), "{err}");
    assert!(!d.join("lmp2").exists());
}
