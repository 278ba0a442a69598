//! The moduli table in the continuum: the file of [`sinterscale_core::moduli_table`] (its
//! format, provenance and rows are core's, shared with the DEM side that writes it) with its
//! fitted forms resolved (the file's `[fit]`, or fitted here with [`fit_moduli`]), and
//! [`TabulatedModuli`], the moduli source that interpolates it. Full description:
//! docs/continuum.md.

use crate::moduli::{fit_moduli, Moduli, ModuliFit, ModuliSample, ModuliSource, Pchip, TemperatureScaling};
use serde::{Deserialize, Serialize};
use sinterscale_core::config::Checker;
use sinterscale_core::error::InputError;
pub use sinterscale_core::material::SourceKind;
use sinterscale_core::moduli_table::{check_fit, ModuliTableFile};
pub use sinterscale_core::moduli_table::{Provenance, COLUMNS, FORMAT, FORMAT_VERSION};
use std::path::Path;

/// A moduli table in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct ModuliTable {
    /// The temperature the samples were obtained at, K.
    pub reference_temperature_k: f64,
    pub provenance: Provenance,
    /// Sorted by strictly increasing relative density.
    pub samples: Vec<ModuliSample>,
    /// Fitted forms: from the file's `[fit]`, or fitted on reading.
    pub fit: ModuliFit,
}

impl ModuliTable {
    /// A table from samples (sorted here), fitting the forms with [`fit_moduli`].
    pub fn from_samples(reference_temperature_k: f64, provenance: Provenance, mut samples: Vec<ModuliSample>) -> Result<Self, String> {
        samples.sort_by(|a, b| a.relative_density.total_cmp(&b.relative_density));
        let fit = fit_moduli(&samples).map_err(|e| e.to_string())?;
        let t = ModuliTable { reference_temperature_k, provenance, samples, fit };
        t.file().check().map_err(|(_, m)| m)?;
        Ok(t)
    }

    /// The table as its file's content.
    pub fn file(&self) -> ModuliTableFile {
        ModuliTableFile {
            reference_temperature_k: self.reference_temperature_k,
            provenance: self.provenance.clone(),
            samples: self.samples.clone(),
            fit: Some(self.fit),
        }
    }

    /// The file text (TOML header as `# ` lines, then the CSV).
    pub fn to_text(&self) -> String {
        self.file().to_text()
    }

    /// Writes the table (the CSV and its sidecar `STEM.meta.toml`), each atomically.
    pub fn write(&self, path: &Path) -> Result<(), InputError> {
        self.file().write(path)
    }

    /// Reads a table (the CSV and its sidecar `STEM.meta.toml`, or the one-file form); without
    /// a `[fit]` in the header, the forms are fitted to the rows.
    pub fn read(path: &Path) -> Result<Self, InputError> {
        Self::from_file(ModuliTableFile::read(path)?, path)
    }

    /// Parses the one-file form (errors name the file and the line or key); without a `[fit]`
    /// in the header, the forms are fitted to the rows.
    pub fn parse(text: &str, file: &Path) -> Result<Self, InputError> {
        Self::from_file(ModuliTableFile::parse(text, file)?, file)
    }

    fn from_file(f: ModuliTableFile, file: &Path) -> Result<Self, InputError> {
        let c = Checker::new(file);
        let fit = match f.fit {
            Some(fit) => fit,
            None => {
                let fit = fit_moduli(&f.samples)
                    .map_err(|e| c.invalid("fit", format!("no [fit] in the header and the samples cannot be fitted: {e}")))?;
                check_fit(&fit).map_err(|message| InputError::File { file: file.to_path_buf(), message })?;
                fit
            }
        };
        Ok(ModuliTable { reference_temperature_k: f.reference_temperature_k, provenance: f.provenance, samples: f.samples, fit })
    }

    /// Relative-density range of the samples.
    pub fn range(&self) -> (f64, f64) {
        (self.samples[0].relative_density, self.samples[self.samples.len() - 1].relative_density)
    }
}

/// How a [`TabulatedModuli`] evaluates between and beyond the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Monotone cubic (PCHIP) through ln η_s, ln η_v and σ_sint against x = −ln(1 − ρ)
    /// (in which ψ-forms are nearly straight) inside the sample range;
    /// outside it, the fitted form scaled to meet the end sample (continuous, and monotone
    /// wherever the fitted form is).
    Pchip,
    /// The fitted forms everywhere.
    Fit,
}

/// The interpolation abscissa x = −ln(1 − ρ), increasing with ρ.
fn porosity_coordinate(rho: f64) -> f64 {
    -(1.0 - rho).ln()
}

/// Moduli from a table, scaled in temperature from its reference temperature.
#[derive(Debug, Clone)]
pub struct TabulatedModuli {
    pub table: ModuliTable,
    pub interpolation: Interpolation,
    /// Scaling of the viscosities; its reference temperature should be the table's.
    pub scaling: TemperatureScaling,
    ln_eta_s: Pchip,
    ln_eta_v: Pchip,
    sigma: Pchip,
}

