//! Output helpers: atomic writes, CSV tables with units in their headers, JSON summaries, and a
//! strict CSV reader for user tables.
//!
//! Every output goes through [`atomic_write`]: a temporary file in the same directory, flushed
//! and synced, then renamed over the target, so a crash never leaves a half-written file.

use crate::error::InputError;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

fn write_err(path: &Path, source: std::io::Error) -> InputError {
    InputError::Write { path: path.to_path_buf(), source }
}

/// Writes `bytes` to `path` atomically (temporary file + rename), creating parent directories.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), InputError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|e| write_err(path, e))?;
    f.commit()
}

/// A file that appears under its name only when [`AtomicFile::commit`] is called; dropped
/// without commit, it leaves nothing behind.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<Self, InputError> {
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| write_err(path, e))?;
        let name = path.file_name().ok_or_else(|| InputError::File { file: path.to_path_buf(), message: "not a file name".into() })?;
        let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
        let file = std::fs::File::create(&tmp).map_err(|e| write_err(&tmp, e))?;
        Ok(AtomicFile { target: path.to_path_buf(), tmp, file: Some(std::io::BufWriter::new(file)) })
    }

    pub fn path(&self) -> &Path {
        &self.target
    }

    /// Flushes, syncs and renames the temporary file onto the target.
    pub fn commit(mut self) -> Result<(), InputError> {
        let w = self.file.take().expect("AtomicFile used after commit");
        let f = w.into_inner().map_err(|e| write_err(&self.target, e.into_error()))?;
        f.sync_all().map_err(|e| write_err(&self.target, e))?;
        drop(f);
        std::fs::rename(&self.tmp, &self.target).map_err(|e| write_err(&self.target, e))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.file.as_mut().expect("AtomicFile used after commit").write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().expect("AtomicFile used after commit").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Serialises `value` as pretty JSON into `path`, atomically.
pub fn write_json<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), InputError> {
    let mut s = serde_json::to_string_pretty(value).map_err(|e| write_err(path, std::io::Error::other(e)))?;
    s.push('\n');
    atomic_write(path, s.as_bytes())
}

/// Columns whose values are names (categories), not numbers: the column, and its names in the
/// order of their codes. [`Table`] keeps the code (0, 1, …) in memory and writes the name, so
/// that a CSV reader sees `hold`, not `2`; the reader takes the name (or, in older files, the
/// code) back. The vocabulary is part of the output format (docs/outputs.md).
pub const CATEGORIES: &[(&str, &[&str])] = &[
    // the hot press's stage of each row (dem hot_press: 0 cold pressing, then the thermal cycle)
    ("stage", &["pressing", "heating", "hold", "cooling"]),
    // `sinter dem press`: settling under gravity, then the punch
    ("phase", &["settling", "pressing"]),
];

/// The names of a categorical column, if `column` is one.
pub fn category_names(column: &str) -> Option<&'static [&'static str]> {
    CATEGORIES.iter().find(|(c, _)| *c == column).map(|(_, n)| *n)
}

/// The unit suffixes of column names (docs/outputs.md): the quantity in snake case, then its
/// unit in lower case, `_per_` for a quotient and a digit for a power (`time_s`,
/// `temperature_k`, `d_m2_per_s`, `strain_rate_z_per_s`, `eta_s_pa_s`, `msd_a2`); a column
/// without a unit suffix is dimensionless or a count.
pub const UNIT_SUFFIXES: &[&str] = &[
    "_s",
    "_ps",
    "_k",
    "_m",
    "_a",
    "_a2",
    "_a3",
    "_m2",
    "_pa",
    "_pa_s",
    "_bar",
    "_n",
    "_j",
    "_ev",
    "_kg",
    "_per_s",
    "_m_per_s",
    "_m2_per_s",
    "_m3_per_s",
    "_kj_per_mol",
    "_j_per_m2",
];

