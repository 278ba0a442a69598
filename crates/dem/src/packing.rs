//! Initial packings: random sequential insertion of non-overlapping spheres in the die (a loose
//! packing, then settled by the engine) or in a periodic box (a gas, then compacted by the
//! engine: `process::rve`), and `x y z r` text files.

use crate::distribution::SizeDistribution;
use glam::DVec3;
use rand::{Rng, SeedableRng};
use sinterscale_core::InputError;
use std::path::Path;

/// Sphere centres and radii.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Packing {
    pub centres: Vec<DVec3>,
    pub radii: Vec<f64>,
}

impl Packing {
    pub fn len(&self) -> usize {
        self.centres.len()
    }
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }
    pub fn solid_volume(&self) -> f64 {
        self.radii.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum()
    }
    /// Largest overlap between two spheres, or between a sphere and the die (radius `rc`, bottom 0).
    pub fn max_overlap(&self, rc: f64) -> f64 {
        let mut m = 0.0f64;
        for i in 0..self.len() {
            let (c, r) = (self.centres[i], self.radii[i]);
            m = m.max(r - c.z).max(r + (c.x * c.x + c.y * c.y).sqrt() - rc);
            for j in 0..i {
                m = m.max(r + self.radii[j] - (c - self.centres[j]).length());
            }
        }
        m
    }
}

/// Random sequential insertion gives up after this many failed attempts in a row: the region is
/// then jammed (in the paper's die the runs of failures stay below 3000 at the default solid
/// fraction 0.25 and below 5e4 at 0.30; at 0.32 they reach 3e6 and 1751 spheres need 8.7e6
/// attempts, beyond that insertion does not finish). Without it, 60 000 spheres asked at a
/// fraction of 0.5 took 3e8 attempts (minutes) to fail.
pub const MAX_FAILURES_IN_A_ROW: usize = 1_000_000;

/// Random sequential addition of `n` spheres with radii from `dist` into the cylinder of radius
/// `die_radius` between z = 0 and z = `height`, none overlapping another or the die (seeded).
/// When the region is too full the error says how many spheres fit.
pub fn random_loose(n: usize, dist: &SizeDistribution, die_radius: f64, height: f64, seed: u64) -> Result<Packing, String> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let rmax = dist.r_max();
    if !((2.0 * height).is_finite() && (2.0 * die_radius).is_finite()) {
        return Err(format!(
            "the insertion region (radius {die_radius:e} m, height {height:e} m) is beyond the lengths the engine can represent"
        ));
    }
    if 2.0 * rmax >= height || rmax >= die_radius {
        return Err(format!("the largest sphere (r = {rmax:e} m) does not fit the insertion region"));
    }
    // Cells at least one largest diameter wide find every overlap in the ±1 stencil; wider cells
    // find the same ones, so a tall, sparse region gets cells wide enough for at most ~4 per
    // sphere (a region of 1e-300 solid fraction asked for 335 GB of cells).
    let mut cell = 2.0 * rmax;
    // (counted in f64: a count beyond usize must not wrap around)
    let cells_of = |cell: f64| -> (f64, f64) { ((2.0 * die_radius / cell).ceil() + 1.0, (height / cell).ceil() + 1.0) };
    let max_cells = (4.0 * n as f64).max(64.0);
    while {
        let (nxy, nz) = cells_of(cell);
        nxy * nxy * nz > max_cells
    } {
        cell *= 2.0;
    }
    let (nxy, nz) = cells_of(cell);
    let (nxy, nz) = (nxy as usize, nz as usize);
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); nxy * nxy * nz];
    let key = |c: DVec3| -> (usize, usize, usize) {
        (
            (((c.x + die_radius) / cell) as usize).min(nxy - 1),
            (((c.y + die_radius) / cell) as usize).min(nxy - 1),
            ((c.z / cell) as usize).min(nz - 1),
        )
    };
    let mut p = Packing::default();
    let max_attempts = 5_000usize.saturating_mul(n.max(100));
    let mut attempts = 0usize;
    let mut failed_in_a_row = 0usize;
    let mut r = dist.sample(&mut rng);
    while p.len() < n {
        attempts += 1;
        failed_in_a_row += 1;
        if attempts > max_attempts || failed_in_a_row > MAX_FAILURES_IN_A_ROW {
            let fill = p.solid_volume() / (std::f64::consts::PI * die_radius * die_radius * height);
            let why = if attempts > max_attempts {
                format!("in {attempts} attempts")
            } else {
                format!("{MAX_FAILURES_IN_A_ROW} insertions in a row failed, the region is jammed at a solid fraction of {fill:.3}")
            };
            return Err(format!("only {} of {n} spheres fit without overlap: {why} (raise the insertion height)", p.len()));
        }
        let rr = die_radius - r;
        let rad = rr * rng.gen::<f64>().sqrt();
        let th = std::f64::consts::TAU * rng.gen::<f64>();
        let c = DVec3::new(rad * th.cos(), rad * th.sin(), r + (height - 2.0 * r) * rng.gen::<f64>());
        let (kx, ky, kz) = key(c);
        let mut ok = true;
        'search: for z in kz.saturating_sub(1)..(kz + 2).min(nz) {
            for y in ky.saturating_sub(1)..(ky + 2).min(nxy) {
                for x in kx.saturating_sub(1)..(kx + 2).min(nxy) {
                    for &j in &grid[(z * nxy + y) * nxy + x] {
                        let s = r + p.radii[j as usize];
                        if (p.centres[j as usize] - c).length_squared() < s * s {
                            ok = false;
                            break 'search;
                        }
                    }
                }
            }
        }
        if ok {
            failed_in_a_row = 0;
            grid[(kz * nxy + ky) * nxy + kx].push(p.len() as u32);
            p.centres.push(c);
            p.radii.push(r);
            r = dist.sample(&mut rng);
        }
    }
    p.centres.shrink_to_fit();
    p.radii.shrink_to_fit();
    Ok(p)
}

