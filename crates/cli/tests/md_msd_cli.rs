//! `sinter md msd` on a synthetic LAMMPS dump whose answer is known: a periodic bicrystal whose
//! two grains slide past each other (each a random walk of its own, D_slide = 0.2 Å²/ps, ten
//! times the boundary's D), with the atoms of the two layers at each boundary diffusing in-plane
//! with D = 0.02 Å²/ps (2e-10 m²/s) and every atom vibrating (0.15 Å). Positions are written
//! wrapped into the box with image flags, gzip-compressed, in two files that share a frame, so
//! the reader's unwrapping and joining are part of what is checked.

use flate2::write::GzEncoder;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::io::Write;
use std::path::Path;

mod common;
use common::sinter;

const D: f64 = 0.02; // Å²/ps
const DT_PS: f64 = 0.5; // 250 steps of 2 fs
const GRID: usize = 5; // atoms per row in x and y, 2 Å apart: a 10 × 10 Å² boundary
const LAYERS: usize = 40; // 1 Å apart; planes at z = 10 and 30 Å

fn write_dumps(dir: &Path, frames: usize, seed: u64) -> (Vec<std::path::PathBuf>, usize) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let n = GRID * GRID * LAYERS;
    let hop = Normal::new(0.0, (2.0 * D * DT_PS).sqrt()).unwrap();
    let slide = Normal::new(0.0, (2.0 * 0.2 * DT_PS).sqrt()).unwrap();
    let vib = Normal::new(0.0, 0.15).unwrap();
    let l = 2.0 * GRID as f64;
    let site: Vec<[f64; 3]> =
        (0..n).map(|i| [2.0 * (i % GRID) as f64 + 1.0, 2.0 * ((i / GRID) % GRID) as f64 + 1.0, (i / (GRID * GRID)) as f64 + 0.5]).collect();
    let grain_b: Vec<bool> = site.iter().map(|p| p[2] > 10.0 && p[2] < 30.0).collect();
    let in_gb: Vec<bool> = site.iter().map(|p| (p[2] - 10.0).abs() < 1.0 || (p[2] - 30.0).abs() < 1.0).collect();
    let mut walk = vec![[0.0f64; 2]; n];
    let mut drift = [[0.0f64; 2]; 2];
    let half = frames / 2;
    let paths = [dir.join("gb-1.dump.gz"), dir.join("gb-2.dump.gz")];
    let mut files: Vec<GzEncoder<std::fs::File>> =
        paths.iter().map(|p| GzEncoder::new(std::fs::File::create(p).unwrap(), flate2::Compression::fast())).collect();
    for f in 0..frames {
        if f > 0 {
            for g in drift.iter_mut() {
                g[0] += slide.sample(&mut rng);
                g[1] += slide.sample(&mut rng);
            }
            for i in 0..n {
                if in_gb[i] {
                    walk[i][0] += hop.sample(&mut rng);
                    walk[i][1] += hop.sample(&mut rng);
                }
            }
        }
        let mut text = format!(
            "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n0 {l}\n0 {l}\n0 {}\nITEM: ATOMS id type element x y z ix iy iz\n",
            250 * f,
            LAYERS
        );
        for i in (0..n).rev() {
            let g = usize::from(grain_b[i]);
            let typ = if grain_b[i] { 3 } else { 1 } + (i % 2);
            let el = if i % 2 == 0 { "Ni" } else { "Al" };
            let u = [
                site[i][0] + walk[i][0] + drift[g][0] + vib.sample(&mut rng),
                site[i][1] + walk[i][1] + drift[g][1] + vib.sample(&mut rng),
                site[i][2] + vib.sample(&mut rng),
            ];
            let (ix, iy) = ((u[0] / l).floor(), (u[1] / l).floor());
            text.push_str(&format!("{} {typ} {el} {} {} {} {ix} {iy} 0\n", i + 1, u[0] - ix * l, u[1] - iy * l, u[2]));
        }
        // The frame `half` ends the first file and starts the second, as a restarted run writes.
        if f <= half {
            files[0].write_all(text.as_bytes()).unwrap();
        }
        if f >= half {
            files[1].write_all(text.as_bytes()).unwrap();
        }
    }
    for f in files {
        f.finish().unwrap();
    }
    (paths.to_vec(), in_gb.iter().filter(|b| **b).count())
}

/// `sinter md msd` on the two dumps with the synthetic boundary's slab (0.2 nm) and drift sources
/// (4 Å), the planes or grains given by `how`, `--json`.
fn msd(dir: &Path, paths: &[std::path::PathBuf], how: &[&str]) -> (bool, String, String) {
    let p: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    let mut args = vec!["md", "msd", &p[0], &p[1], "--timestep-fs", "2", "--slab-width-nm", "0.2", "--interior-distance-a", "4", "--json"];
    args.extend_from_slice(how);
    sinter(&args, dir)
}

