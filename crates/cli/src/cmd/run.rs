//! `sinter run`: the multiscale chain on a case (without CONFIG: the built-in NiAl case of
//! Rojek et al.). Stages, in order: atomistic diffusion → (DEM and continuum stages as they
//! land). Each stage writes into RUN/NN-stage/ and is reused when its inputs are unchanged.

use crate::chain::report::Report;
use crate::chain::{code_version, file_hash, Pipeline, Selection, StageStatus};
use crate::output::Ctx;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use sinterscale_core::arrhenius::{self, ArrheniusPoint, PAPER_TEMPERATURES_K};
use sinterscale_core::config::{parse_toml, Checker};
use sinterscale_core::io::{write_json, Table};
use sinterscale_core::material::{MaterialCard, SourceKind};
use std::path::{Path, PathBuf};

/// Run the multiscale chain (without CONFIG: the built-in NiAl case of Rojek et al.).
///
/// Stages whose inputs (settings, input files, code version) have not changed since they last
/// ran in the run directory are reused; --force reruns all, --from STAGE reruns STAGE and those
/// after it, --only STAGE runs just that stage (the earlier ones must have run). Writes
/// RUN/provenance.json, RUN/report.md and RUN/report.html.
///
/// Example: sinter run
///          sinter run my-case.toml --out runs/my-case --from atomistic --json
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The case (TOML); without it, the built-in NiAl case.
    pub config: Option<PathBuf>,
    /// Run directory for every stage's files.
    #[arg(long, default_value = "runs/default")]
    pub out: PathBuf,
    /// Rerun every stage even if its inputs are unchanged.
    #[arg(long)]
    pub force: bool,
    /// Rerun from this stage on.
    #[arg(long, value_name = "STAGE")]
    pub from: Option<String>,
    /// Run only this stage (earlier stages must have run in the run directory).
    #[arg(long, value_name = "STAGE", conflicts_with = "from")]
    pub only: Option<String>,
}

