//! VTK XML PolyData (`.vtp`) frames of the particles and a `.pvd` collection, the format
//! ParaView, VTK and OVITO all open: one `Verts` cell per particle, the points array named
//! `Points`, every array inline as `format="binary"` (base64 of a UInt32 byte-count header
//! followed by the little-endian payload, as VTK itself writes them).

use sinterscale_core::InputError;
use std::path::{Path, PathBuf};

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding.
pub fn base64(data: &[u8]) -> String {
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let v = ((b[0] as u32) << 16) | ((b[1] as u32) << 8) | b[2] as u32;
        s.push(B64[(v >> 18) as usize & 63] as char);
        s.push(B64[(v >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 { B64[(v >> 6) as usize & 63] as char } else { '=' });
        s.push(if c.len() > 2 { B64[v as usize & 63] as char } else { '=' });
    }
    s
}

/// A point or cell array: name, components, values (Float64) or integers (Int32).
#[derive(Clone)]
pub enum Array<'a> {
    F64 { name: &'a str, components: usize, values: Vec<f64> },
    I32 { name: &'a str, components: usize, values: Vec<i32> },
}

fn encoded(payload: Vec<u8>) -> String {
    let mut b = (payload.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(&payload);
    base64(&b)
}

fn data_array(a: &Array) -> String {
    match a {
        Array::F64 { name, components, values } => format!(
            "        <DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"binary\">\n          {}\n        </DataArray>\n",
            encoded(values.iter().flat_map(|v| v.to_le_bytes()).collect())
        ),
        Array::I32 { name, components, values } => format!(
            "        <DataArray type=\"Int32\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"binary\">\n          {}\n        </DataArray>\n",
            encoded(values.iter().flat_map(|v| v.to_le_bytes()).collect())
        ),
    }
}

/// A VTK PolyData piece: points with point arrays, and cells (a vertex per point, lines,
/// polygons) with cell arrays given in VTK's cell order (vertices, then lines, then polygons).
#[derive(Default)]
pub struct PolyData<'a> {
    /// x, y, z of each point.
    pub points: Vec<f64>,
    pub point_data: Vec<Array<'a>>,
    /// One vertex cell per point (particles).
    pub verts: bool,
    pub lines: Vec<[i32; 2]>,
    pub polys: Vec<Vec<i32>>,
    pub cell_data: Vec<Array<'a>>,
}

fn cells(tag: &str, cells: &[&[i32]]) -> String {
    let mut offsets = Vec::with_capacity(cells.len());
    let mut conn = Vec::new();
    for c in cells {
        conn.extend_from_slice(c);
        offsets.push(conn.len() as i32);
    }
    format!(
        "      <{tag}>\n{}{}      </{tag}>\n",
        data_array(&Array::I32 { name: "connectivity", components: 1, values: conn }),
        data_array(&Array::I32 { name: "offsets", components: 1, values: offsets })
    )
}

impl PolyData<'_> {
    /// The `.vtp` text.
    pub fn to_xml(&self) -> String {
        let n = self.points.len() / 3;
        let nv = if self.verts { n } else { 0 };
        let mut s = String::new();
        s.push_str(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n",
        );
        s.push_str("  <PolyData>\n");
        s.push_str(&format!(
            "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{nv}\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">\n",
            self.lines.len(),
            self.polys.len()
        ));
        let has = |name: &str| self.point_data.iter().any(|a| matches!(a, Array::F64 { name: m, .. } if *m == name));
        s.push_str(if has("radius") { "      <PointData Scalars=\"radius\">\n" } else { "      <PointData>\n" });
        for a in &self.point_data {
            s.push_str(&data_array(a));
        }
        s.push_str("      </PointData>\n");
        if !self.cell_data.is_empty() {
            s.push_str("      <CellData>\n");
            for a in &self.cell_data {
                s.push_str(&data_array(a));
            }
            s.push_str("      </CellData>\n");
        }
        s.push_str("      <Points>\n");
        s.push_str(&data_array(&Array::F64 { name: "Points", components: 3, values: self.points.clone() }));
        s.push_str("      </Points>\n");
        if self.verts {
            let v: Vec<[i32; 1]> = (0..n as i32).map(|i| [i]).collect();
            s.push_str(&cells("Verts", &v.iter().map(|c| &c[..]).collect::<Vec<_>>()));
        }
        if !self.lines.is_empty() {
            s.push_str(&cells("Lines", &self.lines.iter().map(|c| &c[..]).collect::<Vec<_>>()));
        }
        if !self.polys.is_empty() {
            s.push_str(&cells("Polys", &self.polys.iter().map(|c| &c[..]).collect::<Vec<_>>()));
        }
        s.push_str("    </Piece>\n  </PolyData>\n</VTKFile>\n");
        s
    }
}

/// The `.vtp` text for points `xyz` (3 per point, a vertex cell each) and point arrays.
pub fn polydata(xyz: &[f64], arrays: &[Array]) -> String {
    PolyData { points: xyz.to_vec(), point_data: arrays.to_vec(), verts: true, ..Default::default() }.to_xml()
}

/// Frames written so far, for the `.pvd` index.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub dir: PathBuf,
    pub stem: String,
    /// (time in the `.pvd`, file) of the frames written.
    pub frames: Vec<(f64, String)>,
    /// The world time that is t = 0 in the `.pvd` (the start of heating for the thermal cycle,
    /// so that ParaView's first frame is at 0 s, not at the cold pressing's end).
    pub time_origin: f64,
}

