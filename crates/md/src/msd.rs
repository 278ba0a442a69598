//! Mean squared displacement and diffusion coefficients (issue 4); filled in by its own work.
