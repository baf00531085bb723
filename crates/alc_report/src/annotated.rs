//! `annotated.mcap`: the input drive and its analysis in one file, for Foxglove (or
//! PlotJuggler, Lichtblick), on the input's own clock.
//!
//! - every input message, copied byte for byte on a channel like its own (topic, schema,
//!   encodings, metadata; publish time = log time where the input has none, as bags), the
//!   camera optionally left out;
//! - `/alc_forensics/frames` (JSON, with its JSON Schema): per perception frame, at the frame
//!   message's log time, the numbers the report plots — confidence, σ_data / σ_model / σ_total
//!   near and far, the window flag, the logged deviation and each pipeline's deviation, steering
//!   command and speed;
//! - `/alc_forensics/log` (`foxglove.Log`, JSON): each attack window's opening and closing
//!   (level WARNING) with its figures;
//! - `/alc_forensics/tf` (`foxglove.FrameTransform`): world → ego per frame, from the logged
//!   (or dead-reckoned) pose;
//! - `/alc_forensics/scene/ego` (`foxglove.SceneUpdate`, frame `ego`): per frame, the lane lines
//!   and OpenPilot's desired path as the analysis's planner fitted them, and the
//!   uncertainty-bounded lanes (orange) of the paper's method (0–50 m);
//! - `/alc_forensics/scene/desired` (`foxglove.SceneUpdate`, frame `world`): per frame, every
//!   replayed pipeline's desired path ahead of its replayed car (0, 10, 30, 50 m), one line each
//!   in the colour of its trajectory in `/scene/world`;
//! - `/alc_forensics/scene/world` (`foxglove.SceneUpdate`, frame `world`, once): the logged
//!   track, every replay's trajectory and the lane centre;
//! - `/alc_forensics/image_annotations` (`foxglove.ImageAnnotations`), where the log has camera
//!   frames and they are copied: the fitted lane lines, the desired path and the bounded lanes
//!   projected into the image (the camera of
//!   `--model`'s CameraInfo, else the default camera), stamped with the frames' capture time;
//!   OpenPilot's frame events (`thumbnail`, `roadCameraState`) are copied but not annotated
//!   without `--model` (the log has no camera model), and a `/log` entry says so;
//! - metadata records `alc_forensics.attack_windows` and `alc_forensics.verdict`;
//! - `report.json` and the plots as attachments; beside it, `foxglove-layout.json` (3D, image,
//!   plot and log panels for this file).

use crate::ReportError;
use alc_analyze::Analysis;
use alc_core::{Diagnostics, StreamKind, TimeNs};
use alc_ingest::{Log, RawWriter, Selection, SourceEvent};
use serde::Serialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

/// What the annotated file holds of the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum AnnotatedMcap {
    /// Every input message.
    #[default]
    Full,
    /// Every input message but the camera frames.
    WithoutImages,
}

pub const FRAMES_TOPIC: &str = "/alc_forensics/frames";
pub const LOG_TOPIC: &str = "/alc_forensics/log";
pub const TF_TOPIC: &str = "/alc_forensics/tf";
pub const SCENE_EGO_TOPIC: &str = "/alc_forensics/scene/ego";
pub const SCENE_WORLD_TOPIC: &str = "/alc_forensics/scene/world";
pub const IMAGE_ANNOTATIONS_TOPIC: &str = "/alc_forensics/image_annotations";
pub const SCENE_DESIRED_TOPIC: &str = "/alc_forensics/scene/desired";

fn image_annotations_schema() -> Value {
    let point = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}}});
    let color = json!({"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}});
    json!({
        "title": "foxglove.ImageAnnotations",
        "type": "object",
        "properties": {
            "circles": {"type": "array", "items": {"type": "object"}},
            "points": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time_schema(),
                "type": {"type": "integer", "minimum": 0, "maximum": 4, "description": "0 unknown, 1 points, 2 line loop, 3 line strip, 4 line list"},
                "points": {"type": "array", "items": point},
                "outline_color": color, "outline_colors": {"type": "array", "items": color}, "fill_color": color, "thickness": {"type": "number"}
            }}},
            "texts": {"type": "array", "items": {"type": "object"}}
        },
        "required": ["circles", "points", "texts"]
    })
}

