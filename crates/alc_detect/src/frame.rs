//! One frame's confidence and uncertainty.

use alc_core::{LaneLine, LanePerception, TimeNs};
use alc_plan::{FitError, OpenPilotPlanner, PathPlan, mean_total_std};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

pub use alc_plan::NEAR_RANGE_M;

/// Confidence and uncertainty of one frame (means over the left and right lines, m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameAnalysis {
    pub stamp_ns: TimeNs,
    /// `lr_prob` with OpenPilot's modifiers: the frame's confidence.
    pub confidence: f64,
    /// Line probs as perceived.
    pub l_prob: f64,
    pub r_prob: f64,
    pub lane_width_m: f64,
    pub sigma_data_near_m: f64,
    pub sigma_data_full_m: f64,
    /// `None` when the frame carries no model std (unavailable, not zero).
    pub sigma_model_near_m: Option<f64>,
    pub sigma_model_full_m: Option<f64>,
    pub sigma_total_near_m: f64,
    pub sigma_total_full_m: f64,
    /// OpenPilot's plan of the frame.
    #[serde(skip)]
    #[schemars(skip)]
    pub plan: Option<PathPlan>,
}

/// One distance bin of the per-distance profile.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct ProfileBin {
    pub x_from_m: f64,
    pub x_to_m: f64,
    pub frames: u64,
    pub sigma_data_m: f64,
    /// `None` when no frame carried a model std.
    pub sigma_model_m: Option<f64>,
    pub sigma_total_m: f64,
}

/// Mean uncertainty per look-ahead distance, accumulated frame by frame (bounded memory).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DistanceProfile {
    pub bin_m: f64,
    pub bins: Vec<ProfileBin>,
    #[serde(skip)]
    #[schemars(skip)]
    sums: Vec<(u64, f64, u64, f64, f64)>,
}

impl DistanceProfile {
    pub fn new(bin_m: f64) -> Self {
        DistanceProfile { bin_m, bins: Vec::new(), sums: Vec::new() }
    }

    /// Adds a frame (left and right lines).
    pub fn add(&mut self, frame: &LanePerception) {
        for line in [&frame.left, &frame.right] {
            for (i, &x) in frame.x_m.iter().enumerate() {
                let b = (f64::from(x) / self.bin_m).floor().max(0.0) as usize;
                if self.sums.len() <= b {
                    self.sums.resize(b + 1, (0, 0.0, 0, 0.0, 0.0));
                }
                let d = f64::from(line.std_m[i]);
                let m = line.model_std_m.get(i).map(|&m| f64::from(m));
                let e = &mut self.sums[b];
                e.0 += 1;
                e.1 += d;
                if let Some(m) = m {
                    e.2 += 1;
                    e.3 += m;
                }
                e.4 += (d * d + m.unwrap_or(0.0).powi(2)).sqrt();
            }
        }
    }

    /// Finalises the means.
    pub fn finish(&mut self) {
        self.bins = self
            .sums
            .iter()
            .enumerate()
            .filter(|(_, s)| s.0 > 0)
            .map(|(b, s)| ProfileBin {
                x_from_m: b as f64 * self.bin_m,
                x_to_m: (b + 1) as f64 * self.bin_m,
                frames: s.0 / 2,
                sigma_data_m: s.1 / s.0 as f64,
                sigma_model_m: (s.2 > 0).then(|| s.3 / s.2 as f64),
                sigma_total_m: s.4 / s.0 as f64,
            })
            .collect();
    }
}

fn mean_over(line: &LaneLine, x: &[f32], max_x: f32, model: bool) -> Option<f64> {
    let vals = if model { &line.model_std_m } else { &line.std_m };
    if vals.len() != x.len() {
        return None;
    }
    let sel: Vec<f64> = x.iter().zip(vals).filter(|(xi, _)| **xi <= max_x).map(|(_, v)| f64::from(*v)).collect();
    (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
}

/// Analyses frames in order, keeping OpenPilot's lane-width state as the car would have.
#[derive(Debug, Clone, Default)]
pub struct FrameAnalyzer {
    planner: OpenPilotPlanner,
}

impl FrameAnalyzer {
    pub fn analyze(&mut self, frame: &LanePerception, speed_mps: f64) -> Result<FrameAnalysis, FitError> {
        let plan = self.planner.plan(frame, speed_mps)?;
        let x = &frame.x_m;
        let avg = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => Some((a + b) / 2.0),
            _ => None,
        };
        let full = f32::INFINITY;
        let sd_near =
            avg(mean_over(&frame.left, x, NEAR_RANGE_M, false), mean_over(&frame.right, x, NEAR_RANGE_M, false))
                .unwrap_or(f64::NAN);
        let sd_full =
            avg(mean_over(&frame.left, x, full, false), mean_over(&frame.right, x, full, false)).unwrap_or(f64::NAN);
        Ok(FrameAnalysis {
            stamp_ns: frame.header.stamp,
            confidence: plan.lr_prob,
            l_prob: plan.l_prob,
            r_prob: plan.r_prob,
            lane_width_m: plan.lane_width_m,
            sigma_data_near_m: sd_near,
            sigma_data_full_m: sd_full,
            sigma_model_near_m: avg(
                mean_over(&frame.left, x, NEAR_RANGE_M, true),
                mean_over(&frame.right, x, NEAR_RANGE_M, true),
            ),
            sigma_model_full_m: avg(mean_over(&frame.left, x, full, true), mean_over(&frame.right, x, full, true)),
            sigma_total_near_m: alc_plan::sigma_total_near(frame),
            sigma_total_full_m: (mean_total_std(&frame.left, x, full) + mean_total_std(&frame.right, x, full)) / 2.0,
            plan: Some(plan),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(std: f32, model: Option<f32>, prob: f32) -> LanePerception {
        let n = 100;
        let line = |o: f32| LaneLine {
            y_m: vec![o; n],
            std_m: vec![std; n],
            prob,
            model_std_m: model.map_or(vec![], |m| vec![m; n]),
        };
        LanePerception {
            x_m: (0..n).map(|i| 2.0 * i as f32).collect(),
            left: line(1.8),
            right: line(-1.8),
            path: line(0.0),
            ..Default::default()
        }
    }

    #[test]
    fn total_combines_data_and_model_and_model_may_be_unavailable() {
        let mut a = FrameAnalyzer::default();
        let r = a.analyze(&frame(0.3, Some(0.4), 0.9), 29.0).expect("analyses");
        assert!((r.sigma_total_near_m - 0.5).abs() < 1e-6);
        assert_eq!(r.sigma_model_near_m.map(|m| (m * 1e6).round() / 1e6), Some(0.4));
        assert!((r.confidence - 0.99).abs() < 1e-6);
        let r = a.analyze(&frame(0.3, None, 0.9), 29.0).expect("analyses");
        assert_eq!(r.sigma_model_near_m, None);
        assert!((r.sigma_total_near_m - 0.3).abs() < 1e-6);
    }

    #[test]
    fn profile_bins_average_per_distance() {
        let mut p = DistanceProfile::new(10.0);
        p.add(&frame(0.2, Some(0.1), 0.9));
        p.add(&frame(0.4, None, 0.9));
        p.finish();
        assert_eq!(p.bins.len(), 20);
        assert!((p.bins[0].sigma_data_m - 0.3).abs() < 1e-6);
        assert!((p.bins[0].sigma_model_m.expect("model") - 0.1).abs() < 1e-6);
        assert_eq!(p.bins[0].frames, 10);
    }
}
