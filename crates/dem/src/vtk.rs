//! VTK XML PolyData (`.vtp`) frames of the particles and a `.pvd` collection, the format
//! ParaView, VTK and OVITO all open: one `Verts` cell per particle, the points array named
//! `Points`, every array inline as `format="binary"` (base64 of a UInt32 byte-count header
//! followed by the little-endian payload, as VTK itself writes them).

use sinterscale_core::io::AtomicFile;
use sinterscale_core::InputError;
use std::io::Write;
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

/// Base64 as it is written: whole 3-byte groups go out at once, the last one or two bytes wait
/// for the next write or for [`B64Writer::finish`] (padding).
struct B64Writer<'w> {
    out: &'w mut dyn Write,
    carry: [u8; 2],
    carried: usize,
    buf: Vec<u8>,
}

impl<'w> B64Writer<'w> {
    fn new(out: &'w mut dyn Write) -> Self {
        B64Writer { out, carry: [0; 2], carried: 0, buf: Vec::with_capacity(4 * 1024) }
    }

    fn group(&mut self, b: [u8; 3], len: usize) {
        let v = ((b[0] as u32) << 16) | ((b[1] as u32) << 8) | b[2] as u32;
        self.buf.push(B64[(v >> 18) as usize & 63]);
        self.buf.push(B64[(v >> 12) as usize & 63]);
        self.buf.push(if len > 1 { B64[(v >> 6) as usize & 63] } else { b'=' });
        self.buf.push(if len > 2 { B64[v as usize & 63] } else { b'=' });
    }

    fn push(&mut self, mut data: &[u8]) -> std::io::Result<()> {
        while self.carried > 0 && !data.is_empty() {
            if self.carried == 2 {
                let b = [self.carry[0], self.carry[1], data[0]];
                self.group(b, 3);
                self.carried = 0;
                data = &data[1..];
            } else {
                self.carry[1] = data[0];
                self.carried = 2;
                data = &data[1..];
            }
        }
        let whole = data.len() / 3 * 3;
        for c in data[..whole].chunks_exact(3) {
            self.group([c[0], c[1], c[2]], 3);
            if self.buf.len() >= 4 * 1024 {
                self.out.write_all(&self.buf)?;
                self.buf.clear();
            }
        }
        for &b in &data[whole..] {
            self.carry[self.carried] = b;
            self.carried += 1;
        }
        Ok(())
    }

    fn finish(mut self) -> std::io::Result<()> {
        if self.carried > 0 {
            let b = [self.carry[0], if self.carried > 1 { self.carry[1] } else { 0 }, 0];
            self.group(b, self.carried);
        }
        self.out.write_all(&self.buf)
    }
}

/// One `DataArray` element: a UInt32 byte count, then `count` values of `bytes` bytes each, as
/// one base64 stream.
fn write_array<T, const B: usize>(
    w: &mut dyn Write,
    vtk_type: &str,
    name: &str,
    components: usize,
    values: impl ExactSizeIterator<Item = T>,
    le: impl Fn(T) -> [u8; B],
) -> std::io::Result<()> {
    writeln!(w, "        <DataArray type=\"{vtk_type}\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"binary\">")?;
    w.write_all(b"          ")?;
    let mut b = B64Writer::new(w);
    b.push(&((values.len() * B) as u32).to_le_bytes())?;
    for v in values {
        b.push(&le(v))?;
    }
    b.finish()?;
    w.write_all(b"\n        </DataArray>\n")
}

fn write_f64s(w: &mut dyn Write, name: &str, components: usize, values: &[f64]) -> std::io::Result<()> {
    write_array(w, "Float64", name, components, values.iter().copied(), f64::to_le_bytes)
}

fn write_i32s(w: &mut dyn Write, name: &str, components: usize, values: impl ExactSizeIterator<Item = i32>) -> std::io::Result<()> {
    write_array(w, "Int32", name, components, values, i32::to_le_bytes)
}

fn write_data_array(w: &mut dyn Write, a: &Array) -> std::io::Result<()> {
    match a {
        Array::F64 { name, components, values } => write_f64s(w, name, *components, values),
        Array::I32 { name, components, values } => write_i32s(w, name, *components, values.iter().copied()),
    }
}

