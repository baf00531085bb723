//! The reference: the lane centre in the log's world frame, and deviations from it.
//!
//! With ground truth, each frame gives a centre point: the logged pose moved by
//! `−lateral_offset_from_center` along the lane normal (lane heading = yaw − heading error).
//! Without, the centre is reconstructed from benign frames: the midpoint of the perceived left
//! and right lines at x = 0, moved into the world by the logged pose; frames in attack windows
//! (or otherwise suspicious) are left out and the centre is interpolated across them.
//!
//! The driver's lane changes split the reference: frames during a lane change, an override or
//! their settling are left out (with ground truth too: its offset is from the lane the car is
//! in, which the change switches), and each stretch between completed lane changes has a
//! centre line of its own — after a change the reference is the new lane. A stretch begins at
//! the frame its lane change completes; a time belongs to the stretch that has begun by then
//! (the first stretch before any).

use crate::frames::LoggedFrame;
use alc_core::{GroundTruth, Pose2, TimeNs};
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
    pub t: TimeNs,
    pub pose: Pose2,
    pub from_truth: Option<(f64, f64)>,
    /// Midpoint of the perceived lines at x = 0 (ego frame, +left), m.
    pub perceived_mid_m: Option<f64>,
    pub suspicious: bool,
    /// During a driver action (lane change, override) or its settling: left out.
    pub driver: bool,
    /// The lane the car is in, counted from its first (completed changes left minus right).
    pub lane: i32,
}

impl CentrePoint {
    pub fn of(f: &LoggedFrame, suspicious: bool, driver: bool, lane: i32) -> Option<CentrePoint> {
        let pose = f.pose?;
        let mid = match (f.perception.left.y_m.first(), f.perception.right.y_m.first()) {
            (Some(&l), Some(&r)) => Some((f64::from(l) + f64::from(r)) / 2.0),
            _ => None,
        };
        let truth =
            f.ground_truth.as_ref().map(|g: &GroundTruth| (g.lateral_offset_from_center_m, g.heading_error_rad));
        Some(CentrePoint { t: f.stamp, pose, from_truth: truth, perceived_mid_m: mid, suspicious, driver, lane })
    }
}

/// The lane centre as roads (resampled polylines), one per stretch between lane changes.
#[derive(Debug, Clone)]
pub struct CentreLine {
    /// Each stretch's first time, lane and centre, in time order.
    pub stretches: Vec<(TimeNs, i32, Road)>,
    pub source: CentreSource,
}

/// Where the last deviation was found: the stretch and the sample before it.
pub type CentreHint = Option<(usize, usize)>;

impl CentreLine {
    /// Builds the centre line; `None` if no stretch has three usable points over 10 m.
    pub fn build(points: &[CentrePoint], lane_width_m: f64) -> Option<CentreLine> {
        let all_truth = !points.is_empty() && points.iter().all(|p| p.from_truth.is_some());
        let point = |p: &CentrePoint| -> Option<(f64, f64)> {
            if p.driver {
                return None;
            }
            if all_truth {
                let (offset, heading_err) = p.from_truth?;
                let lane_heading = p.pose.yaw_rad - heading_err;
                Some((p.pose.x_m + offset * lane_heading.sin(), p.pose.y_m - offset * lane_heading.cos()))
            } else if p.suspicious {
                None
            } else {
                p.perceived_mid_m.map(|m| p.pose.world_from_ego(0.0, m))
            }
        };
        // Runs of points in one lane: first time, lane, world points.
        type Run = (TimeNs, i32, Vec<(f64, f64)>);
        let mut runs: Vec<Run> = Vec::new();
        // A stretch begins where the car is in its lane (the frame a lane change completes), not
        // at its first usable point: the settling frames after a change are the new lane's.
        for p in points {
            if runs.last().is_none_or(|(_, lane, _)| *lane != p.lane) {
                runs.push((p.t, p.lane, Vec::new()));
            }
            if let (Some(xy), Some((_, _, pts))) = (point(p), runs.last_mut()) {
                pts.push(xy);
            }
        }
        let stretches: Vec<(TimeNs, i32, Road)> = runs
            .into_iter()
            .filter_map(|(t, lane, pts)| Some((t, lane, Road::from_track("centre", &pts, lane_width_m)?)))
            .collect();
        (!stretches.is_empty()).then_some(CentreLine {
            stretches,
            source: if all_truth { CentreSource::GroundTruth } else { CentreSource::BenignPerception },
        })
    }

