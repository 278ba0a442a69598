//! sinterscale-md: the atomistic scale. EAM molecular dynamics in LAMMPS metal units
//! (Å, eV, ps, amu, K, bar), agreeing with LAMMPS to round-off.

pub mod bicrystal;
pub mod msd;