#[test]
fn recovers_a_known_boundary_diffusivity_from_a_lammps_dump_with_sliding_grains() {
    let dir = tempfile::tempdir().unwrap();
    let (paths, n_gb) = write_dumps(dir.path(), 1000, 7);
    let (ok, out, err) = msd(dir.path(), &paths, &["--plane-z", "10,30"]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["frames"], 1000, "the shared frame is kept once");
    assert_eq!(j["regime"], "diffusive", "{j}");
    let truth = D * 1e-8;
    let series = j["series"].as_array().unwrap();
    assert_eq!(series.iter().map(|s| s["species"].as_str().unwrap()).collect::<Vec<_>>(), ["all", "Al", "Ni"]);
    for s in series {
        let ci = [s["d_gb_ci95_m2_s"][0].as_f64().unwrap(), s["d_gb_ci95_m2_s"][1].as_f64().unwrap()];
        assert!(ci[0] <= truth && truth <= ci[1], "{}: 95 % interval {ci:?} misses {truth}", s["species"]);
        assert!(ci[1] / ci[0] < 2.0, "{}: a meaningful interval {ci:?}", s["species"]);
    }
    // δ·D from all atoms: the diffusing layers are the two (1 Å apart) at each boundary, so
    // δ = 2 Å and δ·D = 2 Å × D (check: the n_gb = 100 atoms at 4 Å³ each over the two 10 × 10
    // Å² boundaries are 2 Å thick); Å³/ps → m³/s by 1e-18
    assert_eq!(n_gb, 100);
    let dd = j["delta_d_gb_all_atoms_m3_s"].as_f64().unwrap();
    let se = j["delta_d_gb_all_atoms_std_error_m3_s"].as_f64().unwrap();
    let truth_dd = 2.0 * D * 1e-18;
    assert!((dd - truth_dd).abs() < 2.4 * se && se < 0.15 * truth_dd, "δ·D {dd:e} ± {se:e} vs {truth_dd:e}");
    // Without per-grain drift removal the sliding would dominate: the grains moved by Å.
    let slide = j["grain_sliding_a"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap().abs()).fold(0.0, f64::max);
    assert!(slide > 3.0, "the grains did slide: {slide} Å");
}

/// Without --plane-z, grain B's types locate the planes at the first frame: midway between the
/// grains' facing layers, at 9.5 and 10.5 Å (29.5 and 30.5 Å) with 0.15 Å of vibration, so
/// within 0.2 Å (≈ 4 sd of the midpoint of the two extreme atoms of 25) of 10 and 30 Å.
#[test]
fn the_grain_types_locate_the_boundary_planes() {
    let dir = tempfile::tempdir().unwrap();
    let (paths, _) = write_dumps(dir.path(), 1000, 9);
    let (ok, out, err) = msd(dir.path(), &paths, &["--grain-b-types", "3,4"]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["planes_from"], "grain types");
    let planes: Vec<f64> = j["planes_z_a"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(planes.len() == 2 && (planes[0] - 10.0).abs() < 0.2 && (planes[1] - 30.0).abs() < 0.2, "{planes:?}");
    let s = &j["series"][0];
    let ci = [s["d_gb_ci95_m2_s"][0].as_f64().unwrap(), s["d_gb_ci95_m2_s"][1].as_f64().unwrap()];
    assert!(ci[0] <= D * 1e-8 && D * 1e-8 <= ci[1], "95 % interval {ci:?} misses {}", D * 1e-8);
    // A type the dump does not hold leaves one grain: no interface, refused with the reason.
    let (ok, _, err) = msd(dir.path(), &paths, &["--grain-b-types", "7"]);
    assert!(!ok && err.contains("--grain-b-types") && err.contains("interfaces"), "{err}");
}

#[test]
fn bad_dumps_and_arguments_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let (paths, _) = write_dumps(dir.path(), 20, 8);
    let p = paths[0].display().to_string();
    for (args, want) in [
        (vec!["md", "msd", &p, "--timestep-fs", "0", "--plane-z", "10,30"], "--timestep-fs 0"),
        (vec!["md", "msd", &p, "--timestep-fs", "2", "--plane-z", "10,30", "--window", "5"], "--window `5`"),
        (vec!["md", "msd", &p, "--timestep-fs", "2", "--plane-z", "10,30", "--species", "Ni"], "NAME=TYPE"),
        (vec!["md", "msd", "missing.dump", "--timestep-fs", "2", "--plane-z", "10"], "missing.dump"),
        (vec!["md", "msd", &p, "--timestep-fs", "2"], "--grain-b-types"),
    ] {
        let (ok, _, err) = sinter(&args, dir.path());
        assert!(!ok && err.contains(want), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "one line: {err}");
    }
}
