//! OpenPilot v0.6.6 lane planner: lane and path polynomials from the perception frame, the
//! lane-width estimate, the probability modifiers, `lr_prob` and `calc_d_poly`.
//!
//! - `l_poly`, `r_poly`, `p_poly`: pinned weighted fits ([`crate::fit_pinned_cubic`]) of the
//!   left line, right line and predicted path; `+0.06 m` camera offset on `l_poly`, `r_poly`.
//! - lane width: [`LaneWidthEstimator`], updated with the raw line probs.
//! - `calc_d_poly`: `w = min(4, width)`; `l *= interp(|l_c0|, [2, 2.5], [1, 0])`, same for `r`;
//!   `lr = l + r − l·r`; `d_lane = (l·(l_poly − w/2) + r·(r_poly + w/2)) / (l + r + 1e-4)`;
//!   `d_poly = lr·d_lane + (1 − lr)·p_poly`, coefficient-wise. `lr` is the frame's confidence.

use crate::fit::{FitError, fit_pinned_cubic};
use crate::lane_width::LaneWidthEstimator;
use alc_core::{Cubic, LanePerception, interp};
use serde::{Deserialize, Serialize};

/// OpenPilot's `CAMERA_OFFSET`, added to the lane lines' constant terms, m.
pub const CAMERA_OFFSET_M: f64 = 0.06;

/// Planner switches. The defaults are OpenPilot v0.6.6.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PlannerOptions {
    pub camera_offset_m: f64,
    /// Later OpenPilot: scale the line probs by `interp(w_t, [4, 5], [1, 0])` where `w_t` is the
    /// width between the lines at 0, 1.5 and 3 s ahead.
    pub width_checks: bool,
    /// Later OpenPilot: scale each line prob by `interp(std, [0.15, 0.3], [1, 0])` of its std at
    /// the first point.
    pub std_penalties: bool,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        PlannerOptions { camera_offset_m: CAMERA_OFFSET_M, width_checks: false, std_penalties: false }
    }
}

/// The desired path of one frame and the probabilities that weighted it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DPoly {
    pub d_poly: Cubic,
    /// Line probs after the modifiers.
    pub l_prob: f64,
    pub r_prob: f64,
    /// `l + r − l·r` of the modified probs: the frame's perception confidence.
    pub lr_prob: f64,
}

/// `calc_d_poly` of OpenPilot v0.6.6.
pub fn calc_d_poly(
    l_poly: &Cubic,
    r_poly: &Cubic,
    p_poly: &Cubic,
    l_prob: f64,
    r_prob: f64,
    lane_width_m: f64,
) -> DPoly {
    let w = lane_width_m.min(4.0);
    let l = l_prob * interp(l_poly.c0().abs(), &[2.0, 2.5], &[1.0, 0.0]);
    let r = r_prob * interp(r_poly.c0().abs(), &[2.0, 2.5], &[1.0, 0.0]);
    let from_left = l_poly.offset(-w / 2.0);
    let from_right = r_poly.offset(w / 2.0);
    let lr = l + r - l * r;
    let d_lane = from_left.scale(l).add(&from_right.scale(r)).scale(1.0 / (l + r + 1e-4));
    let d_poly = d_lane.scale(lr).add(&p_poly.scale(1.0 - lr));
    DPoly { d_poly, l_prob: l, r_prob: r, lr_prob: lr }
}

/// Everything the planner computed for one frame (OpenPilot's PathPlan and more).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathPlan {
    /// Lane lines with the camera offset applied.
    pub l_poly: Cubic,
    pub r_poly: Cubic,
    /// Predicted path.
    pub p_poly: Cubic,
    pub d_poly: Cubic,
    /// Line probs as the perception gave them (PathPlan `lProb`, `rProb`).
    pub l_prob: f64,
    pub r_prob: f64,
    /// Line probs after the modifiers, as they weighted the desired path.
    pub l_prob_used: f64,
    pub r_prob_used: f64,
    /// The frame's perception confidence.
    pub lr_prob: f64,
    pub lane_width_m: f64,
}

/// OpenPilot's lane planner with its lane-width state.
#[derive(Debug, Clone, Default)]
pub struct OpenPilotPlanner {
    pub options: PlannerOptions,
    pub width: LaneWidthEstimator,
}

impl OpenPilotPlanner {
    pub fn new(options: PlannerOptions) -> Self {
        OpenPilotPlanner { options, width: LaneWidthEstimator::default() }
    }

    /// Fits the frame's lines and path (no state change).
    pub fn fit(&self, frame: &LanePerception) -> Result<(Cubic, Cubic, Cubic), FitError> {
        let l = fit_pinned_cubic(&frame.x_m, &frame.left.y_m, &frame.left.std_m)?.offset(self.options.camera_offset_m);
        let r =
            fit_pinned_cubic(&frame.x_m, &frame.right.y_m, &frame.right.std_m)?.offset(self.options.camera_offset_m);
        let p = fit_pinned_cubic(&frame.x_m, &frame.path.y_m, &frame.path.std_m)?;
        Ok((l, r, p))
    }

    /// Plans one frame: fits, updates the lane width, computes the desired path.
    pub fn plan(&mut self, frame: &LanePerception, speed_mps: f64) -> Result<PathPlan, FitError> {
        let (l_poly, r_poly, p_poly) = self.fit(frame)?;
        Ok(self.plan_polys(
            l_poly,
            r_poly,
            p_poly,
            f64::from(frame.left.prob),
            f64::from(frame.right.prob),
            first(&frame.left.std_m),
            first(&frame.right.std_m),
            speed_mps,
        ))
    }