/// Whether a column name follows the output convention: lower-case ASCII letters, digits and
/// underscores only (no brackets, spaces, `/`, `^` or non-ASCII units such as `Å`), not
/// starting with a digit, and no unit written the old ways (`_1_s`, `_m_s`, `_m2_s`).
pub fn column_name_problem(name: &str) -> Option<String> {
    if name.is_empty() {
        return Some("an empty column name".into());
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')) {
        return Some(format!("`{name}`: `{c}` is not a lower-case letter, digit or `_` (units are suffixes: `time_s`, `d_m2_per_s`)"));
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) || name.starts_with('_') || name.ends_with('_') || name.contains("__") {
        return Some(format!("`{name}`: not a snake-case name"));
    }
    for old in ["_1_s", "_m_s", "_m2_s", "_m3_s"] {
        if name.ends_with(old) || name.contains(&format!("{old}_")) {
            return Some(format!("`{name}`: the unit `{old}` is written `_per_s` style (`_1_s` → `_per_s`, `_m2_s` → `_m2_per_s`)"));
        }
    }
    None
}

fn check_columns(columns: &[String]) {
    for c in columns {
        if let Some(p) = column_name_problem(c) {
            panic!("a CSV column outside the output convention (docs/outputs.md): {p}");
        }
    }
}

/// The sidecar of a CSV file: `DIR/STEM.meta.toml` beside `DIR/STEM.csv`. A CSV we write has no
/// comment lines (pandas' `read_csv` reads it with its defaults); what it needs to be understood
/// (format, provenance, where a synthetic curve came from) is in the sidecar.
pub fn sidecar_path(csv: &Path) -> PathBuf {
    let stem = csv.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    csv.with_file_name(format!("{stem}.meta.toml"))
}

/// Writes `value` as the TOML sidecar of `csv` ([`sidecar_path`]), atomically.
pub fn write_sidecar<T: Serialize>(csv: &Path, value: &T) -> Result<PathBuf, InputError> {
    let path = sidecar_path(csv);
    let text = toml::to_string(value).map_err(|e| write_err(&path, std::io::Error::other(e)))?;
    atomic_write(&path, text.as_bytes())?;
    Ok(path)
}

