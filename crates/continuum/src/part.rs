//! `sinter part`: the case file of a part-scale run, its run and its outputs.
//!
//! (Over 600 lines on purpose: the case schema, its checks and the outputs of one command,
//! kept together as `sinter macro`'s case is; the solver itself is in `fem/`.)
//!
//! A case has `[material]` exactly as `sinter macro` has it (parsed and checked by the same
//! code, [`crate::case::Case`]; the FEM is viscous-only, so `elasticity` must be `"rigid"` or
//! left out), `[geometry]`, `[process]`, `[mesh]`, `[solver]`, `[output]`. Every key is in
//! docs/part.md; unknown keys are errors, and every value is checked, with the file and key
//! named, before any mesh is built. The library entry points are [`PartCase::load`],
//! [`run`] (typed, serialisable [`PartResult`]) and [`write_outputs`].

use crate::case::{CaseFile, ElasticityKind, MaterialSection, PathKind, PathSection};
use crate::closed_form::SkorokhodConst;
use crate::fem::boundary::{classify, EdgeKind, Friction, Supports, Tools};
use crate::fem::output::{density_map, write_vtk_series, Frame};
use crate::fem::solve::{integrate, FemError, Problem, Settings, State, Stats};
use crate::fem::{ElementKind, Mesh};
use crate::moduli::{ModuliSource, Skorokhod};
use crate::schedule::Schedule;
use serde::{Deserialize, Serialize};
use sinterscale_core::config::{load_toml, Checker};
use sinterscale_core::error::InputError;
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::MaterialCard;
use sinterscale_core::plot::{Figure, Series, Style};
use std::path::{Path, PathBuf};