    /// Plans from already fitted polynomials (e.g. the mitigated planner's inputs).
    #[expect(clippy::too_many_arguments, reason = "mirrors OpenPilot's update_d_poly inputs")]
    pub fn plan_polys(
        &mut self,
        l_poly: Cubic,
        r_poly: Cubic,
        p_poly: Cubic,
        l_prob: f64,
        r_prob: f64,
        l_std_m: f64,
        r_std_m: f64,
        speed_mps: f64,
    ) -> PathPlan {
        let lane_width_m = self.width.update(l_poly.c0(), r_poly.c0(), l_prob, r_prob, speed_mps);
        let (mut l, mut r) = (l_prob, r_prob);
        if self.options.width_checks {
            let k = [0.0, 1.5, 3.0]
                .iter()
                .map(|t| {
                    let x = speed_mps * t;
                    interp(l_poly.eval(x) - r_poly.eval(x), &[4.0, 5.0], &[1.0, 0.0])
                })
                .fold(1.0, f64::min);
            l *= k;
            r *= k;
        }
        if self.options.std_penalties {
            l *= interp(l_std_m, &[0.15, 0.3], &[1.0, 0.0]);
            r *= interp(r_std_m, &[0.15, 0.3], &[1.0, 0.0]);
        }
        let d = calc_d_poly(&l_poly, &r_poly, &p_poly, l, r, lane_width_m);
        PathPlan {
            l_poly,
            r_poly,
            p_poly,
            d_poly: d.d_poly,
            l_prob,
            r_prob,
            l_prob_used: d.l_prob,
            r_prob_used: d.r_prob,
            lr_prob: d.lr_prob,
            lane_width_m,
        }
    }
}

fn first(v: &[f32]) -> f64 {
    v.first().map_or(f64::NAN, |&s| f64::from(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calc_d_poly_by_hand() {
        // Lanes at +1.9 / -1.7 (after camera offset), path at 0.3, probs 0.8 / 0.6, width 3.6.
        let l = Cubic([0.0, 0.0, 0.01, 1.9]);
        let r = Cubic([0.0, 0.0, 0.01, -1.7]);
        let p = Cubic([0.0, 0.0, 0.0, 0.3]);
        let d = calc_d_poly(&l, &r, &p, 0.8, 0.6, 3.6);
        let lr = 0.8 + 0.6 - 0.48;
        assert!((d.lr_prob - lr).abs() < 1e-12);
        let d_lane_c0 = (0.8 * (1.9 - 1.8) + 0.6 * (-1.7 + 1.8)) / (1.4 + 1e-4);
        assert!((d.d_poly.c0() - (lr * d_lane_c0 + (1.0 - lr) * 0.3)).abs() < 1e-12);
        let d_lane_c1 = (0.8 * 0.01 + 0.6 * 0.01) / (1.4 + 1e-4);
        assert!((d.d_poly.0[2] - lr * d_lane_c1).abs() < 1e-12);
    }

    #[test]
    fn far_lines_lose_their_prob_and_width_is_capped() {
        let l = Cubic::constant(2.25);
        let r = Cubic::constant(-1.8);
        let d = calc_d_poly(&l, &r, &Cubic::ZERO, 1.0, 1.0, 5.0);
        assert!((d.l_prob - 0.5).abs() < 1e-12);
        assert_eq!(d.r_prob, 1.0);
        // w = min(4, 5) = 4: from left 0.25, from right 0.2.
        let expect = (0.5 * 0.25 + 1.0 * 0.2) / (1.5 + 1e-4);
        assert!((d.d_poly.c0() - expect).abs() < 1e-12, "{}", d.d_poly.c0());
        let gone = calc_d_poly(&Cubic::constant(2.6), &Cubic::constant(-2.6), &Cubic::constant(0.4), 1.0, 1.0, 3.7);
        assert_eq!(gone.lr_prob, 0.0);
        assert_eq!(gone.d_poly, Cubic::constant(0.4));
    }

    #[test]
    fn planner_centres_between_symmetric_lines() {
        let n = 192;
        let line = |y: f32| alc_core::LaneLine {
            y_m: vec![y; n],
            std_m: (0..n).map(|i| 0.05 + 0.003 * i as f32).collect(),
            prob: 0.95,
            model_std_m: vec![],
        };
        let frame = LanePerception {
            x_m: (0..n).map(|i| i as f32).collect(),
            left: line(1.8),
            right: line(-1.8),
            path: line(0.2),
            ..Default::default()
        };
        let mut p = OpenPilotPlanner::default();
        let plan = p.plan(&frame, 29.0).expect("plans");
        assert!((plan.l_poly.c0() - 1.86).abs() < 1e-6);
        assert!((plan.lr_prob - (0.95 + 0.95 - 0.95 * 0.95)).abs() < 1e-6);
        // Lanes centred at +0.06 (camera offset), path at 0.2, weighted by lr.
        let expect = plan.lr_prob * 0.06 + (1.0 - plan.lr_prob) * 0.2;
        assert!((plan.d_poly.c0() - expect).abs() < 2e-3, "{}", plan.d_poly.c0());
        assert!((p.width.width_m - 3.7).abs() < 0.01);
    }
}