/// A numeric table whose column names carry their units (`time_s`, `relative_density`); the
/// columns of [`CATEGORIES`] hold a name's code and are written as the name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub fn new<S: Into<String>>(columns: impl IntoIterator<Item = S>) -> Self {
        Table { columns: columns.into_iter().map(Into::into).collect(), rows: Vec::new() }
    }

    /// Appends a row; panics if its length differs from the header (a programming error).
    pub fn push(&mut self, row: Vec<f64>) {
        assert_eq!(row.len(), self.columns.len(), "row length must match the header");
        self.rows.push(row);
    }

    /// Index of a column by name.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// A column's values.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.column_index(name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }

    /// CSV text: header, then rows in shortest round-trip formatting (`{:e}` keeps every bit).
    /// Panics on a column name outside the convention (a programming error: every table we
    /// write follows it, docs/outputs.md).
    pub fn to_csv(&self) -> String {
        check_columns(&self.columns);
        let mut s = self.columns.join(",");
        s.push('\n');
        let names: Vec<Option<&[&str]>> = self.columns.iter().map(|c| category_names(c)).collect();
        for r in &self.rows {
            // NaN is a value not defined for this row (no punch while settling): an empty cell,
            // never the text NaN (issue 13); the reader gives it back as NaN
            let cell = |(v, names): (&f64, &Option<&[&str]>)| match names {
                Some(n) if v.fract() == 0.0 && *v >= 0.0 && (*v as usize) < n.len() => n[*v as usize].to_string(),
                _ if v.is_nan() => String::new(),
                _ => fmt_num(*v),
            };
            let cells: Vec<String> = r.iter().zip(&names).map(cell).collect();
            s.push_str(&cells.join(","));
            s.push('\n');
        }
        s
    }

    pub fn write_csv(&self, path: &Path) -> Result<(), InputError> {
        atomic_write(path, self.to_csv().as_bytes())
    }

    /// Reads a CSV with a header row. Blank lines and lines starting with `#` are skipped; every
    /// cell must be a finite number, except that an empty cell of an `optional` column reads as
    /// NaN (a value not defined for that row: what [`Table::to_csv`] writes for NaN); `required`
    /// columns must be present, `optional` ones may be; any other column is an error (it is
    /// probably a typo).
    pub fn read_csv(path: &Path, required: &[&str], optional: &[&str]) -> Result<Table, InputError> {
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Read { path: path.to_path_buf(), source })?;
        Self::parse_csv(&text, path, required, optional)
    }

    pub fn parse_csv(text: &str, file: &Path, required: &[&str], optional: &[&str]) -> Result<Table, InputError> {
        Self::parse_csv_lines(text, file, required, optional).map(|(t, _)| t)
    }

    /// [`Table::parse_csv`], and the 1-based line number of every row (for row-level messages).
    pub fn parse_csv_lines(text: &str, file: &Path, required: &[&str], optional: &[&str]) -> Result<(Table, Vec<usize>), InputError> {
        let err = |line: usize, message: String| InputError::Table { file: file.to_path_buf(), line, message };
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (hline, header) = lines
            .next()
            .ok_or_else(|| InputError::File { file: file.to_path_buf(), message: "empty table: expected a header row".into() })?;
        let columns: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        for c in &columns {
            if !required.contains(&c.as_str()) && !optional.contains(&c.as_str()) {
                let mut all: Vec<&str> = required.to_vec();
                all.extend_from_slice(optional);
                return Err(err(hline + 1, format!("unknown column `{c}`; expected columns {}", all.join(", "))));
            }
        }
        for r in required {
            if !columns.iter().any(|c| c == r) {
                return Err(err(hline + 1, format!("missing column `{r}`; the header is `{}`", header.trim())));
            }
        }
        let mut rows = Vec::new();
        let mut row_lines = Vec::new();
        for (ln, line) in lines {
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != columns.len() {
                return Err(err(ln + 1, format!("{} cells, expected {} (the header's columns)", cells.len(), columns.len())));
            }
            let mut row = Vec::with_capacity(cells.len());
            for (c, cell) in cells.iter().enumerate() {
                if cell.is_empty() && !required.contains(&columns[c].as_str()) {
                    // a value not defined for this row (what `to_csv` writes for NaN), in a
                    // column the caller can do without
                    row.push(f64::NAN);
                    continue;
                }
                if let Some(k) = category_names(&columns[c]).and_then(|n| n.iter().position(|n| n == cell)) {
                    row.push(k as f64);
                    continue;
                }
                let v: f64 = cell.parse().map_err(|_| {
                    let expected = match category_names(&columns[c]) {
                        Some(n) => format!("one of {}", n.join(", ")),
                        None => "a number".to_string(),
                    };
                    err(ln + 1, format!("column `{}`: \"{cell}\" is not {expected}", columns[c]))
                })?;
                if !v.is_finite() {
                    return Err(err(ln + 1, format!("column `{}`: {cell} is not finite", columns[c])));
                }
                row.push(v);
            }
            rows.push(row);
            row_lines.push(ln + 1);
        }
        if rows.is_empty() {
            return Err(InputError::File { file: file.to_path_buf(), message: "the table has a header but no data rows".into() });
        }
        Ok((Table { columns, rows }, row_lines))
    }
}

/// One cell of a [`RecordTable`]: a label or a number, each in the format its column promises.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// A name, always in double quotes (a boundary like `[100-110]` reads as one token).
    Name(String),
    /// A bare word (species, region); quoted only if it holds a comma, quote or line break.
    Word(String),
    /// A count.
    Int(i64),
    /// A number in [`fmt_num`]'s shortest round trip.
    Num(f64),
    /// A number always with an exponent (`1.5e-13`, `3e-1`), for columns spanning decades.
    Sci(f64),
    /// No value (an optional quantity not defined for this row).
    Empty,
}

impl Cell {
    /// An optional number with an exponent, empty when absent.
    pub fn sci_opt(v: Option<f64>) -> Cell {
        v.map_or(Cell::Empty, Cell::Sci)
    }

    fn write(&self, out: &mut String) {
        let quoted = |out: &mut String, s: &str| {
            out.push('"');
            out.push_str(&s.replace('"', "\"\""));
            out.push('"');
        };
        match self {
            Cell::Name(s) => quoted(out, s),
            Cell::Word(s) if s.contains([',', '"', '\n', '\r']) => quoted(out, s),
            Cell::Word(s) => out.push_str(s),
            Cell::Int(i) => out.push_str(&i.to_string()),
            Cell::Num(v) => out.push_str(&fmt_num(*v)),
            Cell::Sci(v) => out.push_str(&format!("{v:e}")),
            Cell::Empty => {}
        }
    }
}

