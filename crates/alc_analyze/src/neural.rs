//! Neural perception in `analyze` (`--model`): the logged camera frames are decoded and run
//! through the lane network with Monte Carlo dropout; its outputs replace the logged perception
//! in the per-frame analysis, the windows and every replay, and the logged perception is
//! compared with the recomputed one. In the replays, frames are re-perceived from their image
//! warped to the replayed viewpoint (the image-level counterfactual), or, as an option, by
//! moving the recomputed lane points geometrically.

use alc_core::{Diagnostics, GrayFrame, ImageHeader, LanePerception, Pose2, StreamKind, StreamRecord, TimeNs};
use alc_ingest::StreamEvent;
use alc_perceive::{LaneModel, McDropout, ModelInfo};
use alc_replay::LoggedFrame;
use alc_world::Camera;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// How the replays re-perceive a logged frame from the replayed pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Reperception {
    /// Warp the camera frame to the replayed viewpoint and run the network on it.
    #[default]
    Image,
    /// Move the perceived lane points rigidly into the replayed ego frame.
    Geometric,
}

/// `analyze --model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NeuralConfig {
    /// The lane network (ONNX).
    pub model: String,
    #[serde(default)]
    pub mc: McDropout,
    #[serde(default)]
    pub reperception: Reperception,
    /// A logged-vs-recomputed difference above this is a finding, m.
    #[serde(default = "NeuralConfig::default_mismatch_threshold_m")]
    pub mismatch_threshold_m: f64,
    /// The camera's mounting height above the road, m (`CameraInfo` does not carry it); `None`:
    /// the default camera's 1.22 m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_height_m: Option<f64>,
}

impl NeuralConfig {
    /// A mean |Δy| of 0.3 m within 30 m is about four times the network's held-out error at
    /// those distances (docs/neural.md): more than model error alone explains.
    pub fn default_mismatch_threshold_m() -> f64 {
        0.3
    }

    /// The model at `model`, every other setting at its default.
    pub fn new(model: String) -> Self {
        NeuralConfig {
            model,
            mc: McDropout::default(),
            reperception: Reperception::default(),
            mismatch_threshold_m: NeuralConfig::default_mismatch_threshold_m(),
            camera_height_m: None,
        }
    }
}

/// How the logged perception compares with the recomputed one (left and right lines, mean
/// |Δy| over the look-ahead points within 30 m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PerceptionComparison {
    pub frames: u64,
    pub mean_abs_diff_m: f64,
    pub max_abs_diff_m: f64,
    pub time_of_max_ns: Option<TimeNs>,
    pub threshold_m: f64,
    pub frames_over_threshold: u64,
}

/// The neural part of the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct NeuralReport {
    pub model: ModelInfo,
    pub mc: McDropout,
    pub reperception: Reperception,
    pub camera: Camera,
    /// Where the camera model came from (`camera_info + metadata`, or defaults).
    pub camera_source: String,
    pub frames_perceived: u64,
    pub frames_failed: u64,
    pub comparison: Option<PerceptionComparison>,
    /// Replay steps re-perceived from warped images, over all pipelines.
    pub image_steps: u64,
    /// With image re-perception: the OpenPilot replay re-run with geometric re-perception, and
    /// the largest difference between the two replays' deviations.
    pub openpilot_geometric_max_abs_deviation_m: Option<f64>,
    pub image_vs_geometric_max_diff_m: Option<f64>,
    /// The same difference over benign frames only (outside windows, not attacked by the
    /// ground truth): largest, mean, and how many frames.
    pub image_vs_geometric_benign_max_diff_m: Option<f64>,
    pub image_vs_geometric_benign_mean_diff_m: Option<f64>,
    pub image_vs_geometric_benign_frames: u64,
}

/// The model and its state during one analysis.
pub(crate) struct Neural {
    pub model: LaneModel,
    pub cfg: NeuralConfig,
    pub camera: Camera,
    pub camera_source: String,
    pub perceived: u64,
    pub failed: u64,
    /// Decoded frames by perception stamp, until their frame is assembled.
    pub images: BTreeMap<TimeNs, Arc<GrayFrame>>,
    /// Logged perception by stamp, for the comparison.
    pub logged: BTreeMap<TimeNs, LanePerception>,
    pub diffs: Vec<(TimeNs, f64)>,
    pub next_id: u64,
    /// What a camera frame may claim (its dimensions).
    pub limits: alc_core::Limits,
}

