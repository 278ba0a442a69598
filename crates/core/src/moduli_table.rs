//! The moduli-table file and its vocabulary: η_s(ρ), η_v(ρ), σ_sint(ρ) at a reference
//! temperature, with provenance; written by the DEM side (the chain's moduli study), read by the
//! continuum (`sinter macro`, material model "table"). Core owns the format so that neither scale
//! owns the other's input; the fitting of the forms is the continuum's
//! (`sinterscale_continuum::moduli::fit_moduli`).
//!
//!
//! What sinterscale writes: a plain CSV `STEM.csv` (a header row, then numbers: `pandas.read_csv`
//! reads it with its defaults) and its sidecar `STEM.meta.toml`, the TOML header below without
//! the `# ` prefixes. The reader also takes the one-file form, for tables typed by hand: the
//! lines before the column header all start with `# ` and, with that prefix removed, form the
//! TOML header; then comes the CSV:
//!
//! ```text
//! # format = "sinterscale-moduli-table"
//! # format_version = 1
//! # reference_temperature_k = 1673.0
//! # [provenance]
//! # source = "dem"
//! # description = "DEM die runs at 30 MPa, 1751 particles, moving window of 20 samples"
//! # created_by = "sinter moduli 0.1.0"
//! # material = "NiAl"
//! # particle_radius_m = 3.97e-6
//! # activation_energy_kj_mol = 213.0
//! # runs = ["runs/30mpa/densification.csv"]
//! # [provenance.parameters]
//! # pressure_pa = 30e6
//! # [fit]
//! # eta_s = { a = 1.2e12, b = 2.3 }
//! # eta_v = { a = 3.4e11, b = 3.1, e = 1.2 }
//! # sigma_sint = { a = 1.5e6, b = 2.0 }
//! relative_density,eta_s_pa_s,eta_v_pa_s,sigma_sint_pa
//! 0.62,4.1e11,1.2e12,5.7e5
//! ...
//! ```
//!
//! A CSV with a sidecar must not also have a `# ` header (the sidecar is read only for a CSV
//! without one).
//!
//! A free-text remark in the header is a TOML comment, i.e. `# # remark`. Rows: relative
//! density strictly increasing in (0, 1); η_s, η_v > 0; σ_sint ≥ 0. `[fit]` is optional: when
//! present it is used as the table's fitted forms (the writer may have fitted with its own
//! weights); when absent the reader fits with [`fit_moduli`] (then all values must be > 0).
//! Full description: docs/continuum.md.

use crate::config::{parse_toml, Checker};
use crate::error::InputError;
use crate::io::{atomic_write, fmt_num, Table};
use crate::material::SourceKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const FORMAT: &str = "sinterscale-moduli-table";
pub const FORMAT_VERSION: u32 = 1;
pub const COLUMNS: [&str; 4] = ["relative_density", "eta_s_pa_s", "eta_v_pa_s", "sigma_sint_pa"];

/// The three material functions at one state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Moduli {
    /// Shear viscous modulus η_s, Pa·s.
    pub eta_s_pa_s: f64,
    /// Volumetric (bulk) viscous modulus η_v, Pa·s.
    pub eta_v_pa_s: f64,
    /// Sintering stress σ_sint (positive: the powder pulls itself together), Pa.
    pub sigma_sint_pa: f64,
}

/// A fitted form  value(ρ) = a ρ^b / (1 − ρ)^e  (φ = a ρ^b with e = 0; ψ = c ρ^d/(1−ρ)^e).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PowerForm {
    pub a: f64,
    pub b: f64,
    #[serde(default)]
    pub e: f64,
}

impl PowerForm {
    pub fn eval(&self, rho: f64) -> f64 {
        self.a * rho.powf(self.b) / (1.0 - rho).powf(self.e)
    }
    /// True when the form increases with ρ on (0, 1) (b ≥ 0, e ≥ 0, a > 0).
    pub fn is_increasing(&self) -> bool {
        self.a > 0.0 && self.b >= 0.0 && self.e >= 0.0
    }
}

/// One sample of the moduli at a relative density (at the table's reference temperature).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModuliSample {
    pub relative_density: f64,
    pub eta_s_pa_s: f64,
    pub eta_v_pa_s: f64,
    pub sigma_sint_pa: f64,
}

/// The fitted forms of a moduli table with their quality.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuliFit {
    /// η_s = a ρ^b (Pa·s).
    pub eta_s: PowerForm,
    /// η_v = a ρ^b / (1−ρ)^e (Pa·s).
    pub eta_v: PowerForm,
    /// σ_sint = a ρ^b (Pa).
    pub sigma_sint: PowerForm,
    /// Root-mean-square residual of ln(value) for η_s, η_v, σ_sint.
    #[serde(default)]
    pub rms_log_residual: [f64; 3],
}

