//! Stage 2, `pressing`: DEM cold pressing of the specimen to the target pressure (loose packing,
//! settling, pressing); the green compact's density, coordination and wall stress ratio.

use crate::pipeline::Stage;
use crate::Env;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_core::material::MaterialCard;
use sinterscale_dem::process::hot_press;
use std::path::Path;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PressingOut {
    pub text: String,
    pub particles: usize,
    pub green_density: f64,
    pub green_density_inner: f64,
    pub coordination: f64,
    /// Mean radial wall stress over the axial stress (NaN without an axial stress).
    #[serde(with = "sinterscale_core::io::nan_as_null")]
    pub wall_stress_ratio: f64,
    pub wall_s: f64,
    pub press_csv: String,
}

pub struct Pressing;

impl Stage for Pressing {
    const NAME: &'static str = "pressing";
    type Env<'a> = Env<'a>;
    /// The material card the DEM starts with (its E and ν press the powder).
    type Input<'a> = MaterialCard;
    type Output = PressingOut;

    fn settings(env: &Env, card: &MaterialCard) -> Result<Value> {
        Ok(json!({"sinter": env.case.dem.text, "constants": crate::pipeline::dem_constants(card)}))
    }

    fn run(env: &Env, card: &MaterialCard, dir: &Path) -> Result<PressingOut> {
        let s = env.case.dem.setup_card(card, dir, "sinter.toml", dir, 0, false)?;
        let p = env.pool.install(|| hot_press::press_stage(&s, &mut |m: &str| (env.say)(&format!("  {m}"))))?;
        let g = &p.green;
        let ratio = if g.axial_stress_pa != 0.0 { g.wall_stress_pa / g.axial_stress_pa } else { f64::NAN };
        Ok(PressingOut {
            text: format!(
                "pressing: {} spheres to {:.1} MPa: green density {:.4} (inner {:.4}), coordination {:.2}, wall stress ratio {:.3}\n",
                s.press.packing.len(),
                s.press.target_pressure.unwrap_or(f64::NAN) / 1e6,
                g.relative_density,
                g.relative_density_inner,
                g.coordination,
                ratio
            ),
            particles: s.press.packing.len(),
            green_density: g.relative_density,
            green_density_inner: g.relative_density_inner,
            coordination: g.coordination,
            wall_stress_ratio: ratio,
            wall_s: p.stage_wall.settle_s + p.stage_wall.press_s,
            press_csv: "press.csv".into(),
        })
    }
}