/// A cell block: the connectivity of `count` cells (the ends of `offsets`) and the offsets.
fn write_cells(
    w: &mut dyn Write,
    tag: &str,
    connectivity: impl ExactSizeIterator<Item = i32>,
    offsets: impl ExactSizeIterator<Item = i32>,
) -> std::io::Result<()> {
    writeln!(w, "      <{tag}>")?;
    write_i32s(w, "connectivity", 1, connectivity)?;
    write_i32s(w, "offsets", 1, offsets)?;
    writeln!(w, "      </{tag}>")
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

/// The `.vtp` of a piece, written as it is encoded (a frame of 10⁶ spheres is ~120 MB of text:
/// held whole in memory it was the peak of a large run).
#[allow(clippy::too_many_arguments)]
fn write_piece(
    w: &mut dyn Write,
    points: &[f64],
    point_data: &[Array],
    verts: bool,
    lines: &[[i32; 2]],
    polys: &[Vec<i32>],
    cell_data: &[Array],
) -> std::io::Result<()> {
    let n = points.len() / 3;
    let nv = if verts { n } else { 0 };
    w.write_all(
        b"<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n",
    )?;
    w.write_all(b"  <PolyData>\n")?;
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{nv}\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">",
        lines.len(),
        polys.len()
    )?;
    let has = |name: &str| point_data.iter().any(|a| matches!(a, Array::F64 { name: m, .. } if *m == name));
    w.write_all(if has("radius") { b"      <PointData Scalars=\"radius\">\n" } else { b"      <PointData>\n" })?;
    for a in point_data {
        write_data_array(w, a)?;
    }
    w.write_all(b"      </PointData>\n")?;
    if !cell_data.is_empty() {
        w.write_all(b"      <CellData>\n")?;
        for a in cell_data {
            write_data_array(w, a)?;
        }
        w.write_all(b"      </CellData>\n")?;
    }
    w.write_all(b"      <Points>\n")?;
    write_f64s(w, "Points", 3, points)?;
    w.write_all(b"      </Points>\n")?;
    if verts {
        write_cells(w, "Verts", 0..n as i32, 1..n as i32 + 1)?;
    }
    if !lines.is_empty() {
        write_cells(w, "Lines", Counted(lines.iter().flatten().copied(), 2 * lines.len()), (1..lines.len() as i32 + 1).map(|k| 2 * k))?;
    }
    if !polys.is_empty() {
        let conn = polys.iter().flatten().copied();
        let total: usize = polys.iter().map(Vec::len).sum();
        let offsets = polys.iter().scan(0i32, |end, p| {
            *end += p.len() as i32;
            Some(*end)
        });
        write_cells(w, "Polys", Counted(conn, total), Counted(offsets, polys.len()))?;
    }
    w.write_all(b"    </Piece>\n  </PolyData>\n</VTKFile>\n")
}

/// An iterator with its length known in advance (for the byte-count header).
struct Counted<I>(I, usize);

impl<I: Iterator> Iterator for Counted<I> {
    type Item = I::Item;
    fn next(&mut self) -> Option<I::Item> {
        let v = self.0.next();
        if v.is_some() {
            self.1 -= 1;
        }
        v
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.1, Some(self.1))
    }
}

impl<I: Iterator> ExactSizeIterator for Counted<I> {}

impl PolyData<'_> {
    /// Writes the `.vtp` to `w` as it is encoded.
    pub fn write_xml(&self, w: &mut dyn Write) -> std::io::Result<()> {
        write_piece(w, &self.points, &self.point_data, self.verts, &self.lines, &self.polys, &self.cell_data)
    }

    /// The `.vtp` text.
    pub fn to_xml(&self) -> String {
        let mut v = Vec::new();
        self.write_xml(&mut v).expect("writing to memory does not fail");
        String::from_utf8(v).expect("the .vtp text is ASCII")
    }
}

