//! The targets: every parser and config loader of the workspace, each called as its command calls
//! it (parse and validate; nothing is run), with its seeds.
//!
//! (Over 600 lines on purpose: one flat table of 24 targets, each a few lines, read as a list.)
//!
//! Seeds are the repository's examples (compiled in) and small valid inputs written here: a tiny
//! three-element setfl and a funcfl, a LAMMPS data file, DEM packings, a moduli table, hot-press
//! logs, and checkpoints written by the engines themselves. Paths inside the seeds point into a
//! scratch directory that holds those files, so that a config's loader reaches its deeper checks.
//! With `SINTERSCALE_SHARED` set (or `../shared` beside the repository), the shared potentials
//! and reference data are read as further seeds at run time; nothing is copied from there.

use crate::mutate::Kind;
use crate::{Target, Verdict};
use sinterscale_continuum::{ModuliSample, ModuliTable, Provenance};
use sinterscale_core::io::Table;
use sinterscale_dem::engine::checkpoint as dem_checkpoint;
use sinterscale_dem::laws::SinteringLaw;
use sinterscale_dem::process::calibrate::{self, HotPressLog};
use sinterscale_dem::process::{hot_press as sinter, press};
use sinterscale_dem::{packing, HertzMindlin};
use sinterscale_md::eam::{EamTables, Funcfl, Setfl};
use sinterscale_md::force::{evaluate, Eam};
use sinterscale_md::lattice::{Lattice, LatticeKind};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The temporary directory that holds a run's input files; removed when dropped.
pub struct Scratch {
    pub dir: PathBuf,
}