/// The chain's case file. Every section is optional; missing ones take the built-in NiAl case.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ChainConfig {
    #[serde(default)]
    pub case: CaseConfig,
    #[serde(default)]
    pub atomistic: AtomisticConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseConfig {
    /// Case name, used in the report.
    #[serde(default = "default_name")]
    pub name: String,
    /// A built-in material (NiAl) or the path of a material card.
    #[serde(default = "default_material")]
    pub material: String,
    /// Master seed; every stage derives its own from it.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

impl Default for CaseConfig {
    fn default() -> Self {
        CaseConfig { name: default_name(), material: default_material(), seed: default_seed() }
    }
}

fn default_name() -> String {
    "NiAl, Rojek et al.".into()
}
fn default_material() -> String {
    "NiAl".into()
}
fn default_seed() -> u64 {
    2016
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtomisticConfig {
    /// Temperatures of the diffusion study, K.
    #[serde(default = "default_temperatures")]
    pub temperatures_k: Vec<f64>,
}

impl Default for AtomisticConfig {
    fn default() -> Self {
        AtomisticConfig { temperatures_k: default_temperatures() }
    }
}

fn default_temperatures() -> Vec<f64> {
    PAPER_TEMPERATURES_K.to_vec()
}

const STAGES: [&str; 1] = ["atomistic"];

fn load_config(path: Option<&Path>) -> Result<(ChainConfig, String)> {
    let Some(p) = path else {
        return Ok((ChainConfig::default(), String::from("# built-in default case\n")));
    };
    let text = std::fs::read_to_string(p).map_err(|source| sinterscale_core::InputError::Read { path: p.to_path_buf(), source })?;
    let cfg: ChainConfig = parse_toml(&text, p)?;
    let c = Checker::new(p);
    if cfg.atomistic.temperatures_k.len() < 2 {
        return Err(c.invalid("atomistic.temperatures_k", "an Arrhenius fit needs at least 2 temperatures").into());
    }
    for (i, t) in cfg.atomistic.temperatures_k.iter().enumerate() {
        c.temperature(&format!("atomistic.temperatures_k[{i}]"), *t)?;
    }
    Ok((cfg, text))
}

pub fn run(args: Args, ctx: &Ctx) -> Result<()> {
    let (cfg, config_text) = load_config(args.config.as_deref())?;
    let card = MaterialCard::load(&cfg.case.material)?;
    let out = args.out.clone();
    let mut pipe =
        Pipeline::new(out.clone(), STAGES.to_vec(), Selection { force: args.force, from: args.from.clone(), only: args.only.clone() })?;
    pipe.quiet = ctx.json;
    let card_file = args.config.as_ref().and_then(|_| Path::new(&cfg.case.material).exists().then(|| PathBuf::from(&cfg.case.material)));
    let mut sources: Vec<serde_json::Value> = card
        .quantities()
        .iter()
        .map(|(k, q)| serde_json::json!({"key": k, "value": q.value, "unit": q.unit, "source": q.source, "reference": q.reference}))
        .collect();

    // Stage 1: atomistic diffusion. The MD study needs a potential and the MD engine's diffusion
    // driver; until it runs here, the stage uses the material card's MD values (Table 1).
    let atomistic = pipe.stage("atomistic", &serde_json::json!({"config": cfg.atomistic, "material": card.to_toml()}), &[], |dir| {
        atomistic_from_card(&card, &cfg.atomistic.temperatures_k, dir)
    })?;
    sources.push(serde_json::json!({
        "key": "gb diffusivity (atomistic stage)",
        "source": atomistic["source"], "reference": atomistic["source_note"],
    }));

    // Provenance and report.
    let mut input_files = serde_json::Map::new();
    if let Some(p) = &args.config {
        input_files.insert(p.display().to_string(), file_hash(p)?.into());
    }
    if let Some(p) = &card_file {
        input_files.insert(p.display().to_string(), file_hash(p)?.into());
    }
    let stages: Vec<serde_json::Value> = pipe
        .records
        .iter()
        .map(|r| serde_json::json!({"name": r.name, "dir": r.dir, "status": r.status, "wall_s": r.wall_s, "inputs_hash": r.inputs_hash, "code_version": r.code_version}))
        .collect();
    let provenance = serde_json::json!({
        "code_version": code_version(),
        "config_file": args.config,
        "config_text": config_text,
        "config": cfg,
        "input_files_sha256": input_files,
        "seeds": {"case": cfg.case.seed},
        "values": sources,
        "stages": stages,
    });
    write_json(&out.join("provenance.json"), &provenance)?;
    let report = build_report(&cfg, &card, &pipe)?;
    let (md, html) = report.write(&out)?;

    let mut text = String::new();
    for r in &pipe.records {
        text.push_str(&format!(
            "stage {:<12} {:<7} {:>8.2} s  {}\n",
            r.name,
            if r.status == StageStatus::Ran { "ran" } else { "reused" },
            r.wall_s,
            r.dir.display()
        ));
    }
    text.push_str(&format!("\n{}", atomistic["text"].as_str().unwrap_or("")));
    text.push_str(&format!(
        "\nreport: {}\n        {}\nprovenance: {}\n",
        html.display(),
        md.display(),
        out.join("provenance.json").display()
    ));
    let summary = serde_json::json!({
        "run_dir": out,
        "report_html": html, "report_md": md, "provenance": out.join("provenance.json"),
        "stages": pipe.records.iter().map(|r| serde_json::json!({"name": r.name, "status": r.status, "wall_s": r.wall_s, "summary": r.summary})).collect::<Vec<_>>(),
    });
    ctx.report(&text, &summary);
    Ok(())
}

/// The atomistic stage from the card's per-boundary MD laws (the paper's Table 1): D(T) at the
/// study temperatures, an Arrhenius fit per boundary (which returns the card's D0 and Q), the
/// Arrhenius plot, and the card itself.
fn atomistic_from_card(card: &MaterialCard, temps: &[f64], dir: &Path) -> Result<serde_json::Value> {
    let mut text = String::from("atomistic: grain-boundary diffusivity from the material card's MD values (Table 1 of Rojek et al.)\n");
    let mut fits = Vec::new();
    let mut data = Vec::new();
    for row in &card.md_gb_diffusion {
        let law = row.law();
        let pts: Vec<ArrheniusPoint> = temps.iter().map(|&t| ArrheniusPoint { t_k: t, d_m2_s: law.eval(t), d_err_m2_s: None }).collect();
        let slug = row.boundary.trim_matches(['[', ']']).to_string();
        let mut table = Table::new(["T_K", "D_m2_s"]);
        for p in &pts {
            table.push(vec![p.t_k, p.d_m2_s]);
        }
        table.write_csv(&dir.join(format!("gb-{slug}.csv")))?;
        let fit = arrhenius::fit(&pts)?;
        text.push_str(&format!("  {:<10} D0 = {:.4e} m²/s, Q = {:.2} kJ/mol\n", row.boundary, fit.law.d0_m2_s, fit.law.q_kj_mol()));
        fits.push(serde_json::json!({"boundary": row.boundary, "d0_m2_s": fit.law.d0_m2_s, "q_kj_mol": fit.law.q_kj_mol(), "csv": format!("gb-{slug}.csv")}));
        data.push((row.boundary.clone(), pts));
    }
    let (tmin, tmax) = temps.iter().fold((f64::INFINITY, 0f64), |(a, b), &t| (a.min(t), b.max(t)));
    let fig = arrhenius::figure("Grain-boundary diffusion in B2 NiAl", &data, &[], true, (tmin - 25.0, tmax + 25.0));
    fig.save(&dir.join("arrhenius"))?;
    card.write(&dir.join("material.toml"))?;
    let avg = card.md_gb_diffusion_average.as_ref().map(|a| a.law());
    if let Some(a) = avg {
        text.push_str(&format!(
            "  average (the DEM's start before calibration): D0 = {:.3e} m²/s, Q = {:.0} kJ/mol\n",
            a.d0_m2_s,
            a.q_kj_mol()
        ));
    }
    let source = card.md_gb_diffusion.first().map(|r| r.d0.source).unwrap_or(SourceKind::Default);
    Ok(serde_json::json!({
        "text": text,
        "source": source,
        "source_note": "material card md_gb_diffusion (no MD run in this chain yet)",
        "fits": fits,
        "average": avg.map(|a| serde_json::json!({"d0_m2_s": a.d0_m2_s, "q_kj_mol": a.q_kj_mol()})),
        "figures": [{"title": "Arrhenius plot of grain-boundary diffusion, with the paper's Table 1", "png": "arrhenius.png"}],
        "material_card": "material.toml",
    }))
}

fn build_report(cfg: &ChainConfig, card: &MaterialCard, pipe: &Pipeline) -> Result<Report> {
    let mut r = Report::new(format!("sinterscale run: {}", cfg.case.name));
    r.text(format!(
        "Code version {}. Stages and their wall times are in the table; every parameter with its source at the end.",
        code_version()
    ));
    r.table(
        vec!["stage".into(), "status".into(), "wall [s]".into(), "directory".into()],
        pipe.records
            .iter()
            .map(|s| {
                vec![s.name.clone(), format!("{:?}", s.status).to_lowercase(), format!("{:.2}", s.wall_s), s.dir.display().to_string()]
            })
            .collect(),
    );
    for rec in &pipe.records {
        r.heading(format!("Stage: {}", rec.name));
        if let Some(t) = rec.summary["text"].as_str() {
            r.text(t.to_string());
        }
        if let Some(figs) = rec.summary["figures"].as_array() {
            for f in figs {
                if let (Some(title), Some(png)) = (f["title"].as_str(), f["png"].as_str()) {
                    r.figure(title, rec.dir.join(png));
                }
            }
        }
    }
    r.heading("Parameters and their sources");
    r.table(
        vec!["key".into(), "value".into(), "unit".into(), "source".into(), "reference".into()],
        card.quantities()
            .iter()
            .map(|(k, q)| {
                vec![k.clone(), format!("{}", q.value), q.unit.clone(), format!("{:?}", q.source).to_lowercase(), q.reference.clone()]
            })
            .collect(),
    );
    Ok(r)
}
