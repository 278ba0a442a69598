//! `sinter md`: the atomistic engine (EAM molecular dynamics in LAMMPS metal units).

use crate::output::Ctx;
use anyhow::{Context, Result};
use clap::Subcommand;
use sinterscale_md::dynamics::Md;
use sinterscale_md::eam::EamTables;
use sinterscale_md::force::{evaluate, Eam};
use sinterscale_md::io::read_lammps_data;
use sinterscale_md::lattice::{make_antisites, make_vacancies, Lattice, LatticeKind};
use sinterscale_md::minimize::{minimize, BoxRelax, MinSettings};
use std::path::PathBuf;
use std::sync::Arc;

/// `--engine` of `sinter md diffusion`.
#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub enum EngineArg {
    Sinterscale,
    Lammps,
}

#[derive(Subcommand)]
pub enum Cmd {
    #[command(verbatim_doc_comment)]
    /// Energy, per-atom energies, forces and the virial pressure tensor of a configuration.
    ///
    /// Reads a LAMMPS data file (atom style atomic) and a setfl (.eam.alloy) or funcfl (.eam)
    /// potential, and prints the results in atom-id order: energies in eV, forces in eV/Å,
    /// pressures in bar (LAMMPS metal units). Data-file types map to the potential's elements
    /// in file order unless --elements says otherwise.
    ///
    /// Example: sinter md eval --potential ../shared/potentials/Mishin-Ni-Al-2009.eam.alloy --data ../shared/reference/data.fixed_6x6x6 --json
    Eval {
        /// Potential file (setfl .eam.alloy or funcfl .eam).
        #[arg(long)]
        potential: PathBuf,
        /// LAMMPS data file.
        #[arg(long)]
        data: PathBuf,
        /// Elements of the data file's types 1, 2, ... (comma-separated).
        #[arg(long, value_delimiter = ',')]
        elements: Option<Vec<String>>,
        /// In text mode, also print every atom's force and energy.
        #[arg(long)]
        atoms: bool,
    },
    #[command(verbatim_doc_comment)]
    /// Run a TOML-described MD job: build or read a system, minimise, run MD stages.
    ///
    /// Writes OUT/thermo.csv, dumps, OUT/final.data and the checkpoint OUT/md.ckpt; --resume
    /// continues from a checkpoint bit for bit. The JSON summary has atoms, steps, wall_s,
    /// atom_steps_per_s and the final thermo values. See docs/md.md for every key.
    ///
    /// Example: sinter md run examples/md/bench-nial-16k.toml --json
    Run {
        /// The run's TOML file.
        config: PathBuf,
        /// Continue from this checkpoint (written by the same config).
        #[arg(long)]
        resume: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    #[command(verbatim_doc_comment)]
    /// Grain-boundary and volume diffusion study: MSD → D per temperature → Arrhenius D0, Q.
    ///
    /// For each system (a bicrystal boundary like [100-110], or bulk) and temperature: build,
    /// translation scan and relaxation (γ_gb), NPT equilibration, NVT production, MSD per species
    /// and region (boundary slab d = 2 with per-grain drift removal, grain interiors, bulk d = 3),
    /// D_inst and D_avg with block standard errors. Writes OUT/d_per_t.csv, OUT/msd_*.csv,
    /// OUT/summary.json, OUT/arrhenius.{png,svg} and an updated material card OUT/NiAl-md.toml.
    /// Runs are checkpointed: rerunning the same command reuses finished runs and resumes an
    /// interrupted one. See docs/diffusion.md for every key.
    ///
    /// With --export-lammps DIR nothing is run: for every system and temperature, DIR/TAG_TK/ gets
    /// the LAMMPS data file (the relaxed structure with the study's initial velocities; grain B as
    /// types 3, 4), the input deck doing the same NPT and NVT runs with the same potential, step
    /// and damping times, and analyse.sh, the `sinter md msd` command with the study's analysis.
    ///
    /// With --engine lammps the same decks run on LAMMPS (--lammps CMD, $SINTERSCALE_LAMMPS, or
    /// lmp on the PATH), one run after another in OUT/lammps/runs/, and the dumps go through the
    /// study's own analysis: OUT/lammps/ gets the same d_per_t.csv, summary, plot and card.
    ///
    /// Built with `--features mpi`, `mpirun -np N sinter md diffusion …` spreads the boundaries'
    /// relaxations and the runs over the ranks; rank 0 writes the study, identical to one
    /// process's (docs/mpi.md).
    ///
    /// Example: sinter md diffusion examples/md/gb-diffusion-quick.toml --json
    ///          sinter md diffusion examples/md/gb-diffusion-paper.toml --export-lammps lammps-paper
    ///          sinter md diffusion examples/md/gb-diffusion-paper.toml --engine lammps --lammps "mpirun -np 8 lmp"
    ///          mpirun -np 2 target/release/sinter md diffusion examples/mpi/md-study.toml --threads 1
    Diffusion {
        /// The study's TOML file.
        config: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Write the LAMMPS data files, input decks and analysis commands of the study's runs into
        /// this directory instead of running them.
        #[arg(long, value_name = "DIR", conflicts_with = "engine")]
        export_lammps: Option<PathBuf>,
        /// The MD engine: sinterscale's own, or LAMMPS on the exported decks.
        #[arg(long, value_enum)]
        engine: Option<EngineArg>,
        /// How to start LAMMPS for --engine lammps (e.g. "mpirun -np 8 lmp"; default:
        /// $SINTERSCALE_LAMMPS, else lmp, lmp_serial or lmp_mpi on the PATH).
        #[arg(long, value_name = "CMD", requires = "engine")]
        lammps: Option<String>,
    },
    #[command(verbatim_doc_comment)]
    /// Relax a perfect cubic crystal to zero pressure: lattice constant and cohesive energy;
    /// with --defects (B2 only), the four raw point-defect energies at that lattice constant.
    ///
    /// Defect energies are E(defect) − E(perfect) of a cells³ supercell relaxed at constant
    /// volume (vacancies V_A, V_B and antisites A_B, B_A of the two sublattices).
    ///
    /// Example: sinter md relax --potential ../shared/potentials/Mishin-Ni-Al-2009.eam.alloy --lattice b2 --a 2.87 --defects --cells 10
    Relax {
        #[arg(long)]
        potential: PathBuf,
        /// b2, fcc, bcc or sc.
        #[arg(long, default_value = "b2")]
        lattice: String,
        /// Starting lattice constant, Å.
        #[arg(long)]
        a: f64,
        /// Cells along each axis for the lattice-constant relaxation and the defects.
        #[arg(long, default_value_t = 8)]
        cells: usize,
        /// Species of the sublattices (default: the potential's elements in order).
        #[arg(long, value_delimiter = ',')]
        species: Option<Vec<String>>,
        /// Also compute the raw point-defect energies (B2).
        #[arg(long)]
        defects: bool,
    },
    Msd(crate::cmd::md_msd::Args),
}

pub fn run(cmd: Cmd, ctx: &Ctx) -> Result<()> {
    match cmd {
        Cmd::Msd(a) => crate::cmd::md_msd::run(a, ctx)?,
        Cmd::Eval { potential, data, elements, atoms } => {
            let tables = EamTables::read(&potential)?;
            let mut sys = read_lammps_data(&data)?;
            let names: Vec<String> = match elements {
                Some(e) => {
                    anyhow::ensure!(
                        e.len() == sys.ntypes(),
                        "--elements lists {} names but {} has {} atom types",
                        e.len(),
                        data.display(),
                        sys.ntypes()
                    );
                    e
                }
                None => {
                    anyhow::ensure!(
                        sys.ntypes() <= tables.elements.len(),
                        "{} has {} atom types but the potential has only {} elements; give --elements",
                        data.display(),
                        sys.ntypes(),
                        tables.elements.len()
                    );
                    tables.elements[..sys.ntypes()].iter().map(|e| e.name.clone()).collect()
                }
            };
            sys.type_names = names.clone();
            let eam = Eam::for_species(tables, &names)?;
            let ev = evaluate(&sys, &eam)?;
            let p = ev.pressure_tensor_bar;
            let mut text = format!(
                "{} atoms, {} types ({})\nE = {:.16} eV ({:.12} eV/atom)\nP = {:.10} bar\npxx, pyy, pzz = {:.10}, {:.10}, {:.10} bar\npxy, pxz, pyz = {:.10}, {:.10}, {:.10} bar\n",
                ev.atoms,
                names.len(),
                names.join(", "),
                ev.energy,
                ev.energy / ev.atoms as f64,
                ev.pressure_bar,
                p[0],
                p[1],
                p[2],
                p[3],
                p[4],
                p[5]
            );
            if atoms {
                text.push_str("# id type fx fy fz E_i\n");
                for k in 0..ev.atoms {
                    let f = ev.forces[k];
                    text.push_str(&format!(
                        "{} {} {:.17e} {:.17e} {:.17e} {:.17e}\n",
                        ev.ids[k],
                        ev.types[k] + 1,
                        f[0],
                        f[1],
                        f[2],
                        ev.per_atom_energy[k]
                    ));
                }
            }
            let json = serde_json::json!({
                "atoms": ev.atoms,
                "elements": names,
                "energy_ev": ev.energy,
                "pressure_bar": ev.pressure_bar,
                "pressure_tensor_bar": {"xx": p[0], "yy": p[1], "zz": p[2], "xy": p[3], "xz": p[4], "yz": p[5]},
                "virial_ev": ev.virial,
                "volume_a3": ev.volume,
                "ids": ev.ids,
                "types": ev.types.iter().map(|t| t + 1).collect::<Vec<_>>(),
                "per_atom_energy_ev": ev.per_atom_energy,
                "forces_ev_a": ev.forces,
            });
            ctx.report(&text, &json);
        }
        Cmd::Run { config, resume, threads } => {
            let go = || -> Result<sinterscale_md::run::RunSummary> {
                let mut progress = |m: &str| ctx.progress(m);
                Ok(sinterscale_md::run::run_file(&config, resume.as_deref(), &mut progress)?)
            };
            let summary = match threads {
                Some(n) => {
                    anyhow::ensure!(n >= 1, "--threads {n}: expected at least 1");
                    rayon::ThreadPoolBuilder::new().num_threads(n).build().context("starting the thread pool")?.install(go)?
                }
                None => go()?,
            };
            let t = &summary.final_thermo;
            let text = format!(
                "{} atoms, {} MD steps in {:.3} s ({:.0} atom-steps/s, {} threads, {} neighbour builds)\nfinal: step {} T = {:.3} K, PE = {:.6} eV, E = {:.6} eV, P = {:.3} bar, box {:.6} x {:.6} x {:.6} Å\noutput: {}\n",
                summary.atoms,
                summary.steps,
                summary.md_wall_s,
                summary.atom_steps_per_s,
                summary.threads,
                summary.neighbor_builds,
                t.step,
                t.temp_k,
                t.pe_ev,
                t.etotal_ev,
                t.press_bar,
                t.lx,
                t.ly,
                t.lz,
                summary.output_dir.display()
            );
            ctx.report(&text, &serde_json::to_value(&summary)?);
        }
        Cmd::Diffusion { config, threads, export_lammps: Some(dir), .. } => {
            let _ = threads;
            one_rank("--export-lammps")?;
            let mut progress = |m: &str| ctx.progress(m);
            let runs = sinterscale_md::study::export_lammps(&config, &dir, &mut progress)?;
            let mut text = format!("LAMMPS decks for {} runs in {}\n", runs.len(), dir.display());
            for r in &runs {
                text.push_str(&format!(
                    "  {} {} K: {} atoms, {} NPT + {} NVT steps, dump every {}: {}\n",
                    r.system,
                    r.t_k,
                    r.atoms,
                    r.npt_steps,
                    r.nvt_steps,
                    r.dump_every,
                    r.dir.join("in.lammps").display()
                ));
            }
            text.push_str(
                "run each with `lmp -in in.lammps` (or `mpirun -np N lmp -in in.lammps`) in its directory, then `sh analyse.sh`\n",
            );
            ctx.report(&text, &serde_json::json!({ "export_lammps": dir, "runs": runs }));
        }
        Cmd::Diffusion { config, threads, export_lammps: None, engine, lammps } => {
            use sinterscale_md::study::{Engine, LammpsCommand};
            let engine = match engine.unwrap_or(EngineArg::Sinterscale) {
                EngineArg::Sinterscale => {
                    anyhow::ensure!(lammps.is_none(), "--lammps CMD goes with --engine lammps");
                    Engine::Native
                }
                EngineArg::Lammps => {
                    // (LAMMPS spreads its own runs: --lammps "mpirun -np N lmp")
                    one_rank("--engine lammps")?;
                    let cmd = LammpsCommand::find(lammps.as_deref())?;
                    ctx.progress(&format!("LAMMPS: `{}` (from {})", cmd.argv.join(" "), cmd.found_by));
                    Engine::Lammps(cmd)
                }
            };
            // under MPI the temperatures are spread over the ranks and rank 0 writes the study
            let go = || -> Result<Option<sinterscale_md::study::StudySummary>> {
                let mut progress = |m: &str| ctx.progress(m);
                let cfg = sinterscale_md::study::load(&config)?;
                let ranks = sinterscale_core::ranks::current();
                if ranks.size() == 1 {
                    // one process: its runs spread over its threads
                    return Ok(Some(sinterscale_md::study::run_study_with(&cfg, &config, &engine, &mut progress)?));
                }
                Ok(sinterscale_md::study::run_study_spread(&cfg, &config, &engine, ranks, &mut progress)?)
            };
            let s = match threads {
                Some(n) => {
                    anyhow::ensure!(n >= 1, "--threads {n}: expected at least 1");
                    rayon::ThreadPoolBuilder::new().num_threads(n).build().context("starting the thread pool")?.install(go)?
                }
                None => go()?,
            };
            let Some(s) = s else { return Ok(()) };
            let mut text = format!("B2 reference: a0 = {:.6} Å, E_coh = {:.6} eV/atom\n", s.a0_a, s.e_coh_ev);
            if let Some(e) = &s.elastic {
                text.push_str(&format!(
                    "C11, C12, C44 = {:.2}, {:.2}, {:.2} GPa; E = {:.1} GPa, ν = {:.3} (VRH, 0 K)\n",
                    e.c11_gpa, e.c12_gpa, e.c44_gpa, e.youngs_gpa, e.poisson
                ));
            }
            for x in &s.surfaces {
                text.push_str(&format!("γ_s{} = {:.3} J/m² ({})\n", x.plane, x.gamma_j_m2, x.faces));
            }
            if let Some(p) = s.dihedral_angle_deg {
                text.push_str(&format!("Ψ = {p:.1}° (Young, mean γ_s and γ_gb)\n"));
            }
            for g in &s.structures {
                text.push_str(&format!(
                    "{}: γ_gb = {:.4} J/m² at shift ({:.3}, {:.3}) Å, {} atoms, strain {:.2} %\n",
                    g.boundary,
                    g.gamma_gb_j_m2,
                    g.shift_a[0],
                    g.shift_a[1],
                    g.atoms,
                    100.0 * g.max_strain
                ));
            }
            for r in &s.runs {
                for x in r.series.iter().filter(|x| x.species == "all") {
                    text.push_str(&format!(
                        "{} {} K {}: D_inst = {:.3e} ± {:.1e} m²/s, D_avg = {:.3e} m²/s\n",
                        r.system, r.t_k, x.region, x.d_inst_m2_s.value, x.d_inst_m2_s.std_error, x.d_avg_m2_s.value
                    ));
                }
            }
            for f in s.fits.iter().filter(|f| f.species == "all") {
                text.push_str(&format!(
                    "{} {}: D0 = {:.3e} m²/s, Q = {:.1} ± {:.1} kJ/mol\n",
                    f.system, f.region, f.d0_m2_s, f.q_kj_mol, f.q_se_kj_mol
                ));
            }
            for n in &s.fit_notes {
                text.push_str(&format!("note: {n}\n"));
            }
            text.push_str(&format!("card: {}\noutput: {}\n", s.card.display(), s.output.display()));
            ctx.report(&text, &serde_json::to_value(&s)?);
        }
        Cmd::Relax { potential, lattice, a, cells, species, defects } => {
            let kind = match lattice.to_lowercase().as_str() {
                "b2" => LatticeKind::B2,
                "fcc" => LatticeKind::Fcc,
                "bcc" => LatticeKind::Bcc,
                "sc" => LatticeKind::Sc,
                other => anyhow::bail!("--lattice {other}: expected b2, fcc, bcc or sc"),
            };
            anyhow::ensure!(a.is_finite() && a > 0.0, "--a {a}: expected a positive lattice constant in Å");
            anyhow::ensure!(cells >= 1, "--cells must be at least 1");
            anyhow::ensure!(!defects || kind == LatticeKind::B2, "--defects needs --lattice b2");
            let tables = EamTables::read(&potential)?;
            let lat = Lattice::new(kind, a);
            lat.check_supercell([cells; 3], tables.cut, 1.0, "--a", "--cells").map_err(|(k, m)| anyhow::anyhow!("{k}: {m}"))?;
            let species = species.unwrap_or_else(|| tables.elements.iter().take(lat.sublattices()).map(|e| e.name.clone()).collect());
            anyhow::ensure!(species.len() == lat.sublattices(), "--species: {kind:?} needs {} names", lat.sublattices());
            let map = tables.map_elements(&species)?;
            let masses: Vec<f64> = map.iter().map(|&e| tables.elements[e].mass).collect();
            let eam = Arc::new(Eam::new(tables, map)?);
            let sys = lat.build([cells; 3], &species, &masses);
            let mut md = Md::new(sys, eam.clone(), 1.0)?;
            let r = minimize(&mut md, &MinSettings { box_relax: BoxRelax::Iso, ptol_bar: 1e-3, ..Default::default() })?;
            anyhow::ensure!(r.converged, "box relaxation did not converge: {}", r.reason);
            let a0 = md.sys.bx.len[0] / cells as f64;
            let ecoh = md.potential_energy() / md.sys.len() as f64;
            let mut text =
                format!("a0 = {a0:.10} Å, E_coh = {ecoh:.10} eV/atom ({} atoms, P = {:.2e} bar)\n", md.sys.len(), r.pressure_bar[0]);
            let mut json =
                serde_json::json!({"lattice": lattice, "species": species, "a0_a": a0, "e_coh_ev_atom": ecoh, "atoms": md.sys.len()});
            if defects {
                let perfect = Lattice::new(kind, a0).build([cells; 3], &species, &masses);
                let e0 = Md::new(perfect.clone(), eam.clone(), 1.0)?.potential_energy();
                let (sa, sb) = (&species[0], &species[1]);
                let mut out = serde_json::Map::new();
                // ids 1 and 2 are the A and B atoms of the first cell.
                for (name, vac, anti) in [
                    (format!("V_{sa}"), Some(1u64), None),
                    (format!("V_{sb}"), Some(2), None),
                    (format!("{sa}_{sb}"), None, Some((2u64, 0u32))),
                    (format!("{sb}_{sa}"), None, Some((1, 1))),
                ] {
                    let mut s = perfect.clone();
                    if let Some(id) = vac {
                        make_vacancies(&mut s, &[id])?;
                    }
                    if let Some((id, t)) = anti {
                        make_antisites(&mut s, &[id], t)?;
                    }
                    let mut m = Md::new(s, eam.clone(), 1.0)?;
                    let r = minimize(&mut m, &MinSettings { ftol: 1e-6, ..Default::default() })?;
                    anyhow::ensure!(r.converged, "{name}: relaxation did not converge: {}", r.reason);
                    let e = m.potential_energy() - e0;
                    text.push_str(&format!("{name:>8}: {e:.6} eV\n"));
                    out.insert(name, serde_json::json!(e));
                }
                json["raw_defect_energies_ev"] = serde_json::Value::Object(out);
                json["defect_cells"] = serde_json::json!(cells);
            }
            ctx.report(&text, &json);
        }
    }
    Ok(())
}

/// Refuses an option that does not spread over MPI ranks when there are several.
fn one_rank(what: &str) -> Result<()> {
    let n = sinterscale_core::ranks::current().size();
    anyhow::ensure!(n == 1, "{what} runs on one process, not on {n} MPI ranks (start it without mpirun)");
    Ok(())
}