impl Scratch {
    /// Under `SINTERSCALE_FUZZ_TMP`, else `/dev/shm` where there is one (a file write there costs
    /// microseconds, on a disk-backed /tmp milliseconds), else the system's temporary directory.
    pub fn new() -> std::io::Result<Scratch> {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let base = std::env::var_os("SINTERSCALE_FUZZ_TMP").map(PathBuf::from).unwrap_or_else(|| {
            let shm = Path::new("/dev/shm");
            if shm.is_dir() && std::fs::metadata(shm).is_ok_and(|m| !m.permissions().readonly()) {
                shm.to_path_buf()
            } else {
                std::env::temp_dir()
            }
        });
        let dir = base.join(format!("sinterscale-fuzz-{}-{k}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        crate::register_scratch(&dir);
        Ok(Scratch { dir })
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("cannot write the fuzz scratch file {}: {e}", p.display()));
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn table_row(n: usize, h: f64, f: &dyn Fn(f64) -> f64) -> String {
    (0..n).map(|k| format!("{:e}", f(k as f64 * h))).collect::<Vec<_>>().join(" ") + "\n"
}

/// A small well-formed setfl with Ni, Al and Cu (50-point tables, cutoff 4.9 Å): F = −√ρ,
/// ρ = e^(−r), r·φ = 2 r e^(−2r) (4.9 − r).
pub fn tiny_setfl() -> String {
    let (n, h) = (50usize, 0.1f64);
    let mut s = String::from("tiny fuzz seed\nwritten by crates/fuzz\n-\n3 Ni Al Cu\n");
    s.push_str(&format!("{n} {h} {n} {h} 4.9\n"));
    for (z, m, a, lat) in [(28, 58.71, 3.52, "fcc"), (13, 26.98, 4.05, "fcc"), (29, 63.55, 3.615, "fcc")] {
        s.push_str(&format!("{z} {m} {a} {lat}\n"));
        s.push_str(&table_row(n, h, &|rho| -rho.sqrt()));
        s.push_str(&table_row(n, h, &|r| (-r).exp()));
    }
    for _ in 0..6 {
        s.push_str(&table_row(n, h, &|r| 2.0 * r * (-2.0 * r).exp() * (4.9 - r)));
    }
    s
}

/// A small funcfl (Cu): the same shapes, Z(r) = √(r·φ/27.2/0.529).
pub fn tiny_funcfl() -> String {
    let (n, h) = (40usize, 0.1f64);
    let mut s = format!("tiny fuzz seed\n29 63.55 3.615 fcc\n{n} {h} {n} {h} 3.9\n");
    s.push_str(&table_row(n, h, &|rho| -rho.sqrt()));
    s.push_str(&table_row(n, h, &|r| (2.0 * r * (-2.0 * r).exp() * (3.9 - r) / (27.2 * 0.529)).max(0.0).sqrt()));
    s.push_str(&table_row(n, h, &|r| (-r).exp()));
    s
}

/// Sets a (dotted) key of a TOML text, e.g. `potential.file`, keeping the rest.
fn set_key(text: &str, key: &str, value: toml::Value) -> String {
    let mut v: toml::Table = toml::from_str(text).expect("seed TOML parses");
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = &mut v;
    for p in &parts[..parts.len() - 1] {
        t = t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(Default::default())).as_table_mut().expect("a table");
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    toml::to_string(&v).expect("serialises")
}

fn path_value(p: &Path) -> toml::Value {
    toml::Value::String(p.display().to_string())
}

/// A scratch file by its name alone: the configs in the scratch directory resolve it against
/// their own directory, and the seeds stay the same from run to run (a path would hold the
/// process id, and the mutations would fall elsewhere).
fn name_value(p: &Path) -> toml::Value {
    toml::Value::String(p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default())
}

/// The shared directory, if it is there.
fn shared_dir() -> Option<PathBuf> {
    let p = std::env::var_os("SINTERSCALE_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    p.is_dir().then_some(p)
}

/// Shared files under `sub` ending in one of `exts`, below `max_bytes` (large files only slow the
/// mutations down).
fn shared_seeds(sub: &str, exts: &[&str], max_bytes: u64) -> Vec<Vec<u8>> {
    let Some(dir) = shared_dir().map(|d| d.join(sub)) else { return Vec::new() };
    let Ok(entries) = std::fs::read_dir(&dir) else { return Vec::new() };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| exts.iter().any(|x| p.to_string_lossy().ends_with(x)))
        .filter(|p| std::fs::metadata(p).is_ok_and(|m| m.len() <= max_bytes))
        .collect();
    files.sort();
    files.iter().filter_map(|p| std::fs::read(p).ok()).collect()
}

fn text(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

fn verdict<T, E: std::fmt::Display>(r: Result<T, E>) -> Verdict {
    match r {
        Ok(_) => Verdict::Accepted,
        Err(e) => Verdict::Refused(e.to_string()),
    }
}

/// anyhow errors as `sinter` prints them: the causes joined on one line.
fn verdict_anyhow<T>(r: anyhow::Result<T>) -> Verdict {
    match r {
        Ok(_) => Verdict::Accepted,
        Err(e) => Verdict::Refused(format!("{e:#}")),
    }
}

const PRESS_SMALL: &str = r#"format_version = 1
title = "fuzz seed: 20 spheres"
[material]
card = "NiAl"
[die]
radius_m = 20e-6
[particles]
count = 20
seed = 3
insertion_solid_fraction = 0.25
distribution = { kind = "normal", mean_m = 3.97e-6, std_m = 0.397e-6 }
[time]
mass_scale = 100.0
gravity_m_s2 = 1e6
skin_m = 1.6e-6
[settle]
steps = 100
[press]
control = "servo"
pressure_pa = 30e6
steps = 100
[output]
dir = "fuzz-never-written"
"#;

/// A press config with every key set (the generated specimen; a small one).
const PRESS_FULL: &str = r#"format_version = 1
title = "fuzz seed: every key"
[material]
card = "NiAl"
youngs_modulus_pa = 1.88e11
poisson_ratio = 0.31
density_kg_m3 = 5910.0
[die]
radius_m = 20e-6
wall_friction = 0.2
[particles]
count = 15
seed = 4
insertion_height_m = 60e-6
insertion_solid_fraction = 0.25
distribution = { kind = "log_normal", median_m = 3.9e-6, sigma_ln = 0.1, min_m = 3e-6, max_m = 5e-6 }
[contact]
friction = 0.3
restitution = 0.5
damping = "liggghts"
limit_force = true
[time]
dt_s = 1e-9
rayleigh_fraction = 0.15
hertz_velocity_m_s = 1.0
hertz_steps = 30.0
mass_scale = 10.0
gravity_m_s2 = 1e6
skin_m = 1.6e-6
threads = 1
[settle]
steps = 10
[press]
steps = 10
control = "force"
schedule = [[0.0, 0.0], [1e-6, 30e6]]
kp = 3.0
v_max_m_s = 0.5
punch_mass_kg = 1e-9
gap_m = 0.2e-6
[output]
dir = "fuzz-never-written"
csv_every = 10
vtk_every = 5
checkpoint_every = 5
inner_radius_fraction = 0.5
inner_margin_diameters = 1.0
"#;

/// A `[sinter]` section with every key (a schedule variant is made from it by the mutations'
/// key swaps and by [`SINTER_SCHEDULES`]).
const SINTER_FULL: &str = r#"
[sinter]
t_start_k = 1073.0
initial_temperature_k = 293.0
heating_rate_k_min = 20.0
hold_temperature_k = 1673.0
hold_min = 30.0
cooling_rate_k_min = 10.0
final_temperature_k = 400.0
pressures_pa = [5e6, 15e6, 30e6]
d0b_m2_s = 9e-5
q_kj_mol = 213.0
eta_t = 0.01
damping_ratio = 0.5
dt_s = 0.1
stability_fraction = 0.2
mass_scale = 1e12
cold_step_multiple = 10
punch_mass_kg = 1e-6
gravity_m_s2 = 9.81
settle_gravity_m_s2 = 1e6
thermal_expansion = true
thermal_expansion_1_k = 1.5e-5
update_every_steps = 10
csv_every_s = 30.0
vtk_every_s = 300.0
checkpoint_every_s = 600.0
"#;

const SINTER_SCHEDULES: &str = r#"
[sinter]
initial_temperature_k = 293.0
temperature_schedule = [[0.0, 293.0], [4140.0, 1673.0], [5940.0, 1673.0], [6000.0, 1500.0]]
pressure_schedule = [[0.0, 30e6], [5940.0, 30e6], [6000.0, 1e5]]
"#;

/// An md run with every key: a defective B2 crystal, minimisation, NPT, NVT, Langevin and NVE.
fn md_run_full(potential: &Path) -> String {
    format!(
        r#"[potential]
file = "{}"
[system]
lattice = "b2"
a = 2.87
cells = [3, 3, 3]
species = ["Ni", "Al"]
[[system.defects]]
kind = "vacancy"
count = 2
of = "Ni"
seed = 3
[[system.defects]]
kind = "antisite"
ids = [5]
to = "Ni"
[velocities]
temperature_k = 300.0
seed = 5
distribution = "gaussian"
[neighbor]
skin = 1.0
[[stage]]
kind = "minimize"
[stage.min]
ftol = 1e-6
max_iter = 100
dt_ps = 0.001
dtmax_ps = 0.01
box_relax = "iso"
p_bar = 0.0
ptol_bar = 1.0
max_box_iter = 10
[[stage]]
kind = "npt"
steps = 10
dt_ps = 0.001
temperature_k = 300.0
tdamp_ps = 0.1
pressure_bar = 0.0
pdamp_ps = 1.0
coupling = "aniso"
seed = 1
thermo_every = 5
dump_every = 5
dump_file = "d.xyz"
[[stage]]
kind = "langevin"
steps = 10
temperature_k = 300.0
[[stage]]
kind = "nvt"
steps = 10
temperature_k = 300.0
[[stage]]
kind = "nve"
steps = 10
[output]
dir = "fuzz-never-written"
thermo_csv = true
final_data = true
checkpoint_every = 10
checkpoint = true
"#,
        potential.display()
    )
}

/// A macro case with every key (schedules included).
const MACRO_FULL: &str = r#"[material]
model = "skorokhod"
eta0_pa_s = 4.0e10
surface_energy_j_m2 = 2.0
particle_radius_m = 3.97e-6
temperature_scaling = "arrhenius"
reference_temperature_k = 1673.0
activation_energy_kj_mol = 213.0
elasticity = "elastic"
youngs_modulus_pa = 1.88e11
poisson_ratio = 0.31
thermal_expansion_per_k = 1.5e-5
[path]
kind = "die"
initial_relative_density = 0.65
end_time_s = 600.0
temperature_schedule = [[0.0, 1273.0], [300.0, 1673.0]]
axial_control = "strain_rate"
axial_strain_rate_schedule = [[0.0, -1e-4], [600.0, -1e-4]]
[solver]
time_step_s = 1.0
theta = 0.5
[output]
directory = "fuzz-never-written"
every = 10
"#;

const SINTER_EXTRA: &str = r#"
[sinter]
initial_temperature_k = 293.0
heating_rate_k_min = 20.0
hold_temperature_k = 1673.0
hold_min = 30.0
t_start_k = 1073.0
dt_s = 0.1
csv_every_s = 30.0
"#;

const EX_MD: [&str; 2] = [include_str!("../../../examples/md/bench-nial-16k.toml"), include_str!("../../../examples/md/bench-cu-32k.toml")];
const EX_STUDY: [&str; 5] = [
    include_str!("../../../examples/md/gb-diffusion-tiny.toml"),
    include_str!("../../../examples/md/gb-diffusion-quick.toml"),
    include_str!("../../../examples/md/gb-diffusion-paper.toml"),
    include_str!("../../../examples/md/gb-diffusion-100-110-400ps.toml"),
    include_str!("../../../examples/md/gb-diffusion-100-110-long.toml"),
];
const EX_PRESS: [&str; 2] =
    [include_str!("../../../examples/dem/press-paper-30mpa.toml"), include_str!("../../../examples/dem/bench-liggghts.toml")];
const EX_SINTER: [&str; 3] = [
    include_str!("../../../examples/dem/sinter-quick.toml"),
    include_str!("../../../examples/dem/sinter-paper-30mpa.toml"),
    include_str!("../../../examples/dem/sinter-pressure-study.toml"),
];
const EX_MACRO: [&str; 3] = [
    include_str!("../../../examples/macro/die-30mpa.toml"),
    include_str!("../../../examples/macro/die-ramp.toml"),
    include_str!("../../../examples/macro/free-sintering.toml"),
];
const EX_MODULI: &str = include_str!("../../../examples/moduli/nial-moduli.toml");
const EX_CURVE: &str = include_str!("../../../examples/data/nial-synthetic-curve.csv");

/// A generated moduli table (Skorokhod-like forms on 8 densities).
fn moduli_table_text() -> String {
    let samples: Vec<ModuliSample> = (0..8)
        .map(|k| {
            let rho = 0.6 + 0.04 * k as f64;
            let th = 1.0 - rho;
            ModuliSample {
                relative_density: rho,
                eta_s_pa_s: 1e10 * rho * rho / th,
                eta_v_pa_s: 1.3e10 * rho.powi(3) / th,
                sigma_sint_pa: 2e6 * rho * rho,
            }
        })
        .collect();
    let prov = Provenance {
        source: sinterscale_continuum::table::SourceKind::User,
        description: "fuzz seed: Skorokhod-like forms".into(),
        created_by: String::new(),
        material: "NiAl".into(),
        particle_radius_m: Some(3.97e-6),
        activation_energy_kj_mol: Some(213.0),
        runs: Vec::new(),
        parameters: Default::default(),
    };
    ModuliTable::from_samples(1673.0, prov, samples).expect("a valid generated table").to_text()
}

/// An x y z r packing of spheres on a square grid in a die of radius 20 µm.
fn packing_text(n: usize) -> String {
    let mut s = String::from("# x y z r (m)\n");
    for k in 0..n {
        let (i, j, l) = (k % 3, (k / 3) % 3, k / 9);
        s.push_str(&format!("{:e} {:e} {:e} 4e-6\n", (i as f64 - 1.0) * 9e-6, (j as f64 - 1.0) * 9e-6, 4.5e-6 + 9e-6 * l as f64));
    }
    s
}

/// A hot-press log: 10 rows, the punch moving 0.1 mm down over the heating.
fn hot_press_log() -> String {
    let mut s = String::from("# fuzz seed: hot-press log\ntime_s,temperature_k,punch_displacement_m,force_n\n");
    for k in 0..10 {
        s.push_str(&format!("{},{},{:e},9425\n", 60 * k, 293 + 150 * k, 1e-5 * k as f64));
    }
    s
}

/// The inputs shared by several targets, written once into the scratch directory.
pub struct Fixtures {
    pub scratch: Scratch,
    pub setfl: PathBuf,
    pub tables: EamTables,
    pub eam_b2: Arc<Eam>,
    pub curve: PathBuf,
    pub sinter_small: PathBuf,
    pub moduli_table: PathBuf,
    pub hertz: HertzMindlin,
    pub sinter_law: SinteringLaw,
    pub md_checkpoint: Vec<u8>,
    pub dem_checkpoints: Vec<Vec<u8>>,
    pub dem_sinter_checkpoint: Vec<u8>,
}

impl Fixtures {
    pub fn new() -> Result<Fixtures, String> {
        let scratch = Scratch::new().map_err(|e| format!("creating the scratch directory: {e}"))?;
        let setfl = scratch.write("tiny.eam.alloy", tiny_setfl().as_bytes());
        let tables = EamTables::read(&setfl).map_err(|e| e.to_string())?;
        let eam_b2 = Arc::new(Eam::for_species(tables.clone(), &["Ni".into(), "Al".into()]).map_err(|e| e.to_string())?);
        let curve = scratch.write("curve.csv", EX_CURVE.as_bytes());
        scratch.write("packing.txt", packing_text(20).as_bytes());
        let sinter_small = scratch.write("sinter-small.toml", format!("{PRESS_SMALL}{SINTER_EXTRA}").as_bytes());
        let moduli_table = scratch.write("moduli-table.txt", moduli_table_text().as_bytes());
        // an MD checkpoint of a 16-atom B2 crystal after 3 steps
        let sys = Lattice::new(LatticeKind::B2, 2.87).build([2, 2, 2], &["Ni".into(), "Al".into()], &[58.71, 26.98]);
        let mut md = sinterscale_md::dynamics::Md::new(sys, eam_b2.clone(), 1.0).map_err(|e| e.to_string())?;
        md.sys.maxwell_boltzmann(300.0, 1);
        let ck = scratch.path("seed.ckpt");
        sinterscale_md::checkpoint::write_checkpoint(&ck, &md, sinterscale_core::checkpoint::ConfigHash::NONE)
            .map_err(|e| e.to_string())?;
        let md_checkpoint = std::fs::read(&ck).map_err(|e| e.to_string())?;
        // DEM checkpoints: the small press world at rest and after some settling steps; the
        // sintering law's world
        let ps = press::load(&scratch.write("press-seed.toml", PRESS_SMALL.as_bytes())).map_err(|e| e.to_string())?;
        let mut w = press::build_world(&ps);
        let extra = serde_json::json!({"phase": 0, "done": 0, "settled_top_m": 0.0, "punch_start_m": 0.0, "wall_s": 0.0});
        let mut dem_checkpoints = vec![dem_checkpoint::to_bytes(&w, &extra)];
        w.run(300);
        dem_checkpoints.push(dem_checkpoint::to_bytes(&w, &extra));
        let ss = sinter::load(&sinter_small).map_err(|e| e.to_string())?;
        let mut p = sinterscale_dem::Particles::new();
        for (x, r) in ss.press.packing.centres.iter().zip(&ss.press.packing.radii) {
            p.push(*x, *r, ss.press.material.density, 0);
        }
        let mut die = sinterscale_dem::Die::new(ss.press.die_radius);
        die.material = 1;
        let mut ws = sinterscale_dem::World::new(p, die, ss.law.clone(), ss.press.params.clone());
        ws.run(100);
        let dem_sinter_checkpoint = dem_checkpoint::to_bytes(&ws, &extra);
        Ok(Fixtures {
            setfl,
            tables,
            eam_b2,
            curve,
            sinter_small,
            moduli_table,
            hertz: ps.law.clone(),
            sinter_law: ss.law.clone(),
            md_checkpoint,
            dem_checkpoints,
            dem_sinter_checkpoint,
            scratch,
        })
    }
}

/// A target that writes its input to `name` in the scratch directory and calls `load` on it.
fn file_target(
    fx: &Arc<Fixtures>,
    target: &'static str,
    name: &'static str,
    kind: Kind,
    seeds: Vec<Vec<u8>>,
    load: impl Fn(&Fixtures, &Path) -> Verdict + Send + Sync + 'static,
) -> Target {
    let fx = fx.clone();
    let p = fx.scratch.path(name);
    Target {
        name: target,
        kind,
        seeds,
        run: Box::new(move |input| {
            if let Err(e) = std::fs::write(&p, input) {
                return Verdict::Broken(format!("cannot write the scratch input {}: {e}", p.display()));
            }
            load(&fx, &p)
        }),
    }
}

fn seeds_of(texts: impl IntoIterator<Item = String>) -> Vec<Vec<u8>> {
    texts.into_iter().map(String::into_bytes).collect()
}

/// Every target, in a fixed order.
pub fn all(fx: &Arc<Fixtures>) -> Vec<Target> {
    let sc = &fx.scratch;
    let mut t = Vec::new();

    // --- MD potentials and data
    let mut setfl_seeds = vec![tiny_setfl().into_bytes()];
    setfl_seeds.extend(shared_seeds("potentials", &[".eam.alloy"], 400_000));
    t.push(Target {
        name: "setfl",
        kind: Kind::Text,
        seeds: setfl_seeds,
        run: Box::new(|input| {
            let s = match Setfl::parse(&text(input), Path::new("fuzz.eam.alloy")) {
                Ok(s) => s,
                Err(e) => return Verdict::Refused(e.to_string()),
            };
            let n = s.elements.len();
            verdict(Eam::new(EamTables::from_setfl(&s), (0..n).collect()))
        }),
    });
    let mut funcfl_seeds = vec![tiny_funcfl().into_bytes()];
    funcfl_seeds.extend(shared_seeds("potentials", &[".eam"], 400_000));
    t.push(Target {
        name: "funcfl",
        kind: Kind::Text,
        seeds: funcfl_seeds,
        run: Box::new(|input| match Funcfl::parse(&text(input), Path::new("fuzz.eam")) {
            Ok(f) => verdict(Eam::new(EamTables::from_funcfl(&[f]), vec![0])),
            Err(e) => Verdict::Refused(e.to_string()),
        }),
    });
    // the potential in use: a B2 Ni–Al crystal (setfl) or an fcc crystal (funcfl), evaluated with
    // the parsed tables (the force kernel's table lookups included)
    {
        let b2 = Lattice::new(LatticeKind::B2, 2.87).build([3, 3, 3], &["Ni".into(), "Al".into()], &[58.71, 26.98]);
        let mut seeds = vec![tiny_setfl().into_bytes()];
        seeds.extend(shared_seeds("potentials", &["NiAlH_jea.eam.alloy"], 400_000));
        t.push(Target {
            name: "setfl-eval",
            kind: Kind::Text,
            seeds,
            run: Box::new(move |input| {
                let s = match Setfl::parse(&text(input), Path::new("fuzz.eam.alloy")) {
                    Ok(s) => s,
                    Err(e) => return Verdict::Refused(e.to_string()),
                };
                match Eam::for_species(EamTables::from_setfl(&s), &["Ni".into(), "Al".into()]) {
                    Ok(eam) => verdict(evaluate(&b2, &eam)),
                    Err(e) => Verdict::Refused(e.to_string()),
                }
            }),
        });
        let fcc = Lattice::new(LatticeKind::Fcc, 3.615).build([3, 3, 3], &["Cu".into()], &[63.55]);
        let mut seeds = vec![tiny_funcfl().into_bytes()];
        seeds.extend(shared_seeds("potentials", &[".eam"], 400_000));
        t.push(Target {
            name: "funcfl-eval",
            kind: Kind::Text,
            seeds,
            run: Box::new(move |input| match Funcfl::parse(&text(input), Path::new("fuzz.eam")) {
                Ok(f) => match Eam::new(EamTables::from_funcfl(&[f]), vec![0]) {
                    Ok(eam) => verdict(evaluate(&fcc, &eam)),
                    Err(e) => Verdict::Refused(e.to_string()),
                },
                Err(e) => Verdict::Refused(e.to_string()),
            }),
        });
    }
    let data_seed = {
        let mut s = Lattice::new(LatticeKind::B2, 2.87).build([2, 2, 2], &["Ni".into(), "Al".into()], &[58.71, 26.98]);
        s.maxwell_boltzmann(300.0, 2);
        let p = sc.path("seed.data");
        sinterscale_md::io::write_lammps_data(&p, &s, "fuzz seed").expect("writes the seed data file");
        std::fs::read(&p).expect("reads it back")
    };
    let mut data_seeds = vec![data_seed];
    data_seeds.extend(shared_seeds("reference", &["data.fixed_6x6x6"], 100_000));
    t.push(Target {
        name: "lammps-data",
        kind: Kind::Text,
        seeds: data_seeds.clone(),
        run: Box::new(|input| verdict(sinterscale_md::io::parse_lammps_data(&text(input), Path::new("fuzz.data")))),
    });
    // `sinter md eval`: a data file evaluated with the potential (neighbour grid and list included)
    {
        let fx2 = fx.clone();
        t.push(Target {
            name: "md-eval",
            kind: Kind::Text,
            seeds: data_seeds,
            run: Box::new(move |input| {
                let sys = match sinterscale_md::io::parse_lammps_data(&text(input), Path::new("fuzz.data")) {
                    Ok(s) => s,
                    Err(e) => return Verdict::Refused(e.to_string()),
                };
                if sys.ntypes() > fx2.tables.elements.len() {
                    return Verdict::Refused("more types than the potential's elements".into());
                }
                let names: Vec<String> = fx2.tables.elements[..sys.ntypes()].iter().map(|e| e.name.clone()).collect();
                match Eam::for_species(fx2.tables.clone(), &names) {
                    Ok(eam) => verdict(evaluate(&sys, &eam)),
                    Err(e) => Verdict::Refused(e.to_string()),
                }
            }),
        });
    }

    // --- MD configs
    let mut md_seeds = seeds_of(EX_MD.iter().map(|s| set_key(s, "potential.file", name_value(&fx.setfl))));
    md_seeds.push(md_run_full(Path::new("tiny.eam.alloy")).into_bytes());
    md_seeds.push(
        format!(
            "[potential]\nfile = \"{}\"\n[system]\ndata = \"{}\"\nspecies = [\"Ni\", \"Al\"]\n[[stage]]\nkind = \"nve\"\nsteps = 5\n",
            "tiny.eam.alloy", "seed.data"
        )
        .into_bytes(),
    );
    t.push(file_target(fx, "md-run", "md-run.toml", Kind::Toml, md_seeds, |_, p| {
        verdict(sinterscale_md::run::load(p).and_then(|cfg| sinterscale_md::run::setup(&cfg, p)))
    }));
    let mut study_seeds = seeds_of(EX_STUDY.iter().map(|s| s.to_string()));
    // every key of the study, as the loader fills them in
    if let Ok(cfg) = sinterscale_md::study::load(&sc.write("study-seed.toml", EX_STUDY[0].as_bytes())) {
        let mut full = toml::to_string(&cfg).expect("serialises");
        full = full.replace("[analysis]\n", "[analysis]\nwindow_ps = [0.2, 0.8]\n");
        study_seeds.push(full.into_bytes());
    }
    t.push(file_target(fx, "md-diffusion", "study.toml", Kind::Toml, study_seeds, |_, p| verdict(sinterscale_md::study::load(p))));

    // --- DEM configs
    let mut press_seeds = vec![PRESS_SMALL.to_string(), PRESS_FULL.to_string()];
    // the same specimen read from an `x y z r` file
    press_seeds.push(
        PRESS_SMALL
            .replace("count = 20\n", "file = \"packing.txt\"\n")
            .replace("distribution = { kind = \"normal\", mean_m = 3.97e-6, std_m = 0.397e-6 }\n", ""),
    );
    press_seeds.push(EX_PRESS[0].to_string());
    if let Some(sh) = shared_dir() {
        let f = sh.join("reference/dem-liggghts/particles.txt");
        if f.exists() {
            press_seeds.push(set_key(EX_PRESS[1], "particles.file", path_value(&f)));
        }
    }
    t.push(file_target(fx, "dem-press", "press.toml", Kind::Toml, seeds_of(press_seeds), |_, p| verdict(press::load(p))));
    let mut sinter_seeds =
        vec![format!("{PRESS_SMALL}{SINTER_EXTRA}"), format!("{PRESS_FULL}{SINTER_FULL}"), format!("{PRESS_SMALL}{SINTER_SCHEDULES}")];
    sinter_seeds.extend(EX_SINTER.iter().map(|s| s.to_string()));
    t.push(file_target(fx, "dem-sinter", "sinter.toml", Kind::Toml, seeds_of(sinter_seeds.clone()), |_, p| verdict(sinter::load(p))));
    // `sinter dem calibrate`: the sinter config, the curve and the settings (a first comment line
    // `# calibrate: d0_start d0_min d0_max tol` carries the command-line values, so that they are
    // mutated too)
    let cal_seeds = seeds_of(sinter_seeds.iter().map(|s| format!("# calibrate: 1.24e-5 1e-7 1e-2 0.01\n{s}")));
    t.push(file_target(fx, "dem-calibrate", "calibrate.toml", Kind::Toml, cal_seeds, |fx, p| {
        let text = std::fs::read_to_string(p).unwrap_or_default();
        let mut v = [1.24e-5, 1e-7, 1e-2, 0.01];
        if let Some(rest) = text.lines().next().and_then(|l| l.strip_prefix("# calibrate:")) {
            for (k, tok) in rest.split_whitespace().take(4).enumerate() {
                v[k] = tok.parse().unwrap_or(v[k]);
            }
        }
        let setup = match sinter::load(p) {
            Ok(s) => s,
            Err(e) => return Verdict::Refused(e.to_string()),
        };
        let card = match sinterscale_core::material::MaterialCard::load("NiAl") {
            Ok(c) => c,
            Err(e) => return Verdict::Broken(format!("the built-in card: {e}")),
        };
        let log = HotPressLog {
            die_diameter_m: 2.0 * setup.press.die_radius,
            powder_mass_kg: 1e-9,
            final_height_m: 1e-4,
            theoretical_density_kg_m3: card.properties.theoretical_density.si,
        };
        let curve = match calibrate::read_measured(&fx.curve, Some(&log)) {
            Ok(c) => c,
            Err(e) => return Verdict::Broken(format!("the seed curve: {e}")),
        };
        verdict(calibrate::check_settings(std::slice::from_ref(&curve), v[0], (v[1], v[2]), v[3]))
    }));
    // a particle-size table (particles.distribution kind = "table")
    {
        let cfg = PRESS_SMALL.replace(
            "distribution = { kind = \"normal\", mean_m = 3.97e-6, std_m = 0.397e-6 }",
            "distribution = { kind = \"table\", file = \"psd.csv\", basis = \"number\" }",
        );
        let cfg = sc.write("press-psd.toml", cfg.as_bytes());
        let seeds = seeds_of([
            "radius_m,cumulative_fraction\n3.0e-6,0\n3.5e-6,0.2\n4.0e-6,0.6\n4.5e-6,1.0\n".to_string(),
            "# diameters\ndiameter_m,cumulative_fraction\n6e-6,0\n8e-6,0.5\n9e-6,1\n".to_string(),
        ]);
        t.push(file_target(fx, "psd-table", "psd.csv", Kind::Text, seeds, move |_, _| verdict(press::load(&cfg))));
    }
    t.push(Target {
        name: "xyzr-packing",
        kind: Kind::Text,
        seeds: seeds_of([packing_text(20), packing_text(3)]),
        run: Box::new(|input| verdict(packing::parse_xyzr(&text(input), Path::new("fuzz.txt")))),
    });

    // --- moduli study, macro case, chain case (the CLI's own loaders)
    let moduli_seed = set_key(EX_MODULI, "sinter", name_value(&fx.sinter_small));
    t.push(file_target(fx, "moduli", "moduli.toml", Kind::Toml, seeds_of([moduli_seed]), |_, p| {
        verdict_anyhow(sinterscale_chain::moduli_study::load(p))
    }));
    let mut macro_seeds: Vec<String> = EX_MACRO.iter().map(|s| s.to_string()).collect();
    macro_seeds.push(MACRO_FULL.to_string());
    macro_seeds.push(
        MACRO_FULL
            .replace("kind = \"die\"", "kind = \"forging\"\npressure_schedule = [[0.0, 0.0], [100.0, 30e6]]")
            .replace("axial_control = \"strain_rate\"\naxial_strain_rate_schedule = [[0.0, -1e-4], [600.0, -1e-4]]\n", ""),
    );
    macro_seeds.push(format!(
        "[material]\nmodel = \"table\"\ntable = \"{}\"\n[path]\nkind = \"die\"\npressure_pa = 30e6\ninitial_relative_density = 0.65\nend_time_s = 600.0\ntemperature_k = 1673.0\n",
        "moduli-table.txt"
    ));
    t.push(file_target(fx, "macro", "macro.toml", Kind::Toml, seeds_of(macro_seeds), |_, p| {
        verdict(sinterscale_continuum::case::Case::load(p))
    }));
    let chain_seeds = seeds_of([
        toml::to_string(&sinterscale_chain::case::ChainConfig::default()).expect("serialises"),
        format!(
            "[case]\nname = \"fuzz\"\nmaterial = \"NiAl\"\nseed = 7\n[atomistic]\nstudy = \"none\"\nmax_q_relative_error = 0.3\n[dem]\nsinter = \"{}\"\nthreads = 1\n[calibration]\nmeasured = \"{}\"\nd0_min_m2_s = 1e-6\nd0_max_m2_s = 1e-3\ntolerance_ln = 0.02\n[moduli]\npressures_pa = [5e6, 15e6, 30e6]\nwindow_s = 120.0\n",
            "sinter-small.toml", "curve.csv"
        ),
    ]);
    {
        let run_dir = sc.path("chain-run");
        t.push(file_target(fx, "chain", "case.toml", Kind::Toml, chain_seeds, move |_, p| {
            // `sinter run CASE --only <no such stage>`: the case is read and checked, the card
            // loaded, and the stage list refuses the name before any stage or lock
            let args = sinterscale_cli::cmd::run::Args {
                config: Some(p.to_path_buf()),
                out: Some(run_dir.clone()),
                quick: false,
                measured: None,
                force: false,
                from: None,
                only: Some("fuzz-no-such-stage".into()),
                threads: Some(1),
            };
            match sinterscale_cli::cmd::run::run(args, &sinterscale_cli::output::Ctx { json: true, ..Default::default() }) {
                Ok(()) => Verdict::Broken("the chain ran with a stage that does not exist".into()),
                Err(e) if format!("{e:#}").contains("unknown stage `fuzz-no-such-stage`") => Verdict::Accepted,
                Err(e) => Verdict::Refused(format!("{e:#}")),
            }
        }));
    }

    // --- tables and curves
    t.push(Target {
        name: "csv-table",
        kind: Kind::Text,
        seeds: seeds_of([
            "T_K,D_m2_s,D_err_m2_s\n1573,1e-13,1e-14\n1623,2e-13,2e-14\n".to_string(),
            "# a comment\ntime_s,temperature_k,relative_density\n0,293,0.6\n60,313,0.61\n".to_string(),
        ]),
        run: Box::new(|input| {
            let t = text(input);
            let f = Path::new("fuzz.csv");
            let a = Table::parse_csv(&t, f, &["T_K", "D_m2_s"], &["D_err_m2_s"]);
            let b = Table::parse_csv(&t, f, &["time_s"], &["temperature_k", "relative_density"]);
            match (a, b) {
                (Ok(_), _) | (_, Ok(_)) => Verdict::Accepted,
                (Err(e), _) => Verdict::Refused(e.to_string()),
            }
        }),
    });
    {
        let log = HotPressLog { die_diameter_m: 0.02, powder_mass_kg: 0.0108, final_height_m: 6e-3, theoretical_density_kg_m3: 5910.0 };
        t.push(Target {
            name: "measured-curve",
            kind: Kind::Text,
            seeds: seeds_of([EX_CURVE.to_string(), hot_press_log()]),
            run: Box::new(move |input| verdict(calibrate::parse_measured(&text(input), Path::new("fuzz.csv"), Some(&log)))),
        });
    }
    t.push(Target {
        name: "arrhenius",
        kind: Kind::Text,
        seeds: seeds_of([
            "T_K,D_m2_s\n1573,1.07e-13\n1623,2.2e-13\n1673,4.3e-13\n".to_string(),
            "# with errors\nT_K,D_m2_s,D_err_m2_s\n1573,1.07e-13,1e-14\n1623,2.2e-13,2e-14\n1673,4.3e-13,3e-14\n".to_string(),
        ]),
        run: Box::new(|input| {
            let points = match sinterscale_core::arrhenius::parse_points(&text(input), Path::new("fuzz.csv")) {
                Ok(p) => p,
                Err(e) => return Verdict::Refused(e.to_string()),
            };
            match sinterscale_core::arrhenius::fit(&points) {
                Ok(f) if !(f.law.d0_m2_s.is_finite() && f.law.d0_m2_s > 0.0 && f.law.q_j_mol.is_finite() && f.q_se_j_mol.is_finite()) => {
                    Verdict::Broken(format!("a fit with a non-finite result: {f:?}"))
                }
                Ok(_) => Verdict::Accepted,
                Err(e) => Verdict::Refused(e.to_string()),
            }
        }),
    });
    t.push(Target {
        name: "moduli-table",
        kind: Kind::Text,
        seeds: seeds_of([moduli_table_text()]),
        run: Box::new(|input| verdict(ModuliTable::parse(&text(input), Path::new("fuzz-moduli.txt")))),
    });
    t.push(Target {
        name: "material-card",
        kind: Kind::Toml,
        seeds: seeds_of([sinterscale_core::material::MaterialCard::builtin_text("NiAl").expect("built-in").to_string()]),
        run: Box::new(|input| verdict(sinterscale_core::material::MaterialCard::from_toml(&text(input), Path::new("fuzz-card.toml")))),
    });

    // --- checkpoints
    t.push(file_target(fx, "md-checkpoint", "md.ckpt", Kind::Binary, vec![fx.md_checkpoint.clone()], |fx, p| {
        verdict(sinterscale_md::checkpoint::read_checkpoint(p, fx.eam_b2.clone()))
    }));
    {
        let fx2 = fx.clone();
        t.push(Target {
            name: "dem-checkpoint",
            kind: Kind::Binary,
            seeds: fx.dem_checkpoints.clone(),
            run: Box::new(move |input| verdict(dem_checkpoint::from_bytes(input, fx2.hertz.clone()))),
        });
        let fx3 = fx.clone();
        t.push(Target {
            name: "dem-checkpoint-sinter",
            kind: Kind::Binary,
            seeds: vec![fx.dem_sinter_checkpoint.clone()],
            run: Box::new(move |input| verdict(dem_checkpoint::from_bytes(input, fx3.sinter_law.clone()))),
        });
    }
    t
}
