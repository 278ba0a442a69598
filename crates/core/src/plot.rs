//! Plots as PNG and SVG with an embedded font (DejaVu Sans), so that no system font is needed.
//!
//! A [`Figure`] is plain data (series of points, axis labels, log axes); [`Figure::save`] writes
//! `STEM.png` and `STEM.svg` atomically. Log axes are drawn by plotting log10 of the values on a
//! linear axis labelled with powers of ten.

use crate::error::InputError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in and known to be valid; a failure here would be a build defect.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Points,
    LinePoints,
    Dashed,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    /// Index into the palette; `None` takes the series' position.
    pub color: Option<usize>,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Series { label: label.into(), points, style, color: None }
    }
    pub fn color(mut self, c: usize) -> Self {
        self.color = Some(c);
        self
    }
}

#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
    pub size: (u32, u32),
}

/// The legend's row height and its padding, px.
const LEGEND_ROW: u32 = 22;
const LEGEND_PAD: u32 = 10;

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

impl Figure {
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            log_y: false,
            series: Vec::new(),
            size: (900, 600),
        }
    }
    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }
    pub fn log_x(mut self) -> Self {
        self.log_x = true;
        self
    }
    pub fn add(&mut self, s: Series) -> &mut Self {
        self.series.push(s);
        self
    }

    fn transformed(&self) -> Vec<Vec<(f64, f64)>> {
        let tx = |v: f64| if self.log_x { v.log10() } else { v };
        let ty = |v: f64| if self.log_y { v.log10() } else { v };
        self.series
            .iter()
            .map(|s| s.points.iter().map(|&(x, y)| (tx(x), ty(y))).filter(|(x, y)| x.is_finite() && y.is_finite()).collect())
            .collect()
    }

    fn ranges(data: &[Vec<(f64, f64)>]) -> ((f64, f64), (f64, f64)) {
        let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
        let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
        for s in data {
            for &(x, y) in s {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
        let pad = |(lo, hi): (f64, f64)| {
            if !lo.is_finite() {
                return (0.0, 1.0);
            }
            let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) * 0.1 };
            (lo - 0.05 * span, hi + 0.05 * span)
        };
        (pad(xr), pad(yr))
    }

    /// The legend's rows: one per labelled series, below the chart (never over the data).
    fn legend_rows(&self) -> usize {
        self.series.iter().filter(|s| !s.label.is_empty()).count()
    }

    /// The image size: the chart keeps `size`; the legend below it adds its rows.
    pub fn image_size(&self) -> (u32, u32) {
        let rows = self.legend_rows() as u32;
        (self.size.0, self.size.1 + if rows > 0 { LEGEND_PAD + LEGEND_ROW * rows } else { 0 })
    }

    /// The title in lines that fit the width: the font shrinks from 22 to 16 px, then the title
    /// breaks at spaces (a cut title was issue 20's complaint about the DEM plots).
    fn title_lines<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> (Vec<String>, u32) {
        let width = self.size.0.saturating_sub(30);
        let fits = |t: &str, px: u32| {
            root.estimate_text_size(t, &TextStyle::from(("sans-serif", px).into_font())).map_or(true, |(w, _)| w <= width)
        };
        for px in (16..=22).rev().step_by(2) {
            if fits(&self.title, px) {
                return (vec![self.title.clone()], px);
            }
        }
        let px = 16;
        let mut lines: Vec<String> = Vec::new();
        for word in self.title.split(' ') {
            match lines.last_mut() {
                Some(l) if fits(&format!("{l} {word}"), px) => {
                    l.push(' ');
                    l.push_str(word);
                }
                _ => lines.push(word.to_string()),
            }
        }
        (lines, px)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (lines, px) = self.title_lines(&root);
        let title_h = 12 + lines.len() as u32 * (px + 6);
        let (top, rest) = root.split_vertically(title_h);
        for (k, l) in lines.iter().enumerate() {
            let style = TextStyle::from(("sans-serif", px).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
            top.draw(&Text::new(l.clone(), (self.size.0 as i32 / 2, 8 + k as i32 * (px as i32 + 6)), style)).map_err(e)?;
        }
        let (chart_area, legend_area) = rest.split_vertically(self.size.1.saturating_sub(title_h));
        let data = self.transformed();
        let ((x0, x1), (y0, y1)) = Self::ranges(&data);
        let mut chart = ChartBuilder::on(&chart_area)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        let (lx, ly) = (self.log_x, self.log_y);
        let fx = move |v: &f64| if lx { format!("{:.1e}", 10f64.powf(*v)) } else { short(*v) };
        let fy = move |v: &f64| if ly { format!("{:.1e}", 10f64.powf(*v)) } else { short(*v) };
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        let mut row = 0;
        for (k, (s, pts)) in self.series.iter().zip(&data).enumerate() {
            let c = PALETTE[s.color.unwrap_or(k) % PALETTE.len()];
            match s.style {
                Style::Line | Style::LinePoints => {
                    chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2))).map_err(e)?;
                    if s.style == Style::LinePoints {
                        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(e)?;
                    }
                }
                Style::Dashed => {
                    chart.draw_series(DashedLineSeries::new(pts.iter().copied(), 8, 5, c.stroke_width(2))).map_err(e)?;
                }
                Style::Points => {
                    chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(e)?;
                }
            }
            if s.label.is_empty() {
                continue;
            }
            // the legend row: the series' mark, then its label, below the x axis
            let y = (LEGEND_PAD / 2 + LEGEND_ROW * row + LEGEND_ROW / 2) as i32;
            let x = 95;
            match s.style {
                Style::Line => legend_area.draw(&PathElement::new(vec![(x, y), (x + 28, y)], c.stroke_width(3))).map_err(e)?,
                Style::Dashed => {
                    for a in [x, x + 12, x + 24] {
                        legend_area.draw(&PathElement::new(vec![(a, y), (a + 6, y)], c.stroke_width(3))).map_err(e)?;
                    }
                }
                Style::LinePoints => {
                    legend_area.draw(&PathElement::new(vec![(x, y), (x + 28, y)], c.stroke_width(3))).map_err(e)?;
                    legend_area.draw(&Circle::new((x + 14, y), 4, c.filled())).map_err(e)?;
                }
                Style::Points => legend_area.draw(&Circle::new((x + 14, y), 4, c.filled())).map_err(e)?,
            }
            let style = TextStyle::from(("sans-serif", 15).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
            legend_area.draw(&Text::new(s.label.clone(), (x + 40, y), style)).map_err(e)?;
            row += 1;
        }
        root.present().map_err(e)?;
        Ok(())
    }

    /// SVG text of the figure.
    pub fn to_svg(&self) -> Result<String, String> {
        register_font();
        let mut s = String::new();
        self.draw(SVGBackend::with_string(&mut s, self.image_size()).into_drawing_area())?;
        Ok(s)
    }

    /// Writes `stem.png` and `stem.svg` atomically; returns both paths.
    pub fn save(&self, stem: &Path) -> Result<(PathBuf, PathBuf), InputError> {
        register_font();
        let png = stem.with_extension("png");
        let svg = stem.with_extension("svg");
        let fail = |p: &Path, m: String| InputError::Write { path: p.to_path_buf(), source: std::io::Error::other(m) };
        let dir = png.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        std::fs::create_dir_all(&dir).map_err(|e| InputError::Write { path: dir.clone(), source: e })?;
        // The bitmap backend picks its encoder from the extension, so the temporary keeps `.png`.
        let tmp = dir.join(format!(".{}.tmp-{}.png", png.file_stem().unwrap_or_default().to_string_lossy(), std::process::id()));
        let r = self.draw(BitMapBackend::new(&tmp, self.image_size()).into_drawing_area());
        if let Err(m) = r {
            let _ = std::fs::remove_file(&tmp);
            return Err(fail(&png, m));
        }
        std::fs::rename(&tmp, &png).map_err(|e| InputError::Write { path: png.clone(), source: e })?;
        let text = self.to_svg().map_err(|m| fail(&svg, m))?;
        crate::io::atomic_write(&svg, text.as_bytes())?;
        Ok((png, svg))
    }
}