/// A CSV table whose rows mix labels and numbers (results per system, species and region); the
/// numeric [`Table`] is for series that are read back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordTable {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Cell>>,
}

impl RecordTable {
    pub fn new<S: Into<String>>(columns: impl IntoIterator<Item = S>) -> Self {
        RecordTable { columns: columns.into_iter().map(Into::into).collect(), rows: Vec::new() }
    }

    /// Appends a row; panics if its length differs from the header (a programming error).
    pub fn push(&mut self, row: Vec<Cell>) {
        assert_eq!(row.len(), self.columns.len(), "row length must match the header");
        self.rows.push(row);
    }

    /// The CSV text; panics on a column name outside the convention, as [`Table::to_csv`].
    pub fn to_csv(&self) -> String {
        check_columns(&self.columns);
        let mut s = self.columns.join(",");
        s.push('\n');
        for r in &self.rows {
            for (k, c) in r.iter().enumerate() {
                if k > 0 {
                    s.push(',');
                }
                c.write(&mut s);
            }
            s.push('\n');
        }
        s
    }

    pub fn write_csv(&self, path: &Path) -> Result<(), InputError> {
        atomic_write(path, self.to_csv().as_bytes())
    }
}

/// Formats a number so that it parses back to the same f64 (Rust's shortest round trip).
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 || (v.abs() >= 1e-4 && v.abs() < 1e7) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Serde for an f64 that may be NaN (a value not known yet, e.g. the punch's start while
/// settling): serde_json writes NaN as `null`, and `null` reads back as NaN.
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(*v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/out.txt");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        let names: Vec<_> = std::fs::read_dir(p.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn uncommitted_file_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"half").unwrap();
        }
        assert!(!p.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let mut t = Table::new(["temperature_k", "d_m2_per_s"]);
        t.push(vec![1573.0, 1.234_567_890_123e-13]);
        t.push(vec![0.1 + 0.2, -3.0e-300]);
        let back = Table::parse_csv(&t.to_csv(), Path::new("x.csv"), &["temperature_k", "d_m2_per_s"], &[]).unwrap();
        assert_eq!(back, t);
    }

    /// Issue 13: a value not defined for a row (NaN in memory) is an empty cell, never the text
    /// NaN, and reads back as NaN in an optional column; in a required column it is an error.
    #[test]
    fn undefined_values_are_empty_cells() {
        let mut t = Table::new(["time_s", "punch_height_m"]);
        t.push(vec![0.5, f64::NAN]);
        t.push(vec![1.0, 2e-5]);
        let text = t.to_csv();
        assert_eq!(text, "time_s,punch_height_m\n0.5,\n1,2e-5\n");
        let back = Table::parse_csv(&text, Path::new("x.csv"), &["time_s"], &["punch_height_m"]).unwrap();
        assert!(back.rows[0][1].is_nan() && back.rows[1][1] == 2e-5);
        let e = Table::parse_csv(&text, Path::new("x.csv"), &["time_s", "punch_height_m"], &[]).unwrap_err().to_string();
        assert!(e.contains("x.csv:2") && e.contains("punch_height_m"), "{e}");
        let e = Table::parse_csv("a\nNaN\n", Path::new("y.csv"), &[], &["a"]).unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
    }

    #[test]
    fn record_table_cells_keep_their_formats() {
        let mut t = RecordTable::new(["system", "temperature_k", "species", "d", "d_m2_per_s", "plateau_a2", "delta_d_m3_per_s"]);
        t.push(vec![
            Cell::Name("[100-110]".into()),
            Cell::Num(1573.0),
            Cell::Word("all".into()),
            Cell::Int(2),
            Cell::Sci(1.25e-13),
            Cell::Sci(0.3),
            Cell::sci_opt(None),
        ]);
        t.push(vec![
            Cell::Name("a \"b\"".into()),
            Cell::Num(0.1 + 0.2),
            Cell::Word("x,y".into()),
            Cell::Int(-3),
            Cell::Sci(0.0),
            Cell::Sci(f64::MAX),
            Cell::sci_opt(Some(2.5e-22)),
        ]);
        assert_eq!(
            t.to_csv(),
            "system,temperature_k,species,d,d_m2_per_s,plateau_a2,delta_d_m3_per_s\n\"[100-110]\",1573,all,2,1.25e-13,3e-1,\n\"a \"\"b\"\"\",0.30000000000000004,\"x,y\",-3,0e0,1.7976931348623157e308,2.5e-22\n"
        );
    }

    #[test]
    fn csv_errors_name_line_and_column() {
        let f = Path::new("d.csv");
        let e = Table::parse_csv("T_K,D_m2_s\n1573,abc\n", f, &["T_K", "D_m2_s"], &[]).unwrap_err();
        assert!(e.to_string().contains("d.csv:2") && e.to_string().contains("D_m2_s"), "{e}");
        let e = Table::parse_csv("T_K,D\n1573,1\n", f, &["T_K", "D_m2_s"], &[]).unwrap_err();
        assert!(e.to_string().contains("unknown column `D`"), "{e}");
        let e = Table::parse_csv("T_K\n1573\n", f, &["T_K", "D_m2_s"], &[]).unwrap_err();
        assert!(e.to_string().contains("missing column `D_m2_s`"), "{e}");
        let e = Table::parse_csv("T_K,D_m2_s\n1573\n", f, &["T_K", "D_m2_s"], &[]).unwrap_err();
        assert!(e.to_string().contains("1 cells, expected 2"), "{e}");
        let e = Table::parse_csv("# only a comment\n", f, &["T_K"], &[]).unwrap_err();
        assert!(e.to_string().contains("empty table"), "{e}");
    }

    /// Issue 20: a categorical column is written as names (pandas reads `hold`, not 2) and read
    /// back to the same codes; an old file with the codes still reads; a wrong name is refused
    /// with the names expected.
    #[test]
    fn categories_are_written_as_names_and_read_back() {
        let mut t = Table::new(["stage", "time_s"]);
        for (k, time) in [(0.0, 0.0), (1.0, 30.0), (2.0, 5400.0), (3.0, 7000.0)] {
            t.push(vec![k, time]);
        }
        let csv = t.to_csv();
        assert_eq!(csv, "stage,time_s\npressing,0\nheating,30\nhold,5400\ncooling,7000\n");
        let f = Path::new("s.csv");
        assert_eq!(Table::parse_csv(&csv, f, &["stage", "time_s"], &[]).unwrap(), t);
        let old = Table::parse_csv("stage,time_s\n2,1\n", f, &["stage", "time_s"], &[]).unwrap();
        assert_eq!(old.rows, vec![vec![2.0, 1.0]]);
        let e = Table::parse_csv("stage,time_s\nsoak,1\n", f, &["stage", "time_s"], &[]).unwrap_err().to_string();
        assert!(e.contains("s.csv:2") && e.contains("one of pressing, heating, hold, cooling"), "{e}");
    }

    #[test]
    fn column_names_follow_the_unit_convention() {
        for good in [
            "time_s",
            "temperature_k",
            "d_inst_m2_per_s",
            "strain_rate_z_per_s",
            "eta_s_pa_s",
            "msd_gb_all_a2",
            "relative_density",
            "stage",
        ] {
            assert_eq!(column_name_problem(good), None, "{good}");
        }
        for bad in ["T [K]", "D_avg [m^2/s]", "temp_K", "strain_rate_z_1_s", "punch_velocity_m_s", "d0b_m2_s", "plateau_Å2", "", "2theta"]
        {
            assert!(column_name_problem(bad).is_some(), "{bad}");
        }
    }

    #[test]
    #[should_panic(expected = "outside the output convention")]
    fn a_table_outside_the_convention_is_not_written() {
        let _ = Table::new(["T [K]"]).to_csv();
    }

    #[test]
    fn a_sidecar_sits_beside_its_csv() {
        assert_eq!(sidecar_path(Path::new("run/05-moduli/moduli-table.csv")), Path::new("run/05-moduli/moduli-table.meta.toml"));
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("c.csv");
        let p = write_sidecar(&csv, &serde_json::json!({ "source": "dem", "d0b_m2_s": 9e-5 })).unwrap();
        let back: toml::Value = toml::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        assert_eq!(back["source"].as_str(), Some("dem"));
    }
}