/// Random sequential addition of `n` spheres with radii from `dist` into the periodic cube of
/// edge `edge` (none overlapping another or its periodic images; seeded). Radii are drawn
/// first and inserted largest first, which lets a dense gas (solid fraction up to ~0.35) fill.
pub fn random_periodic(n: usize, dist: &SizeDistribution, edge: f64, seed: u64) -> Result<Packing, String> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    if !(edge.is_finite() && edge > 0.0) {
        return Err(format!("the periodic box edge {edge:e} m must be positive and finite"));
    }
    let mut radii: Vec<f64> = (0..n).map(|_| dist.sample(&mut rng)).collect();
    let rmax = radii.iter().copied().fold(0.0, f64::max);
    if 6.0 * rmax > edge {
        return Err(format!("the largest sphere (r = {rmax:e} m) is too large for a periodic box of edge {edge:e} m"));
    }
    radii.sort_by(|a, b| b.total_cmp(a));
    // cells of at least one largest diameter: the ±1 stencil (wrapped) finds every overlap
    let m = ((edge / (2.0 * rmax)).floor() as usize).clamp(3, 1 << 10);
    let h = edge / m as f64;
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); m * m * m];
    let key =
        |c: DVec3| -> [usize; 3] { [((c.x / h) as usize).min(m - 1), ((c.y / h) as usize).min(m - 1), ((c.z / h) as usize).min(m - 1)] };
    let image = |d: f64| d - edge * (d / edge).round();
    let mut p = Packing::default();
    let max_attempts = 5_000usize.saturating_mul(n.max(100));
    let mut attempts = 0usize;
    for &r in &radii {
        loop {
            attempts += 1;
            if attempts > max_attempts {
                return Err(format!("only {} of {n} spheres fit without overlap in {attempts} attempts (enlarge the box)", p.len()));
            }
            let c = DVec3::new(edge * rng.gen::<f64>(), edge * rng.gen::<f64>(), edge * rng.gen::<f64>());
            let [kx, ky, kz] = key(c);
            let mut ok = true;
            'search: for dz in [m - 1, 0, 1] {
                for dy in [m - 1, 0, 1] {
                    for dx in [m - 1, 0, 1] {
                        let cell = (((kz + dz) % m) * m + (ky + dy) % m) * m + (kx + dx) % m;
                        for &j in &grid[cell] {
                            let q = p.centres[j as usize];
                            let s = r + p.radii[j as usize];
                            let (x, y, z) = (image(q.x - c.x), image(q.y - c.y), image(q.z - c.z));
                            if x * x + y * y + z * z < s * s {
                                ok = false;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if ok {
                grid[(kz * m + ky) * m + kx].push(p.len() as u32);
                p.centres.push(c);
                p.radii.push(r);
                break;
            }
        }
    }
    Ok(p)
}

/// Reads `x y z r` lines (metres; `#` comments and blank lines skipped).
pub fn read_xyzr(path: &Path) -> Result<Packing, InputError> {
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Read { path: path.to_path_buf(), source })?;
    parse_xyzr(&text, path)
}

pub fn parse_xyzr(text: &str, file: &Path) -> Result<Packing, InputError> {
    let mut p = Packing::default();
    for (k, line) in text.lines().enumerate() {
        let s = line.split('#').next().unwrap_or("").trim();
        if s.is_empty() {
            continue;
        }
        let err = |message: String| InputError::Table { file: file.to_path_buf(), line: k + 1, message };
        let v: Vec<&str> = s.split_whitespace().collect();
        if v.len() != 4 {
            return Err(err(format!("expected 4 numbers `x y z r` (metres), found {} fields", v.len())));
        }
        let mut x = [0.0; 4];
        for (m, f) in v.iter().enumerate() {
            x[m] = f.parse::<f64>().map_err(|_| err(format!("field {} `{f}` is not a number", m + 1)))?;
            if !x[m].is_finite() {
                return Err(err(format!("field {} `{f}` is not finite", m + 1)));
            }
        }
        if x[3] <= 0.0 {
            return Err(err(format!("radius {} must be positive", x[3])));
        }
        p.centres.push(DVec3::new(x[0], x[1], x[2]));
        p.radii.push(x[3]);
    }
    if p.is_empty() {
        return Err(InputError::File { file: file.to_path_buf(), message: "no particles (expected lines `x y z r` in metres)".into() });
    }
    Ok(p)
}

/// Writes `x y z r` lines, atomically.
pub fn write_xyzr(path: &Path, p: &Packing) -> Result<(), InputError> {
    let mut s = String::from("# x y z r  (m)\n");
    for (c, r) in p.centres.iter().zip(&p.radii) {
        s.push_str(&format!("{:.9e} {:.9e} {:.9e} {:.9e}\n", c.x, c.y, c.z, r));
    }
    sinterscale_core::io::atomic_write(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insertion_is_seeded_and_overlap_free() {
        let d = SizeDistribution::Uniform { min: 3.6e-6, max: 4.4e-6 };
        let a = random_loose(300, &d, 50e-6, 40e-6, 5).unwrap();
        assert_eq!(a, random_loose(300, &d, 50e-6, 40e-6, 5).unwrap());
        assert_eq!(a.len(), 300);
        assert!(a.max_overlap(50e-6) <= 0.0);
        assert!(random_loose(10_000, &d, 20e-6, 20e-6, 5).unwrap_err().contains("only"));
    }

    /// Issue 13: a region 1e290 m tall (from a solid fraction of 1e-300) indexed out of bounds;
    /// the cell grid is now bounded by the sphere count, and the spheres are the same ones as
    /// with the fine grid (the grid only finds the candidates of the exact overlap test).
    #[test]
    fn tall_sparse_regions_get_a_bounded_grid_and_the_same_packing() {
        let d = SizeDistribution::Uniform { min: 3.6e-6, max: 4.4e-6 };
        let p = random_loose(50, &d, 50e-6, 1e290, 5).unwrap();
        assert_eq!(p.len(), 50);
        assert!(p.max_overlap(50e-6) <= 0.0);
        assert!(random_loose(50, &d, 50e-6, f64::INFINITY, 5).unwrap_err().contains("beyond the lengths"));
        // found by the fuzz harness: a die radius of 1e308 (2R overflows) indexed an empty grid
        assert!(random_loose(15, &d, 1e308, 30.0, 5).unwrap_err().contains("beyond the lengths"));
        assert_eq!(random_loose(15, &d, 1e300, 30.0, 5).unwrap().len(), 15);
        // 300 spheres in 40 µm: 13 × 13 × 6 fine cells ≤ 4 per sphere, so the bound does not bite ...
        let fine = random_loose(300, &d, 50e-6, 40e-6, 5).unwrap();
        // ... in 4 mm it does (13 × 13 × 456 fine cells > 1200): the accepted spheres must not change.
        let tall = random_loose(300, &d, 50e-6, 4e-3, 5).unwrap();
        let unbounded = {
            // the same insertion with a grid of one cell (every sphere a candidate)
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
            let mut q = Packing::default();
            let mut r = d.sample(&mut rng);
            while q.len() < 300 {
                let rr = 50e-6 - r;
                let rad = rr * rng.gen::<f64>().sqrt();
                let th = std::f64::consts::TAU * rng.gen::<f64>();
                let c = DVec3::new(rad * th.cos(), rad * th.sin(), r + (4e-3 - 2.0 * r) * rng.gen::<f64>());
                if q.centres.iter().zip(&q.radii).all(|(x, s)| (*x - c).length_squared() >= (r + s) * (r + s)) {
                    q.centres.push(c);
                    q.radii.push(r);
                    r = d.sample(&mut rng);
                }
            }
            q
        };
        assert_eq!(tall, unbounded);
        assert_eq!(fine.len(), 300);
    }

    /// Found by the fuzz harness: 60 000 spheres at a solid fraction of 0.5 took minutes to fail;
    /// a jammed region now fails after a million failed insertions in a row, with its fraction.
    #[test]
    fn a_jammed_region_fails_fast_with_its_fraction() {
        let d = SizeDistribution::Uniform { min: 3.6e-6, max: 4.4e-6 };
        // 20 000 spheres of 4 µm in a region of 100 µm radius, 2.5 mm high: a fraction of 0.5
        let v = 20_000.0 * 4.0 / 3.0 * std::f64::consts::PI * 4e-6f64.powi(3);
        let h = v / (0.5 * std::f64::consts::PI * 100e-6f64.powi(2));
        let t0 = std::time::Instant::now();
        let e = random_loose(20_000, &d, 100e-6, h, 1).unwrap_err();
        assert!(e.contains("insertions in a row failed") && e.contains("jammed at a solid fraction of 0.3"), "{e}");
        // well below the 5000 attempts per sphere (1e8) of the old budget: seconds, not minutes
        assert!(t0.elapsed().as_secs_f64() < 60.0, "{:?}", t0.elapsed());
    }

    #[test]
    fn xyzr_errors_name_the_line() {
        let f = Path::new("p.txt");
        let p = parse_xyzr("# c\n1 2 3 0.5\n\n4 5 6 1e-6\n", f).unwrap();
        assert_eq!(p.len(), 2);
        let e = parse_xyzr("1 2 3 0.5\n1 2 x 1\n", f).unwrap_err();
        assert!(e.to_string().contains("p.txt:2") && e.to_string().contains("`x`"), "{e}");
        let e = parse_xyzr("1 2 3\n", f).unwrap_err();
        assert!(e.to_string().contains("4 numbers"), "{e}");
        assert!(parse_xyzr("1 2 3 -1\n", f).is_err());
        assert!(parse_xyzr("# nothing\n", f).is_err());
    }
}
