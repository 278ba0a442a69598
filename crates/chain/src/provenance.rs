//! `RUN/provenance.json`: the code version, the case (text and parsed values), the SHA-256 of
//! every input file, the seeds, every parameter with its source (the card's, then what this run
//! used for the DEM's diffusivity), and each stage's status, wall time and inputs hash.

use crate::atomistic::AtomisticOut;
use crate::calibration::CalibrationOut;
use crate::case::Case;
use crate::pipeline::{code_version, file_hash, Pipeline};
use anyhow::Result;
use serde_json::json;
use sinterscale_core::io::write_json;
use std::path::PathBuf;

/// Writes `RUN/provenance.json` and returns its path.
pub fn write(case: &Case, pipe: &Pipeline, atomistic: &AtomisticOut, calibration: &CalibrationOut) -> Result<PathBuf> {
    let mut hashes = serde_json::Map::new();
    for p in &case.input_files {
        hashes.insert(p.display().to_string(), file_hash(p)?.into());
    }
    let mut values: Vec<serde_json::Value> = case
        .card
        .quantities()
        .iter()
        .map(|(k, q)| json!({"key": k, "value": q.value, "unit": q.unit, "source": q.source, "reference": q.reference}))
        .collect();
    let st = &atomistic.dem_start;
    let start = st.law();
    values.push(json!({"key": "D0b, Q used before calibration", "value": [start.d0_m2_s, start.q_kj_mol()], "unit": "m2/s, kJ/mol", "source": st.source, "reference": st.reference}));
    values.push(json!({"key": "D0b calibrated", "value": calibration.d0b_m2_s, "unit": "m2/s", "source": "fit", "reference": calibration.measured_label}));
    let stages: Vec<serde_json::Value> = pipe
        .records
        .iter()
        // relative to provenance.json's directory (the run directory): right after a move
        .map(|r| {
            let dir = r.dir.strip_prefix(&pipe.run_dir).unwrap_or(&r.dir);
            json!({"name": r.name, "dir": dir, "status": r.status, "wall_s": r.wall_s, "inputs_hash": r.inputs_hash, "code_version": r.code_version})
        })
        .collect();
    let provenance = json!({
        "code_version": code_version(),
        "profile": if case.quick { "quick" } else { "default" },
        "config_file": case.config_file,
        "config_text": case.config_text,
        "config": case.config,
        "input_files_sha256": hashes,
        "seeds": {"case": case.config.case.seed, "synthetic_curve_packing_offset": 1},
        "values": values,
        "stages": stages,
    });
    let path = pipe.run_dir.join("provenance.json");
    write_json(&path, &provenance)?;
    Ok(path)
}
