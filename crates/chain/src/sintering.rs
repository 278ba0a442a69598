//! Stage 3, `sintering`: the hot-pressing cycle with the diffusivity the DEM starts from (the
//! material card of the atomistic stage; the paper's Fig. 6, "initial analysis").

use crate::pipeline::Stage;
use crate::{Env, FigureRef};
use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sinterscale_core::material::MaterialCard;
use sinterscale_dem::process::hot_press::{self, SinterSummary};
use std::path::Path;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SinteringOut {
    pub text: String,
    pub summary: SinterSummary,
    pub figures: Vec<FigureRef>,
}

pub struct Sintering;

impl Stage for Sintering {
    const NAME: &'static str = "sintering";
    type Env<'a> = Env<'a>;
    /// The material card the DEM starts with.
    type Input<'a> = MaterialCard;
    type Output = SinteringOut;

    fn settings(env: &Env, card: &MaterialCard) -> Result<Value> {
        let law = card.gb_diffusion.law();
        Ok(
            json!({"sinter": env.case.dem.text, "start": {"d0": law.d0_m2_s, "q": law.q_j_mol}, "constants": crate::pipeline::dem_constants(card)}),
        )
    }

    fn run(env: &Env, card: &MaterialCard, dir: &Path) -> Result<SinteringOut> {
        let mut s = env.case.dem.setup_card(card, dir, "sinter.toml", dir, 0, false)?;
        let law = card.gb_diffusion.law();
        s.law.params.material.gb_diffusion = law;
        let sum = env.pool.install(|| hot_press::run(&s, &mut |m: &str| (env.say)(&format!("  {m}"))))?;
        let mut text = format!(
            "sintering with D0b = {:.3e} m²/s, Q = {:.1} kJ/mol: ρ {:.4} at the start of the hold, {:.4} after {:.0} min (wall {:.1} s)\n",
            law.d0_m2_s,
            law.q_kj_mol(),
            sum.relative_density_hold_start,
            sum.relative_density_end_of_hold,
            (sum.hold_end_s - sum.hold_start_s) / 60.0,
            sum.wall_s
        );
        for w in &sum.warnings {
            text.push_str(&format!("  warning: {w}\n"));
        }
        Ok(SinteringOut {
            text,
            summary: sum,
            figures: vec![FigureRef::new("Densification with the atomistic diffusivity (before calibration)", "density.png")],
        })
    }
}
