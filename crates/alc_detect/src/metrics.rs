//! Detection metrics against ground truth (`GroundTruth.attack_active`).

use crate::windows::AttackWindow;
use alc_core::TimeNs;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DetectionMetrics {
    /// Frames with ground truth.
    pub frames: u64,
    pub attack_frames: u64,
    /// Of the frames inside windows, the share the attack was acting on.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub frame_precision: Option<f64>,
    /// Of the frames the attack acted on, the share inside windows.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub frame_recall: Option<f64>,
    /// The true attack intervals (`attack_active` runs).
    pub true_attack_intervals: Vec<(TimeNs, TimeNs)>,
    /// For each true interval: time from its start to the start of the first window that
    /// overlaps it, s (`None`: missed; negative: flagged before it).
    pub detection_latency_s: Vec<Option<f64>>,
    /// Windows that overlap no true interval.
    pub false_windows: u64,
}

/// Scores windows against per-frame truth `(stamp, attack_active)`.
pub fn score(windows: &[AttackWindow], truth: &[(TimeNs, bool)]) -> DetectionMetrics {
    let in_window = |t: TimeNs| windows.iter().any(|w| w.contains(t));
    let (mut tp, mut fp, mut fneg) = (0u64, 0u64, 0u64);
    let mut intervals: Vec<(TimeNs, TimeNs)> = Vec::new();
    let mut open: Option<(TimeNs, TimeNs)> = None;
    for &(t, active) in truth {
        match (in_window(t), active) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fneg += 1,
            _ => {}
        }
        open = match (open, active) {
            (None, true) => Some((t, t)),
            (Some((s, _)), true) => Some((s, t)),
            (Some(iv), false) => {
                intervals.push(iv);
                None
            }
            (None, false) => None,
        };
    }
    intervals.extend(open);
    let overlaps = |w: &AttackWindow, (s, e): (TimeNs, TimeNs)| w.start_time_ns <= e && w.end_time_ns >= s;
    let latency = intervals
        .iter()
        .map(|&iv| windows.iter().filter(|w| overlaps(w, iv)).map(|w| w.start_time_ns.secs_since(iv.0)).next())
        .collect();
    let false_windows = windows.iter().filter(|w| !intervals.iter().any(|&iv| overlaps(w, iv))).count() as u64;
    let ratio = |a: u64, b: u64| (b > 0).then(|| a as f64 / b as f64);
    DetectionMetrics {
        frames: truth.len() as u64,
        attack_frames: tp + fneg,
        frame_precision: ratio(tp, tp + fp),
        frame_recall: ratio(tp, tp + fneg),
        true_attack_intervals: intervals,
        detection_latency_s: latency,
        false_windows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(a: i64, b: i64) -> AttackWindow {
        AttackWindow {
            start_time_ns: TimeNs(a),
            end_time_ns: TimeNs(b),
            duration_s: 0.0,
            frames: 0,
            distance_m: 0.0,
            min_confidence: 0.0,
            peak_sigma_total_m: 0.0,
            max_logged_deviation_m: None,
            during_driver_action: false,
        }
    }

    #[test]
    fn precision_recall_latency_and_false_windows() {
        let truth: Vec<(TimeNs, bool)> = (0..20).map(|k| (TimeNs(k), (5..10).contains(&k))).collect();
        let m = score(&[window(6, 11), window(15, 16)], &truth);
        // In windows: 6..=11 (6 frames, 4 true) and 15, 16 (false).
        assert_eq!(m.frame_precision, Some(4.0 / 8.0));
        assert_eq!(m.frame_recall, Some(4.0 / 5.0));
        assert_eq!(m.true_attack_intervals, vec![(TimeNs(5), TimeNs(9))]);
        assert_eq!(m.detection_latency_s, vec![Some(1e-9)]);
        assert_eq!(m.false_windows, 1);
        let none = score(&[], &truth);
        assert_eq!(none.detection_latency_s, vec![None]);
        assert_eq!(none.frame_precision, None);
    }
}