impl Series {
    pub fn new(dir: &Path, stem: &str) -> Self {
        Series { dir: dir.to_path_buf(), stem: stem.to_string(), frames: Vec::new(), time_origin: 0.0 }
    }

    /// The series with `time_origin` (world time) as its t = 0.
    pub fn from_origin(mut self, time_origin: f64) -> Self {
        self.time_origin = time_origin;
        self
    }

    /// Continues a series already on disk: keeps the frames of `STEM.pvd` up to world time `time`.
    pub fn adopt_existing(&mut self, time: f64) {
        let time = time - self.time_origin;
        let Ok(text) = std::fs::read_to_string(self.dir.join(format!("{}.pvd", self.stem))) else { return };
        for line in text.lines() {
            let field = |k: &str| line.split(&format!("{k}=\"")).nth(1).and_then(|r| r.split('"').next()).map(str::to_string);
            if let (Some(t), Some(f)) = (field("timestep").and_then(|t| t.parse::<f64>().ok()), field("file")) {
                if t <= time {
                    self.frames.push((t, f));
                }
            }
        }
    }

    /// Writes frame `FRAME` as DIR/STEM_NNNNN.vtp and rewrites DIR/STEM.pvd, both atomically.
    pub fn write(&mut self, time: f64, xyz: &[f64], arrays: &[Array]) -> Result<PathBuf, InputError> {
        self.write_text(time, &polydata(xyz, arrays))
    }

    /// [`Series::write`] of any piece (walls, necks).
    pub fn write_polydata(&mut self, time: f64, piece: &PolyData) -> Result<PathBuf, InputError> {
        self.write_text(time, &piece.to_xml())
    }

    fn write_text(&mut self, time: f64, vtp: &str) -> Result<PathBuf, InputError> {
        let name = format!("{}_{:05}.vtp", self.stem, self.frames.len());
        let path = self.dir.join(&name);
        sinterscale_core::io::atomic_write(&path, vtp.as_bytes())?;
        self.frames.push((time - self.time_origin, name));
        let mut pvd = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (t, f) in &self.frames {
            pvd.push_str(&format!("    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>\n"));
        }
        pvd.push_str("  </Collection>\n</VTKFile>\n");
        sinterscale_core::io::atomic_write(&self.dir.join(format!("{}.pvd", self.stem)), pvd.as_bytes())?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_vectors() {
        // RFC 4648 test vectors
        for (i, o) in
            [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE="), ("foobar", "Zm9vYmFy")]
        {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn polydata_structure() {
        let s = polydata(&[0.0, 0.0, 0.0, 1.0, 2.0, 3.0], &[Array::F64 { name: "radius", components: 1, values: vec![0.5, 0.25] }]);
        assert!(s.contains("NumberOfPoints=\"2\"") && s.contains("Name=\"Points\"") && s.contains("Name=\"radius\""));
        // header (16 bytes) + two f64: base64 of 20 bytes is 28 characters
        let line = s.lines().skip_while(|l| !l.contains("Name=\"radius\"")).nth(1).unwrap().trim();
        assert_eq!(line.len(), 28);
        let mut raw = 16u32.to_le_bytes().to_vec();
        raw.extend_from_slice(&0.5f64.to_le_bytes());
        raw.extend_from_slice(&0.25f64.to_le_bytes());
        assert_eq!(line, base64(&raw));
    }
}
