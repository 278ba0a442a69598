//! `sinter run`: the multiscale chain on a case. Today its chain is the atomistic stage from the
//! paper's Table 1 (MD diffusivities → Arrhenius fits → material card); the DEM and continuum
//! stages join as they land.

use crate::output::Ctx;
use anyhow::Result;
use sinterscale_core::arrhenius::{self, ArrheniusPoint, PAPER_TEMPERATURES_K, TABLE1};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::MaterialCard;
use std::path::PathBuf;

/// Run the multiscale chain (without CONFIG: the built-in NiAl case of Rojek et al.).
///
/// Example: sinter run
///          sinter run --out runs/nial --json
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Run directory for every stage's files.
    #[arg(long, default_value = "runs/default")]
    pub out: PathBuf,
}

pub fn run(args: Args, ctx: &Ctx) -> Result<()> {
    let out = args.out;
    let card = MaterialCard::builtin("NiAl").expect("built-in card");
    let stage = out.join("01-atomistic");
    let mut text = String::from("stage atomistic: grain-boundary diffusivity of B2 NiAl (Rojek et al., Table 1)\n");
    let mut fits = Vec::new();
    let mut data = Vec::new();
    for row in TABLE1 {
        let pts: Vec<ArrheniusPoint> =
            PAPER_TEMPERATURES_K.iter().map(|&t| ArrheniusPoint { t_k: t, d_m2_s: row.law.eval(t), d_err_m2_s: None }).collect();
        let slug = row.boundary.trim_matches(['[', ']']).to_string();
        let mut table = Table::new(["T_K", "D_m2_s"]);
        for p in &pts {
            table.push(vec![p.t_k, p.d_m2_s]);
        }
        table.write_csv(&stage.join(format!("gb-{slug}.csv")))?;
        let fit = arrhenius::fit(&pts)?;
        text.push_str(&format!(
            "  {:<10} D0 = {:.4e} m²/s (Table 1: {:.3e}), Q = {:.2} kJ/mol (Table 1: {:.0})\n",
            row.boundary,
            fit.law.d0_m2_s,
            row.law.d0_m2_s,
            fit.law.q_kj_mol(),
            row.law.q_kj_mol()
        ));
        fits.push(serde_json::json!({
            "boundary": row.boundary, "d0_m2_s": fit.law.d0_m2_s, "q_kj_mol": fit.law.q_kj_mol(),
            "table1_d0_m2_s": row.law.d0_m2_s, "table1_q_kj_mol": row.law.q_kj_mol(),
        }));
        data.push((row.boundary.to_string(), pts));
    }
    let fig = arrhenius::figure("Grain-boundary diffusion in B2 NiAl", &data, &[], true, (1550.0, 1700.0));
    let (png, _) = fig.save(&stage.join("arrhenius"))?;
    card.write(&stage.join("material-NiAl.toml"))?;
    let avg = card.md_gb_diffusion_average.as_ref().map(|a| a.law()).expect("NiAl card has the Table 1 average");
    text.push_str(&format!(
        "  average used by the DEM before calibration: D0 = {:.3e} m²/s, Q = {:.0} kJ/mol\n  plot: {}\n  material card: {}\n",
        avg.d0_m2_s,
        avg.q_kj_mol(),
        png.display(),
        stage.join("material-NiAl.toml").display()
    ));
    let summary = serde_json::json!({
        "run_dir": out,
        "stages": { "atomistic": { "fits": fits, "plot": png, "material_card": stage.join("material-NiAl.toml") } },
    });
    write_json(&out.join("summary.json"), &summary)?;
    ctx.report(&text, &summary);
    Ok(())
}
