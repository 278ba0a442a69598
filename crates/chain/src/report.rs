//! `report.md` and a self-contained `report.html` (images embedded as base64) of a chain run.

use crate::atomistic::AtomisticOut;
use crate::calibration::CalibrationOut;
use crate::case::Case;
use crate::pipeline::{code_version, Pipeline};
use base64::Engine;
use sinterscale_core::io::atomic_write;
use std::path::{Path, PathBuf};

/// A block of the report.
pub enum Block {
    Heading(String),
    Text(String),
    /// A figure: caption and PNG path.
    Figure(String, PathBuf),
    /// A table: header and rows of cells.
    Table(Vec<String>, Vec<Vec<String>>),
}

pub struct Report {
    pub title: String,
    pub blocks: Vec<Block>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// A table cell: a Markdown link `[text](href)` becomes an HTML anchor, anything else text.
fn html_cell(c: &str) -> String {
    if let Some((text, href)) = c.strip_prefix('[').and_then(|r| r.strip_suffix(')')).and_then(|r| r.split_once("](")) {
        return format!("<a href=\"{}\">{}</a>", esc(href).replace('"', "&quot;"), esc(text));
    }
    esc(c)
}

/// A unit as the report writes it, one way for every table (cards may write `m2/s`, `m^2/s`,
/// `um`): superscript powers, µ, and a dash for a dimensionless quantity.
pub fn pretty_unit(u: &str) -> String {
    if u == "1" || u.is_empty() {
        return "–".into();
    }
    let mut out = String::new();
    let mut chars = u.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '^' => {}
            '2' if out.ends_with(|p: char| p.is_alphabetic()) => out.push('²'),
            '3' if out.ends_with(|p: char| p.is_alphabetic()) => out.push('³'),
            'u' if out.is_empty() || out.ends_with(['/', ' ', '·']) => {
                // a micro prefix: u followed by a unit letter (um, us)
                if chars.peek().is_some_and(|n| n.is_alphabetic()) {
                    out.push('µ');
                } else {
                    out.push('u');
                }
            }
            _ => out.push(c),
        }
    }
    out
}

impl Report {
    pub fn new(title: impl Into<String>) -> Self {
        Report { title: title.into(), blocks: Vec::new() }
    }
    pub fn heading(&mut self, s: impl Into<String>) {
        self.blocks.push(Block::Heading(s.into()));
    }
    pub fn text(&mut self, s: impl Into<String>) {
        self.blocks.push(Block::Text(s.into()));
    }
    pub fn figure(&mut self, caption: impl Into<String>, png: PathBuf) {
        self.blocks.push(Block::Figure(caption.into(), png));
    }
    pub fn table(&mut self, header: Vec<String>, rows: Vec<Vec<String>>) {
        self.blocks.push(Block::Table(header, rows));
    }

    /// Markdown with image links relative to `dir`.
    pub fn to_markdown(&self, dir: &Path) -> String {
        let mut s = format!("# {}\n\n", self.title);
        for b in &self.blocks {
            match b {
                Block::Heading(h) => s.push_str(&format!("## {h}\n\n")),
                Block::Text(t) => s.push_str(&format!("{t}\n\n")),
                Block::Figure(c, p) => {
                    let rel = p.strip_prefix(dir).unwrap_or(p);
                    s.push_str(&format!("![{c}]({})\n\n*{c}*\n\n", rel.display()));
                }
                Block::Table(h, rows) => {
                    s.push_str(&format!("| {} |\n|{}\n", h.join(" | "), "---|".repeat(h.len())));
                    for r in rows {
                        s.push_str(&format!("| {} |\n", r.iter().map(|c| c.replace('|', "\\|")).collect::<Vec<_>>().join(" | ")));
                    }
                    s.push('\n');
                }
            }
        }
        s
    }