// The Foxglove messages written per frame, typed (serialising them straight to bytes is a
// fraction of building `serde_json::Value` trees); field order is the schemas' order.
const NONE: [u8; 0] = [];

#[derive(Serialize)]
struct Time {
    sec: i64,
    nsec: i64,
}

#[derive(Serialize)]
struct Xy {
    x: f64,
    y: f64,
}

#[derive(Serialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

impl Color {
    fn of(rgba: [f64; 4]) -> Color {
        Color { r: rgba[0], g: rgba[1], b: rgba[2], a: rgba[3] }
    }
}

/// foxglove.PointsAnnotation (a line strip).
#[derive(Serialize)]
struct PointsAnnotation {
    timestamp: Time,
    r#type: u8,
    points: Vec<Xy>,
    outline_color: Color,
    outline_colors: [u8; 0],
    fill_color: Color,
    thickness: f64,
}

#[derive(Serialize)]
struct ImageAnnotations {
    circles: [u8; 0],
    points: Vec<PointsAnnotation>,
    texts: [u8; 0],
}

#[derive(Serialize)]
struct Pose {
    position: Xyz,
    orientation: Quat,
}

/// foxglove.LinePrimitive (a line strip).
#[derive(Serialize)]
struct LinePrimitive {
    r#type: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Xyz>,
    color: Color,
    colors: [u8; 0],
    indices: [u8; 0],
}

/// foxglove.SceneEntity with line primitives only.
#[derive(Serialize)]
struct SceneEntity<'a> {
    timestamp: Time,
    frame_id: &'a str,
    id: &'a str,
    lifetime: Time,
    frame_locked: bool,
    metadata: [u8; 0],
    arrows: [u8; 0],
    cubes: [u8; 0],
    spheres: [u8; 0],
    cylinders: [u8; 0],
    lines: Vec<LinePrimitive>,
    triangles: [u8; 0],
    texts: [u8; 0],
    models: [u8; 0],
}

#[derive(Serialize)]
struct SceneUpdate<'a> {
    deletions: [u8; 0],
    entities: Vec<SceneEntity<'a>>,
}

#[derive(Serialize)]
struct FrameTransform {
    timestamp: Time,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Xyz,
    rotation: Quat,
}

/// A line strip in the image through the camera-relative ground points `pts` (x forward, y
/// left of the camera), projected with `camera`.
fn image_strip(
    at: TimeNs,
    camera: &alc_world::Camera,
    pts: impl IntoIterator<Item = (f64, f64)>,
    rgba: [f64; 4],
) -> PointsAnnotation {
    let points = pts
        .into_iter()
        .filter_map(|(x, y)| camera.project(x, y))
        .filter(|(u, v)| u.is_finite() && v.is_finite())
        .map(|(x, y)| Xy { x, y })
        .collect();
    PointsAnnotation {
        timestamp: time(at),
        r#type: 3,
        points,
        outline_color: Color::of(rgba),
        outline_colors: NONE,
        fill_color: Color::of([0.0; 4]),
        thickness: 1.0,
    }
}

fn time(at: TimeNs) -> Time {
    Time { sec: at.0.div_euclid(TimeNs::NS_PER_S), nsec: at.0.rem_euclid(TimeNs::NS_PER_S) }
}

fn quat_z(yaw: f64) -> Quat {
    Quat { x: 0.0, y: 0.0, z: (yaw / 2.0).sin(), w: (yaw / 2.0).cos() }
}

/// The JSON Schemas of the Foxglove messages written, by their documented fields.
fn time_schema() -> Value {
    json!({"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}})
}

fn vec3_schema() -> Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn quat_schema() -> Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}})
}

fn frame_transform_schema() -> Value {
    json!({
        "title": "foxglove.FrameTransform",
        "type": "object",
        "properties": {"timestamp": time_schema(), "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"}, "translation": vec3_schema(), "rotation": quat_schema()},
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
    })
}

