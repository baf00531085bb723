//! The reference: the lane centre in the log's world frame, and deviations from it.
//!
//! With ground truth, each frame gives a centre point: the logged pose moved by
//! `−lateral_offset_from_center` along the lane normal (lane heading = yaw − heading error).
//! Without, the centre is reconstructed from benign frames: the midpoint of the perceived left
//! and right lines at x = 0, moved into the world by the logged pose; frames in attack windows
//! (or otherwise suspicious) are left out and the centre is interpolated across them.

use crate::frames::LoggedFrame;
use alc_core::{GroundTruth, Pose2};
use alc_world::Road;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Where the centre line came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CentreSource {
    GroundTruth,
    BenignPerception,
}

/// What the centre line needs of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentrePoint {
    pub pose: Pose2,
    pub from_truth: Option<(f64, f64)>,
    /// Midpoint of the perceived lines at x = 0 (ego frame, +left), m.
    pub perceived_mid_m: Option<f64>,
    pub suspicious: bool,
}

impl CentrePoint {
    pub fn of(f: &LoggedFrame, suspicious: bool) -> Option<CentrePoint> {
        let pose = f.pose?;
        let mid = match (f.perception.left.y_m.first(), f.perception.right.y_m.first()) {
            (Some(&l), Some(&r)) => Some((f64::from(l) + f64::from(r)) / 2.0),
            _ => None,
        };
        let truth =
            f.ground_truth.as_ref().map(|g: &GroundTruth| (g.lateral_offset_from_center_m, g.heading_error_rad));
        Some(CentrePoint { pose, from_truth: truth, perceived_mid_m: mid, suspicious })
    }
}

/// The lane centre as a road (resampled polyline) with the lane width.
#[derive(Debug, Clone)]
pub struct CentreLine {
    pub road: Road,
    pub source: CentreSource,
}

impl CentreLine {
    /// Builds the centre line; `None` if fewer than three usable points or under 10 m.
    pub fn build(points: &[CentrePoint], lane_width_m: f64) -> Option<CentreLine> {
        let all_truth = !points.is_empty() && points.iter().all(|p| p.from_truth.is_some());
        let pts: Vec<(f64, f64)> = if all_truth {
            points
                .iter()
                .filter_map(|p| {
                    let (offset, heading_err) = p.from_truth?;
                    let lane_heading = p.pose.yaw_rad - heading_err;
                    Some((p.pose.x_m + offset * lane_heading.sin(), p.pose.y_m - offset * lane_heading.cos()))
                })
                .collect()
        } else {
            points
                .iter()
                .filter(|p| !p.suspicious)
                .filter_map(|p| p.perceived_mid_m.map(|m| p.pose.world_from_ego(0.0, m)))
                .collect()
        };
        let road = Road::from_track("centre", &pts, lane_width_m)?;
        Some(CentreLine {
            road,
            source: if all_truth { CentreSource::GroundTruth } else { CentreSource::BenignPerception },
        })
    }

    /// Signed lateral deviation (+left) of a world point from the centre, with a search hint.
    pub fn deviation(&self, x: f64, y: f64, hint: &mut Option<usize>) -> f64 {
        let p = self.road.project(x, y, *hint);
        *hint = Some(p.index);
        p.lateral_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_and_perception_give_the_same_straight_centre() {
        // A car 0.3 m left of the centre of a straight road along +x.
        let pts: Vec<CentrePoint> = (0..100)
            .map(|i| CentrePoint {
                pose: Pose2::new(i as f64 * 1.5, 0.3, 0.0),
                from_truth: Some((0.3, 0.0)),
                perceived_mid_m: Some(-0.3),
                suspicious: i % 10 == 0,
            })
            .collect();
        let a = CentreLine::build(&pts, 3.6).expect("centre");
        assert_eq!(a.source, CentreSource::GroundTruth);
        let mut h = None;
        assert!((a.deviation(50.0, 0.3, &mut h) - 0.3).abs() < 1e-9);
        let no_truth: Vec<CentrePoint> = pts.iter().map(|p| CentrePoint { from_truth: None, ..*p }).collect();
        let b = CentreLine::build(&no_truth, 3.6).expect("centre");
        assert_eq!(b.source, CentreSource::BenignPerception);
        let mut h = None;
        assert!((b.deviation(50.0, -0.2, &mut h) + 0.2).abs() < 1e-9);
        assert!(CentreLine::build(&pts[..2], 3.6).is_none());
    }
}