    /// One HTML file with the figures embedded.
    pub fn to_html(&self) -> std::io::Result<String> {
        let mut s = format!(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em;line-height:1.45}}\
             table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:.25em .6em;text-align:left}}th{{background:#eee}}\
             figure{{margin:1.5em 0}}img{{max-width:100%}}figcaption{{font-style:italic;color:#444}}pre{{background:#f6f6f6;padding:.6em}}</style></head><body>\n<h1>{t}</h1>\n",
            t = esc(&self.title)
        );
        for b in &self.blocks {
            match b {
                Block::Heading(h) => s.push_str(&format!("<h2>{}</h2>\n", esc(h))),
                Block::Text(t) => {
                    for para in t.split("\n\n") {
                        s.push_str(&format!("<p>{}</p>\n", esc(para).replace('\n', "<br>")));
                    }
                }
                Block::Figure(c, p) => {
                    let bytes = std::fs::read(p)?;
                    let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                    s.push_str(&format!(
                        "<figure><img alt=\"{c}\" src=\"data:image/png;base64,{b64}\"><figcaption>{c}</figcaption></figure>\n",
                        c = esc(c)
                    ));
                }
                Block::Table(h, rows) => {
                    s.push_str("<table><tr>");
                    for c in h {
                        s.push_str(&format!("<th>{}</th>", esc(c)));
                    }
                    s.push_str("</tr>\n");
                    for r in rows {
                        s.push_str("<tr>");
                        for c in r {
                            s.push_str(&format!("<td>{}</td>", html_cell(c)));
                        }
                        s.push_str("</tr>\n");
                    }
                    s.push_str("</table>\n");
                }
            }
        }
        s.push_str("</body></html>\n");
        Ok(s)
    }

    /// Writes DIR/report.md and DIR/report.html atomically.
    pub fn write(&self, dir: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
        let md = dir.join("report.md");
        let html = dir.join("report.html");
        atomic_write(&md, self.to_markdown(dir).as_bytes())?;
        atomic_write(&html, self.to_html()?.as_bytes())?;
        Ok((md, html))
    }
}

/// The chain's report: the stage table, each stage's text and figures, every parameter with its
/// source and what this run used for the DEM's diffusivity.
pub fn chain_report(case: &Case, pipe: &Pipeline, atomistic: &AtomisticOut, calibration: &CalibrationOut) -> anyhow::Result<Report> {
    let mut r = Report::new(format!("sinterscale run: {}", case.config.case.name));
    r.text(format!(
        "Code version {}. The multiscale chain of Rojek et al.: MD diffusivity → DEM pressing and sintering → calibration of D0b → viscous moduli → continuum prediction. Stage times below; every parameter with its source at the end.",
        code_version()
    ));
    r.table(
        vec!["stage".into(), "status".into(), "wall [s]".into(), "directory".into()],
        pipe.records
            .iter()
            .map(|s| {
                // a link relative to the report, which lies in the run directory: right wherever
                // the run is moved or opened from
                let rel = s.dir.strip_prefix(&pipe.run_dir).unwrap_or(&s.dir).display().to_string();
                vec![s.name.clone(), format!("{:?}", s.status).to_lowercase(), format!("{:.1}", s.wall_s), format!("[{rel}]({rel}/)")]
            })
            .collect(),
    );
    for rec in &pipe.records {
        r.heading(format!("Stage: {}", rec.name));
        if let Some(t) = rec.summary["text"].as_str() {
            r.text(t.to_string());
        }
        let figures: Vec<crate::FigureRef> = serde_json::from_value(rec.summary["figures"].clone()).unwrap_or_default();
        for f in figures {
            let p = rec.dir.join(&f.png);
            if p.exists() {
                r.figure(f.title, p);
            }
        }
    }
    r.heading("Parameters and their sources");
    r.text(format!(
        "The material card's values (`card: …`) as given, then what this run's DEM used (`this run: …`). The card's gb_diffusion.d0 is its stored value, for reference; this run's DEM started from the value in the row 'this run: DEM D0b before calibration' and the moduli, macro and part stages used the calibrated one ({:.4e} m²/s).",
        calibration.d0b_m2_s
    ));
    let mut rows: Vec<Vec<String>> = case
        .card
        .quantities()
        .iter()
        .map(|(k, q)| {
            vec![
                format!("card: {k}"),
                format!("{}", q.value),
                pretty_unit(&q.unit),
                format!("{:?}", q.source).to_lowercase(),
                q.reference.clone(),
            ]
        })
        .collect();
    // What this run used for the DEM's diffusivity, in the order of the chain.
    let st = &atomistic.dem_start;
    let source = format!("{:?}", st.source).to_lowercase();
    rows.push(vec![
        "this run: DEM D0b before calibration".into(),
        format!("{:.4e}", st.d0_m2_s),
        "m²/s".into(),
        source.clone(),
        st.reference.clone(),
    ]);
    rows.push(vec!["this run: DEM Q".into(), format!("{:.1}", st.q_kj_mol), "kJ/mol".into(), source, st.reference.clone()]);
    rows.push(vec![
        "this run: DEM D0b calibrated (used by moduli, macro, part)".into(),
        format!("{:.4e}", calibration.d0b_m2_s),
        "m²/s".into(),
        "fit".into(),
        calibration.measured_label.clone(),
    ]);
    r.table(vec!["key".into(), "value".into(), "unit".into(), "source".into(), "reference".into()], rows);
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_are_written_one_way() {
        for (given, shown) in [
            ("m2/s", "m²/s"),
            ("m^2/s", "m²/s"),
            ("um", "µm"),
            ("kg/m3", "kg/m³"),
            ("Å3", "Å³"),
            ("J/m2", "J/m²"),
            ("1", "–"),
            ("1/K", "1/K"),
            ("GPa", "GPa"),
            ("us", "µs"),
            ("deg", "deg"),
        ] {
            assert_eq!(pretty_unit(given), shown, "{given}");
        }
    }

    #[test]
    fn link_cells_become_anchors() {
        assert_eq!(html_cell("[01-atomistic](01-atomistic/)"), "<a href=\"01-atomistic/\">01-atomistic</a>");
        assert_eq!(html_cell("a < b"), "a &lt; b");
    }
}
