//! sinterscale-continuum: the macroscopic viscous sintering model (docs/model.md §4, the paper's
//! eqs. 8–15).
//!
//! * [`moduli`]: η_s(ρ, T), η_v(ρ, T), σ_sint(ρ): Skorokhod's closed forms, the fitted forms
//!   φ = a ρ^b, ψ = c ρ^d/(1−ρ)^e and their least-squares fit, monotone interpolation,
//!   temperature scaling η ∝ T/D(T);
//! * [`table`]: the moduli-table file written by the DEM side and read here;
//! * [`point`]: the θ-scheme material-point integrator with mixed stress/strain-rate control
//!   and the standard loading paths;
//! * [`closed_form`]: Skorokhod's densification curves for the tests;
//! * [`extract`]: moduli from averaged stress and viscous strain rate (eq. 14);
//! * [`case`]: the `sinter macro` case file, its run and its outputs;
//! * [`fem`]: axisymmetric finite elements for parts (updated Lagrangian, B-bar Q1, friction);
//! * [`part`]: the `sinter part` case file, its run and its outputs.
//!
//! Documentation of the inputs and file formats: docs/continuum.md.

pub mod case;
pub mod closed_form;
pub mod dem_series;
pub mod extract;
pub mod fem;
pub mod moduli;
pub mod neck;
pub mod part;
pub mod point;
pub mod rve_series;
pub mod schedule;
pub mod table;

pub use extract::{moduli_from_averages, moduli_from_principal, Eq14};
pub use moduli::{fit_moduli, Moduli, ModuliFit, ModuliSample, ModuliSource, PowerForm, Skorokhod, TemperatureScaling};
pub use point::{Control, Elasticity, Loading, Model, Record, Settings, SolveError};
pub use schedule::Schedule;
pub use table::{Interpolation, ModuliTable, Provenance, TabulatedModuli};
