//! Attack windows (DESIGN §5.4): a frame is suspicious when its confidence falls below
//! `enter_confidence` (or, optionally, its near-range total std exceeds `enter_sigma_m`); a
//! window stays open until the confidence is back above `exit_confidence` (hysteresis).
//! Windows closer than `merge_gap_s` are merged; windows shorter than `min_duration_s` are
//! dropped (and counted).

use alc_core::TimeNs;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The window detector's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// A window opens below this confidence.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub enter_confidence: f64,
    /// An open window closes above this confidence (hysteresis).
    #[schemars(range(min = 0.0, max = 1.0))]
    pub exit_confidence: f64,
    /// Also open a window when the near-range total std exceeds this (m); `None`: confidence only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enter_sigma_m: Option<f64>,
    /// Windows shorter than this are dropped (and counted), s.
    pub min_duration_s: f64,
    /// Windows closer than this are merged, s.
    pub merge_gap_s: f64,
    /// While the driver acts (a lane change, an override), confidence is not evidence: the
    /// lines sweep across the car, or the driver steers. A frame then opens or holds a window
    /// only when its near-range σ_total exceeds this factor times the largest on the drive's
    /// own clean frames so far (engaged, no driver action, outside windows; at least
    /// [`INTENT_BASELINE_FRAMES`] of them) — the rule that set the lane network's σ trigger
    /// (the benign maximum plus 25 %).
    pub intent_sigma_factor: f64,
}

/// Clean frames the σ baseline needs before frames during driver actions are judged by it.
pub const INTENT_BASELINE_FRAMES: u64 = 20;

impl Default for DetectorConfig {
    /// Opens where the mitigation engages ([`alc_plan::LOW_CONFIDENCE`], from the benign
    /// confidence statistics), and 0.95 to close keeps a flickering frame from splitting a window.
    fn default() -> Self {
        DetectorConfig {
            enter_confidence: alc_plan::LOW_CONFIDENCE,
            exit_confidence: 0.95,
            enter_sigma_m: None,
            min_duration_s: 0.1,
            merge_gap_s: 0.5,
            intent_sigma_factor: 1.25,
        }
    }
}

/// One attack window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AttackWindow {
    pub start_time_ns: TimeNs,
    pub end_time_ns: TimeNs,
    pub duration_s: f64,
    pub frames: u64,
    /// Distance travelled during the window (from the logged pose track or speed), m.
    pub distance_m: f64,
    #[schemars(range(min = 0.0, max = 1.0))]
    pub min_confidence: f64,
    /// Largest near-range total std in the window, m.
    pub peak_sigma_total_m: f64,
    /// Largest |logged deviation| from the lane centre in the window, m (filled by the caller).
    pub max_logged_deviation_m: Option<f64>,
    /// The window opened during a driver action (a lane change, an override), on σ_total
    /// above the drive's clean frames' ([`DetectorConfig::intent_sigma_factor`]).
    #[serde(default)]
    pub during_driver_action: bool,
}

impl AttackWindow {
    pub fn contains(&self, t: TimeNs) -> bool {
        self.start_time_ns <= t && t <= self.end_time_ns
    }
}

/// Groups frames into windows as they arrive.
#[derive(Debug)]
pub struct WindowDetector {
    pub config: DetectorConfig,
    open: Option<OpenWindow>,
    closed: Vec<AttackWindow>,
    /// Windows dropped for being shorter than the minimum duration.
    pub dropped: u64,
    /// The largest near-range σ_total on clean frames so far, and their count.
    clean_sigma_max: f64,
    clean_frames: u64,
}

#[derive(Debug)]
struct OpenWindow(Box<OpenInner>);

#[derive(Debug)]
struct OpenInner {
    start: TimeNs,
    end: TimeNs,
    frames: u64,
    s_start: f64,
    s_end: f64,
    min_conf: f64,
    peak_sigma: f64,
    during_driver_action: bool,
}

/// How a frame bears on the window: it opens one, it keeps one open, and whether a window it
/// opens is one during a driver action.
#[derive(Debug, Clone, Copy)]
struct Judged {
    opens: bool,
    stays: bool,
    during_driver_action: bool,
}

impl WindowDetector {
    pub fn new(config: DetectorConfig) -> Self {
        WindowDetector { config, open: None, closed: Vec::new(), dropped: 0, clean_sigma_max: 0.0, clean_frames: 0 }
    }

    /// The σ_total above which a frame during a driver action is suspicious, once the drive has
    /// enough clean frames.
    pub fn intent_sigma_threshold(&self) -> Option<f64> {
        (self.clean_frames >= INTENT_BASELINE_FRAMES && self.clean_sigma_max > 0.0)
            .then_some(self.clean_sigma_max * self.config.intent_sigma_factor)
    }

    /// Adds a frame during a driver action (see [`DetectorConfig::intent_sigma_factor`]).
    /// Returns whether the frame is in a window.
    pub fn push_during_intent(
        &mut self,
        t: TimeNs,
        confidence: f64,
        sigma_total_near_m: Option<f64>,
        s_m: f64,
    ) -> bool {
        let over = self.intent_sigma_threshold().zip(sigma_total_near_m).is_some_and(|(thr, s)| s > thr);
        self.step(
            t,
            confidence,
            sigma_total_near_m,
            s_m,
            Judged { opens: over, stays: over, during_driver_action: true },
        )
    }

    /// Whether a frame with these values is suspicious on its own.
    pub fn suspicious(&self, confidence: f64, sigma_total_near_m: Option<f64>) -> bool {
        confidence < self.config.enter_confidence
            || self.config.enter_sigma_m.zip(sigma_total_near_m).is_some_and(|(thr, s)| s > thr)
    }

