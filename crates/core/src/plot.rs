//! Plots as PNG and SVG with an embedded font (DejaVu Sans), so that no system font is needed.
//!
//! A [`Figure`] is plain data (series of points, axis labels, log axes); [`Figure::save`] writes
//! `STEM.png` and `STEM.svg` atomically. Log axes are drawn by plotting log10 of the values on a
//! linear axis labelled with powers of ten.

use crate::error::InputError;
use plotters::coord::Shift;
use plotters::prelude::*;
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

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let data = self.transformed();
        let ((x0, x1), (y0, y1)) = Self::ranges(&data);
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 22))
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
        for (k, (s, pts)) in self.series.iter().zip(&data).enumerate() {
            let c = PALETTE[s.color.unwrap_or(k) % PALETTE.len()];
            let legend = move |(x, y): (i32, i32)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3));
            match s.style {
                Style::Line | Style::LinePoints => {
                    let a = chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2))).map_err(e)?;
                    a.label(s.label.clone()).legend(legend);
                    if s.style == Style::LinePoints {
                        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(e)?;
                    }
                }
                Style::Dashed => {
                    let a = chart.draw_series(DashedLineSeries::new(pts.iter().copied(), 8, 5, c.stroke_width(2))).map_err(e)?;
                    a.label(s.label.clone()).legend(legend);
                }
                Style::Points => {
                    let a = chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(e)?;
                    a.label(s.label.clone()).legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
                }
            }
        }
        if self.series.iter().any(|s| !s.label.is_empty()) {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 15))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(e)?;
        }
        root.present().map_err(e)?;
        Ok(())
    }

    /// SVG text of the figure.
    pub fn to_svg(&self) -> Result<String, String> {
        register_font();
        let mut s = String::new();
        self.draw(SVGBackend::with_string(&mut s, self.size).into_drawing_area())?;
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
        let r = self.draw(BitMapBackend::new(&tmp, self.size).into_drawing_area());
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
        // IHDR: width and height as set.
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 900);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 600);
        let s = std::fs::read_to_string(&svg).unwrap();
        assert!(s.starts_with("<svg") && s.contains("1/T [1/K]"));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no temporaries left");
    }
}