fn short(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.2e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_real_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = Figure::new("test", "1/T [1/K]", "D [m²/s]").log_y();
        f.add(Series::new("line", vec![(1.0, 1e-12), (2.0, 1e-10), (3.0, 1e-9)], Style::Line));
        f.add(Series::new("pts", vec![(1.5, 1e-11)], Style::Points));
        f.add(Series::new("dash", vec![(1.0, 2e-12), (3.0, 2e-9)], Style::Dashed));
        let (png, svg) = f.save(&dir.path().join("fig")).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        // IHDR: the width as set; the height the chart's 600 px and the legend's 3 rows below it
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 900);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 600 + LEGEND_PAD + 3 * LEGEND_ROW);
        let s = std::fs::read_to_string(&svg).unwrap();
        assert!(s.starts_with("<svg") && s.contains("1/T [1/K]"));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no temporaries left");
    }

    /// Issue 20: a title too long for the width at 22 px shrinks, then breaks into lines that
    /// each fit (measured with the embedded font); a short one stays one line at 22 px.
    #[test]
    fn titles_fit_the_width() {
        register_font();
        let mut buf = String::new();
        let root = SVGBackend::with_string(&mut buf, (900, 600)).into_drawing_area();
        let short = Figure::new("Arrhenius plot", "x", "y");
        assert_eq!(short.title_lines(&root), (vec!["Arrhenius plot".to_string()], 22));
        let long = Figure::new(
            "DEM hot press: relative density of the whole column and of the inner cylinder against time, heating at 20 K/min to 1673 K, then the hold",
            "x",
            "y",
        );
        let (lines, px) = long.title_lines(&root);
        assert!(lines.len() >= 2 && px == 16, "{lines:?}");
        assert_eq!(lines.join(" "), long.title, "no word lost");
        for l in &lines {
            let (w, _) = root.estimate_text_size(l, &TextStyle::from(("sans-serif", px).into_font())).unwrap();
            assert!(w <= 870, "{l}: {w} px");
        }
    }
}
