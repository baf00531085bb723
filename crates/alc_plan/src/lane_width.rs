//! OpenPilot's lane-width estimator (`LanePlanner.update_d_poly`, v0.6.6).
//!
//! Every frame: `certainty += 0.05·(l_prob·r_prob − certainty)`,
//! `estimate += 0.005·(|l_c0 − r_c0| − estimate)`, `speed_width = interp(v, [0, 31], [2.8, 3.5])`,
//! `width = certainty·estimate + (1 − certainty)·speed_width`. Initial certainty 1, estimate
//! and width 3.7 m. Widths in m, speed in m/s.

use alc_core::interp;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneWidthEstimator {
    pub certainty: f64,
    pub estimate_m: f64,
    pub width_m: f64,
}

impl Default for LaneWidthEstimator {
    fn default() -> Self {
        LaneWidthEstimator { certainty: 1.0, estimate_m: 3.7, width_m: 3.7 }
    }
}

impl LaneWidthEstimator {
    /// Updates with one frame's lane constant terms (camera offset applied) and raw probs.
    pub fn update(&mut self, l_c0: f64, r_c0: f64, l_prob: f64, r_prob: f64, speed_mps: f64) -> f64 {
        self.certainty += 0.05 * (l_prob * r_prob - self.certainty);
        self.estimate_m += 0.005 * ((l_c0 - r_c0).abs() - self.estimate_m);
        let speed_width = interp(speed_mps, &[0.0, 31.0], &[2.8, 3.5]);
        self.width_m = self.certainty * self.estimate_m + (1.0 - self.certainty) * speed_width;
        self.width_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_by_hand() {
        let mut e = LaneWidthEstimator::default();
        // cert = 1 + 0.05(0.81 - 1) = 0.9905; est = 3.7 + 0.005(3.6 - 3.7) = 3.6995;
        // speed width at 20 m/s = 2.8 + 0.7·20/31; width = cert·est + (1-cert)·speed width.
        let w = e.update(1.86, -1.74, 0.9, 0.9, 20.0);
        let speed_w = 2.8 + 0.7 * 20.0 / 31.0;
        let expect = 0.9905 * 3.6995 + (1.0 - 0.9905) * speed_w;
        assert!((w - expect).abs() < 1e-12, "{w} vs {expect}");
        assert!((e.certainty - 0.9905).abs() < 1e-12);
    }

    #[test]
    fn converges_to_the_measured_width_and_falls_back_to_speed_width() {
        let mut e = LaneWidthEstimator::default();
        for _ in 0..3000 {
            e.update(1.6, -1.6, 1.0, 1.0, 25.0);
        }
        assert!((e.width_m - 3.2).abs() < 1e-3);
        for _ in 0..400 {
            e.update(1.6, -1.6, 0.0, 0.0, 31.0);
        }
        assert!((e.width_m - 3.5).abs() < 0.05, "{e:?}");
    }
}
