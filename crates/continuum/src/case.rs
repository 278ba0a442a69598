//! The `sinter macro` case file: a material (moduli source), a loading path with its schedules,
//! solver settings and outputs. Every key is documented in docs/continuum.md; unknown keys are
//! errors, and every value is checked with an error naming the file and key.

use crate::closed_form::SkorokhodConst;
use crate::moduli::{ModuliSource, Skorokhod, TemperatureScaling};
use crate::neck::{NeckDependence, NeckOffsetModuli};
use crate::point::{Elasticity, Loading, Model, Record, Settings, SolveError};
use crate::schedule::Schedule;
use crate::table::{Interpolation, ModuliTable, TabulatedModuli};
use serde::{Deserialize, Serialize};
use serde_json::json;
use sinterscale_core::config::{load_toml, Checker};
use sinterscale_core::error::InputError;
use sinterscale_core::io::Table;
use sinterscale_core::material::MaterialCard;
use sinterscale_core::plot::{Figure, Series, Style};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
/// The case file; built as a struct by callers (the chain's macro stage), it also writes the
/// record of what ran (`toml::to_string`: only the keys that are set).
pub struct CaseFile {
    pub material: MaterialSection,
    pub path: PathSection,
    #[serde(default, skip_serializing_if = "SolverSection::is_empty")]
    pub solver: SolverSection,
    #[serde(default, skip_serializing_if = "OutputSection::is_empty")]
    pub output: OutputSection,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    Skorokhod,
    Table,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ScalingKind {
    None,
    Arrhenius,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ElasticityKind {
    Elastic,
    Rigid,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    pub model: ModelKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta0_pa_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub surface_energy_j_m2: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub particle_radius_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interpolation: Option<Interpolation>,
    /// The mean neck radius a/r at the start (model = "table" with a neck dependence, written by
    /// an RVE study: crates/continuum/src/neck.rs); absent: the table's own necks ā(ρ).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_neck_radius_over_r: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature_scaling: Option<ScalingKind>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_temperature_k: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub activation_energy_kj_mol: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub elasticity: Option<ElasticityKind>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub youngs_modulus_pa: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub poisson_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thermal_expansion_per_k: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PathKind {
    Free,
    Hydrostatic,
    Forging,
    Die,
    Film,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AxialControl {
    Stress,
    StrainRate,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PathSection {
    pub kind: PathKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_pa: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure_schedule: Option<Vec<[f64; 2]>>,
    pub initial_relative_density: f64,
    pub end_time_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature_k: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature_schedule: Option<Vec<[f64; 2]>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axial_control: Option<AxialControl>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axial_strain_rate_per_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axial_strain_rate_schedule: Option<Vec<[f64; 2]>>,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_step_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub directory: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub every: Option<usize>,
}

impl SolverSection {
    pub fn is_empty(&self) -> bool {
        self.time_step_s.is_none() && self.theta.is_none()
    }
}

impl OutputSection {
    pub fn is_empty(&self) -> bool {
        self.directory.is_none() && self.every.is_none()
    }
}

/// A checked case, ready to run.
pub struct Case {
    pub file: PathBuf,
    pub kind: PathKind,
    pub axial: AxialControl,
    pub moduli: Box<dyn ModuliSource>,
    /// Set for Skorokhod materials (for the closed-form comparison in the summary).
    pub skorokhod: Option<Skorokhod>,
    pub elasticity: Elasticity,
    pub thermal_expansion_per_k: f64,
    pub loading: Loading,
    /// The pressure schedule (Pa, compression positive), where the path has one.
    pub pressure: Option<Schedule>,
    pub initial_relative_density: f64,
    pub end_time_s: f64,
    pub settings: Settings,
    /// From `[output] directory`, if given (relative to the current directory).
    pub output_directory: Option<PathBuf>,
    pub every: usize,
}

fn schedule(c: &Checker, key: &str, pairs: &[[f64; 2]], temperature: bool) -> Result<Schedule, InputError> {
    for (i, p) in pairs.iter().enumerate() {
        c.non_negative(&format!("{key}[{i}][0] (time_s)"), p[0])?;
        if temperature {
            c.temperature(&format!("{key}[{i}][1]"), p[1])?;
        } else {
            c.range(&format!("{key}[{i}][1]"), p[1], None, None)?;
        }
    }
    Schedule::new_increasing(pairs.iter().map(|p| (p[0], p[1])).collect())
        .map_err(|m| c.invalid(key, format!("{m}; expected [[time_s, value], …] with increasing times")))
}

/// Exactly one of a constant and a schedule.
fn one_of(
    c: &Checker,
    constant: (&str, Option<f64>),
    sched: (&str, &Option<Vec<[f64; 2]>>),
    temperature: bool,
    what: &str,
) -> Result<Option<Schedule>, InputError> {
    match (constant.1, sched.1) {
        (Some(_), Some(_)) => Err(c.invalid(sched.0, format!("give either `{}` or `{}`, not both", constant.0, sched.0))),
        (Some(v), None) => {
            if temperature {
                c.temperature(constant.0, v)?;
            } else {
                c.range(constant.0, v, None, None)?;
            }
            Ok(Some(Schedule::constant(v)))
        }
        (None, Some(p)) => schedule(c, sched.0, p, temperature).map(Some),
        (None, None) => {
            let _ = what;
            Ok(None)
        }
    }
}

impl Case {
    pub fn load(path: &Path) -> Result<Case, InputError> {
        let f: CaseFile = load_toml(path)?;
        Self::from_file(f, path)
    }

    pub fn from_file(f: CaseFile, file: &Path) -> Result<Case, InputError> {
        let c = Checker::new(file);
        let missing =
            |key: &str, expected: &str| InputError::MissingKey { file: file.to_path_buf(), key: key.into(), expected: expected.into() };
        let nial = MaterialCard::builtin("NiAl").expect("the built-in NiAl card");
        let m = &f.material;

        // Elastic and thermal constants (defaults: the NiAl card).
        let elasticity = match m.elasticity.unwrap_or(ElasticityKind::Elastic) {
            ElasticityKind::Rigid => {
                if m.youngs_modulus_pa.is_some() || m.poisson_ratio.is_some() {
                    return Err(c.invalid("material.youngs_modulus_pa", "elasticity = \"rigid\" takes no elastic constants"));
                }
                Elasticity::Rigid
            }
            ElasticityKind::Elastic => {
                let e = c.positive("material.youngs_modulus_pa", m.youngs_modulus_pa.unwrap_or(nial.properties.youngs_modulus.si))?;
                let nu = c.range(
                    "material.poisson_ratio",
                    m.poisson_ratio.unwrap_or(nial.properties.poisson_ratio.si),
                    Some((-1.0, false)),
                    Some((0.5, false)),
                )?;
                Elasticity::Isotropic { youngs_modulus_pa: e, poisson_ratio: nu }
            }
        };
        let alpha =
            c.non_negative("material.thermal_expansion_per_k", m.thermal_expansion_per_k.unwrap_or(nial.properties.thermal_expansion.si))?;
        let q_default = nial.gb_diffusion.q.si;

        let (moduli, skorokhod): (Box<dyn ModuliSource>, Option<Skorokhod>) = match m.model {
            ModelKind::Skorokhod => {
                for (key, given) in [
                    ("material.table", m.table.is_some()),
                    ("material.interpolation", m.interpolation.is_some()),
                    ("material.initial_neck_radius_over_r", m.initial_neck_radius_over_r.is_some()),
                ] {
                    if given {
                        return Err(c.invalid(key, "belongs to model = \"table\", not \"skorokhod\""));
                    }
                }
                let eta0 = c.positive("material.eta0_pa_s", m.eta0_pa_s.ok_or_else(|| missing("material.eta0_pa_s", "η0 in Pa·s"))?)?;
                let gamma = c.positive(
                    "material.surface_energy_j_m2",
                    m.surface_energy_j_m2.ok_or_else(|| missing("material.surface_energy_j_m2", "the surface energy γ_s in J/m²"))?,
                )?;
                let r0 = c.positive(
                    "material.particle_radius_m",
                    m.particle_radius_m.ok_or_else(|| missing("material.particle_radius_m", "the particle radius r0 in m"))?,
                )?;
                let scaling = match m.temperature_scaling.unwrap_or(ScalingKind::None) {
                    ScalingKind::None => {
                        if m.reference_temperature_k.is_some() || m.activation_energy_kj_mol.is_some() {
                            return Err(c.invalid(
                                "material.temperature_scaling",
                                "reference_temperature_k / activation_energy_kj_mol need temperature_scaling = \"arrhenius\"",
                            ));
                        }
                        TemperatureScaling::None
                    }
                    ScalingKind::Arrhenius => {
                        let tr = m.reference_temperature_k.ok_or_else(|| {
                            missing("material.reference_temperature_k", "the temperature (K) at which eta0_pa_s is given")
                        })?;
                        let q = m.activation_energy_kj_mol.map(|q| q * 1e3).unwrap_or(q_default);
                        TemperatureScaling::Arrhenius {
                            q_j_mol: c.non_negative("material.activation_energy_kj_mol", q)?,
                            reference_temperature_k: c.temperature("material.reference_temperature_k", tr)?,
                        }
                    }
                };
                let s = Skorokhod::new(eta0, gamma, r0, scaling);
                (Box::new(s), Some(s))
            }
            ModelKind::Table => {
                for (key, given) in [
                    ("material.eta0_pa_s", m.eta0_pa_s.is_some()),
                    ("material.surface_energy_j_m2", m.surface_energy_j_m2.is_some()),
                    ("material.particle_radius_m", m.particle_radius_m.is_some()),
                    ("material.reference_temperature_k", m.reference_temperature_k.is_some()),
                ] {
                    if given {
                        return Err(c.invalid(
                            key,
                            "belongs to model = \"skorokhod\"; a table carries its own (the reference temperature is in its header)",
                        ));
                    }
                }
                let rel = m.table.as_ref().ok_or_else(|| missing("material.table", "the moduli-table file (relative to the case file)"))?;
                let path = if rel.is_absolute() { rel.clone() } else { file.parent().unwrap_or(Path::new(".")).join(rel) };
                let table = ModuliTable::read(&path)?;
                let scaling = match m.temperature_scaling.unwrap_or(ScalingKind::Arrhenius) {
                    ScalingKind::None => {
                        if m.activation_energy_kj_mol.is_some() {
                            return Err(c.invalid("material.activation_energy_kj_mol", "needs temperature_scaling = \"arrhenius\""));
                        }
                        TemperatureScaling::None
                    }
                    ScalingKind::Arrhenius => {
                        let q =
                            m.activation_energy_kj_mol.or(table.provenance.activation_energy_kj_mol).map(|q| q * 1e3).unwrap_or(q_default);
                        TemperatureScaling::Arrhenius {
                            q_j_mol: c.non_negative("material.activation_energy_kj_mol", q)?,
                            reference_temperature_k: table.reference_temperature_k,
                        }
                    }
                };
                let neck = match m.initial_neck_radius_over_r {
                    None => None,
                    Some(a) => {
                        let a = c.range("material.initial_neck_radius_over_r", a, Some((0.0, false)), Some((1.0, false)))?;
                        let dep = NeckDependence::from_table(&table)
                            .map_err(|e| c.invalid("material.table", format!("{}: {e}", path.display())))?
                            .ok_or_else(|| {
                                c.invalid(
                                    "material.initial_neck_radius_over_r",
                                    format!(
                                        "the table {} gives no neck dependence (neck_radius_over_r, eta_v_neck_exponent, eta_s_neck_exponent in its provenance parameters: an RVE study writes them)",
                                        path.display()
                                    ),
                                )
                            })?;
                        Some((a, dep))
                    }
                };
                let tm = TabulatedModuli::new(table, m.interpolation.unwrap_or(Interpolation::Pchip), scaling);
                match neck {
                    None => (Box::new(tm), None),
                    // δ = a/r − ā(ρ0), kept (neck.rs); ρ0 is read again below with its checks
                    Some((a, dep)) => {
                        let delta = dep.offset(f.path.initial_relative_density, a);
                        (Box::new(NeckOffsetModuli::new(Box::new(tm), dep, delta)), None)
                    }
                }
            }
        };

        let p = &f.path;
        let rho0 = c.range("path.initial_relative_density", p.initial_relative_density, Some((0.0, false)), Some((1.0, false)))?;
        let end = c.positive("path.end_time_s", p.end_time_s)?;
        let temperature = one_of(
            &c,
            ("path.temperature_k", p.temperature_k),
            ("path.temperature_schedule", &p.temperature_schedule),
            true,
            "temperature",
        )?
        .ok_or_else(|| missing("path.temperature_k", "a temperature in K, or path.temperature_schedule"))?;
        let pressure =
            one_of(&c, ("path.pressure_pa", p.pressure_pa), ("path.pressure_schedule", &p.pressure_schedule), false, "pressure")?;
        let axial = p.axial_control.unwrap_or(AxialControl::Stress);
        if p.kind != PathKind::Die && p.axial_control.is_some() {
            return Err(c.invalid("path.axial_control", "only a die path (kind = \"die\") has an axial control"));
        }
        let rate = one_of(
            &c,
            ("path.axial_strain_rate_per_s", p.axial_strain_rate_per_s),
            ("path.axial_strain_rate_schedule", &p.axial_strain_rate_schedule),
            false,
            "rate",
        )?;
        if rate.is_some() && !(p.kind == PathKind::Die && axial == AxialControl::StrainRate) {
            return Err(c.invalid("path.axial_strain_rate_per_s", "needs kind = \"die\" and axial_control = \"strain_rate\""));
        }
        let takes_pressure =
            matches!(p.kind, PathKind::Hydrostatic | PathKind::Forging) || (p.kind == PathKind::Die && axial == AxialControl::Stress);
        let pressure = match (takes_pressure, pressure) {
            (true, Some(s)) => Some(s),
            (true, None) => {
                return Err(missing("path.pressure_pa", "the pressure in Pa (compression positive), or path.pressure_schedule"))
            }
            (false, Some(s)) if !s.knots().iter().all(|k| k.1 == 0.0) => {
                return Err(c.invalid("path.pressure_pa", format!("a {:?} path takes no pressure", p.kind).to_lowercase()));
            }
            (false, _) => None,
        };
        let loading = match (p.kind, axial) {
            (PathKind::Free, _) => Loading::free(temperature),
            (PathKind::Film, _) => Loading::film(temperature),
            (PathKind::Hydrostatic, _) => Loading::hydrostatic(pressure.clone().expect("checked"), temperature),
            (PathKind::Forging, _) => Loading::forging(pressure.clone().expect("checked"), temperature),
            (PathKind::Die, AxialControl::Stress) => Loading::die(pressure.clone().expect("checked"), temperature),
            (PathKind::Die, AxialControl::StrainRate) => Loading::die_strain_rate(
                rate.ok_or_else(|| {
                    missing(
                        "path.axial_strain_rate_per_s",
                        "the axial strain rate in 1/s (negative compacts), or path.axial_strain_rate_schedule",
                    )
                })?,
                temperature,
            ),
        };

        let mut settings = Settings::new(end / 1000.0);
        if let Some(dt) = f.solver.time_step_s {
            settings.time_step_s = c.range("solver.time_step_s", dt, Some((0.0, false)), Some((end, true)))?;
        }
        if let Some(th) = f.solver.theta {
            settings.theta = c.range("solver.theta", th, Some((0.5, true)), Some((1.0, true)))?;
        }
        let every = f.output.every.unwrap_or(1);
        if every == 0 {
            return Err(c.invalid("output.every", "0: expected a positive number of steps between output rows"));
        }
        settings.record_every = every;
        if end / settings.time_step_s > crate::point::MAX_STEPS {
            return Err(c.invalid(
                "solver.time_step_s",
                format!(
                    "{} s over path.end_time_s = {end} s is {:.3e} steps, more than {:e}: take a longer step",
                    settings.time_step_s,
                    end / settings.time_step_s,
                    crate::point::MAX_STEPS
                ),
            ));
        }
        Ok(Case {
            file: file.to_path_buf(),
            kind: p.kind,
            axial,
            moduli,
            skorokhod,
            elasticity,
            thermal_expansion_per_k: alpha,
            loading,
            pressure,
            initial_relative_density: rho0,
            end_time_s: end,
            settings,
            output_directory: f.output.directory.clone(),
            every,
        })
    }

    pub fn run(&self) -> Result<Vec<Record>, SolveError> {
        let model =
            Model { moduli: self.moduli.as_ref(), elasticity: self.elasticity, thermal_expansion_per_k: self.thermal_expansion_per_k };
        model.simulate(&self.loading, self.initial_relative_density, self.end_time_s, &self.settings)
    }

    /// Skorokhod's closed-form final density (viscous limit), where one applies: a Skorokhod
    /// material at constant temperature and pressure, stress-controlled axially.
    pub fn closed_form_final_density(&self) -> Option<f64> {
        let s = self.skorokhod?;
        if !self.loading.temperature_k.is_constant() || self.axial == AxialControl::StrainRate {
            return None;
        }
        let p = match &self.pressure {
            Some(p) if p.is_constant() => p.knots()[0].1,
            Some(_) => return None,
            None => 0.0,
        };
        if p < 0.0 {
            return None;
        }
        let e = SkorokhodConst { eta0_pa_s: s.eta0(self.loading.temperature_k.eval(0.0)), k_pa: s.k_pa };
        let (r0, t) = (self.initial_relative_density, self.end_time_s);
        Some(match self.kind {
            PathKind::Free => e.free(r0, t),
            PathKind::Film => e.film(r0, t),
            PathKind::Hydrostatic => e.hydrostatic(r0, p, t),
            PathKind::Forging => e.forging(r0, p, t),
            PathKind::Die => e.die(r0, p, t),
        })
    }

    /// Writes `macro.csv`, `density.{png,svg}`, `stress.{png,svg}` and `summary.json` into
    /// `dir`; returns the summary.
    pub fn write_outputs(&self, records: &[Record], dir: &Path) -> Result<serde_json::Value, InputError> {
        let mut t = Table::new([
            "time_s",
            "temperature_k",
            "relative_density",
            "sigma_z_pa",
            "sigma_r_pa",
            "sigma_theta_pa",
            "sigma_m_pa",
            "sigma_sint_pa",
            "eps_z",
            "eps_r",
            "eps_v_z",
            "eps_v_r",
            "eps_el_z",
            "eps_el_r",
            "eps_th",
            "height_ratio",
            "eta_s_pa_s",
            "eta_v_pa_s",
            "densification_rate_per_s",
        ]);
        // the run kept every `output.every`-th step and the last (thinned further above
        // point::MAX_RECORDS states)
        for r in records {
            t.push(vec![
                r.time_s,
                r.temperature_k,
                r.relative_density,
                r.stress_pa[0],
                r.stress_pa[1],
                r.stress_pa[2],
                r.mean_stress_pa(),
                r.moduli.sigma_sint_pa,
                r.strain[0],
                r.strain[1],
                r.viscous_strain[0],
                r.viscous_strain[1],
                r.elastic_strain[0],
                r.elastic_strain[1],
                r.thermal_strain,
                r.height_ratio(),
                r.moduli.eta_s_pa_s,
                r.moduli.eta_v_pa_s,
                r.densification_rate_per_s(),
            ]);
        }
        let csv = dir.join("macro.csv");
        t.write_csv(&csv)?;
        let minutes = |f: &dyn Fn(&Record) -> f64| records.iter().map(|r| (r.time_s / 60.0, f(r))).collect::<Vec<_>>();
        let kind = format!("{:?}", self.kind).to_lowercase();
        let mut fd = Figure::new(format!("Relative density, {kind} path"), "time [min]", "relative density [-]");
        fd.add(Series::new("integrator", minutes(&|r| r.relative_density), Style::Line));
        if let (Some(s), true) = (self.skorokhod, self.closed_form_final_density().is_some()) {
            // The closed-form curve of the same case (viscous limit), sampled at the output times.
            let e = SkorokhodConst { eta0_pa_s: s.eta0(self.loading.temperature_k.eval(0.0)), k_pa: s.k_pa };
            let p = self.pressure.as_ref().map_or(0.0, |p| p.knots()[0].1);
            let r0 = self.initial_relative_density;
            let cf = |t: f64| match self.kind {
                PathKind::Free => e.free(r0, t),
                PathKind::Film => e.film(r0, t),
                PathKind::Hydrostatic => e.hydrostatic(r0, p, t),
                PathKind::Forging => e.forging(r0, p, t),
                PathKind::Die => e.die(r0, p, t),
            };
            let pts: Vec<(f64, f64)> = (0..=40).map(|k| self.end_time_s * k as f64 / 40.0).map(|t| (t / 60.0, cf(t))).collect();
            fd.add(Series::new("Skorokhod closed form (viscous limit)", pts, Style::Points));
        }
        let (png_d, svg_d) = fd.save(&dir.join("density"))?;
        let mut fs = Figure::new(format!("Stresses, {kind} path (tension positive)"), "time [min]", "stress [MPa]");
        fs.add(Series::new("σ_z", minutes(&|r| r.stress_pa[0] / 1e6), Style::Line));
        fs.add(Series::new("σ_r = σ_θ", minutes(&|r| r.stress_pa[1] / 1e6), Style::Dashed));
        fs.add(Series::new("σ_sint", minutes(&|r| r.moduli.sigma_sint_pa / 1e6), Style::Line));
        let (png_s, svg_s) = fs.save(&dir.join("stress"))?;
        let last = records.last().expect("a run has at least the initial state");
        let first = records[0];
        let summary = json!({
            "case": self.file,
            "path": kind,
            "axial_control": format!("{:?}", self.axial).to_lowercase(),
            "moduli": self.moduli.describe(),
            "elasticity": self.elasticity,
            "thermal_expansion_per_k": self.thermal_expansion_per_k,
            "settings": self.settings,
            "steps": crate::point::step_count(&self.loading, self.end_time_s, &self.settings),
            "max_iterations": records.iter().map(|r| r.iterations).max().unwrap_or(0),
            "initial_relative_density": first.relative_density,
            "end_time_s": last.time_s,
            "temperature_k": last.temperature_k,
            "relative_density": last.relative_density,
            "closed_form_relative_density": self.closed_form_final_density(),
            "sigma_z_pa": last.stress_pa[0],
            "sigma_r_pa": last.stress_pa[1],
            "sigma_sint_pa": last.moduli.sigma_sint_pa,
            "eps_z": last.strain[0],
            "eps_r": last.strain[1],
            "height_ratio": last.height_ratio(),
            "eta_s_pa_s": last.moduli.eta_s_pa_s,
            "eta_v_pa_s": last.moduli.eta_v_pa_s,
            "files": { "csv": csv, "density_png": png_d, "density_svg": svg_d, "stress_png": png_s, "stress_svg": svg_s,
                       "summary": dir.join("summary.json") },
        });
        sinterscale_core::io::write_json(&dir.join("summary.json"), &summary)?;
        Ok(summary)
    }
}