    /// Adds a frame; `s_m` is the distance travelled so far. Returns whether the frame is in a
    /// window.
    pub fn push(&mut self, t: TimeNs, confidence: f64, sigma_total_near_m: Option<f64>, s_m: f64) -> bool {
        let suspicious = self.suspicious(confidence, sigma_total_near_m);
        let stays = suspicious || confidence < self.config.exit_confidence;
        let judged = Judged { opens: suspicious, stays, during_driver_action: false };
        let in_window = self.step(t, confidence, sigma_total_near_m, s_m, judged);
        if !in_window && let Some(sigma) = sigma_total_near_m.filter(|s| s.is_finite()) {
            self.clean_sigma_max = self.clean_sigma_max.max(sigma);
            self.clean_frames += 1;
        }
        in_window
    }

    fn step(&mut self, t: TimeNs, confidence: f64, sigma_total_near_m: Option<f64>, s_m: f64, judged: Judged) -> bool {
        let Judged { opens: suspicious, stays, during_driver_action } = judged;
        let sigma = sigma_total_near_m.unwrap_or(f64::NAN);
        match self.open.as_mut() {
            Some(OpenWindow(w)) => {
                if stays {
                    w.end = t;
                    w.s_end = s_m;
                    w.frames += 1;
                    w.min_conf = w.min_conf.min(confidence);
                    w.peak_sigma = w.peak_sigma.max(sigma);
                    true
                } else {
                    self.close();
                    false
                }
            }
            None if suspicious => {
                self.open = Some(OpenWindow(Box::new(OpenInner {
                    start: t,
                    end: t,
                    frames: 1,
                    s_start: s_m,
                    s_end: s_m,
                    min_conf: confidence,
                    peak_sigma: sigma,
                    during_driver_action,
                })));
                true
            }
            None => false,
        }
    }

    fn close(&mut self) {
        if let Some(OpenWindow(w)) = self.open.take() {
            self.closed.push(AttackWindow {
                start_time_ns: w.start,
                end_time_ns: w.end,
                duration_s: w.end.saturating_sub(w.start).as_secs_f64(),
                frames: w.frames,
                distance_m: w.s_end - w.s_start,
                min_confidence: w.min_conf,
                peak_sigma_total_m: w.peak_sigma,
                max_logged_deviation_m: None,
                during_driver_action: w.during_driver_action,
            });
        }
    }

    /// Closes the last window, merges close ones and drops short ones.
    pub fn finish(&mut self) -> Vec<AttackWindow> {
        self.close();
        let gap = TimeNs::from_secs_f64(self.config.merge_gap_s);
        let mut merged: Vec<AttackWindow> = Vec::new();
        for w in self.closed.drain(..) {
            match merged.last_mut() {
                Some(prev) if w.start_time_ns.saturating_sub(prev.end_time_ns) <= gap => {
                    prev.end_time_ns = w.end_time_ns;
                    prev.duration_s = prev.end_time_ns.saturating_sub(prev.start_time_ns).as_secs_f64();
                    prev.frames += w.frames;
                    prev.distance_m += w.distance_m;
                    prev.min_confidence = prev.min_confidence.min(w.min_confidence);
                    prev.peak_sigma_total_m = prev.peak_sigma_total_m.max(w.peak_sigma_total_m);
                    prev.during_driver_action |= w.during_driver_action;
                }
                _ => merged.push(w),
            }
        }
        let before = merged.len();
        // A one-frame window has duration 0: keep windows that span at least the minimum.
        merged.retain(|w| w.duration_s + 1e-9 >= self.config.min_duration_s);
        self.dropped += (before - merged.len()) as u64;
        merged
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(confs: &[f64], cfg: DetectorConfig) -> (Vec<AttackWindow>, u64) {
        let mut d = WindowDetector::new(cfg);
        for (k, &c) in confs.iter().enumerate() {
            d.push(TimeNs(k as i64 * 50_000_000), c, Some(0.1), k as f64);
        }
        let w = d.finish();
        (w, d.dropped)
    }

    #[test]
    fn hysteresis_keeps_a_window_open_between_thresholds() {
        let confs = [0.99, 0.5, 0.92, 0.93, 0.99, 0.99];
        let (w, _) = run(&confs, DetectorConfig::default());
        assert_eq!(w.len(), 1);
        assert_eq!((w[0].start_time_ns, w[0].end_time_ns), (TimeNs(50_000_000), TimeNs(150_000_000)));
        assert_eq!(w[0].min_confidence, 0.5);
        assert_eq!(w[0].distance_m, 2.0);
    }

    #[test]
    fn close_windows_merge_and_short_ones_drop() {
        let mut confs = vec![0.99; 60];
        for c in &mut confs[10..14] {
            *c = 0.4;
        }
        for c in &mut confs[18..22] {
            *c = 0.4;
        }
        confs[40] = 0.5; // a single frame: duration 0 < 0.1 s
        let (w, dropped) = run(&confs, DetectorConfig::default());
        assert_eq!(w.len(), 1, "{w:?}");
        assert_eq!(w[0].frames, 8);
        assert_eq!(dropped, 1);
        let (w, _) = run(&confs, DetectorConfig { merge_gap_s: 0.1, ..Default::default() });
        assert_eq!(w.len(), 2);
    }

    #[test]
    fn sigma_threshold_opens_windows_too() {
        let mut d = WindowDetector::new(DetectorConfig { enter_sigma_m: Some(0.5), ..Default::default() });
        assert!(!d.push(TimeNs(0), 0.99, Some(0.2), 0.0));
        assert!(d.push(TimeNs(50_000_000), 0.99, Some(0.8), 1.0));
        assert!(!d.push(TimeNs(100_000_000), 0.99, Some(0.2), 2.0));
        assert_eq!(d.finish().len(), 0, "a single frame is shorter than the minimum");
    }
}
