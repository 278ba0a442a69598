//! Piecewise-linear schedules of a quantity in time (temperature, pressure, strain rate).

use serde::{Deserialize, Serialize};

/// Knots (t_i, v_i) with strictly increasing t_i; linear between knots, constant before the
/// first and after the last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    knots: Vec<(f64, f64)>,
}

impl Schedule {
    pub fn constant(v: f64) -> Self {
        Schedule { knots: vec![(0.0, v)] }
    }

    /// Knots must be non-empty, finite, with strictly increasing times; otherwise a message
    /// saying which knot is wrong.
    pub fn new(knots: Vec<(f64, f64)>) -> Result<Self, String> {
        if knots.is_empty() {
            return Err("a schedule needs at least one [time_s, value] pair".into());
        }
        for (i, &(t, v)) in knots.iter().enumerate() {
            if !(t.is_finite() && v.is_finite()) {
                return Err(format!("pair {i}: [{t}, {v}] is not finite"));
            }
            if i > 0 && t <= knots[i - 1].0 {
                return Err(format!("pair {i}: time {t} s does not increase after {} s", knots[i - 1].0));
            }
        }
        Ok(Schedule { knots })
    }

    pub fn knots(&self) -> &[(f64, f64)] {
        &self.knots
    }

    pub fn eval(&self, t: f64) -> f64 {
        let k = &self.knots;
        if t <= k[0].0 {
            return k[0].1;
        }
        if t >= k[k.len() - 1].0 {
            return k[k.len() - 1].1;
        }
        let i = k.partition_point(|p| p.0 <= t) - 1;
        let (t0, v0) = k[i];
        let (t1, v1) = k[i + 1];
        v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    }

    /// The slope on the piece that starts at or contains `t` (the right derivative).
    pub fn slope_after(&self, t: f64) -> f64 {
        let k = &self.knots;
        if k.len() < 2 || t < k[0].0 || t >= k[k.len() - 1].0 {
            return 0.0;
        }
        let i = k.partition_point(|p| p.0 <= t) - 1;
        (k[i + 1].1 - k[i].1) / (k[i + 1].0 - k[i].0)
    }

    /// ∫ from a to b (exact: the schedule is piecewise linear).
    pub fn integral(&self, a: f64, b: f64) -> f64 {
        let mut pts = vec![a];
        pts.extend(self.knots.iter().map(|p| p.0).filter(|&t| t > a && t < b));
        pts.push(b);
        pts.windows(2).map(|w| 0.5 * (w[1] - w[0]) * (self.eval(w[0]) + self.eval(w[1]))).sum()
    }

    /// The knot times strictly inside (a, b).
    pub fn breakpoints_in(&self, a: f64, b: f64) -> impl Iterator<Item = f64> + '_ {
        self.knots.iter().map(|p| p.0).filter(move |&t| t > a && t < b)
    }

    /// The schedule with every value multiplied by `f` (e.g. −1: a pressure as a stress).
    pub fn scaled(&self, f: f64) -> Schedule {
        Schedule { knots: self.knots.iter().map(|&(t, v)| (t, f * v)).collect() }
    }

    /// True when the value never changes.
    pub fn is_constant(&self) -> bool {
        self.knots.iter().all(|p| p.1 == self.knots[0].1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piecewise_linear() {
        let s = Schedule::new(vec![(10.0, 300.0), (70.0, 1500.0), (100.0, 1500.0)]).unwrap();
        assert_eq!(s.eval(0.0), 300.0);
        assert_eq!(s.eval(40.0), 900.0);
        assert_eq!(s.eval(500.0), 1500.0);
        assert_eq!(s.slope_after(10.0), 20.0);
        assert_eq!(s.slope_after(70.0), 0.0);
        assert_eq!(s.slope_after(5.0), 0.0);
        assert!((s.integral(0.0, 100.0) - (3000.0 + 0.5 * 60.0 * 1800.0 + 30.0 * 1500.0)).abs() < 1e-9);
        assert_eq!(s.breakpoints_in(0.0, 80.0).collect::<Vec<_>>(), vec![10.0, 70.0]);
        assert!(Schedule::new(vec![(0.0, 1.0), (0.0, 2.0)]).unwrap_err().contains("pair 1"));
        assert!(Schedule::new(vec![]).is_err());
    }
}