impl Neural {
    pub fn new(model: LaneModel, cfg: NeuralConfig, limits: alc_core::Limits) -> Self {
        let mut camera = Camera::default();
        if let Some(h) = cfg.camera_height_m {
            camera.height_m = h;
        }
        Neural {
            model,
            cfg,
            camera,
            camera_source: "defaults (no camera info in the log)".into(),
            perceived: 0,
            failed: 0,
            images: BTreeMap::new(),
            logged: BTreeMap::new(),
            diffs: Vec::new(),
            next_id: 0,
            limits,
        }
    }

    /// Takes one stream event: a camera frame becomes the network's perception event (stamped
    /// with the image's stamp); the logged perception is kept for the comparison; camera info
    /// sets the camera model. Every other event is handed back for the frame assembler.
    pub fn on_event(&mut self, ev: StreamEvent, diags: &mut Diagnostics) -> Option<StreamEvent> {
        match &ev.record {
            StreamRecord::Image(img) => {
                let stamp = img.header.stamp;
                let p = self.perceive(img, stamp, &ev.topic, diags)?;
                Some(StreamEvent { kind: StreamKind::Perception, record: StreamRecord::Perception(p), ..ev })
            }
            StreamRecord::Perception(p) => {
                self.logged.insert(p.header.stamp, p.clone());
                None
            }
            StreamRecord::CameraInfo(ci) => {
                if self.camera_source.starts_with("defaults") {
                    self.camera = Camera::from_info(ci, &self.camera);
                    self.camera_source = format!(
                        "camera info on `{}` (mounting height {} m {})",
                        ev.topic,
                        self.camera.height_m,
                        if self.cfg.camera_height_m.is_some() { "as configured" } else { "assumed" }
                    );
                }
                None
            }
            _ => Some(ev),
        }
    }

    /// Decodes a logged frame and runs the network on it; a frame that cannot be decoded or
    /// perceived is counted and reported at its stamp.
    fn perceive(
        &mut self,
        img: &ImageHeader,
        stamp: TimeNs,
        topic: &str,
        diags: &mut Diagnostics,
    ) -> Option<LanePerception> {
        let mut fail = |kind: alc_core::DiagnosticKind, message: String| {
            self.failed += 1;
            diags.push(kind, Some(topic), Some(stamp), message);
            None
        };
        let gray = match alc_perceive::decode(&img.format, &img.data, &self.limits) {
            Ok(g) => g,
            Err(e @ alc_perceive::PerceiveError::TooLarge { .. }) => {
                return fail(alc_core::DiagnosticKind::LimitExceeded, alc_core::error_chain(&e));
            }
            Err(e) => return fail(alc_core::DiagnosticKind::Undecodable, alc_core::error_chain(&e)),
        };
        let key = self.next_id;
        self.next_id += 1;
        match self.model.perceive(&gray, &self.cfg.mc, key) {
            Ok(out) => {
                self.perceived += 1;
                self.images.insert(stamp, Arc::new(gray));
                Some(out.to_perception(&self.model.info.lookahead_m, stamp, key))
            }
            Err(e) => fail(
                alc_core::DiagnosticKind::Undecodable,
                format!("the lane model cannot perceive this frame: {}", alc_core::error_chain(&e)),
            ),
        }
    }

    /// Attaches the frame's image and compares the logged perception with the recomputed one.
    pub fn assembled(&mut self, f: &mut LoggedFrame) {
        f.image = self.images.remove(&f.stamp);
        let near = self
            .logged
            .range(TimeNs(f.stamp.0 - 30_000_000)..=TimeNs(f.stamp.0 + 30_000_000))
            .min_by_key(|(t, _)| (t.0 - f.stamp.0).abs())
            .map(|(t, p)| (*t, p.clone()));
        if let Some((t, logged)) = near {
            self.logged.remove(&t);
            if let Some(d) = compare(&logged, &f.perception) {
                self.diffs.push((f.stamp, d));
            }
        }
        // Bounded: drop what can no longer match.
        let old = TimeNs(f.stamp.0 - 5_000_000_000);
        self.images.retain(|t, _| *t >= old);
        self.logged.retain(|t, _| *t >= old);
    }