fn scene_update_schema() -> Value {
    let color = json!({"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}});
    let line = json!({
        "type": "object",
        "properties": {
            "type": {"type": "integer", "minimum": 0, "maximum": 2, "description": "0 line strip, 1 line loop, 2 line list"},
            "pose": {"type": "object", "properties": {"position": vec3_schema(), "orientation": quat_schema()}},
            "thickness": {"type": "number"},
            "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": vec3_schema()},
            "color": color,
            "colors": {"type": "array", "items": color},
            "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}
        }
    });
    let arr = json!({"type": "array", "items": {"type": "object"}});
    json!({
        "title": "foxglove.SceneUpdate",
        "type": "object",
        "properties": {
            "deletions": arr,
            "entities": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "timestamp": time_schema(), "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": time_schema(), "frame_locked": {"type": "boolean"},
                    "metadata": arr, "arrows": arr, "cubes": arr, "spheres": arr, "cylinders": arr, "lines": {"type": "array", "items": line}, "triangles": arr, "texts": arr, "models": arr
                }
            }}
        },
        "required": ["deletions", "entities"]
    })
}

/// A line strip through `pts` (x, y), `rgba` its colour.
fn strip(pts: impl IntoIterator<Item = (f64, f64)>, rgba: [f64; 4], thickness: f64) -> LinePrimitive {
    let points =
        pts.into_iter().filter(|(x, y)| x.is_finite() && y.is_finite()).map(|(x, y)| Xyz { x, y, z: 0.0 }).collect();
    LinePrimitive {
        r#type: 0,
        pose: Pose { position: Xyz { x: 0.0, y: 0.0, z: 0.0 }, orientation: quat_z(0.0) },
        thickness,
        scale_invariant: false,
        points,
        color: Color::of(rgba),
        colors: NONE,
        indices: NONE,
    }
}

fn entity<'a>(at: TimeNs, frame: &'a str, id: &'a str, lifetime: TimeNs, lines: Vec<LinePrimitive>) -> SceneEntity<'a> {
    SceneEntity {
        timestamp: time(at),
        frame_id: frame,
        id,
        lifetime: time(lifetime),
        frame_locked: frame == "ego",
        metadata: NONE,
        arrows: NONE,
        cubes: NONE,
        spheres: NONE,
        cylinders: NONE,
        lines,
        triangles: NONE,
        texts: NONE,
        models: NONE,
    }
}

fn scene(entities: Vec<SceneEntity<'_>>) -> SceneUpdate<'_> {
    SceneUpdate { deletions: NONE, entities }
}

/// Distinct colours for the pipelines (logged and OpenPilot first).
const PALETTE: [[f64; 4]; 10] = [
    [0.9, 0.2, 0.2, 1.0],
    [0.2, 0.5, 0.9, 1.0],
    [0.2, 0.8, 0.3, 1.0],
    [0.9, 0.6, 0.1, 1.0],
    [0.6, 0.3, 0.8, 1.0],
    [0.1, 0.8, 0.8, 1.0],
    [0.8, 0.8, 0.2, 1.0],
    [0.9, 0.4, 0.7, 1.0],
    [0.5, 0.5, 0.5, 1.0],
    [0.3, 0.3, 0.9, 1.0],
];

/// A Foxglove layout for the annotated file: 3D (following the ego frame), the camera when
/// there is one, the per-frame plots, the log.
pub fn layout(image_topic: Option<&str>, pipelines: &[&str]) -> Value {
    let series = vec![
        json!({"value": format!("{FRAMES_TOPIC}.confidence"), "enabled": true, "timestampMethod": "receiveTime"}),
        json!({"value": format!("{FRAMES_TOPIC}.sigma_total_near_m"), "enabled": true, "timestampMethod": "receiveTime"}),
    ];
    let deviations: Vec<Value> = std::iter::once(format!("{FRAMES_TOPIC}.logged_deviation_m"))
        .chain(pipelines.iter().map(|p| format!("{FRAMES_TOPIC}.pipelines.{}.deviation_m", key(p))))
        .map(|v| json!({"value": v, "enabled": true, "timestampMethod": "receiveTime"}))
        .collect();
    let mut config = serde_json::Map::new();
    config.insert("3D!scene".into(), json!({"followTf": "ego", "topics": {TF_TOPIC: {"visible": true}, SCENE_EGO_TOPIC: {"visible": true}, SCENE_DESIRED_TOPIC: {"visible": true}, SCENE_WORLD_TOPIC: {"visible": true}}}));
    config.insert("Plot!perception".into(), json!({"title": "confidence and σ_total (near)", "paths": series}));
    config.insert("Plot!deviation".into(), json!({"title": "deviation from the lane centre, m", "paths": deviations}));
    config.insert("RosOut!log".into(), json!({"topicToRender": LOG_TOPIC}));
    let left = match image_topic {
        Some(t) => {
            config.insert(
                "Image!camera".into(),
                json!({"imageMode": {"imageTopic": t, "annotations": {IMAGE_ANNOTATIONS_TOPIC: {"visible": true}}}}),
            );
            json!({"first": "Image!camera", "second": "3D!scene", "direction": "column", "splitPercentage": 40})
        }
        None => json!("3D!scene"),
    };
    json!({
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"first": left, "second": {"first": "Plot!perception", "second": {"first": "Plot!deviation", "second": "RosOut!log", "direction": "column", "splitPercentage": 70}, "direction": "column", "splitPercentage": 35}, "direction": "row", "splitPercentage": 55}
    })
}

