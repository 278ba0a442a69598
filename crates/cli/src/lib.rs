//! The `sinter` command line as a library: the commands (their argument structs and run
//! functions), the chain and the output context; `main.rs` parses the arguments and dispatches.
//! A library so that the fuzz harness (crates/fuzz) calls each command's own parse-and-validate
//! step rather than a copy of it.

pub mod cmd;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod output;