    pub fn comparison(&self) -> Option<PerceptionComparison> {
        if self.diffs.is_empty() {
            return None;
        }
        let max = self.diffs.iter().copied().fold((TimeNs(0), f64::MIN), |m, d| if d.1 > m.1 { d } else { m });
        let thr = self.cfg.mismatch_threshold_m;
        Some(PerceptionComparison {
            frames: self.diffs.len() as u64,
            mean_abs_diff_m: self.diffs.iter().map(|d| d.1).sum::<f64>() / self.diffs.len() as f64,
            max_abs_diff_m: max.1,
            time_of_max_ns: Some(max.0),
            threshold_m: thr,
            frames_over_threshold: self.diffs.iter().filter(|d| d.1 > thr).count() as u64,
        })
    }
}

fn interp(xs: &[f32], ys: &[f32], x: f32) -> Option<f64> {
    if xs.len() != ys.len() || xs.is_empty() || x < xs[0] || x > xs[xs.len() - 1] {
        return None;
    }
    let i = xs.partition_point(|&v| v <= x).clamp(1, xs.len() - 1);
    let (x0, x1) = (xs[i - 1], xs[i]);
    let t = if x1 > x0 { (x - x0) / (x1 - x0) } else { 0.0 };
    Some(f64::from(ys[i - 1] + t * (ys[i] - ys[i - 1])))
}

/// Mean |Δy| of the left and right lines at the recomputed frame's points within 30 m.
fn compare(logged: &LanePerception, model: &LanePerception) -> Option<f64> {
    let mut sum = 0.0;
    let mut n = 0;
    for (a, b) in [(&logged.left, &model.left), (&logged.right, &model.right)] {
        for (j, &x) in model.x_m.iter().enumerate() {
            if x > 30.0 {
                break;
            }
            if let Some(y) = interp(&logged.x_m, &a.y_m, x) {
                sum += (y - f64::from(b.y_m[j])).abs();
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / f64::from(n))
}

/// The image-level counterfactual: warps logged frame `src` from its pose `from` to the
/// replayed camera pose `to` and runs the network on it. The MC-dropout masks are keyed by the
/// step and the source frame, not by the pipeline (common random numbers): replays that stand
/// at the same place at the same step see the same perception, so the analysis computes it
/// once per distinct place (`Streaming::step_replays`) and the outputs do not depend on which
/// other pipelines run, nor on which thread's network session computed them.
pub(crate) fn reperceive(
    model: &mut LaneModel,
    camera: &Camera,
    mc: &alc_perceive::McDropout,
    src: &LoggedFrame,
    from: &Pose2,
    to: &Pose2,
    step: u64,
) -> Option<LanePerception> {
    let img = src.image.as_ref()?;
    let d = camera.displacement(from, to);
    let warped = alc_perceive::warp(img, camera, d.x_m, d.y_m, d.yaw_rad);
    let out =
        model.perceive(&warped, mc, (1 << 40) | ((src.index as u64 & 0xf_ffff) << 20) | (step & 0xf_ffff)).ok()?;
    Some(out.to_perception(&model.info.lookahead_m, src.stamp, src.perception.frame_id))
}

/// One re-perception a step needs: the source frame (history index) and the two poses.
pub(crate) type Sighting = (usize, Pose2, Pose2);

/// Runs the step's distinct re-perceptions, spread over `main` and the extra network sessions
/// in `pool` (one thread each: `alc_core::par::map_on_states`), in job order.
pub(crate) fn reperceive_all(
    main: &mut Neural,
    pool: &mut [LaneModel],
    history: &alc_replay::FrameHistory,
    f: &LoggedFrame,
    jobs: &[Sighting],
) -> Vec<Option<LanePerception>> {
    let (camera, mc) = (main.camera, main.cfg.mc);
    let mut sessions: Vec<&mut LaneModel> = std::iter::once(&mut main.model).chain(pool.iter_mut()).collect();
    alc_core::par::map_on_states(&mut sessions, jobs, |model, (src, from, to)| {
        history.frame(*src, f).and_then(|s| reperceive(model, &camera, &mc, s, from, to, f.index as u64))
    })
}
