//! sinterscale-core: what every scale shares.
//!
//! Physical constants and unit conversions at the boundaries between scales, the Arrhenius law
//! and its weighted fit, material cards whose every value carries a unit and a source, strict
//! configuration loading, and the output helpers (atomic writes, CSV with units, JSON, plots)
//! that every stage uses.

pub mod arrhenius;
pub mod checkpoint;
pub mod config;
pub mod constants;
pub mod densification;
pub mod error;
pub mod io;
pub mod limits;
pub mod material;
pub mod moduli_table;
pub mod plot;
pub mod progress;
pub mod ranks;
pub mod schedule;
pub mod stats;
#[cfg(feature = "test-support")]
pub mod test_support;
pub mod units;

pub use error::InputError;
