//! Frames of a part-scale run and their files: VTK XML unstructured grids (`.vtu`, ASCII, one
//! per frame) with a ParaView collection (`.pvd`) of their times, and a PNG density map.
//!
//! The section lies in the x–y plane of the VTK files (x = r, y = z, metres); cells are VTK_QUAD.
//! Cell data are element averages over the Gauss points; tensors are VTK's 6-component
//! symmetric order (XX, YY, ZZ, XY, YZ, XZ) = (rr, zz, θθ, rz, 0, 0). The VTU XML is written
//! here (it is small) rather than through `vtkio` (see FIELD-NOTES.md), atomically.

use super::mesh::Mesh;
use super::solve::{Flow, State};
use plotters::prelude::*;
use sinterscale_core::error::InputError;
use sinterscale_core::io::atomic_write;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One output frame: the deformed mesh and the fields on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub time_s: f64,
    pub temperature_k: f64,
    pub x: Vec<[f64; 2]>,
    /// Nodal velocity (v_r, v_z), m/s.
    pub v: Vec<[f64; 2]>,
    /// Element relative density (mean of its Gauss points).
    pub density: Vec<f64>,
    /// Element stress (rr, zz, θθ, rz), Pa.
    pub stress: Vec<[f64; 4]>,
    /// Element strain rate (rr, zz, θθ, rz tensor component = γ̇/2), 1/s.
    pub strain_rate: Vec<[f64; 4]>,
}

impl Frame {
    pub fn new(state: &State, flow: &Flow) -> Frame {
        let mean4 = |a: &[[f64; 4]; 4]| [0, 1, 2, 3].map(|i| a.iter().map(|g| g[i]).sum::<f64>() / 4.0);
        Frame {
            time_s: state.time_s,
            temperature_k: flow.temperature_k,
            x: state.x.clone(),
            v: flow.v.clone(),
            density: state.rho.iter().map(|r| r.iter().sum::<f64>() / 4.0).collect(),
            stress: flow.stress.iter().map(mean4).collect(),
            strain_rate: flow
                .strain_rate
                .iter()
                .map(|d| {
                    let m = mean4(d);
                    [m[0], m[1], m[2], 0.5 * m[3]]
                })
                .collect(),
        }
    }