impl TabulatedModuli {
    pub fn new(table: ModuliTable, interpolation: Interpolation, scaling: TemperatureScaling) -> Self {
        let x: Vec<f64> = table.samples.iter().map(|s| porosity_coordinate(s.relative_density)).collect();
        let ln_eta_s = Pchip::new(x.clone(), table.samples.iter().map(|s| s.eta_s_pa_s.ln()).collect());
        let ln_eta_v = Pchip::new(x.clone(), table.samples.iter().map(|s| s.eta_v_pa_s.ln()).collect());
        let sigma = Pchip::new(x, table.samples.iter().map(|s| s.sigma_sint_pa).collect());
        TabulatedModuli { table, interpolation, scaling, ln_eta_s, ln_eta_v, sigma }
    }

    /// The moduli at the reference temperature.
    pub fn at_reference(&self, rho: f64) -> Moduli {
        let fit = &self.table.fit;
        match self.interpolation {
            Interpolation::Fit => fit.moduli(rho),
            Interpolation::Pchip => {
                let (lo, hi) = self.table.range();
                if rho < lo || rho > hi {
                    let end = if rho < lo { lo } else { hi };
                    let at = |p: &Pchip| p.eval(porosity_coordinate(end));
                    let (s_end, v_end, k_end) = (at(&self.ln_eta_s).exp(), at(&self.ln_eta_v).exp(), at(&self.sigma));
                    Moduli {
                        eta_s_pa_s: s_end * fit.eta_s.eval(rho) / fit.eta_s.eval(end),
                        eta_v_pa_s: v_end * fit.eta_v.eval(rho) / fit.eta_v.eval(end),
                        sigma_sint_pa: k_end * fit.sigma_sint.eval(rho) / fit.sigma_sint.eval(end),
                    }
                } else {
                    let x = porosity_coordinate(rho);
                    Moduli {
                        eta_s_pa_s: self.ln_eta_s.eval(x).exp(),
                        eta_v_pa_s: self.ln_eta_v.eval(x).exp(),
                        sigma_sint_pa: self.sigma.eval(x),
                    }
                }
            }
        }
    }
}