    /// The stretch a time belongs to: the last to have begun by then, else the first.
    fn stretch_at(&self, t: TimeNs) -> usize {
        self.stretches.partition_point(|(start, ..)| *start <= t).saturating_sub(1)
    }

    /// Signed lateral deviation (+left) of a world point at time `t` from the centre of the
    /// lane the car was in then, with a search hint.
    pub fn deviation(&self, t: TimeNs, x: f64, y: f64, hint: &mut CentreHint) -> f64 {
        let i = self.stretch_at(t);
        let road = &self.stretches[i].2;
        let at = hint.filter(|(s, _)| *s == i).map(|(_, j)| j);
        let p = road.project(x, y, at);
        *hint = Some((i, p.index));
        p.lateral_m
    }

    /// Every stretch's centre samples, in time order.
    pub fn samples(&self) -> impl Iterator<Item = &alc_world::RoadSample> {
        self.stretches.iter().flat_map(|(_, _, r)| r.samples().iter())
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
                t: TimeNs(i * 50_000_000),
                pose: Pose2::new(i as f64 * 1.5, 0.3, 0.0),
                from_truth: Some((0.3, 0.0)),
                perceived_mid_m: Some(-0.3),
                suspicious: i % 10 == 0,
                driver: false,
                lane: 0,
            })
            .collect();
        let a = CentreLine::build(&pts, 3.6).expect("centre");
        assert_eq!(a.source, CentreSource::GroundTruth);
        let mut h = None;
        assert!((a.deviation(TimeNs(0), 50.0, 0.3, &mut h) - 0.3).abs() < 1e-9);
        let no_truth: Vec<CentrePoint> = pts.iter().map(|p| CentrePoint { from_truth: None, ..*p }).collect();
        let b = CentreLine::build(&no_truth, 3.6).expect("centre");
        assert_eq!(b.source, CentreSource::BenignPerception);
        let mut h = None;
        assert!((b.deviation(TimeNs(0), 50.0, -0.2, &mut h) + 0.2).abs() < 1e-9);
        assert!(CentreLine::build(&pts[..2], 3.6).is_none());
    }

    #[test]
    fn after_a_lane_change_the_new_lane_is_the_reference() {
        // A straight road; the car changes one lane (3.6 m) left between frames 40 and 60.
        let w = 3.6;
        let pts: Vec<CentrePoint> = (0..120)
            .map(|i| {
                let y = if i < 40 {
                    0.0
                } else if i < 60 {
                    w * (i - 40) as f64 / 20.0
                } else {
                    w
                };
                let lane = if i < 60 { 0 } else { 1 };
                let centre = f64::from(lane) * w;
                CentrePoint {
                    t: TimeNs(i * 50_000_000),
                    pose: Pose2::new(i as f64 * 1.5, y, 0.0),
                    from_truth: None,
                    perceived_mid_m: Some(centre - y),
                    suspicious: false,
                    driver: (40..66).contains(&i),
                    lane,
                }
            })
            .collect();
        let c = CentreLine::build(&pts, w).expect("centre");
        assert_eq!(c.stretches.len(), 2);
        let mut h = None;
        assert!((c.deviation(TimeNs(10 * 50_000_000), 15.0, 0.2, &mut h) - 0.2).abs() < 1e-9);
        // In the new lane, 0.1 m right of its centre: a deviation of −0.1, not 3.5 m.
        let d = c.deviation(TimeNs(100 * 50_000_000), 150.0, w - 0.1, &mut h);
        assert!((d + 0.1).abs() < 1e-9, "{d}");
    }
}