    /// The VTU document of this frame on the connectivity of `mesh`.
    pub fn to_vtu(&self, mesh: &Mesh) -> String {
        let (np, nc) = (self.x.len(), mesh.quads.len());
        let mut s = String::with_capacity(200 * (np + nc));
        let _ = writeln!(s, "<?xml version=\"1.0\"?>");
        let _ = writeln!(s, "<!-- sinter part: t = {} s, T = {} K -->", self.time_s, self.temperature_k);
        let _ = writeln!(s, "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">");
        let _ = writeln!(s, "<UnstructuredGrid>");
        let _ = writeln!(s, "<Piece NumberOfPoints=\"{np}\" NumberOfCells=\"{nc}\">");
        let _ = writeln!(s, "<PointData Vectors=\"velocity_m_s\">");
        array(&mut s, "velocity_m_per_s", 3, self.v.iter().flat_map(|v| [v[0], v[1], 0.0]));
        let _ = writeln!(s, "</PointData>");
        let _ = writeln!(s, "<CellData Scalars=\"relative_density\" Tensors=\"stress_pa\">");
        array(&mut s, "relative_density", 1, self.density.iter().copied());
        let tensor = |a: &[f64; 4]| [a[0], a[1], a[2], a[3], 0.0, 0.0];
        array(&mut s, "stress_pa", 6, self.stress.iter().flat_map(tensor));
        array(&mut s, "mean_stress_pa", 1, self.stress.iter().map(|a| (a[0] + a[1] + a[2]) / 3.0));
        array(&mut s, "strain_rate_per_s", 6, self.strain_rate.iter().flat_map(tensor));
        array(&mut s, "volumetric_strain_rate_per_s", 1, self.strain_rate.iter().map(|a| a[0] + a[1] + a[2]));
        let _ = writeln!(s, "</CellData>");
        let _ = writeln!(s, "<Points>");
        array(&mut s, "Points", 3, self.x.iter().flat_map(|x| [x[0], x[1], 0.0]));
        let _ = writeln!(s, "</Points>");
        let _ = writeln!(s, "<Cells>");
        let _ = writeln!(s, "<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">");
        for q in &mesh.quads {
            let _ = writeln!(s, "{} {} {} {}", q[0], q[1], q[2], q[3]);
        }
        let _ = writeln!(s, "</DataArray>");
        let _ = writeln!(s, "<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">");
        for k in 0..nc {
            let _ = writeln!(s, "{}", 4 * (k + 1));
        }
        let _ = writeln!(s, "</DataArray>");
        let _ = writeln!(s, "<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">");
        for _ in 0..nc {
            let _ = writeln!(s, "9");
        }
        let _ = writeln!(s, "</DataArray>");
        let _ = writeln!(s, "</Cells>");
        let _ = writeln!(s, "</Piece>");
        let _ = writeln!(s, "</UnstructuredGrid>");
        let _ = writeln!(s, "</VTKFile>");
        s
    }
}

fn array(s: &mut String, name: &str, comps: usize, values: impl Iterator<Item = f64>) {
    let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"ascii\">");
    for (i, v) in values.enumerate() {
        // Non-finite values never reach here (the solver stops first); keep the file valid anyway.
        let v = if v.is_finite() { v } else { 0.0 };
        let _ = write!(s, "{v:e}{}", if (i + 1) % comps == 0 { '\n' } else { ' ' });
    }
    let _ = writeln!(s, "</DataArray>");
}

/// Writes `dir/frames/part_NNNN.vtu` for every frame and `dir/part.pvd`; returns the paths.
pub fn write_vtk_series(dir: &Path, mesh: &Mesh, frames: &[Frame]) -> Result<(PathBuf, Vec<PathBuf>), InputError> {
    let mut files = Vec::new();
    let mut pvd =
        String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n");
    for (k, f) in frames.iter().enumerate() {
        let rel = format!("frames/part_{k:04}.vtu");
        let path = dir.join(&rel);
        atomic_write(&path, f.to_vtu(mesh).as_bytes())?;
        let _ = writeln!(pvd, "<DataSet timestep=\"{:e}\" group=\"\" part=\"0\" file=\"{rel}\"/>", f.time_s);
        files.push(path);
    }
    pvd.push_str("</Collection>\n</VTKFile>\n");
    let pvd_path = dir.join("part.pvd");
    atomic_write(&pvd_path, pvd.as_bytes())?;
    Ok((pvd_path, files))
}

static FONT: &[u8] = include_bytes!("../../../core/assets/DejaVuSans.ttf");

/// A perceptually ordered colour map (viridis, 9 anchors, linear between them), t in [0, 1].
pub fn viridis(t: f64) -> RGBColor {
    const A: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * 8.0;
    let i = (t.floor() as usize).min(7);
    let f = t - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    RGBColor(mix(A[i].0, A[i + 1].0), mix(A[i].1, A[i + 1].1), mix(A[i].2, A[i + 1].2))
}

/// Draws the density map of `frame` (the section in mm, r to the right, z up, with a colour
/// bar) into `path` (PNG, written through a temporary file and renamed).
pub fn density_map(path: &Path, mesh: &Mesh, frame: &Frame, title: &str) -> Result<(), InputError> {
    let fail = |m: String| InputError::Write { path: path.to_path_buf(), source: std::io::Error::other(m) };
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for x in &frame.x {
        for c in 0..2 {
            lo[c] = lo[c].min(x[c] * 1e3);
            hi[c] = hi[c].max(x[c] * 1e3);
        }
    }
    let (dmin, dmax) = frame.density.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &d| (a.min(d), b.max(d)));
    let (cmin, cmax) = if dmax - dmin > 1e-6 { (dmin, dmax) } else { (dmin - 5e-4, dmax + 5e-4) };
    // Equal scales: the plot area's aspect follows the section's.
    let (w_sec, h_sec) = ((hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9));
    let plot_w = 640.0f64;
    let plot_h = (plot_w * h_sec / w_sec).clamp(160.0, 900.0);
    let size = ((plot_w + 260.0) as u32, (plot_h + 120.0) as u32);
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
    std::fs::create_dir_all(&dir).map_err(|e| InputError::Write { path: dir.clone(), source: e })?;
    let tmp = dir.join(format!(".{}.tmp-{}.png", path.file_stem().unwrap_or_default().to_string_lossy(), std::process::id()));
    // Enough digits that the colour bar's six labels differ.
    let digits = ((-((cmax - cmin) / 5.0).log10()).ceil().max(0.0) as usize + 1).clamp(3, 8);
    let draw = || -> Result<(), String> {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        let e = |x: DrawingAreaErrorKind<_>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (left, right) = root.split_horizontally(size.0 - 150);
        let pad_r = 0.02 * w_sec;
        let pad_z = 0.02 * h_sec;
        let mut chart = ChartBuilder::on(&left)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(lo[0] - pad_r..hi[0] + pad_r, lo[1] - pad_z..hi[1] + pad_z)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("r [mm]")
            .y_desc("z [mm]")
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(mesh.quads.iter().zip(&frame.density).map(|(q, &d)| {
                let pts: Vec<(f64, f64)> = q.iter().map(|&i| (frame.x[i][0] * 1e3, frame.x[i][1] * 1e3)).collect();
                Polygon::new(pts, viridis((d - cmin) / (cmax - cmin)).filled())
            }))
            .map_err(e)?;
        let mut bar = ChartBuilder::on(&right)
            .caption("ρ", ("sans-serif", 18))
            .margin_top(40)
            .margin_bottom(60)
            .margin_right(10)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, cmin..cmax)
            .map_err(e)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(6)
            .y_label_formatter(&|v| format!("{v:.digits$}"))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        let n = 100;
        bar.draw_series((0..n).map(|k| {
            let (a, b) = (cmin + (cmax - cmin) * k as f64 / n as f64, cmin + (cmax - cmin) * (k + 1) as f64 / n as f64);
            Rectangle::new([(0.0, a), (1.0, b)], viridis((k as f64 + 0.5) / n as f64).filled())
        }))
        .map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    };
    if let Err(m) = draw() {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(m));
    }
    std::fs::rename(&tmp, path).map_err(|e| InputError::Write { path: path.to_path_buf(), source: e })
}
