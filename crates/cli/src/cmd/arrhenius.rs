//! `sinter arrhenius`: fit D0 and Q to D(T) data, evaluate the law.

use crate::output::Ctx;
use anyhow::{Context, Result};
use clap::Subcommand;
use sinterscale_core::arrhenius::{self, Arrhenius, ArrheniusFit, ArrheniusPoint};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::MaterialCard;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum Cmd {
    #[command(verbatim_doc_comment)]
    /// Fit D(T) = D0 exp(-Q/(R T)) to a CSV table by weighted least squares on ln D vs 1/T.
    ///
    /// The table has a header row with columns temperature_k and d_m2_per_s, and optionally d_err_m2_per_s (the
    /// standard error of D; then the fit is weighted and its errors are absolute). Lines starting
    /// with # are comments. Writes OUT/arrhenius_fit.json and the plot OUT/arrhenius.{png,svg}.
    ///
    /// Example: sinter arrhenius eval --d0 3.66e-7 --q-kj-mol 208 --t-k 1573,1623,1673 --csv gb.csv
    ///          sinter arrhenius fit gb.csv --out fit-gb
    Fit {
        /// CSV file with columns temperature_k, d_m2_per_s[, d_err_m2_per_s] (or the older T_K, D_m2_s, D_err_m2_s).
        data: PathBuf,
        /// Output directory for the plot and the JSON result.
        #[arg(long, default_value = "arrhenius-fit")]
        out: PathBuf,
        /// Label of the data set in the plot.
        #[arg(long, default_value = "data")]
        label: String,
        /// Leave the paper's Table 1 lines out of the plot.
        #[arg(long)]
        no_table1: bool,
    },
    #[command(verbatim_doc_comment)]
    /// Evaluate D(T) for given D0, Q and temperatures.
    ///
    /// Example: sinter arrhenius eval --d0 1.24e-5 --q-kj-mol 213 --t-k 1573,1623,1673
    ///          sinter arrhenius eval --material NiAl --t-k 1673
    Eval {
        /// Pre-exponential factor D0 in m²/s.
        #[arg(long, required_unless_present = "material")]
        d0: Option<f64>,
        /// Activation energy Q in kJ/mol.
        #[arg(long, required_unless_present = "material")]
        q_kj_mol: Option<f64>,
        /// Take D0 and Q from a material card's gb_diffusion instead (a built-in name or a path).
        #[arg(long, conflicts_with_all = ["d0", "q_kj_mol"])]
        material: Option<String>,
        /// Temperatures in K (comma-separated or repeated).
        #[arg(long = "t-k", required = true, value_delimiter = ',', num_args = 1..)]
        t_k: Vec<f64>,
        /// Also write the values as a CSV table (temperature_k, d_m2_per_s), which `fit` reads.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
}

pub fn run(cmd: Cmd, ctx: &Ctx) -> Result<()> {
    match cmd {
        Cmd::Fit { data, out, label, no_table1 } => {
            let points = read_points(&data)?;
            let fit = fit_and_plot(&points, &label, &out, !no_table1).with_context(|| data.display().to_string())?;
            let text = describe_fit(&fit, &label) + &format!("plot: {}\n", out.join("arrhenius.png").display());
            ctx.report(&text, &fit_json(&fit, &label, &out));
        }
        Cmd::Eval { d0, q_kj_mol, material, t_k, csv } => {
            let law = match material {
                Some(m) => MaterialCard::load(&m)?.gb_diffusion.law(),
                None => {
                    let (d0, q) = (d0.expect("clap requires d0"), q_kj_mol.expect("clap requires q"));
                    anyhow::ensure!(d0.is_finite() && d0 > 0.0, "--d0 {d0}: expected a positive D0 in m²/s");
                    anyhow::ensure!(q.is_finite() && q >= 0.0, "--q-kj-mol {q}: expected a non-negative Q in kJ/mol");
                    Arrhenius::from_kj_mol(d0, q)
                }
            };
            for &t in &t_k {
                anyhow::ensure!(t.is_finite() && t > 0.0, "--t-k {t}: expected an absolute temperature > 0 K");
            }
            let mut table = Table::new(["temperature_k", "d_m2_per_s"]);
            let mut text =
                format!("D0 = {:.6e} m²/s, Q = {:.4} kJ/mol\n{:>10}  {:>14}\n", law.d0_m2_s, law.q_kj_mol(), "T [K]", "D [m²/s]");
            for &t in &t_k {
                let d = law.eval(t);
                table.push(vec![t, d]);
                text.push_str(&format!("{t:>10}  {d:>14.6e}\n"));
            }
            if let Some(p) = &csv {
                table.write_csv(p)?;
                text.push_str(&format!("written: {}\n", p.display()));
            }
            let summary = serde_json::json!({
                "d0_m2_s": law.d0_m2_s, "q_kj_mol": law.q_kj_mol(),
                "values": t_k.iter().map(|&t| serde_json::json!({"t_k": t, "d_m2_s": law.eval(t)})).collect::<Vec<_>>(),
                "csv": csv,
            });
            ctx.report(&text, &summary);
        }
    }
    Ok(())
}

/// Reads temperature_k, d_m2_per_s[, d_err_m2_per_s] points (every row checked, errors name the line).
pub fn read_points(path: &Path) -> Result<Vec<ArrheniusPoint>> {
    Ok(arrhenius::read_points(path)?)
}

/// Fits, writes OUT/arrhenius_fit.json and OUT/arrhenius.{png,svg}.
pub fn fit_and_plot(points: &[ArrheniusPoint], label: &str, out: &Path, table1: bool) -> Result<ArrheniusFit> {
    let fit = arrhenius::fit(points).with_context(|| format!("fitting data set `{label}`"))?;
    write_json(&out.join("arrhenius_fit.json"), &fit_json(&fit, label, out))?;
    let (tmin, tmax) = points.iter().fold((f64::INFINITY, 0f64), |(a, b), p| (a.min(p.t_k), b.max(p.t_k)));
    let pad = ((tmax - tmin) * 0.1).max(10.0);
    let fig = arrhenius::figure(
        "Arrhenius plot",
        &[(label.to_string(), points.to_vec())],
        &[(format!("fit: D0={:.3e} m²/s, Q={:.1} kJ/mol", fit.law.d0_m2_s, fit.law.q_kj_mol()), fit.law)],
        table1,
        (tmin - pad, tmax + pad),
    );
    fig.save(&out.join("arrhenius"))?;
    Ok(fit)
}

pub fn describe_fit(fit: &ArrheniusFit, label: &str) -> String {
    format!(
        "{label}: {} points{}\n  D0 = {:.6e} ± {:.3e} m²/s  (ln D0 = {:.6} ± {:.4})\n  Q  = {:.4} ± {:.4} kJ/mol\n  corr(ln D0, Q) = {:.4}, {} = {:.4}\n",
        fit.points,
        if fit.weighted { ", weighted by D_err" } else { "" },
        fit.law.d0_m2_s,
        fit.d0_se_m2_s,
        fit.law.d0_m2_s.ln(),
        fit.ln_d0_se,
        fit.law.q_kj_mol(),
        fit.q_se_j_mol / 1e3,
        fit.correlation,
        if fit.weighted { "reduced chi2" } else { "residual variance" },
        fit.reduced_chi2
    )
}

pub fn fit_json(fit: &ArrheniusFit, label: &str, out: &Path) -> serde_json::Value {
    serde_json::json!({
        "label": label,
        "points": fit.points,
        "weighted": fit.weighted,
        "d0_m2_s": fit.law.d0_m2_s,
        "d0_se_m2_s": fit.d0_se_m2_s,
        "ln_d0_se": fit.ln_d0_se,
        "q_kj_mol": fit.law.q_kj_mol(),
        "q_se_kj_mol": fit.q_se_j_mol / 1e3,
        "covariance_ln_d0_q_j_mol": fit.covariance_ln_d0_q,
        "correlation": fit.correlation,
        "reduced_chi2": fit.reduced_chi2,
        "plot_png": out.join("arrhenius.png"),
        "plot_svg": out.join("arrhenius.svg"),
    })
}