/// The JSON Schema of `foxglove.Log` (its documented fields: timestamp, level, message, name,
/// file, line).
fn log_schema() -> Value {
    json!({
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}},
            "level": {"title": "foxglove.LogLevel", "type": "integer", "minimum": 0, "maximum": 5, "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0}
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"]
    })
}

/// A pipeline's key in the frame messages: its name with `_` for `-` (message paths take
/// identifiers).
fn key(pipeline: &str) -> String {
    pipeline.replace('-', "_")
}

fn number_or_null() -> Value {
    json!({"type": ["number", "null"]})
}

fn frames_schema(pipelines: &[&str]) -> Value {
    let per: serde_json::Map<String, Value> = pipelines
        .iter()
        .map(|p| (key(p), json!({"type": ["object", "null"], "properties": {"deviation_m": {"type": "number"}, "steer_cmd_rad": {"type": "number"}, "speed_mps": {"type": "number"}}})))
        .collect();
    json!({
        "title": "alc_forensics.Frame",
        "description": "One perception frame's analysis (alc-forensics report.json, frames.parquet columns)",
        "type": "object",
        "properties": {
            "stamp_ns": {"type": "integer", "description": "perception header stamp (capture time), ns"},
            "frame_id": {"type": "integer"},
            "confidence": number_or_null(),
            "sigma_data_near_m": number_or_null(),
            "sigma_model_near_m": number_or_null(),
            "sigma_total_near_m": number_or_null(),
            "sigma_total_full_m": number_or_null(),
            "in_window": {"type": "boolean"},
            "window": {"type": ["integer", "null"]},
            "logged_deviation_m": number_or_null(),
            "pipelines": {"type": "object", "properties": per}
        },
        "required": ["stamp_ns", "frame_id", "in_window", "pipelines"]
    })
}

/// A number, or null where it is missing or not finite.
fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// One `/alc_forensics/frames` message (the order of `frames_schema`).
#[derive(Serialize)]
struct FrameMessage {
    stamp_ns: i64,
    frame_id: u64,
    confidence: Option<f64>,
    sigma_data_near_m: Option<f64>,
    sigma_model_near_m: Option<f64>,
    sigma_total_near_m: Option<f64>,
    sigma_total_full_m: Option<f64>,
    in_window: bool,
    window: Option<usize>,
    logged_deviation_m: Option<f64>,
    pipelines: PerPipeline,
}

#[derive(Serialize)]
struct PipelineNumbers {
    deviation_m: f64,
    steer_cmd_rad: f64,
    speed_mps: f64,
}

/// The pipelines' numbers keyed by pipeline, in the order of the analysis.
struct PerPipeline(Vec<(String, Option<PipelineNumbers>)>);

