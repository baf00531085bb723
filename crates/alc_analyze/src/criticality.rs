//! Criticality and comfort metrics of a drive: how close it came, not only whether it crossed.
//!
//! Computed the same way for the logged drive and every replay, from its per-frame samples
//! (time, signed deviation from the lane centre, speed, heading, steering-wheel angle), with
//! backward differences between consecutive frames (docs/metrics.md has the definitions):
//!
//! - lateral velocity `v_lat[i] = (d[i] − d[i−1]) / Δt`, toward the lane line it approaches;
//! - time to lane crossing (first order, the constant-lateral-velocity TTLC):
//!   `TTLC[i] = (D − |d[i]|) / |v_lat[i]|` while inside the lane (`|d| ≤ D`, D the departure
//!   threshold) and moving toward the line on its side (`d·v_lat > 0`, or `d = 0` and moving),
//!   none while moving away or not at all, 0 outside the lane;
//! - lateral acceleration `a_lat[i] = v[i] · (ψ[i] − ψ[i−1]) / Δt` (speed × yaw rate, the angle
//!   difference wrapped to ±π); lateral jerk its backward difference;
//! - steering rate `(δ[i] − δ[i−1]) / Δt`;
//! - time outside the lane: the sum of `Δt` over frames with `|d| > D`; distance outside:
//!   the sum of `v·Δt` over them.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One frame of a drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    /// Signed offset from the lane centre, m (+left); NaN without a centre.
    pub deviation_m: f64,
    pub speed_mps: f64,
    pub yaw_rad: f64,
    /// Steering-wheel angle, rad; NaN when not known.
    pub steer_rad: f64,
}

/// The per-frame series (frames.parquet).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameCriticality {
    /// Time to lane crossing, s: `None` while not approaching a line (or without a centre).
    pub ttlc_s: Option<f64>,
    pub lateral_accel_mps2: Option<f64>,
}

/// A drive's criticality and comfort metrics. Absent values (`null`): not computable from
/// the drive (no lane centre, fewer than two frames, no steering angle).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Criticality {
    /// Smallest time to lane crossing over the frames inside the lane, s (`null`: never
    /// approaching a line).
    pub min_ttlc_s: Option<f64>,
    /// Total time with |deviation| beyond the departure threshold, s.
    pub time_outside_lane_s: Option<f64>,
    /// Distance travelled while outside the lane, m.
    pub distance_outside_lane_m: Option<f64>,
    /// Largest |lateral acceleration|, m/s².
    pub max_abs_lateral_accel_mps2: Option<f64>,
    /// Largest |lateral jerk|, m/s³.
    pub max_abs_lateral_jerk_mps3: Option<f64>,
    /// Largest |steering-wheel angle|, rad.
    pub max_abs_steering_angle_rad: Option<f64>,
    /// Largest |steering-wheel rate|, rad/s.
    pub max_abs_steering_rate_rps: Option<f64>,
}

fn max_abs(acc: Option<f64>, v: f64) -> Option<f64> {
    if v.is_finite() { Some(acc.map_or(v.abs(), |a| a.max(v.abs()))) } else { acc }
}

fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}

