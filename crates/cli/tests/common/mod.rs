//! What the `sinter md …` CLI tests share: the shared directory, running the binary, and the
//! tiny [100-110] diffusion study (a 15 Å-grain bicrystal, 2 ps NPT + short NVT at 2 fs).
#![allow(dead_code)] // each test file uses its own part

use std::path::{Path, PathBuf};
use std::process::Command;

/// The shared directory when it holds the NiAl potential (else the caller skips, saying so).
pub fn shared() -> Option<PathBuf> {
    sinterscale_core::test_support::shared_file(sinterscale_core::test_support::NIAL_POTENTIAL)
        .map(|_| sinterscale_core::config::shared_dir())
}

/// Runs `sinter ARGS` in `dir`: (success, stdout, stderr).
pub fn sinter(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sinter")).args(args).current_dir(dir).output().expect("runs sinter");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// The tiny [100-110] study with this potential file, temperatures (a TOML array's items) and
/// production length; output `study`, 3 blocks, no static properties.
pub fn tiny_study(potential: &str, temperatures_k: &str, production_ps: f64) -> String {
    format!(
        r#"
potential = "{potential}"
output = "study"
systems = ["[100-110]"]
temperatures_k = [{temperatures_k}]
static_properties = false
[md]
dt_fs = 2.0
equilibration_ps = 2.0
production_ps = {production_ps:.1}
sample_every_ps = 0.1
tdamp_ps = 0.1
pdamp_ps = 1.0
[bicrystal]
grain_thickness_a = 15.0
translation_grid = [2, 1]
[analysis]
slab_width_nm = 0.5
blocks = 3
"#
    )
}
