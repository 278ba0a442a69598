//! `sinter material`: show and list material cards.

use crate::output::Ctx;
use anyhow::Result;
use clap::Subcommand;
use sinterscale_core::material::{MaterialCard, BUILTIN};

#[derive(Subcommand)]
pub enum Cmd {
    #[command(verbatim_doc_comment)]
    /// Print a material card, every value with its unit and source.
    ///
    /// Example: sinter material show NiAl
    ///          sinter material show my-card.toml --toml > copy.toml
    Show {
        /// A built-in material name (NiAl) or the path to a card file.
        material: String,
        /// Print the card as TOML (a file you can edit and pass back).
        #[arg(long)]
        toml: bool,
    },
    #[command(verbatim_doc_comment)]
    /// List the built-in material cards.
    ///
    /// Example: sinter material list
    List,
}

pub fn run(cmd: Cmd, ctx: &Ctx) -> Result<()> {
    match cmd {
        Cmd::List => {
            let text = BUILTIN.iter().map(|n| format!("{n}\n")).collect::<String>();
            ctx.report(&text, &serde_json::json!({ "builtin": BUILTIN }));
        }
        Cmd::Show { material, toml } => {
            let card = MaterialCard::load(&material)?;
            if toml && !ctx.json {
                match MaterialCard::builtin_text(&material) {
                    Some(t) => print!("{t}"),
                    None => print!("{}", card.to_toml()),
                }
                return Ok(());
            }
            let rows = card.quantities();
            let mut text = format!("{} — {}\n\n", card.name, card.description);
            let w = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(10);
            for (k, q) in &rows {
                let unc = q.uncertainty.map(|u| format!(" ± {u}")).unwrap_or_default();
                text.push_str(&format!("  {k:<w$}  {:>12}{unc} {:<7} [{:?}] {}\n", q.value, q.unit, q.source, q.reference));
            }
            let summary = serde_json::json!({
                "name": card.name,
                "description": card.description,
                "quantities": rows.iter().map(|(k, q)| serde_json::json!({
                    "key": k, "value": q.value, "unit": q.unit, "si": q.si,
                    "source": q.source, "reference": q.reference, "uncertainty": q.uncertainty,
                })).collect::<Vec<_>>(),
            });
            ctx.report(&text, &summary);
        }
    }
    Ok(())
}
