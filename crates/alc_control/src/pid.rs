//! A longitudinal speed controller: feed-forward of the reference's slope plus PI on the speed
//! error, with acceleration limits (m/s²). Speed in m/s.
//!
//! The car's speed integrates the command (`v̇ = a`), so proportional action alone already
//! removes a constant speed error; the integral term is there for drag-like disturbances
//! (none in the replay) and is off by default.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LongitudinalPid {
    pub kp: f64,
    pub ki: f64,
    pub accel_min_mps2: f64,
    pub accel_max_mps2: f64,
    integral: f64,
}

impl LongitudinalPid {
    pub fn new(kp: f64, ki: f64, accel_min_mps2: f64, accel_max_mps2: f64) -> Self {
        LongitudinalPid { kp, ki, accel_min_mps2, accel_max_mps2, integral: 0.0 }
    }

    /// The acceleration command for reference `v_ref` (changing at `v_ref_slope` m/s²) at speed
    /// `v` over `dt_s`. The integral only grows while the output is not saturated.
    pub fn accel(&mut self, v_ref: f64, v_ref_slope: f64, v: f64, dt_s: f64) -> f64 {
        let e = v_ref - v;
        let unsat = v_ref_slope + self.kp * e + self.ki * (self.integral + e * dt_s);
        let a = unsat.clamp(self.accel_min_mps2, self.accel_max_mps2);
        if a == unsat {
            self.integral += e * dt_s;
        }
        a
    }
}

impl Default for LongitudinalPid {
    /// A 1 s speed response; limits of a highway controller (−3 to +1.5 m/s²).
    fn default() -> Self {
        LongitudinalPid::new(1.0, 0.0, -3.0, 1.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_converges_without_overshoot_and_within_limits() {
        let mut pid = LongitudinalPid::default();
        let mut v = 29.0;
        let mut min_v = f64::MAX;
        for _ in 0..1500 {
            let a = pid.accel(20.0, 0.0, v, 0.01);
            assert!((-3.0..=1.5).contains(&a));
            v += a * 0.01;
            min_v = min_v.min(v);
        }
        assert!((v - 20.0).abs() < 0.01, "{v}");
        assert!(min_v >= 20.0 - 1e-9, "no overshoot: {min_v}");
    }

    #[test]
    fn ramp_is_tracked_with_feed_forward() {
        let mut pid = LongitudinalPid::default();
        let (mut v, mut v_ref) = (29.0, 29.0);
        for _ in 0..200 {
            v_ref -= 2.5 * 0.01;
            v += pid.accel(v_ref, -2.5, v, 0.01) * 0.01;
        }
        assert!((v - v_ref).abs() < 0.05, "{v} vs {v_ref}");
    }
}
