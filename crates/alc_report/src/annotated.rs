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
//! - metadata records `alc_forensics.attack_windows` and `alc_forensics.verdict`;
//! - `report.json` and the plots as attachments.

use crate::ReportError;
use alc_analyze::Analysis;
use alc_core::{Diagnostics, StreamKind, TimeNs};
use alc_ingest::{Log, RawWriter, Selection, SourceEvent};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

/// What the annotated file holds of the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AnnotatedMcap {
    /// Every input message.
    #[default]
    Full,
    /// Every input message but the camera frames.
    WithoutImages,
}

pub const FRAMES_TOPIC: &str = "/alc_forensics/frames";
pub const LOG_TOPIC: &str = "/alc_forensics/log";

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

fn number_or_null() -> Value {
    json!({"type": ["number", "null"]})
}

fn frames_schema(pipelines: &[&str]) -> Value {
    let per: serde_json::Map<String, Value> = pipelines
        .iter()
        .map(|p| ((*p).to_owned(), json!({"type": ["object", "null"], "properties": {"deviation_m": {"type": "number"}, "steer_cmd_rad": {"type": "number"}, "speed_mps": {"type": "number"}}})))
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

fn finite(v: Option<f64>) -> Value {
    v.filter(|x| x.is_finite()).map_or(Value::Null, |x| json!(x))
}

fn log_message(at: TimeNs, level: u8, message: String) -> Value {
    let (sec, nsec) = (at.0.div_euclid(TimeNs::NS_PER_S), at.0.rem_euclid(TimeNs::NS_PER_S));
    json!({"timestamp": {"sec": sec, "nsec": nsec}, "level": level, "message": message, "name": "alc-forensics", "file": "", "line": 0})
}

/// Writes `dir/annotated.mcap` for analysis `a` of its input, attaching `attachments`
/// (paths under `dir`).
pub fn write_annotated(a: &Analysis, dir: &Path, mode: AnnotatedMcap, attachments: &[PathBuf]) -> Result<PathBuf, ReportError> {
    let path = dir.join("annotated.mcap");
    let err = |e: alc_ingest::IngestError| ReportError::Annotated { path: path.clone(), source: Box::new(e) };
    let r = &a.report;
    let mut w = RawWriter::create(&path).map_err(err)?;
    // 1. The input, as it is.
    // Camera frames: the image stream's topic, and any channel of an image type.
    let image_topics: Vec<String> = r.streams.iter().filter(|s| s.stream == StreamKind::Image).map(|s| s.topic.clone()).collect();
    let skip = |info: &alc_ingest::ChannelInfo| mode == AnnotatedMcap::WithoutImages && (image_topics.contains(&info.topic) || alc_ingest::accepts(StreamKind::Image, &info.type_name));
    let mut log = Log::open(Path::new(&r.input.path)).map_err(err)?;
    let mut ids: BTreeMap<u32, u16> = BTreeMap::new();
    let mut failure = None;
    let mut diags = Diagnostics::default();
    log.read_raw(&Selection::All, &mut diags, &mut |ev| {
        let result = match ev {
            SourceEvent::Channel(info) => {
                if skip(info) || ids.contains_key(&info.id) {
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
    let names: Vec<&str> = a.pipelines.iter().map(|p| p.name()).collect();
    let frames = w.json_channel(FRAMES_TOPIC, "alc_forensics.Frame", &frames_schema(&names)).map_err(err)?;
    for row in &a.rows {
        let an = row.analysis.as_ref();
        let per: serde_json::Map<String, Value> = names
            .iter()
            .zip(&row.pipelines)
            .map(|(n, p)| ((*n).to_owned(), p.as_ref().map_or(Value::Null, |p| json!({"deviation_m": p.deviation_m, "steer_cmd_rad": p.steer_cmd_rad, "speed_mps": p.speed_mps}))))
            .collect();
        let v = json!({
            "stamp_ns": row.stamp.0,
            "frame_id": row.frame_id,
            "confidence": finite(an.map(|x| x.confidence)),
            "sigma_data_near_m": finite(an.map(|x| x.sigma_data_near_m)),
            "sigma_model_near_m": finite(an.and_then(|x| x.sigma_model_near_m)),
            "sigma_total_near_m": finite(an.map(|x| x.sigma_total_near_m)),
            "sigma_total_full_m": finite(an.map(|x| x.sigma_total_full_m)),
            "in_window": row.window.is_some(),
            "window": row.window,
            "logged_deviation_m": finite(row.logged_deviation_m),
            "pipelines": per,
        });
        w.write_json(frames, row.log_time, &v).map_err(err)?;
    }
    // 3. The windows, as log entries and metadata.
    let log_time_of = |stamp: TimeNs| a.rows.iter().find(|row| row.stamp >= stamp).map_or(stamp, |row| row.log_time);
    let logs = w.json_channel(LOG_TOPIC, "foxglove.Log", &log_schema()).map_err(err)?;
    let t0 = a.rows.first().map_or(TimeNs(0), |row| row.stamp);
    let mut windows = BTreeMap::new();
    for (k, win) in r.attack_windows.iter().enumerate() {
        let (start, end) = (log_time_of(win.start_time_ns), log_time_of(win.end_time_ns));
        let figures = format!("min confidence {:.3}, peak σ_total {:.3} m, {} frames", win.min_confidence, win.peak_sigma_total_m, win.frames);
        w.write_json(logs, start, &log_message(start, 3, format!("attack window {} opens at {:.2} s ({figures})", k + 1, win.start_time_ns.secs_since(t0)))).map_err(err)?;
        w.write_json(logs, end, &log_message(end, 3, format!("attack window {} closes at {:.2} s after {:.2} s ({figures})", k + 1, win.end_time_ns.secs_since(t0), win.duration_s))).map_err(err)?;
        windows.insert(format!("window_{}", k + 1), format!("{}..{} ns (log time {}..{} ns); {figures}", win.start_time_ns.0, win.end_time_ns.0, start.0, end.0));
    }
    w.metadata("alc_forensics.attack_windows", windows).map_err(err)?;
    let mut verdict = BTreeMap::new();
    if let Some(l) = &r.pipelines.logged {
        verdict.insert("logged".to_owned(), format!("lane departure {}, max |deviation| {} m", l.lane_departure, l.max_abs_deviation_m.map_or("–".into(), |d| format!("{d:.3}"))));
    }
    for p in &r.pipelines.replays {
        verdict.insert(p.pipeline.name().to_owned(), format!("lane departure {}, max |deviation| {} m", p.drive.lane_departure, p.drive.max_abs_deviation_m.map_or("–".into(), |d| format!("{d:.3}"))));
    }
    w.metadata("alc_forensics.verdict", verdict).map_err(err)?;
    // 4. The report and the plots.
    let at = a.rows.first().map_or(TimeNs(0), |row| row.log_time);
    for file in attachments {
        let name = file.strip_prefix(dir).unwrap_or(file).to_string_lossy().replace('\\', "/");
        let media = match file.extension().and_then(|e| e.to_str()) {
            Some("json") => "application/json",
            Some("png") => "image/png",
            Some("md") => "text/markdown",
            _ => "application/octet-stream",
        };
        let data = std::fs::read(file).map_err(|e| ReportError::io(file, e))?;
        w.attach(&name, media, at, &data).map_err(err)?;
    }
    w.finish().map_err(err)?;
    Ok(path)
}