/// The metrics of a drive sampled at `samples` (in time order) against departure threshold
/// `threshold_m`, and the per-frame series (one per sample).
pub fn criticality(samples: &[Sample], threshold_m: f64) -> (Criticality, Vec<FrameCriticality>) {
    let mut c = Criticality::default();
    let mut per = vec![FrameCriticality::default(); samples.len()];
    let has_centre = samples.iter().any(|s| s.deviation_m.is_finite());
    if has_centre {
        c.time_outside_lane_s = Some(0.0);
        c.distance_outside_lane_m = Some(0.0);
    }
    c.max_abs_steering_angle_rad = samples.iter().fold(None, |m, s| max_abs(m, s.steer_rad));
    let mut prev_accel: Option<(f64, f64)> = None;
    for i in 1..samples.len() {
        let (a, b) = (&samples[i - 1], &samples[i]);
        let dt = b.t_s - a.t_s;
        // Not after the previous one: no rate between them; a NaN time is a break (a replay's
        // restart): nothing is differentiated across it.
        if dt.is_nan() {
            prev_accel = None;
            continue;
        }
        if dt <= 0.0 {
            continue;
        }
        // Lane: TTLC, time and distance outside.
        if b.deviation_m.is_finite() {
            let d = b.deviation_m;
            if d.abs() > threshold_m {
                per[i].ttlc_s = Some(0.0);
                c.time_outside_lane_s = c.time_outside_lane_s.map(|x| x + dt);
                c.distance_outside_lane_m = c.distance_outside_lane_m.map(|x| x + b.speed_mps.abs() * dt);
            } else if a.deviation_m.is_finite() {
                let v_lat = (d - a.deviation_m) / dt;
                let approaching = if d == 0.0 { v_lat != 0.0 } else { d * v_lat > 0.0 };
                if approaching {
                    let ttlc = (threshold_m - d.abs()) / v_lat.abs();
                    per[i].ttlc_s = Some(ttlc);
                    c.min_ttlc_s = Some(c.min_ttlc_s.map_or(ttlc, |m| m.min(ttlc)));
                }
            }
        }
        // Lateral acceleration and jerk.
        let accel = b.speed_mps * wrap(b.yaw_rad - a.yaw_rad) / dt;
        if accel.is_finite() {
            per[i].lateral_accel_mps2 = Some(accel);
            c.max_abs_lateral_accel_mps2 = max_abs(c.max_abs_lateral_accel_mps2, accel);
            if let Some((t_prev, a_prev)) = prev_accel {
                c.max_abs_lateral_jerk_mps3 = max_abs(c.max_abs_lateral_jerk_mps3, (accel - a_prev) / (b.t_s - t_prev));
            }
            prev_accel = Some((b.t_s, accel));
        }
        c.max_abs_steering_rate_rps = max_abs(c.max_abs_steering_rate_rps, (b.steer_rad - a.steer_rad) / dt);
    }
    // Sums of frame intervals carry float noise (1.4500000000000002 s): to the nanosecond and
    // the micrometre, below anything measured.
    c.time_outside_lane_s = c.time_outside_lane_s.map(|x| (x * 1e9).round() / 1e9);
    c.distance_outside_lane_m = c.distance_outside_lane_m.map(|x| (x * 1e6).round() / 1e6);
    (c, per)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-9)
    }

    /// A constructed drive at 20 m/s, 0.1 s frames: straight at the centre for 1 s, then
    /// drifting left at 0.5 m/s for 2 s (crossing D = 0.735 m at t = 2.47 s), while yawing at
    /// a constant 0.02 rad/s from t = 1 s and steering 0.1 rad/s.
    fn drive() -> Vec<Sample> {
        (0..=30)
            .map(|i| {
                let t = f64::from(i) * 0.1;
                let drift = (t - 1.0).max(0.0);
                Sample {
                    t_s: t,
                    deviation_m: 0.5 * drift,
                    speed_mps: 20.0,
                    yaw_rad: 0.02 * drift,
                    steer_rad: 0.1 * drift,
                }
            })
            .collect()
    }

    #[test]
    fn hand_computed_values_on_a_constructed_drift() {
        let (c, per) = criticality(&drive(), 0.735);
        // Inside the lane and approaching from t = 1.1 s: TTLC = (0.735 − 0.5(t − 1)) / 0.5,
        // smallest at the last frame inside, t = 2.4 s: (0.735 − 0.70) / 0.5 = 0.07 s.
        assert!(close(c.min_ttlc_s, 0.07), "{c:?}");
        assert!(close(per[11].ttlc_s, (0.735 - 0.05) / 0.5), "{:?}", per[11]);
        assert_eq!(per[5].ttlc_s, None, "not moving laterally: no crossing ahead");
        // Outside from t = 2.5 s to 3.0 s: six frames, each 0.1 s at 20 m/s.
        assert!(close(c.time_outside_lane_s, 0.6) && close(c.distance_outside_lane_m, 12.0), "{c:?}");
        assert_eq!(per[25].ttlc_s, Some(0.0));
        // a_lat = v · yaw rate = 20 · 0.02 = 0.4 m/s²; it steps from 0 at t = 1.1 s: jerk 4 m/s³.
        assert!(close(c.max_abs_lateral_accel_mps2, 0.4) && close(c.max_abs_lateral_jerk_mps3, 4.0), "{c:?}");
        assert!(close(per[20].lateral_accel_mps2, 0.4));
        // δ reaches 0.2 rad at t = 3 s, at 0.1 rad/s.
        assert!(close(c.max_abs_steering_angle_rad, 0.2) && close(c.max_abs_steering_rate_rps, 0.1), "{c:?}");
    }

    #[test]
    fn moving_away_is_no_crossing_and_the_right_side_counts_too() {
        // Mirrored to the right: the same numbers.
        let right: Vec<Sample> = drive()
            .into_iter()
            .map(|s| Sample { deviation_m: -s.deviation_m, yaw_rad: -s.yaw_rad, steer_rad: -s.steer_rad, ..s })
            .collect();
        let (c, _) = criticality(&right, 0.735);
        assert!(
            close(c.min_ttlc_s, 0.07) && close(c.time_outside_lane_s, 0.6) && close(c.max_abs_lateral_accel_mps2, 0.4),
            "{c:?}"
        );
        // Returning to the centre from 0.6 m left: never approaching a line.
        let back: Vec<Sample> = (0..10)
            .map(|i| Sample {
                t_s: f64::from(i) * 0.1,
                deviation_m: 0.6 - 0.05 * f64::from(i),
                speed_mps: 20.0,
                yaw_rad: 0.0,
                steer_rad: f64::NAN,
            })
            .collect();
        let (c, per) = criticality(&back, 0.735);
        assert_eq!(
            (c.min_ttlc_s, c.time_outside_lane_s, c.max_abs_steering_angle_rad, c.max_abs_steering_rate_rps),
            (None, Some(0.0), None, None)
        );
        assert!(per.iter().all(|p| p.ttlc_s.is_none()));
        // Without a centre nothing about the lane is claimed.
        let blind: Vec<Sample> = back.iter().map(|s| Sample { deviation_m: f64::NAN, ..*s }).collect();
        let (c, _) = criticality(&blind, 0.735);
        assert_eq!((c.min_ttlc_s, c.time_outside_lane_s, c.distance_outside_lane_m), (None, None, None));
    }

    #[test]
    fn heading_differences_wrap() {
        let s = |t: f64, yaw: f64| Sample { t_s: t, deviation_m: 0.0, speed_mps: 10.0, yaw_rad: yaw, steer_rad: 0.0 };
        let (c, _) = criticality(&[s(0.0, std::f64::consts::PI - 0.01), s(0.1, -std::f64::consts::PI + 0.01)], 0.735);
        assert!(close(c.max_abs_lateral_accel_mps2, 10.0 * 0.02 / 0.1), "{c:?}");
    }
}
