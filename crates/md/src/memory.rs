//! The MD engine's memory estimate, checked before a system or a neighbour list is allocated
//! (issue 13). Apart from `neighbor` so that `lattice` can check a crystal before building it
//! without an import circle.

/// Bytes per atom that do not depend on the neighbour count: positions, velocities, forces,
/// images, ids and types (~100 B), the list's reference positions, CSR row and bounds (~40 B), the
/// force workspace (densities, F′, per-thread buffers) and the build's transient copies, rounded
/// up.
pub const BYTES_PER_ATOM: f64 = 512.0;
/// Bytes per listed pair: j (u32) and image code (u8), twice while the per-chunk lists are joined,
/// and the force workspace's copy of the pairs within the cutoff (kept at the list's length).
pub const BYTES_PER_PAIR: f64 = 15.0;

/// An estimate of the MD engine's memory for `n` atoms in `volume` Å³ with neighbour radius
/// `rcs` = cutoff + skin Å: (per-atom part, neighbour-list part) in bytes. The half list holds
/// ρ·(4/3)π·rcs³/2 pairs per atom at number density ρ = n/V (at most all n·255 periodic images).
pub fn memory_estimate(n: usize, volume: f64, rcs: f64) -> (f64, f64) {
    let n = n as f64;
    let per_atom = (n / volume) * 4.0 / 3.0 * std::f64::consts::PI * rcs.powi(3) / 2.0;
    let pairs = n * per_atom.min(n * 255.0 / 2.0);
    (n * BYTES_PER_ATOM, pairs * BYTES_PER_PAIR)
}

/// Refuses a system whose engine would need more than the memory limit
/// ([`sinterscale_core::limits`]); the message gives the atoms, the pairs per atom and the estimate.
pub fn check_memory(n: usize, volume: f64, rcs: f64) -> Result<(), String> {
    let (a, p) = memory_estimate(n, volume, rcs);
    let per = if n > 0 { p / BYTES_PER_PAIR / n as f64 } else { 0.0 };
    sinterscale_core::limits::check_memory(&format!("{n} atoms with {per:.3e} neighbour pairs each (cutoff + skin {rcs} Å)"), a + p)
}