impl ModuliFit {
    pub fn moduli(&self, rho: f64) -> Moduli {
        Moduli { eta_s_pa_s: self.eta_s.eval(rho), eta_v_pa_s: self.eta_v.eval(rho), sigma_sint_pa: self.sigma_sint.eval(rho) }
    }
}

/// Where the moduli come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// `dem`, `closed_form`, `measurement` (or `experiment`), `user`, or any other [`SourceKind`].
    pub source: SourceKind,
    /// What was run or measured, in words.
    pub description: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub created_by: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub material: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particle_radius_m: Option<f64>,
    /// Activation energy of the diffusivity behind the moduli; the default Q for temperature scaling.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation_energy_kj_mol: Option<f64>,
    /// The input files or run directories the table was made from.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub runs: Vec<String>,
    /// Any further settings worth keeping (pressures, window length, mass scaling…).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameters: BTreeMap<String, toml::Value>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    format: String,
    format_version: u32,
    reference_temperature_k: f64,
    provenance: Provenance,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fit: Option<ModuliFit>,
}

/// The content of a moduli-table file; `fit` is the header's optional `[fit]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ModuliTableFile {
    /// The temperature the samples were obtained at, K.
    pub reference_temperature_k: f64,
    pub provenance: Provenance,
    /// By strictly increasing relative density.
    pub samples: Vec<ModuliSample>,
    pub fit: Option<ModuliFit>,
}

impl ModuliTableFile {
    fn header(&self) -> Header {
        Header {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            reference_temperature_k: self.reference_temperature_k,
            provenance: self.provenance.clone(),
            fit: self.fit,
        }
    }

    /// The header as TOML: what the sidecar `STEM.meta.toml` holds.
    pub fn header_toml(&self) -> String {
        toml::to_string(&self.header()).expect("a moduli-table header always serialises")
    }

    /// The samples as a plain CSV (a header row, then numbers): `pandas.read_csv` reads it.
    pub fn csv_text(&self) -> String {
        let mut s = COLUMNS.join(",");
        s.push('\n');
        for r in &self.samples {
            let cells = [r.relative_density, r.eta_s_pa_s, r.eta_v_pa_s, r.sigma_sint_pa].map(fmt_num);
            s.push_str(&cells.join(","));
            s.push('\n');
        }
        s
    }