impl Serialize for PerPipeline {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

fn log_message(at: TimeNs, level: u8, message: String) -> Value {
    json!({"timestamp": time(at), "level": level, "message": message, "name": "alc-forensics", "file": "", "line": 0})
}

/// Writes `dir/annotated.mcap` for the analysis of its input, attaching `attachments`
/// (paths under `dir`).
pub fn write_annotated(
    analysis: &Analysis,
    dir: &Path,
    mode: AnnotatedMcap,
    attachments: &[PathBuf],
) -> Result<PathBuf, ReportError> {
    begin_annotated(analysis, dir, mode)?.finish(analysis, attachments)
}

/// An annotated MCAP with everything but its attachments written ([`begin_annotated`]): the
/// report files and plots it attaches can be written meanwhile.
pub struct Annotated {
    w: RawWriter,
    path: PathBuf,
    dir: PathBuf,
    layout: Value,
}

impl std::fmt::Debug for Annotated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Annotated").field("path", &self.path).finish_non_exhaustive()
    }
}

impl Annotated {
    /// Attaches `attachments` (paths under the output directory), finishes the file and writes
    /// the Foxglove layout beside it.
    pub fn finish(mut self, analysis: &Analysis, attachments: &[PathBuf]) -> Result<PathBuf, ReportError> {
        let path = self.path.clone();
        let err = |e: alc_ingest::IngestError| ReportError::Annotated { path: path.clone(), source: Box::new(e) };
        // 4. The report and the plots.
        let at = analysis.rows.first().map_or(TimeNs(0), |row| row.log_time);
        for file in attachments {
            let name = file.strip_prefix(&self.dir).unwrap_or(file).to_string_lossy().replace('\\', "/");
            let media = match file.extension().and_then(|e| e.to_str()) {
                Some("json") => "application/json",
                Some("png") => "image/png",
                Some("md") => "text/markdown",
                _ => "application/octet-stream",
            };
            let data = std::fs::read(file).map_err(|e| ReportError::io(file, e))?;
            self.w.attach(&name, media, at, &data).map_err(err)?;
        }
        self.w.finish().map_err(err)?;
        let layout_path = self.dir.join("foxglove-layout.json");
        let text = serde_json::to_string_pretty(&self.layout)? + "\n";
        std::fs::write(&layout_path, text).map_err(|e| ReportError::io(&layout_path, e))?;
        Ok(path)
    }
}

