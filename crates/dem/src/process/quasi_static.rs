//! Adaptive mass scaling for the quasi-static sintering runs (docs/model.md §2.5; issue 15, item 3).
//!
//! The sintering stage scales the masses so that a step Δt is a fixed fraction of the stiffest
//! contact's period: m = (Δt/f)² k_max. The kinetic energy of the flow then grows as Δt² (its
//! velocities are set by the viscous flow, not by the masses), and so do the inertial forces in
//! the unbalanced-force ratio. A run is quasi-static when both stay well below their limits
//! (kinetic/elastic energy < 0.05 and unbalanced force < 0.01 by default). [`AdaptiveStep`]
//! works on the levels Δt = Δt_max/2^k over windows of [`WINDOW`] checks: one level down
//! (masses /4) when the window's median of either ratio is above 0.8 of its limit, one level
//! back up when the window's largest values are below 0.4 of both, never above Δt_max. The
//! median ignores the bursts of a packing (a contact network rearranging, the sintering forces
//! switching on at T_start, contacts that form with their sintering force at once), whose
//! unbalanced force does not fall with the masses — a smaller mass only shortens them — while a
//! sustained inertial excess does. (The measured floor of the unbalanced-force ratio in the
//! sintering stage, ~2e-3, is of the second kind: it stays at Δt/64.) A check that cannot
//! measure (no elastic energy yet) changes nothing.

use serde::{Deserialize, Serialize};

/// The step of a sintering stage, adapted to its quasi-static checks (serialised whole, window
/// included, so that a checkpointed cycle resumes bit for bit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveStep {
    /// The largest step, s.
    pub dt_max: f64,
    /// Δt = dt_max / 2^level.
    pub level: u32,
    /// The deepest level allowed, 4 (Δt_max/16): a run that would need more is reported by its
    /// checks, not hidden.
    pub max_level: u32,
    pub kinetic_to_elastic_max: f64,
    pub unbalanced_max: f64,
    /// A window's largest kinetic/elastic ratio below this share of its setpoint lets the step
    /// double ([`UP`] by default, as for the unbalanced force). The kinetic energy grows as Δt²,
    /// so only a share under DOWN/4 keeps the doubled step from going straight back down (the
    /// die specimen's cycle at 5 MPa, with UP: 24 changes in 3,600 s, one every ~30 s).
    #[serde(default = "default_up")]
    pub up_kinetic: f64,
    /// The checks since the last change: (kinetic/elastic, unbalanced).
    window: Vec<(f64, f64)>,
    /// Deepest level reached.
    pub deepest: u32,
}

/// Checks per decision.
pub const WINDOW: usize = 6;
/// A window's median above this share of a limit halves the step; its largest values below
/// [`UP`] of both limits double it (the unbalanced force grows about as Δt, the kinetic energy
/// as Δt², so a doubled step stays under the limits).
pub const DOWN: f64 = 0.8;
pub const UP: f64 = 0.4;

fn default_up() -> f64 {
    UP
}

impl AdaptiveStep {
    pub fn new(dt_max: f64, kinetic_to_elastic_max: f64, unbalanced_max: f64) -> Self {
        AdaptiveStep {
            dt_max,
            level: 0,
            max_level: 4,
            kinetic_to_elastic_max,
            unbalanced_max,
            up_kinetic: UP,
            window: Vec::new(),
            deepest: 0,
        }
    }

    /// With the kinetic energy's share for a doubling set to `up` (see [`AdaptiveStep::up_kinetic`]).
    pub fn with_kinetic_up(mut self, up: f64) -> Self {
        self.up_kinetic = up;
        self
    }

    pub fn dt(&self) -> f64 {
        self.dt_max / (1u64 << self.level) as f64
    }

    /// One check with the current ratios; returns the factor by which Δt changes (0.5, 2) or
    /// None. The masses change by its square.
    pub fn check(&mut self, kinetic_to_elastic: f64, unbalanced: f64) -> Option<f64> {
        if !(kinetic_to_elastic.is_finite() && unbalanced.is_finite()) {
            return None;
        }
        self.window.push((kinetic_to_elastic, unbalanced));
        if self.window.len() < WINDOW {
            return None;
        }
        let median = |pick: fn(&(f64, f64)) -> f64| {
            let mut v: Vec<f64> = self.window.iter().map(pick).collect();
            v.sort_by(f64::total_cmp);
            0.5 * (v[(v.len() - 1) / 2] + v[v.len() / 2])
        };
        let largest = |pick: fn(&(f64, f64)) -> f64| self.window.iter().map(pick).fold(0.0, f64::max);
        let (ke, ub) = (median(|c| c.0), median(|c| c.1));
        let (ke_hi, ub_hi) = (largest(|c| c.0), largest(|c| c.1));
        let change = if (ke > DOWN * self.kinetic_to_elastic_max || ub > DOWN * self.unbalanced_max) && self.level < self.max_level {
            self.level += 1;
            self.deepest = self.deepest.max(self.level);
            Some(0.5)
        } else if ke_hi < self.up_kinetic * self.kinetic_to_elastic_max && ub_hi < UP * self.unbalanced_max && self.level > 0 {
            self.level -= 1;
            Some(2.0)
        } else {
            None
        };
        // a full window decides once; the next decision waits for a new one
        self.window.clear();
        change
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_the_window_median_not_a_burst() {
        let mut a = AdaptiveStep::new(0.4, 0.05, 0.01);
        // one burst in a window of calm checks: no change
        for k in 0..WINDOW {
            let ub = if k == 2 { 0.2 } else { 1e-3 };
            assert_eq!(a.check(1e-3, ub), None);
        }
        assert_eq!(a.level, 0);
        // a sustained excess of the force ratio: one level down
        let r: Vec<_> = (0..WINDOW).map(|_| a.check(1e-3, 0.009)).collect();
        assert_eq!(r[WINDOW - 1], Some(0.5));
        assert_eq!(a.dt(), 0.2);
        // calm (all below 0.4 of both limits): back up
        let r: Vec<_> = (0..WINDOW).map(|_| a.check(1e-3, 3e-3)).collect();
        assert_eq!(r[WINDOW - 1], Some(2.0));
        assert_eq!((a.level, a.deepest), (0, 1));
        assert_eq!(a.check(f64::NAN, 0.5), None);
    }
}