    /// The one-file form (TOML header as `# ` lines, then the CSV), which [`Self::parse`] reads:
    /// for a table typed by hand or sent as one file.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        for line in self.header_toml().lines() {
            if line.is_empty() {
                s.push_str("#\n");
            } else {
                s.push_str("# ");
                s.push_str(line);
                s.push('\n');
            }
        }
        s.push_str(&self.csv_text());
        s
    }

    /// Writes `PATH` (the plain CSV) and its sidecar `STEM.meta.toml` (the header), each
    /// atomically; the sidecar first, so that a CSV never stands without its header.
    pub fn write(&self, path: &Path) -> Result<(), InputError> {
        atomic_write(&crate::io::sidecar_path(path), self.header_toml().as_bytes())?;
        atomic_write(path, self.csv_text().as_bytes())
    }

    /// Reads a table: `PATH` with its sidecar `STEM.meta.toml` when there is one (what
    /// [`Self::write`] makes), else the one-file form with the `# ` header.
    pub fn read(path: &Path) -> Result<Self, InputError> {
        let read = |p: &Path| std::fs::read_to_string(p).map_err(|source| InputError::Read { path: p.to_path_buf(), source });
        let text = read(path)?;
        let sidecar = crate::io::sidecar_path(path);
        if sidecar.is_file() && !text.trim_start().starts_with('#') {
            let header: Header = parse_toml(&read(&sidecar)?, &sidecar)?;
            return Self::from_parts(header, &sidecar, &text, path);
        }
        Self::parse(&text, path)
    }

    /// Parses the one-file form; errors name the file and the line or key.
    pub fn parse(text: &str, file: &Path) -> Result<Self, InputError> {
        let mut header_text = String::new();
        for (i, line) in text.lines().enumerate() {
            let t = line.trim_start();
            if t.is_empty() {
                header_text.push('\n');
                continue;
            }
            let Some(rest) = t.strip_prefix('#') else { break };
            if !(rest.is_empty() || rest.starts_with(' ')) {
                return Err(InputError::Table {
                    file: file.to_path_buf(),
                    line: i + 1,
                    message: "header lines must start with `# ` followed by TOML (a remark is `# # …`)".into(),
                });
            }
            header_text.push_str(rest.strip_prefix(' ').unwrap_or(rest));
            header_text.push('\n');
        }
        if header_text.trim().is_empty() {
            return Err(InputError::File {
                file: file.to_path_buf(),
                message: format!(
                    "no header: a moduli table has its header in `{}` beside it, or starts with `# format = \"{FORMAT}\"` and the other `# ` header lines",
                    crate::io::sidecar_path(file).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
                ),
            });
        }
        let header: Header = parse_toml(&header_text, file)?;
        Self::from_parts(header, file, text, file)
    }

    /// The header (read from `header_file`) and the CSV text of `file`, checked.
    fn from_parts(header: Header, header_file: &Path, text: &str, file: &Path) -> Result<Self, InputError> {
        let c = Checker::new(header_file);
        if header.format != FORMAT {
            return Err(c.invalid("format", format!("\"{}\" is not a moduli table; expected \"{FORMAT}\"", header.format)));
        }
        if header.format_version != FORMAT_VERSION {
            return Err(
                c.invalid("format_version", format!("version {} is not supported; expected {FORMAT_VERSION}", header.format_version))
            );
        }
        c.temperature("reference_temperature_k", header.reference_temperature_k)?;
        if let Some(r) = header.provenance.particle_radius_m {
            c.positive("provenance.particle_radius_m", r)?;
        }
        if let Some(q) = header.provenance.activation_energy_kj_mol {
            c.non_negative("provenance.activation_energy_kj_mol", q)?;
        }
        let table = Table::parse_csv(text, file, &COLUMNS, &[])?;
        let col = |n: &str| table.column_index(n).expect("required column");
        let (ir, is, iv, ik) = (col(COLUMNS[0]), col(COLUMNS[1]), col(COLUMNS[2]), col(COLUMNS[3]));
        let samples: Vec<ModuliSample> = table
            .rows
            .iter()
            .map(|r| ModuliSample { relative_density: r[ir], eta_s_pa_s: r[is], eta_v_pa_s: r[iv], sigma_sint_pa: r[ik] })
            .collect();
        // Data line numbers, for messages: the non-comment, non-blank lines after the header row.
        let data_lines: Vec<usize> = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .map(|(i, _)| i + 1)
            .skip(1)
            .collect();
        let f = ModuliTableFile {
            reference_temperature_k: header.reference_temperature_k,
            provenance: header.provenance,
            samples,
            fit: header.fit,
        };
        f.check().map_err(|(row, message)| match row {
            Some(r) => InputError::Table { file: file.to_path_buf(), line: data_lines.get(r).copied().unwrap_or(0), message },
            None => InputError::File { file: file.to_path_buf(), message },
        })?;
        Ok(f)
    }

    /// Row-level checks, then the `[fit]` if there is one: (row index, message).
    pub fn check(&self) -> Result<(), (Option<usize>, String)> {
        if self.samples.len() < 2 {
            return Err((None, format!("a moduli table needs at least 2 rows, got {}", self.samples.len())));
        }
        for (i, s) in self.samples.iter().enumerate() {
            if !(s.relative_density > 0.0 && s.relative_density < 1.0) {
                return Err((Some(i), format!("relative_density {} is not in (0, 1)", s.relative_density)));
            }
            if i > 0 && s.relative_density <= self.samples[i - 1].relative_density {
                return Err((
                    Some(i),
                    format!(
                        "relative_density must increase strictly: {} after {}",
                        s.relative_density,
                        self.samples[i - 1].relative_density
                    ),
                ));
            }
            if !(s.eta_s_pa_s > 0.0 && s.eta_v_pa_s > 0.0) {
                return Err((Some(i), format!("eta_s_pa_s = {} and eta_v_pa_s = {} must be > 0", s.eta_s_pa_s, s.eta_v_pa_s)));
            }
            if s.sigma_sint_pa < 0.0 {
                return Err((Some(i), format!("sigma_sint_pa = {} must be >= 0", s.sigma_sint_pa)));
            }
        }
        if let Some(fit) = &self.fit {
            check_fit(fit).map_err(|m| (None, m))?;
        }
        Ok(())
    }
}

/// The fitted forms must be usable: a > 0, b and e finite.
pub fn check_fit(fit: &ModuliFit) -> Result<(), String> {
    for (name, f) in [("eta_s", fit.eta_s), ("eta_v", fit.eta_v), ("sigma_sint", fit.sigma_sint)] {
        if !(f.a.is_finite() && f.a > 0.0 && f.b.is_finite() && f.e.is_finite()) {
            return Err(format!("fit.{name} = {f:?}: a must be > 0 and b, e finite"));
        }
    }
    Ok(())
}