/// The `.vtp` text for points `xyz` (3 per point, a vertex cell each) and point arrays.
pub fn polydata(xyz: &[f64], arrays: &[Array]) -> String {
    let mut v = Vec::new();
    write_piece(&mut v, xyz, arrays, true, &[], &[], &[]).expect("writing to memory does not fail");
    String::from_utf8(v).expect("the .vtp text is ASCII")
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
        self.write_with(time, &mut |w| write_piece(w, xyz, arrays, true, &[], &[], &[]))
    }

    /// [`Series::write`] of any piece (walls, necks).
    pub fn write_polydata(&mut self, time: f64, piece: &PolyData) -> Result<PathBuf, InputError> {
        self.write_with(time, &mut |w| piece.write_xml(w))
    }

    fn write_with(&mut self, time: f64, body: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>) -> Result<PathBuf, InputError> {
        let name = format!("{}_{:05}.vtp", self.stem, self.frames.len());
        let path = self.dir.join(&name);
        let mut f = AtomicFile::create(&path)?;
        body(&mut f).map_err(|source| InputError::Write { path: path.clone(), source })?;
        f.commit()?;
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

    fn raw<const B: usize>(vals: impl Iterator<Item = [u8; B]>) -> Vec<u8> {
        let body: Vec<u8> = vals.flatten().collect();
        let mut r = (body.len() as u32).to_le_bytes().to_vec();
        r.extend(body);
        r
    }

    /// The line after the `n`-th DataArray named `name` in `text`.
    fn payload<'t>(text: &'t str, name: &str, nth: usize) -> &'t str {
        let key = format!("Name=\"{name}\"");
        let lines: Vec<&str> = text.lines().collect();
        let at = lines.iter().enumerate().filter(|(_, l)| l.contains(&key)).nth(nth).unwrap().0;
        lines[at + 1].trim()
    }

    /// The streamed arrays are the one-shot base64 of the same bytes, for lengths around the
    /// writer's 4 kB buffer and every remainder of the byte count mod 3 (f64: 8 B, i32: 4 B).
    #[test]
    fn streamed_arrays_equal_the_one_shot_encoding() {
        for n in [0usize, 1, 2, 3, 4, 5, 511, 512, 513, 1536, 4097] {
            let v: Vec<f64> = (0..n).map(|k| (k as f64).sin() * 1e-6).collect();
            let mut out = Vec::new();
            write_f64s(&mut out, "a", 1, &v).unwrap();
            let text = String::from_utf8(out).unwrap();
            assert_eq!(payload(&text, "a", 0), base64(&raw(v.iter().map(|x| x.to_le_bytes()))), "{n} f64");
            let k: Vec<i32> = (0..n as i32).map(|k| k * 7919 - 3).collect();
            let mut out = Vec::new();
            write_i32s(&mut out, "b", 1, k.iter().copied()).unwrap();
            let text = String::from_utf8(out).unwrap();
            assert_eq!(payload(&text, "b", 0), base64(&raw(k.iter().map(|x| x.to_le_bytes()))), "{n} i32");
        }
    }

    /// Cells: VTK's connectivity and end offsets, for vertices, lines and polygons.
    #[test]
    fn cell_blocks_hold_connectivity_and_end_offsets() {
        let piece = PolyData {
            points: vec![0.0; 12],
            verts: true,
            lines: vec![[0, 1], [1, 2]],
            polys: vec![vec![0, 1, 2], vec![2, 1, 0, 3]],
            ..Default::default()
        };
        let s = piece.to_xml();
        assert!(s.contains("NumberOfPoints=\"4\" NumberOfVerts=\"4\" NumberOfLines=\"2\" NumberOfStrips=\"0\" NumberOfPolys=\"2\""));
        let i32s = |v: &[i32]| base64(&raw(v.iter().map(|x| x.to_le_bytes())));
        // Verts, Lines, Polys in that order
        assert_eq!(payload(&s, "connectivity", 0), i32s(&[0, 1, 2, 3]));
        assert_eq!(payload(&s, "offsets", 0), i32s(&[1, 2, 3, 4]));
        assert_eq!(payload(&s, "connectivity", 1), i32s(&[0, 1, 1, 2]));
        assert_eq!(payload(&s, "offsets", 1), i32s(&[2, 4]));
        assert_eq!(payload(&s, "connectivity", 2), i32s(&[0, 1, 2, 2, 1, 0, 3]));
        assert_eq!(payload(&s, "offsets", 2), i32s(&[3, 7]));
    }
}