/// The most elements a case may ask for (checked before meshing).
pub const MAX_ELEMENTS: usize = 400_000;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartFile {
    pub material: MaterialSection,
    pub geometry: GeometrySection,
    pub process: ProcessSection,
    #[serde(default)]
    pub mesh: MeshSection,
    #[serde(default)]
    pub solver: SolverSection,
    #[serde(default)]
    pub output: OutputSection,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    Cylinder,
    Ring,
    Stepped,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySection {
    pub shape: Option<Shape>,
    pub radius_m: Option<f64>,
    pub height_m: Option<f64>,
    pub inner_radius_m: Option<f64>,
    pub flange_radius_m: Option<f64>,
    pub flange_height_m: Option<f64>,
    /// A Gmsh MSH 4.1 mesh of the section (x = r, y = z), relative to the case file.
    pub mesh: Option<PathBuf>,
    /// Metres per mesh-file unit (1e-3 for a mesh in mm).
    pub mesh_scale_m: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProcessKind {
    /// Hot pressing in a rigid die: top punch under the pressure, bottom punch fixed.
    Die,
    /// Free sintering on a support plate.
    Free,
    /// Hot isostatic pressing: the pressure on every surface.
    Hip,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSection {
    pub kind: ProcessKind,
    pub pressure_pa: Option<f64>,
    pub pressure_schedule: Option<Vec<[f64; 2]>>,
    pub temperature_k: Option<f64>,
    pub temperature_schedule: Option<Vec<[f64; 2]>>,
    pub end_time_s: f64,
    pub initial_relative_density: f64,
    /// Coulomb coefficient on the die wall (and core rod) and both punches (die only).
    pub wall_friction: Option<f64>,
    /// Coulomb coefficient on the support plate (free only).
    pub plate_friction: Option<f64>,
    /// v_ε / max |v| of the regularised friction law.
    pub friction_regularisation: Option<f64>,
    /// Gravitational acceleration, m/s² (0: none).
    pub gravity_m_s2: Option<f64>,
    /// Density of the fully dense solid, kg/m³ (for gravity).
    pub solid_density_kg_m3: Option<f64>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSection {
    pub elements_radial: Option<usize>,
    pub elements_axial: Option<usize>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    pub time_step_s: Option<f64>,
    pub adaptive: Option<bool>,
    pub tolerance: Option<f64>,
    pub element: Option<ElementKind>,
    pub friction_tolerance: Option<f64>,
    pub contact: Option<ContactKind>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactKind {
    /// A tool node whose reaction pulls is released; it goes back when it reaches the tool.
    Unilateral,
    /// Nodes never leave their tools.
    Bilateral,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    pub directory: Option<PathBuf>,
    /// Number of VTU frames after the initial one (equally spaced in time).
    pub frames: Option<usize>,
}

/// A checked case, ready to run.
pub struct PartCase {
    pub file: PathBuf,
    pub shape: Option<Shape>,
    pub mesh: Mesh,
    pub kind: ProcessKind,
    pub moduli: Box<dyn ModuliSource>,
    /// Set for Skorokhod materials (closed-form reference of the uniform state).
    pub skorokhod: Option<Skorokhod>,
    pub thermal_expansion_per_k: f64,
    pub temperature_k: Schedule,
    /// Punch pressure (die) or external pressure (hip), Pa, compression positive.
    pub pressure_pa: Schedule,
    pub end_time_s: f64,
    pub initial_relative_density: f64,
    pub friction: Friction,
    pub weight_n_m3: f64,
    pub element: ElementKind,
    pub settings: Settings,
    pub frames: usize,
    pub output_directory: Option<PathBuf>,
}

fn schedule(c: &Checker, key: &str, pairs: &[[f64; 2]], temperature: bool) -> Result<Schedule, InputError> {
    for (i, p) in pairs.iter().enumerate() {
        c.non_negative(&format!("{key}[{i}][0] (time_s)"), p[0])?;
        if temperature {
            c.temperature(&format!("{key}[{i}][1]"), p[1])?;
        } else {
            c.non_negative(&format!("{key}[{i}][1]"), p[1])?;
        }
    }
    Schedule::new(pairs.iter().map(|p| (p[0], p[1])).collect())
        .map_err(|m| c.invalid(key, format!("{m}; expected [[time_s, value], …] with increasing times")))
}

impl PartCase {
    pub fn load(path: &Path) -> Result<PartCase, InputError> {
        let f: PartFile = load_toml(path)?;
        Self::from_file(f, path)
    }

    pub fn from_file(f: PartFile, file: &Path) -> Result<PartCase, InputError> {
        let c = Checker::new(file);
        let missing =
            |key: &str, expected: &str| InputError::MissingKey { file: file.to_path_buf(), key: key.into(), expected: expected.into() };
        let dir = file.parent().unwrap_or(Path::new("."));

        // [material]: the macro's section, read by the macro's code (with a placeholder path).
        let mut material = f.material.clone();
        match material.elasticity {
            Some(ElasticityKind::Elastic) => {
                return Err(c.invalid(
                    "material.elasticity",
                    "sinter part is viscous-only (elastic strain rates are negligible over a hold, docs/part.md): use \"rigid\" or leave it out",
                ))
            }
            None => material.elasticity = Some(ElasticityKind::Rigid),
            Some(ElasticityKind::Rigid) => {}
        }
        let placeholder = PathSection {
            kind: PathKind::Free,
            pressure_pa: None,
            pressure_schedule: None,
            initial_relative_density: 0.5,
            end_time_s: 1.0,
            temperature_k: Some(1000.0),
            temperature_schedule: None,
            axial_control: None,
            axial_strain_rate_per_s: None,
            axial_strain_rate_schedule: None,
        };
        if f.material.initial_neck_radius_over_r.is_some() {
            return Err(c.invalid(
                "material.initial_neck_radius_over_r",
                "the part model carries no neck state per element (crates/continuum/src/neck.rs): its table is used with its own mean necks ā(ρ); leave it out",
            ));
        }
        // The powder's thermal strain in a rigid die: the die would have to expand with it, and
        // a viscous-only body held from expanding carries 3αṪη_v (~1e36 Pa at room temperature):
        // the elastic limit this model lacks. So a die case applies none (docs/part.md §1).
        if f.process.kind == ProcessKind::Die && f.material.thermal_expansion_per_k.is_some_and(|a| a != 0.0) {
            return Err(c.invalid(
                "material.thermal_expansion_per_k",
                "a die case applies no thermal strain (the rigid die does not expand with the powder; docs/part.md): leave it out or set 0",
            ));
        }
        let mat = crate::case::Case::from_file(
            CaseFile { material, path: placeholder, solver: Default::default(), output: Default::default() },
            file,
        )?;

        // [process]
        let p = &f.process;
        let end = c.positive("process.end_time_s", p.end_time_s)?;
        let rho0 = c.range("process.initial_relative_density", p.initial_relative_density, Some((0.0, false)), Some((1.0, false)))?;
        let temperature = match (p.temperature_k, &p.temperature_schedule) {
            (Some(_), Some(_)) => {
                return Err(c.invalid("process.temperature_schedule", "give either `temperature_k` or `temperature_schedule`, not both"))
            }
            (Some(t), None) => Schedule::constant(c.temperature("process.temperature_k", t)?),
            (None, Some(s)) => schedule(&c, "process.temperature_schedule", s, true)?,
            (None, None) => return Err(missing("process.temperature_k", "the temperature in K, or process.temperature_schedule")),
        };
        let pressure = match (p.pressure_pa, &p.pressure_schedule) {
            (Some(_), Some(_)) => {
                return Err(c.invalid("process.pressure_schedule", "give either `pressure_pa` or `pressure_schedule`, not both"))
            }
            (Some(v), None) => Some(Schedule::constant(c.non_negative("process.pressure_pa", v)?)),
            (None, Some(s)) => Some(schedule(&c, "process.pressure_schedule", s, false)?),
            (None, None) => None,
        };
        let pressure = match (p.kind, pressure) {
            (ProcessKind::Free, Some(s)) if !s.knots().iter().all(|k| k.1 == 0.0) => {
                return Err(c.invalid("process.pressure_pa", "free sintering takes no pressure (an external pressure is kind = \"hip\")"))
            }
            (ProcessKind::Free, _) => Schedule::constant(0.0),
            (_, Some(s)) => s,
            (k, None) => {
                return Err(missing(
                    "process.pressure_pa",
                    &format!(
                        "the {} pressure in Pa (compression positive), or process.pressure_schedule",
                        if k == ProcessKind::Die { "punch" } else { "external" }
                    ),
                ))
            }
        };
        let mut friction = Friction::none();
        if let Some(mu) = p.wall_friction {
            if p.kind != ProcessKind::Die {
                return Err(c.invalid(
                    "process.wall_friction",
                    "only a die (kind = \"die\") has walls and punches; a support plate is plate_friction",
                ));
            }
            let mu = c.non_negative("process.wall_friction", mu)?;
            (friction.wall, friction.punch, friction.plate) = (mu, mu, mu);
        }
        if let Some(mu) = p.plate_friction {
            if p.kind != ProcessKind::Free {
                return Err(c.invalid("process.plate_friction", "only free sintering (kind = \"free\") stands on a support plate"));
            }
            friction.plate = c.non_negative("process.plate_friction", mu)?;
        }
        if let Some(reg) = p.friction_regularisation {
            friction.regularisation = c.range("process.friction_regularisation", reg, Some((0.0, false)), Some((1.0, false)))?;
        }
        let nial = MaterialCard::builtin("NiAl").expect("the built-in NiAl card");
        let g = c.non_negative("process.gravity_m_s2", p.gravity_m_s2.unwrap_or(0.0))?;
        let rho_s = c.positive("process.solid_density_kg_m3", p.solid_density_kg_m3.unwrap_or(nial.properties.theoretical_density.si))?;
        if g > 0.0 && p.kind == ProcessKind::Hip {
            return Err(c.invalid(
                "process.gravity_m_s2",
                "a HIP part is held by one node only; gravity needs a support (kind = \"die\" or \"free\")",
            ));
        }

        // [solver], [output]
        let s = &f.solver;
        let mut settings = Settings::new(end / 100.0);
        if let Some(dt) = s.time_step_s {
            settings.max_step_s = c.range("solver.time_step_s", dt, Some((0.0, false)), Some((end, true)))?;
        }
        settings.adaptive = s.adaptive.unwrap_or(true);
        settings.unilateral = s.contact.unwrap_or(ContactKind::Unilateral) == ContactKind::Unilateral;
        if let Some(tol) = s.tolerance {
            if !settings.adaptive {
                return Err(c.invalid("solver.tolerance", "needs adaptive = true (fixed steps take solver.time_step_s)"));
            }
            settings.tolerance = c.range("solver.tolerance", tol, Some((0.0, false)), Some((0.1, true)))?;
        }
        if let Some(tol) = s.friction_tolerance {
            settings.friction_tolerance = c.range("solver.friction_tolerance", tol, Some((0.0, false)), Some((1e-2, true)))?;
        }
        let frames = f.output.frames.unwrap_or(20);
        if frames == 0 || frames > 10_000 {
            return Err(c.invalid("output.frames", format!("{frames}: expected 1 to 10000 frames after the initial one")));
        }

        // [geometry] and [mesh] (checked before anything is allocated).
        let gm = &f.geometry;
        let (nr, nz) = (f.mesh.elements_radial, f.mesh.elements_axial);
        let mesh = match (&gm.mesh, gm.shape) {
            (Some(_), Some(_)) => return Err(c.invalid("geometry.mesh", "give either `shape` or `mesh`, not both")),
            (None, None) => {
                return Err(missing("geometry.shape", "\"cylinder\", \"ring\" or \"stepped\", or geometry.mesh (a Gmsh .msh file)"))
            }
            (Some(rel), None) => {
                for (key, given) in [
                    ("geometry.radius_m", gm.radius_m.is_some()),
                    ("geometry.height_m", gm.height_m.is_some()),
                    ("geometry.inner_radius_m", gm.inner_radius_m.is_some()),
                    ("geometry.flange_radius_m", gm.flange_radius_m.is_some()),
                    ("geometry.flange_height_m", gm.flange_height_m.is_some()),
                    ("mesh.elements_radial", nr.is_some()),
                    ("mesh.elements_axial", nz.is_some()),
                ] {
                    if given {
                        return Err(c.invalid(key, "belongs to a built-in shape; a Gmsh mesh carries its own geometry"));
                    }
                }
                let scale = c.positive("geometry.mesh_scale_m", gm.mesh_scale_m.unwrap_or(1.0))?;
                let path = if rel.is_absolute() { rel.clone() } else { dir.join(rel) };
                let mesh = Mesh::read_gmsh(&path, scale).map_err(|message| InputError::File { file: path.clone(), message })?;
                if mesh.quads.len() > MAX_ELEMENTS {
                    return Err(InputError::File {
                        file: path,
                        message: format!("{} elements (after splitting triangles): at most {MAX_ELEMENTS}", mesh.quads.len()),
                    });
                }
                mesh
            }
            (None, Some(shape)) => {
                if gm.mesh_scale_m.is_some() {
                    return Err(c.invalid("geometry.mesh_scale_m", "belongs to geometry.mesh"));
                }
                let req = |key: &str, v: Option<f64>, what: &str| -> Result<f64, InputError> {
                    c.positive(key, v.ok_or_else(|| missing(key, what))?)
                };
                let radius = req("geometry.radius_m", gm.radius_m, "the outer radius in m (the hub's for a stepped part)")?;
                let height = req("geometry.height_m", gm.height_m, "the height in m")?;
                let nr = nr.ok_or_else(|| missing("mesh.elements_radial", "the number of elements across the radius (e.g. 20)"))?;
                let nz = nz.ok_or_else(|| missing("mesh.elements_axial", "the number of elements along the height (e.g. 20)"))?;
                if nr == 0 || nz == 0 || nr.saturating_mul(nz) > MAX_ELEMENTS {
                    return Err(c.invalid(
                        "mesh.elements_radial",
                        format!("{nr} × {nz}: expected at least 1 each and at most {MAX_ELEMENTS} elements"),
                    ));
                }
                let inner = match (shape, gm.inner_radius_m) {
                    (Shape::Cylinder, Some(_)) => {
                        return Err(c.invalid("geometry.inner_radius_m", "a cylinder has no bore: use shape = \"ring\""))
                    }
                    (Shape::Cylinder, None) => 0.0,
                    (Shape::Ring, v) => req("geometry.inner_radius_m", v, "the inner radius in m")?,
                    (Shape::Stepped, v) => c.non_negative("geometry.inner_radius_m", v.unwrap_or(0.0))?,
                };
                if inner >= radius {
                    return Err(c.invalid("geometry.inner_radius_m", format!("{inner} m: must be below radius_m = {radius} m")));
                }
                match shape {
                    Shape::Stepped => {
                        let fr = req("geometry.flange_radius_m", gm.flange_radius_m, "the flange's outer radius in m (> radius_m)")?;
                        let fh = req("geometry.flange_height_m", gm.flange_height_m, "the flange's height in m (< height_m)")?;
                        if fr <= radius {
                            return Err(c.invalid("geometry.flange_radius_m", format!("{fr} m: must exceed radius_m = {radius} m")));
                        }
                        if fh >= height {
                            return Err(c.invalid("geometry.flange_height_m", format!("{fh} m: must be below height_m = {height} m")));
                        }
                        if nz < 2 {
                            return Err(c.invalid("mesh.elements_axial", "a stepped part needs at least 2 elements along the height"));
                        }
                        let extra = ((fr - radius) / ((radius - inner) / nr as f64)).round().max(1.0) as usize;
                        if (nr + extra).saturating_mul(nz) > MAX_ELEMENTS {
                            return Err(c.invalid("mesh.elements_radial", format!("the flange makes more than {MAX_ELEMENTS} elements")));
                        }
                        Mesh::stepped(inner, radius, fr, fh, height, nr, nz)
                    }
                    _ => {
                        for key in ["flange_radius_m", "flange_height_m"] {
                            if (key == "flange_radius_m" && gm.flange_radius_m.is_some())
                                || (key == "flange_height_m" && gm.flange_height_m.is_some())
                            {
                                return Err(c.invalid(&format!("geometry.{key}"), "belongs to shape = \"stepped\""));
                            }
                        }
                        Mesh::ring(inner, radius, height, nr, nz)
                    }
                }
            }
        };
        Ok(PartCase {
            file: file.to_path_buf(),
            shape: gm.shape,
            mesh,
            kind: p.kind,
            moduli: mat.moduli,
            skorokhod: mat.skorokhod,
            thermal_expansion_per_k: if p.kind == ProcessKind::Die { 0.0 } else { mat.thermal_expansion_per_k },
            temperature_k: temperature,
            pressure_pa: pressure,
            end_time_s: end,
            initial_relative_density: rho0,
            friction,
            weight_n_m3: g * rho_s,
            element: s.element.unwrap_or(ElementKind::Q1Bbar),
            settings,
            frames,
            output_directory: f.output.directory.clone(),
        })
    }

    /// The boundary of the section for this process (classified by geometry, docs/part.md §3).
    pub fn supports(&self) -> Supports {
        let tools = match self.kind {
            ProcessKind::Die => Tools { outer_wall: true, inner_wall: true, top: Some(EdgeKind::Punch), bottom: Some(EdgeKind::Plate) },
            ProcessKind::Free => Tools { outer_wall: false, inner_wall: false, top: None, bottom: Some(EdgeKind::Plate) },
            ProcessKind::Hip => Tools { outer_wall: false, inner_wall: false, top: None, bottom: None },
        };
        let mut s = Supports::from_edges(&self.mesh, &classify(&self.mesh, &tools));
        if self.kind == ProcessKind::Hip {
            // The lowest node (nearest the axis among the lowest) holds the part in z.
            let pin = (0..self.mesh.nodes.len())
                .min_by(|&a, &b| {
                    let (x, y) = (self.mesh.nodes[a], self.mesh.nodes[b]);
                    x[1].total_cmp(&y[1]).then(x[0].total_cmp(&y[0]))
                })
                .expect("a checked mesh has nodes");
            s.pinned.push(pin);
        }
        s
    }

    /// The material point's closed-form density of the uniform state (Skorokhod, constant T and
    /// pressure): the die (frictionless), free sintering, or HIP; `None` otherwise.
    pub fn closed_form_relative_density(&self) -> Option<f64> {
        let s = self.skorokhod?;
        if !self.temperature_k.is_constant() || !self.pressure_pa.is_constant() {
            return None;
        }
        let e = SkorokhodConst { eta0_pa_s: s.eta0(self.temperature_k.eval(0.0)), k_pa: s.k_pa };
        let (p, r0, t) = (self.pressure_pa.eval(0.0), self.initial_relative_density, self.end_time_s);
        Some(match self.kind {
            ProcessKind::Die => e.die(r0, p, t),
            ProcessKind::Free => e.free(r0, t),
            ProcessKind::Hip => e.hydrostatic(r0, p, t),
        })
    }
}

/// One row of the history (every accepted time level).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HistoryRow {
    pub time_s: f64,
    pub temperature_k: f64,
    pub pressure_pa: f64,
    pub mean_relative_density: f64,
    pub min_relative_density: f64,
    pub max_relative_density: f64,
    pub height_m: f64,
    pub outer_radius_m: f64,
    pub inner_radius_m: f64,
    /// Punch velocity (die), m/s; 0 otherwise.
    pub punch_velocity_m_s: f64,
    pub friction_iterations: usize,
}

/// Density at a place of the section (element centroid, final configuration).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spot {
    pub relative_density: f64,
    pub r_m: f64,
    pub z_m: f64,
}

/// The summary of a run (the JSON of `sinter part --json`, less the file names).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartSummary {
    pub case: PathBuf,
    pub process: ProcessKind,
    pub shape: Option<Shape>,
    pub moduli: String,
    pub element: ElementKind,
    pub elements: usize,
    pub nodes: usize,
    pub equations: usize,
    pub steps: usize,
    pub rejected_steps: usize,
    pub solves: usize,
    pub factorisations: usize,
    pub max_friction_iterations: usize,
    pub settings: Settings,
    pub friction: Friction,
    pub end_time_s: f64,
    pub initial_relative_density: f64,
    pub mean_relative_density: f64,
    pub min_relative_density: f64,
    pub max_relative_density: f64,
    /// Skorokhod's closed form of the uniform state (a frictionless die, free sintering, HIP).
    pub closed_form_relative_density: Option<f64>,
    pub height_m: f64,
    pub outer_radius_m: f64,
    /// The bore's radius (rings, stepped parts with a bore); `None` for solid parts.
    pub inner_radius_m: Option<f64>,
    pub initial_height_m: f64,
    pub initial_outer_radius_m: f64,
    pub densest: Spot,
    pub least_dense: Spot,
    /// The elements at the corners of the section's bounding box, outer radius first: top and
    /// bottom (for a die: at the die wall under the punch and at the bottom punch).
    pub corner_top_outer: Spot,
    pub corner_bottom_outer: Spot,
    pub corner_top_inner: Spot,
    pub corner_bottom_inner: Spot,
    /// |punch force from the reactions − P·A| / P·A at the end (die), a check of equilibrium.
    pub punch_force_error: Option<f64>,
    /// The most tool contacts at any time level whose reaction pulled the part after the
    /// contact update (0 with unilateral contact; with bilateral contact, where it would open).
    pub max_tensile_contacts: usize,
    /// Tool contacts opened and closed during the run, and open at the end (unilateral).
    pub contact_openings: usize,
    pub contact_closings: usize,
    pub open_contacts: usize,
    pub wall_s: f64,
}

/// A run: summary, history, frames.
#[derive(Debug, Clone, Serialize)]
pub struct PartResult {
    pub summary: PartSummary,
    pub history: Vec<HistoryRow>,
    #[serde(skip)]
    pub frames: Vec<Frame>,
    #[serde(skip)]
    pub final_state: Option<State>,
}

fn extent(x: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in x {
        for c in 0..2 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

/// Runs the case: the FEM from the uniform initial state to the end time.
pub fn run(case: &PartCase) -> Result<PartResult, FemError> {
    let start = std::time::Instant::now();
    let problem = Problem {
        mesh: case.mesh.clone(),
        supports: case.supports(),
        moduli: case.moduli.as_ref(),
        thermal_expansion_per_k: case.thermal_expansion_per_k,
        temperature_k: case.temperature_k.clone(),
        punch_pressure_pa: (case.kind == ProcessKind::Die).then(|| case.pressure_pa.clone()),
        external_pressure_pa: if case.kind == ProcessKind::Hip { case.pressure_pa.clone() } else { Schedule::constant(0.0) },
        weight_n_m3: case.weight_n_m3,
        friction: case.friction,
        element: case.element,
    };
    let frame_times: Vec<f64> = (0..=case.frames).map(|k| case.end_time_s * k as f64 / case.frames as f64).collect();
    let mut next_frame = 0;
    let mut frames = Vec::with_capacity(case.frames + 1);
    let mut history = Vec::new();
    let mut last_punch: Option<(f64, f64)> = None;
    let mut max_tensile = 0;
    let kind = case.element;
    let mesh = &problem.mesh;
    let tol_t = 1e-9 * case.end_time_s;
    let initial = State::uniform(mesh, case.initial_relative_density);
    let (state, stats): (State, Stats) = integrate(&problem, initial, case.end_time_s, &case.settings, &frame_times, |s, f| {
        let (mean, _, lo, hi) = s.density_stats(mesh, kind);
        let (l, u) = extent(&s.x);
        history.push(HistoryRow {
            time_s: s.time_s,
            temperature_k: f.temperature_k,
            pressure_pa: case.pressure_pa.eval(s.time_s),
            mean_relative_density: mean,
            min_relative_density: lo,
            max_relative_density: hi,
            height_m: u[1] - l[1],
            outer_radius_m: u[0],
            inner_radius_m: l[0],
            punch_velocity_m_s: f.punch_velocity.unwrap_or(0.0),
            friction_iterations: f.friction_iterations,
        });
        max_tensile = max_tensile.max(f.tensile.len());
        if let (Some(a), Some(b)) = (f.punch_force_n, f.punch_load_n) {
            last_punch = Some((a, b));
        }
        if next_frame < frame_times.len() && s.time_s >= frame_times[next_frame] - tol_t {
            frames.push(Frame::new(s, f));
            while next_frame < frame_times.len() && s.time_s >= frame_times[next_frame] - tol_t {
                next_frame += 1;
            }
        }
    })?;
    let (mean, _, lo, hi) = state.density_stats(mesh, kind);
    let (l, u) = extent(&state.x);
    let (l0, u0) = extent(&mesh.nodes);
    let centroid = |e: usize| {
        let q = &mesh.quads[e];
        [0, 1].map(|c| q.iter().map(|&i| state.x[i][c]).sum::<f64>() / 4.0)
    };
    let spot = |e: usize| {
        let c = centroid(e);
        Spot { relative_density: state.rho[e].iter().sum::<f64>() / 4.0, r_m: c[0], z_m: c[1] }
    };
    let ne = mesh.quads.len();
    let by = |f: &dyn Fn(usize) -> f64| (0..ne).max_by(|&a, &b| f(a).total_cmp(&f(b))).expect("elements");
    let dens = |e: usize| state.rho[e].iter().sum::<f64>() / 4.0;
    // Corners by the initial centroid, so that they are the same material in every run.
    let c0 = |e: usize| [0, 1].map(|c| mesh.quads[e].iter().map(|&i| mesh.nodes[i][c]).sum::<f64>() / 4.0);
    let corner = |sr: f64, sz: f64| spot(by(&|e| sr * c0(e)[0] + sz * c0(e)[1]));
    let summary = PartSummary {
        case: case.file.clone(),
        process: case.kind,
        shape: case.shape,
        moduli: case.moduli.describe(),
        element: case.element,
        elements: ne,
        nodes: mesh.nodes.len(),
        equations: stats.equations,
        steps: stats.steps,
        rejected_steps: stats.rejected_steps,
        solves: stats.solves,
        factorisations: stats.factorisations,
        max_friction_iterations: stats.max_friction_iterations,
        settings: case.settings,
        friction: case.friction,
        end_time_s: case.end_time_s,
        initial_relative_density: case.initial_relative_density,
        mean_relative_density: mean,
        min_relative_density: lo,
        max_relative_density: hi,
        closed_form_relative_density: case.closed_form_relative_density(),
        height_m: u[1] - l[1],
        outer_radius_m: u[0],
        inner_radius_m: (l0[0] > 0.0).then_some(l[0]),
        initial_height_m: u0[1] - l0[1],
        initial_outer_radius_m: u0[0],
        densest: spot(by(&dens)),
        least_dense: spot(by(&|e| -dens(e))),
        corner_top_outer: corner(1.0, 1.0),
        corner_bottom_outer: corner(1.0, -1.0),
        corner_top_inner: corner(-1.0, 1.0),
        corner_bottom_inner: corner(-1.0, -1.0),
        max_tensile_contacts: max_tensile,
        contact_openings: stats.contact_openings,
        contact_closings: stats.contact_closings,
        open_contacts: stats.open_contacts,
        punch_force_error: last_punch.filter(|p| p.1 != 0.0).map(|(f, load)| ((f - load) / load).abs()),
        wall_s: start.elapsed().as_secs_f64(),
    };
    Ok(PartResult { summary, history, frames, final_state: Some(state) })
}

/// Writes `part.csv`, `frames/part_NNNN.vtu` + `part.pvd`, `density-map.png`,
/// `history.{png,svg}` and `summary.json` into `dir`; returns the summary with the file names.
pub fn write_outputs(case: &PartCase, result: &PartResult, dir: &Path) -> Result<serde_json::Value, InputError> {
    let mut t = Table::new([
        "time_s",
        "temperature_k",
        "pressure_pa",
        "mean_relative_density",
        "min_relative_density",
        "max_relative_density",
        "height_m",
        "outer_radius_m",
        "inner_radius_m",
        "punch_velocity_m_per_s",
        "friction_iterations",
    ]);
    for h in &result.history {
        t.push(vec![
            h.time_s,
            h.temperature_k,
            h.pressure_pa,
            h.mean_relative_density,
            h.min_relative_density,
            h.max_relative_density,
            h.height_m,
            h.outer_radius_m,
            h.inner_radius_m,
            h.punch_velocity_m_s,
            h.friction_iterations as f64,
        ]);
    }
    let csv = dir.join("part.csv");
    t.write_csv(&csv)?;
    let (pvd, vtus) = write_vtk_series(dir, &case.mesh, &result.frames)?;
    let map = dir.join("density-map.png");
    let last = result.frames.last().expect("a run has the final frame");
    let kind = format!("{:?}", case.kind).to_lowercase();
    density_map(&map, &case.mesh, last, &format!("Relative density, {kind}, t = {:.0} s", last.time_s))?;
    let minutes = |f: &dyn Fn(&HistoryRow) -> f64| result.history.iter().map(|h| (h.time_s / 60.0, f(h))).collect::<Vec<_>>();
    let mut fig = Figure::new(format!("Relative density, {kind}"), "time [min]", "relative density [-]");
    fig.add(Series::new("mean", minutes(&|h| h.mean_relative_density), Style::Line));
    fig.add(Series::new("min", minutes(&|h| h.min_relative_density), Style::Dashed));
    fig.add(Series::new("max", minutes(&|h| h.max_relative_density), Style::Dashed));
    let (png, svg) = fig.save(&dir.join("history"))?;
    let mut v = serde_json::to_value(&result.summary).expect("a summary serialises");
    v["files"] = serde_json::json!({
        "csv": csv, "pvd": pvd, "vtu_frames": vtus.len(), "density_map_png": map,
        "history_png": png, "history_svg": svg, "summary": dir.join("summary.json"),
    });
    write_json(&dir.join("summary.json"), &v)?;
    Ok(v)
}