/// Writes `dir/annotated.mcap` up to its attachments: the input, the per-frame numbers, the
/// transforms and scenes, the image annotations, the log and the metadata.
pub fn begin_annotated(analysis: &Analysis, dir: &Path, mode: AnnotatedMcap) -> Result<Annotated, ReportError> {
    let path = dir.join("annotated.mcap");
    let err = |e: alc_ingest::IngestError| ReportError::Annotated { path: path.clone(), source: Box::new(e) };
    let r = &analysis.report;
    // zstd compresses on one helper thread while this one writes: a fixed count, because its
    // multi-threaded frames differ from its inline ones and the bytes must not depend on
    // `--threads`.
    let mut w = RawWriter::create(&path, 1).map_err(err)?;
    // 1. The input, as it is.
    // Camera frames: the image stream's topic, and any channel of an image type.
    let image_topics: Vec<String> =
        r.streams.iter().filter(|s| s.stream == StreamKind::Image).map(|s| s.topic.clone()).collect();
    // A profile's frame layouts (OpenPilot's `thumbnail`, `roadCameraState`) are cameras too.
    let topics = r.config.topic_map().map_err(err)?;
    let profile_camera =
        |info: &alc_ingest::ChannelInfo| topics.layout(info).is_some_and(|(_, l)| l.stream == StreamKind::Image);
    let is_camera = |info: &alc_ingest::ChannelInfo| {
        image_topics.contains(&info.topic)
            || alc_ingest::accepts(StreamKind::Image, &info.type_name)
            || profile_camera(info)
    };
    let mut log = Log::open(&r.input.source_path(), &r.config.limits).map_err(err)?;
    let mut ids: BTreeMap<u32, u16> = BTreeMap::new();
    let mut camera: Option<String> = None;
    let mut camera_model_unknown = false;
    let mut failure = None;
    let mut diags = Diagnostics::default();
    log.read_raw(&Selection::All, &mut diags, &mut |ev| {
        let result = match ev {
            SourceEvent::Channel(info) => {
                let image = is_camera(info);
                if image && camera.is_none() {
                    camera = Some(info.topic.clone());
                    camera_model_unknown = profile_camera(info) && r.neural.is_none();
                }
                if (image && mode == AnnotatedMcap::WithoutImages) || ids.contains_key(&info.id) {
                    Ok(())
                } else {
                    w.copy_channel(info).map(|id| {
                        ids.insert(info.id, id);
                    })
                }
            }
            SourceEvent::Message(m) => match ids.get(&m.channel_id) {
                Some(&id) => w.write_raw(id, m.log_time, m.publish_time.unwrap_or(m.log_time), m.data),
                None => Ok(()),
            },
        };
        match result {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                failure = Some(e);
                ControlFlow::Break(())
            }
        }
    })
    .map_err(err)?;
    if let Some(e) = failure {
        return Err(err(e));
    }
    // 2. The per-frame numbers.
    let names: Vec<&str> = analysis.pipelines.iter().map(|p| p.name()).collect();
    let frames = w.json_channel(FRAMES_TOPIC, "alc_forensics.Frame", &frames_schema(&names)).map_err(err)?;
    for row in &analysis.rows {
        let an = row.analysis.as_ref();
        let per = PerPipeline(
            names
                .iter()
                .zip(&row.pipelines)
                .map(|(n, p)| {
                    (
                        key(n),
                        p.as_ref().map(|p| PipelineNumbers {
                            deviation_m: p.deviation_m,
                            steer_cmd_rad: p.steer_cmd_rad,
                            speed_mps: p.speed_mps,
                        }),
                    )
                })
                .collect(),
        );
        let v = FrameMessage {
            stamp_ns: row.stamp.0,
            frame_id: row.frame_id,
            confidence: finite(an.map(|x| x.confidence)),
            sigma_data_near_m: finite(an.map(|x| x.sigma_data_near_m)),
            sigma_model_near_m: finite(an.and_then(|x| x.sigma_model_near_m)),
            sigma_total_near_m: finite(an.map(|x| x.sigma_total_near_m)),
            sigma_total_full_m: finite(an.map(|x| x.sigma_total_full_m)),
            in_window: row.window.is_some(),
            window: row.window,
            logged_deviation_m: finite(row.logged_deviation_m),
            pipelines: per,
        };
        w.write_json(frames, row.log_time, &v).map_err(err)?;
    }
    // Transforms and scenes.
    let tf = w.json_channel(TF_TOPIC, "foxglove.FrameTransform", &frame_transform_schema()).map_err(err)?;
    let scene_ego = w.json_channel(SCENE_EGO_TOPIC, "foxglove.SceneUpdate", &scene_update_schema()).map_err(err)?;
    let xs: Vec<f64> = (0..=25).map(|i| f64::from(i) * 2.0).collect();
    for row in &analysis.rows {
        if let (Some(x), Some(y), Some(yaw)) = (row.logged_x_m, row.logged_y_m, row.logged_yaw_rad) {
            let v = FrameTransform {
                timestamp: time(row.log_time),
                parent_frame_id: "world",
                child_frame_id: "ego",
                translation: Xyz { x, y, z: 0.0 },
                rotation: quat_z(yaw),
            };
            w.write_json(tf, row.log_time, &v).map_err(err)?;
        }
        if let Some(plan) = row.analysis.as_ref().and_then(|an| an.plan.as_ref()) {
            let poly = |c: &alc_core::Cubic| xs.iter().map(|&x| (x, c.eval(x))).collect::<Vec<_>>();
            let mut lines = vec![
                strip(poly(&plan.l_poly), [1.0, 1.0, 1.0, 0.9], 0.15),
                strip(poly(&plan.r_poly), [1.0, 1.0, 1.0, 0.9], 0.15),
                strip(poly(&plan.d_poly), PALETTE[1], 0.25),
            ];
            if let Some((lb, rb)) = &row.bounded_lanes {
                // Camera frame → the car's: the camera sits left of the centre.
                for b in [lb, rb] {
                    lines.push(strip(poly(&b.offset(alc_plan::CAMERA_OFFSET_M)), [1.0, 0.6, 0.0, 0.9], 0.1));
                }
            }
            let v = scene(vec![entity(row.log_time, "ego", "openpilot_plan", TimeNs(100_000_000), lines)]);
            w.write_json(scene_ego, row.log_time, &v).map_err(err)?;
        }
    }
    // The lanes in the camera image, stamped like the frames they annotate (the camera of
    // `--model`'s CameraInfo, else the default camera). An OpenPilot log carries no camera
    // model (its road camera's intrinsics and mounting are not in the events read): its frames
    // are not annotated unless `--model` gives one; the log channel says so.
    if camera.is_some() && mode == AnnotatedMcap::Full && !camera_model_unknown {
        let cam = r.neural.as_ref().map_or_else(alc_world::Camera::default, |n| n.camera);
        let ann = w
            .json_channel(IMAGE_ANNOTATIONS_TOPIC, "foxglove.ImageAnnotations", &image_annotations_schema())
            .map_err(err)?;
        let near: Vec<f64> = (2..=25).map(|i| f64::from(i) * 2.0).collect();
        for row in &analysis.rows {
            let Some(plan) = row.analysis.as_ref().and_then(|an| an.plan.as_ref()) else { continue };
            // The planner's lane polys are relative to the car's centre; the camera sits left of it.
            let rel = |c: &alc_core::Cubic| {
                near.iter().map(|&x| (x, c.eval(x) - alc_plan::CAMERA_OFFSET_M)).collect::<Vec<_>>()
            };
            let rel_path =
                |c: &alc_core::Cubic| near.iter().map(|&x| (x, c.eval(x) - cam.left_of_centre_m)).collect::<Vec<_>>();
            let mut points = vec![
                image_strip(row.stamp, &cam, rel(&plan.l_poly), [0.2, 1.0, 0.2, 1.0]),
                image_strip(row.stamp, &cam, rel(&plan.r_poly), [0.2, 1.0, 0.2, 1.0]),
                image_strip(row.stamp, &cam, rel_path(&plan.d_poly), PALETTE[1]),
            ];
            if let Some((lb, rb)) = &row.bounded_lanes {
                for b in [lb, rb] {
                    points.push(image_strip(
                        row.stamp,
                        &cam,
                        near.iter().map(|&x| (x, b.eval(x))),
                        [1.0, 0.6, 0.0, 1.0],
                    ));
                }
            }
            w.write_json(ann, row.log_time, &ImageAnnotations { circles: NONE, points, texts: NONE }).map_err(err)?;
        }
    }
    // Every replayed pipeline's desired path (at 0, 10, 30 and 50 m ahead of its replayed car),
    // in the world frame: where each stack was steering at that moment.
    let desired = w.json_channel(SCENE_DESIRED_TOPIC, "foxglove.SceneUpdate", &scene_update_schema()).map_err(err)?;
    for row in &analysis.rows {
        // One entity, a line per pipeline in its colour (the order of `pipelines`).
        let lines: Vec<LinePrimitive> = row
            .pipelines
            .iter()
            .enumerate()
            .filter_map(|(k, p)| {
                let p = p.as_ref()?;
                let (s, c) = p.yaw_rad.sin_cos();
                let pts = [(0.0, 0.0), (10.0, p.desired_y_m[0]), (30.0, p.desired_y_m[1]), (50.0, p.desired_y_m[2])]
                    .map(|(x, y)| (p.x_m + c * x - s * y, p.y_m + s * x + c * y));
                Some(strip(pts, PALETTE[(k + 1) % PALETTE.len()], 0.15))
            })
            .collect();
        if !lines.is_empty() {
            w.write_json(
                desired,
                row.log_time,
                &scene(vec![entity(row.log_time, "world", "desired_paths", TimeNs(100_000_000), lines)]),
            )
            .map_err(err)?;
        }
    }
    let scene_world = w.json_channel(SCENE_WORLD_TOPIC, "foxglove.SceneUpdate", &scene_update_schema()).map_err(err)?;
    if let Some(first) = analysis.rows.first() {
        let mut entities = vec![entity(
            first.log_time,
            "world",
            "logged",
            TimeNs(0),
            vec![strip(analysis.rows.iter().filter_map(|r| r.logged_x_m.zip(r.logged_y_m)), PALETTE[0], 0.3)],
        )];
        for (k, name) in names.iter().enumerate() {
            let pts = analysis
                .rows
                .iter()
                .filter_map(|r| r.pipelines.get(k).and_then(|p| p.as_ref()).map(|p| (p.x_m, p.y_m)));
            entities.push(entity(
                first.log_time,
                "world",
                name,
                TimeNs(0),
                vec![strip(pts, PALETTE[(k + 1) % PALETTE.len()], 0.2)],
            ));
        }
        entities.push(entity(
            first.log_time,
            "world",
            "lane_centre",
            TimeNs(0),
            vec![strip(analysis.centre.iter().copied(), [1.0, 1.0, 0.0, 0.6], 0.1)],
        ));
        w.write_json(scene_world, first.log_time, &scene(entities)).map_err(err)?;
    }
    // 3. The windows, as log entries and metadata.
    let log_time_of =
        |stamp: TimeNs| analysis.rows.iter().find(|row| row.stamp >= stamp).map_or(stamp, |row| row.log_time);
    let logs = w.json_channel(LOG_TOPIC, "foxglove.Log", &log_schema()).map_err(err)?;
    let t0 = analysis.rows.first().map_or(TimeNs(0), |row| row.stamp);
    if let (Some(topic), true, AnnotatedMcap::Full) = (&camera, camera_model_unknown, mode) {
        let at = analysis.rows.first().map_or(TimeNs(0), |row| row.log_time);
        let text = format!(
            "the camera frames on `{topic}` are not annotated: an OpenPilot log carries no camera model (intrinsics, mounting) to project the lanes with"
        );
        w.write_json(logs, at, &log_message(at, 2, text)).map_err(err)?;
    }
    let mut windows = BTreeMap::new();
    for (k, win) in r.attack_windows.iter().enumerate() {
        let (start, end) = (log_time_of(win.start_time_ns), log_time_of(win.end_time_ns));
        let figures = format!(
            "min confidence {:.3}, peak σ_total {:.3} m, {} frames",
            win.min_confidence, win.peak_sigma_total_m, win.frames
        );
        w.write_json(
            logs,
            start,
            &log_message(
                start,
                3,
                format!("attack window {} opens at {:.2} s ({figures})", k + 1, win.start_time_ns.secs_since(t0)),
            ),
        )
        .map_err(err)?;
        w.write_json(
            logs,
            end,
            &log_message(
                end,
                3,
                format!(
                    "attack window {} closes at {:.2} s after {:.2} s ({figures})",
                    k + 1,
                    win.end_time_ns.secs_since(t0),
                    win.duration_s
                ),
            ),
        )
        .map_err(err)?;
        windows.insert(
            format!("window_{}", k + 1),
            format!(
                "{}..{} ns (log time {}..{} ns); {figures}",
                win.start_time_ns.0, win.end_time_ns.0, start.0, end.0
            ),
        );
    }
    w.metadata("alc_forensics.attack_windows", windows).map_err(err)?;
    let mut verdict = BTreeMap::new();
    if let Some(l) = &r.pipelines.logged {
        verdict.insert(
            "logged".to_owned(),
            format!(
                "lane departure {}, max |deviation| {} m",
                l.lane_departure,
                l.max_abs_deviation_m.map_or("–".into(), |d| format!("{d:.3}"))
            ),
        );
    }
    for p in &r.pipelines.replays {
        verdict.insert(
            p.pipeline.name().to_owned(),
            format!(
                "lane departure {}, max |deviation| {} m",
                p.drive.lane_departure,
                p.drive.max_abs_deviation_m.map_or("–".into(), |d| format!("{d:.3}"))
            ),
        );
    }
    w.metadata("alc_forensics.verdict", verdict).map_err(err)?;
    let image = camera.as_deref();
    let layout = layout(if mode == AnnotatedMcap::Full { image } else { None }, &names);
    Ok(Annotated { w, path, dir: dir.to_owned(), layout })
}