impl ModuliSource for TabulatedModuli {
    fn moduli(&self, rho: f64, t_k: f64) -> Moduli {
        let m = self.at_reference(rho);
        let f = self.scaling.factor(t_k);
        Moduli { eta_s_pa_s: m.eta_s_pa_s * f, eta_v_pa_s: m.eta_v_pa_s * f, sigma_sint_pa: m.sigma_sint_pa }
    }
    fn describe(&self) -> String {
        let (lo, hi) = self.table.range();
        format!(
            "moduli table ({:?}, {} rows, ρ {lo}..{hi}, at {} K; {:?}; {}): {}",
            self.table.provenance.source,
            self.table.samples.len(),
            self.table.reference_temperature_k,
            self.interpolation,
            self.scaling.describe(),
            self.table.provenance.description
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::moduli::Skorokhod;
    use sinterscale_core::io::Table;

    fn skorokhod_table() -> (Skorokhod, ModuliTable) {
        let sk = Skorokhod::new(4e11, 2.0, 4e-6, TemperatureScaling::None);
        let samples = (0..9)
            .map(|i| {
                let r = 0.55 + 0.05 * i as f64;
                let m = sk.moduli(r, 1673.0);
                ModuliSample { relative_density: r, eta_s_pa_s: m.eta_s_pa_s, eta_v_pa_s: m.eta_v_pa_s, sigma_sint_pa: m.sigma_sint_pa }
            })
            .collect();
        let prov = Provenance {
            source: SourceKind::ClosedForm,
            description: "Skorokhod, eta0 = 4e11 Pa s".into(),
            created_by: "test".into(),
            material: "NiAl".into(),
            particle_radius_m: Some(4e-6),
            activation_energy_kj_mol: Some(213.0),
            runs: vec!["none".into()],
            parameters: [("eta0_pa_s".to_string(), toml::Value::Float(4e11))].into_iter().collect(),
        };
        (sk, ModuliTable::from_samples(1673.0, prov, samples).unwrap())
    }

    #[test]
    fn round_trip_is_exact_and_csv_readable() {
        let (_, t) = skorokhod_table();
        let text = t.to_text();
        let back = ModuliTable::parse(&text, Path::new("m.csv")).unwrap();
        assert_eq!(back, t);
        // The data part is a plain CSV for core's reader (comments skipped).
        let plain = Table::parse_csv(&text, Path::new("m.csv"), &COLUMNS, &[]).unwrap();
        assert_eq!(plain.rows.len(), 9);
        // Without [fit], the reader fits; Skorokhod samples give its exponents back.
        let no_fit: String = {
            let start = text.find("# [fit]").unwrap();
            let end = text.find("relative_density,").unwrap();
            format!("{}{}", &text[..start], &text[end..])
        };
        let refit = ModuliTable::parse(&no_fit, Path::new("m.csv")).unwrap();
        assert!((refit.fit.eta_v.e - 1.0).abs() < 1e-9 && (refit.fit.eta_s.b - 2.0).abs() < 1e-9);
    }

    /// Issue 20: what `write` makes is a plain CSV (no `#` line: pandas reads it with its
    /// defaults) with the header in `STEM.meta.toml`; `read` gives the same table back, and a
    /// sidecar with a wrong key is refused naming the sidecar.
    #[test]
    fn written_tables_are_a_plain_csv_and_a_sidecar() {
        let (_, t) = skorokhod_table();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("moduli-table.csv");
        t.write(&p).unwrap();
        let csv = std::fs::read_to_string(&p).unwrap();
        assert!(csv.starts_with("relative_density,eta_s_pa_s,eta_v_pa_s,sigma_sint_pa\n") && !csv.contains('#'), "{csv}");
        let side = dir.path().join("moduli-table.meta.toml");
        assert!(std::fs::read_to_string(&side).unwrap().contains("format = \"sinterscale-moduli-table\""));
        assert_eq!(ModuliTable::read(&p).unwrap(), t);
        let bad = std::fs::read_to_string(&side).unwrap().replace("format_version = 1", "format_version = 1\ncolour = 2");
        std::fs::write(&side, bad).unwrap();
        let e = ModuliTable::read(&p).unwrap_err().to_string();
        assert!(e.contains("moduli-table.meta.toml") && e.contains("colour"), "{e}");
        // without its sidecar, the plain CSV is refused with what is missing
        std::fs::remove_file(&side).unwrap();
        let e = ModuliTable::read(&p).unwrap_err().to_string();
        assert!(e.contains("moduli-table.meta.toml"), "{e}");
    }

    /// Skorokhod's forms are ψ/φ forms, so both interpolations reproduce them inside the range
    /// (PCHIP to its interpolation error) and beyond it (the fitted form is exact here).
    #[test]
    fn tabulated_skorokhod_reproduces_the_closed_form() {
        let (sk, t) = skorokhod_table();
        for interp in [Interpolation::Pchip, Interpolation::Fit] {
            let tm = TabulatedModuli::new(t.clone(), interp, TemperatureScaling::None);
            for k in 0..=40 {
                let r = 0.45 + 0.0125 * k as f64;
                let (a, b) = (tm.moduli(r, 1673.0), sk.moduli(r, 1673.0));
                // PCHIP of ln η against −ln(1−ρ) on a 0.05 grid: measured errors 4e-4 inside,
                // 3e-3 in the last interval (the one-sided end slope); the fitted form is exact.
                let tol = match interp {
                    Interpolation::Fit => 1e-10,
                    _ if r > 0.9 => 5e-3,
                    _ => 1e-3,
                };
                for (x, y) in [(a.eta_s_pa_s, b.eta_s_pa_s), (a.eta_v_pa_s, b.eta_v_pa_s), (a.sigma_sint_pa, b.sigma_sint_pa)] {
                    assert!((x / y - 1.0).abs() < tol, "{interp:?} rho={r}: {x} vs {y}");
                }
            }
        }
    }

    #[test]
    fn bad_tables_name_file_and_line() {
        let (_, t) = skorokhod_table();
        let text = t.to_text();
        let e = ModuliTable::parse(&text.replace("format_version = 1", "format_version = 3"), Path::new("m.csv")).unwrap_err();
        assert!(e.to_string().contains("m.csv") && e.to_string().contains("format_version"), "{e}");
        let e = ModuliTable::parse(&text.replace("reference_temperature_k = 1673.0", "reference_temperature_k = -1.0"), Path::new("m.csv"))
            .unwrap_err();
        assert!(e.to_string().contains("reference_temperature_k") && e.to_string().contains("(0, 100000] K"), "{e}");
        let e = ModuliTable::parse(&text.replace("source = \"closed_form\"", "source = \"guess\""), Path::new("m.csv")).unwrap_err();
        assert_eq!(e.kind(), "invalid", "{e}");
        let e =
            ModuliTable::parse(&text.replace("source = \"closed_form\"", "source = \"dem\"\n# sauce = 1"), Path::new("m.csv")).unwrap_err();
        assert_eq!(e.kind(), "unknown_key", "{e}");
        // Swap two data rows: density no longer increasing, error at the second of them.
        let lines: Vec<&str> = text.lines().collect();
        let h = lines.iter().position(|l| l.starts_with("relative_density")).unwrap();
        let mut swapped = lines.clone();
        swapped.swap(h + 2, h + 3);
        let e = ModuliTable::parse(&swapped.join("\n"), Path::new("m.csv")).unwrap_err();
        assert!(e.to_string().contains(&format!("m.csv:{}", h + 4)) && e.to_string().contains("increase"), "{e}");
        let e = ModuliTable::parse("relative_density,eta_s_pa_s,eta_v_pa_s,sigma_sint_pa\n0.6,1,1,1\n", Path::new("m.csv")).unwrap_err();
        assert!(e.to_string().contains("no header"), "{e}");
    }
}
