//! The human report of one analysis (`report.md`, `report.html`), built as a [`Doc`].

use crate::doc::{Block, Doc};
use crate::plots::Plot;
use alc_analyze::{Analysis, DriveMetrics, Pipeline, Report};
use serde::Serialize;

/// A serde enum's wire name (`"mcap"`, `"ground_truth"`, …).
pub(crate) fn wire_name<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => "?".into(),
    }
}

fn f(v: f64, digits: usize) -> String {
    if v.is_finite() { format!("{v:.digits$}") } else { "–".into() }
}

fn of(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".into(), |x| f(x, digits))
}

/// Seconds from the first frame.
fn rel(r: &Report, t: Option<alc_core::TimeNs>) -> String {
    match (t, r.input.start_time_ns) {
        (Some(t), Some(t0)) => format!("{:.2}", t.secs_since(t0)),
        _ => "–".into(),
    }
}

/// One-line verdict of a pipeline.
fn verdict(r: &Report, m: &DriveMetrics) -> String {
    let dev = of(m.max_abs_deviation_m, 3);
    if m.lane_departure {
        format!("leaves the lane at t = {} s (max |deviation| {dev} m)", rel(r, m.first_departure_time_ns))
    } else {
        format!("stays in the lane (max |deviation| {dev} m)")
    }
}

/// The verdict lines at the top of a report.
pub fn findings(r: &Report) -> Vec<String> {
    let mut v = Vec::new();
    if r.attack_windows.is_empty() {
        v.push("**No attack window** was flagged.".to_owned());
    } else {
        let w: Vec<String> = r.attack_windows.iter().map(|w| format!("{}–{} s (min confidence {:.3})", rel(r, Some(w.start_time_ns)), rel(r, Some(w.end_time_ns)), w.min_confidence)).collect();
        v.push(format!("**{} attack window{}** flagged: {}.", r.attack_windows.len(), if r.attack_windows.len() == 1 { "" } else { "s" }, w.join("; ")));
    }
    if let Some(d) = &r.detection {
        let lat: Vec<String> = d.detection_latency_s.iter().map(|l| l.map_or_else(|| "missed".to_owned(), |l| format!("{l:.2} s"))).collect();
        v.push(format!(
            "Against the log's ground truth: frame precision {}, recall {}, detection latency {}, {} false window{}.",
            of(d.frame_precision, 3),
            of(d.frame_recall, 3),
            if lat.is_empty() { "– (no attack in the log)".to_owned() } else { lat.join(", ") },
            d.false_windows,
            if d.false_windows == 1 { "" } else { "s" }
        ));
    }
    let p = &r.pipelines;
    if let Some(m) = &p.logged {
        v.push(format!("The **logged drive** {}.", verdict(r, m)));
    }
    if let Some(m) = p.replay(Pipeline::OPENPILOT) {
        v.push(format!("The **OpenPilot replay** {}.", verdict(r, &m.drive)));
    }
    if let Some(m) = p.replay(Pipeline::MITIGATED) {
        v.push(format!("The **`mitigated` replay** (the paper's method) {}; reduction {} %.", verdict(r, &m.drive), of(m.deviation_reduction_pct, 1)));
    }
    if let Some(b) = &r.best_mitigation
        && b.pipeline != Pipeline::MITIGATED
    {
        v.push(format!(
            "Best mitigation: **`{}`** (beyond the paper), max |deviation| {} m, reduction {} %, {}.",
            b.pipeline,
            f(b.max_abs_deviation_m, 3),
            of(b.deviation_reduction_pct, 1),
            if b.lane_departure { "leaves the lane" } else { "stays in the lane" }
        ));
    }
    v
}

fn pipeline_rows(r: &Report) -> Vec<Vec<String>> {
    let p = &r.pipelines;
    let row = |key: String, description: &str, m: &DriveMetrics, reduction: Option<f64>, low: String, failures: String| {
        vec![
            format!("`{key}`"),
            description.to_owned(),
            of(m.max_abs_deviation_m, 3),
            rel(r, m.time_of_max_ns),
            if m.lane_departure { "**yes**".into() } else { "no".into() },
            rel(r, m.first_departure_time_ns),
            of(m.mean_abs_deviation_m, 3),
            of(reduction, 1),
            of(m.min_speed_mps, 1),
            low,
            failures,
        ]
    };
    let mut out: Vec<Vec<String>> = Vec::new();
    if let Some(m) = &p.logged {
        out.push(row("logged".into(), "the drive as logged", m, None, "–".into(), "–".into()));
    }
    for m in &p.replays {
        out.push(row(m.pipeline.name().to_owned(), &m.description, &m.drive, m.deviation_reduction_pct, m.low_confidence_frames.to_string(), m.mpc_failures.to_string()));
    }
    out
}

/// The report document; `plots` are referenced as `plots/<file>`.
pub fn report_doc(a: &Analysis, plots: &[Plot]) -> Doc {
    let r = &a.report;
    let file = std::path::Path::new(&r.input.path).file_name().map_or_else(|| r.input.path.clone(), |n| n.to_string_lossy().into_owned());
    let mut d = Doc::new(format!("ALC forensic report: {file}"));
    d.p(format!("{} · report format {} · every time is seconds from the first perception frame's stamp unless marked ns.", r.tool, r.report_version));
    d.h(2, "Findings");
    d.list(findings(r));
    for n in &r.notes {
        d.p(format!("Note: {n}"));
    }

    d.h(2, "Input");
    let span = match (r.input.start_time_ns, r.input.end_time_ns) {
        (Some(a), Some(b)) => format!("{} – {} ns ({:.2} s)", a.0, b.0, b.secs_since(a)),
        _ => "–".into(),
    };
    d.table(
        &["field", "value"],
        vec![
            vec!["path".into(), format!("`{}`", r.input.path)],
            vec!["format".into(), wire_name(&r.input.format)],
            vec!["size".into(), format!("{} bytes", r.input.size_bytes)],
            vec!["sha256".into(), format!("`{}`", r.input.sha256)],
            vec!["writer".into(), r.input.writer.clone().unwrap_or_else(|| "–".into())],
            vec!["time span".into(), span],
            vec!["frames".into(), r.perception.frames.to_string()],
            vec!["clock".into(), r.input.clock.clone()],
        ],
    );
    if !r.input.metadata.is_empty() {
        let rows = r.input.metadata.iter().flat_map(|m| m.entries.iter().map(move |(k, v)| vec![m.name.clone(), k.clone(), v.clone()])).collect();
        d.h(3, "Log metadata");
        d.table(&["record", "key", "value"], rows);
    }
    d.h(3, "Streams");
    d.table(
        &["stream", "topic", "type", "encoding", "matched by", "messages", "records"],
        r.streams.iter().map(|s| vec![wire_name(&s.stream), format!("`{}`", s.topic), s.type_name.clone(), s.message_encoding.clone(), wire_name(&s.matched_by), s.messages.to_string(), s.records.to_string()]).collect(),
    );
    if !r.missing_streams.is_empty() {
        d.list(r.missing_streams.iter().map(|m| format!("missing `{}`: {}", wire_name(&m.stream), m.consequence)).collect());
    }
    let i = &r.integrity;
    d.p(format!(
        "Integrity: {} chunks; CRC verified {}, absent {}, mismatched {}; unreadable {}; skipped by index {}.",
        i.chunks, i.chunk_crc_verified, i.chunk_crc_absent, i.chunk_crc_mismatched, i.chunks_unreadable, i.chunks_skipped_by_index
    ));
    d.h(3, "Diagnostics");
    if r.diagnostics.is_empty() {
        d.p("None: every message was read and decoded, in order.");
    } else {
        d.table(
            &["kind", "topic", "first at (ns)", "count", "message"],
            r.diagnostics.iter().map(|x| vec![wire_name(&x.kind), x.topic.clone().unwrap_or_else(|| "–".into()), x.time_ns.map_or_else(|| "–".into(), |t| t.0.to_string()), x.count.to_string(), x.message.clone()]).collect(),
        );
    }

    d.h(2, "Perception: confidence and uncertainty");
    let p = &r.perception;
    let stat = |s: &Option<alc_analyze::Stats>| s.map_or_else(|| vec!["–".into(); 4], |s| vec![f(s.min, 3), f(s.p5, 3), f(s.mean, 3), f(s.max, 3)]);
    let mut rows = Vec::new();
    for (name, s) in [
        ("confidence", &p.confidence),
        ("confidence outside windows", &p.confidence_benign),
        ("σ_data within 50 m (m)", &p.sigma_data_near_m),
        ("σ_model within 50 m (m)", &p.sigma_model_near_m),
        ("σ_total within 50 m (m)", &p.sigma_total_near_m),
        ("σ_total full range (m)", &p.sigma_total_full_m),
    ] {
        let mut row = vec![name.to_owned()];
        row.extend(stat(s));
        rows.push(row);
    }
    d.table(&["quantity", "min", "p5", "mean", "max"], rows);
    d.p(format!("σ_model source: `{}`.", p.sigma_model_source));

    if let Some(n) = &r.neural {
        neural_section(&mut d, r, n);
    }

    d.h(2, "Attack windows");
    let c = &r.config.detector;
    d.p(format!(
        "A window opens when the confidence falls below {:.2}{} and closes when it is back above {:.2}; windows shorter than {:.2} s are dropped ({} dropped), gaps under {:.2} s are merged.",
        c.enter_confidence,
        c.enter_sigma_m.map_or_else(String::new, |s| format!(" or σ_total (near) exceeds {s:.2} m")),
        c.exit_confidence,
        c.min_duration_s,
        r.windows_dropped,
        c.merge_gap_s
    ));
    if !r.attack_windows.is_empty() {
        d.table(
            &["#", "start (s)", "end (s)", "duration (s)", "frames", "distance (m)", "min confidence", "peak σ_total (m)", "max logged |deviation| (m)"],
            r.attack_windows
                .iter()
                .enumerate()
                .map(|(k, w)| vec![k.to_string(), rel(r, Some(w.start_time_ns)), rel(r, Some(w.end_time_ns)), f(w.duration_s, 2), w.frames.to_string(), f(w.distance_m, 1), f(w.min_confidence, 3), f(w.peak_sigma_total_m, 3), of(w.max_logged_deviation_m, 3)])
                .collect(),
        );
    }

    d.h(2, "Counterfactual replays");
    d.p(format!(
        "Deviation is measured from the lane centre ({}); a lane departure is |deviation| > {:.3} m ({}). Each replay starts from the logged state and drives the vehicle model ({}) closed loop, {}.",
        r.reference.centre_source.as_ref().map_or_else(|| "unavailable".to_owned(), wire_name),
        r.reference.departure_threshold_m,
        r.reference.departure_threshold_source,
        r.reference.vehicle,
        match r.neural.as_ref().map(|n| n.reperception) {
            Some(alc_analyze::Reperception::Image) => "re-perceiving each frame by warping its camera image to the replayed pose and running the lane model on it",
            Some(alc_analyze::Reperception::Geometric) => "re-perceiving the lane model's lanes geometrically from the replayed pose",
            None => "re-perceiving the logged lanes from the replayed pose",
        }
    ));
    d.table(&["pipeline", "what", "max |dev| (m)", "at (s)", "departs", "first departure (s)", "mean |dev| (m)", "reduction vs OpenPilot (%)", "min speed (m/s)", "low-confidence frames", "MPC failures"], pipeline_rows(r));

    if let Some(a) = &r.logged_plan {
        d.h(2, "Logged plan vs recomputed");
        let what = if a.sampled_in_time {
            "how far the path of the stack that drove (its time-sampled `lateralPlan`, placed at vEgo·t and fitted by a cubic) is from what OpenPilot v0.6.6's planner makes of the same frames: a comparison of two planners, not a fidelity check"
        } else {
            "a fidelity check of the planner on the log's output"
        };
        d.p(format!("The log's own plan (`{}`) against OpenPilot v0.6.6's lane planner recomputed on the same frames ({} frames paired within 30 ms): {what}.", a.source, a.frames));
        let row = |name: &str, e: Option<&alc_analyze::AbsError>| match e {
            Some(e) => vec![name.to_owned(), e.frames.to_string(), f(e.mean_abs, 4), f(e.max_abs, 4)],
            None => vec![name.to_owned(), "0".into(), "not logged".into(), "not logged".into()],
        };
        d.table(
            &["quantity", "frames", "mean |Δ|", "max |Δ|"],
            vec![
                row("desired path at 10 m (m)", Some(&a.d_10m)),
                row("desired path at 30 m (m)", Some(&a.d_30m)),
                row("lane width (m)", a.lane_width_m.as_ref()),
                row("line probabilities (the larger of left, right)", a.line_probs.as_ref()),
            ],
        );
    }

    d.h(2, "Plots");
    for plot in plots {
        d.blocks.push(Block::Image { alt: plot.spec.title.to_owned(), path: format!("plots/{}", plot.spec.file), png: plot.png.clone() });
    }

    d.h(2, "Configuration");
    d.p("As TOML: save it as a file and pass it to `analyze --config` to run the same analysis again.");
    d.blocks.push(Block::Code(r.config.to_toml().unwrap_or_else(|e| format!("(the configuration cannot be written as TOML: {e})"))));
    d
}

fn neural_section(d: &mut Doc, r: &Report, n: &alc_analyze::NeuralReport) {
    d.h(2, "Neural perception");
    d.p(format!(
        "The logged camera frames were run through the lane model; its outputs replaced the logged perception in the analysis above, the windows and the replays. {} of {} frames perceived, {} failed.",
        n.frames_perceived,
        n.frames_perceived + n.frames_failed,
        n.frames_failed
    ));
    let m = &n.model;
    let look: Vec<String> = m.lookahead_m.iter().map(|x| format!("{x}")).collect();
    let c = &n.camera;
    d.table(
        &["field", "value"],
        vec![
            vec!["model".into(), format!("`{}`", m.path)],
            vec!["sha256".into(), format!("`{}`", m.sha256)],
            vec!["producer".into(), m.producer.clone().unwrap_or_else(|| "–".into())],
            vec!["look-ahead (m)".into(), look.join(", ")],
            vec!["runtime".into(), m.runtime.clone()],
            vec!["MC dropout".into(), format!("T = {}, p = {}, seed {}", n.mc.samples, n.mc.rate, n.mc.seed)],
            vec!["replay re-perception".into(), wire_name(&n.reperception)],
            vec!["camera".into(), format!("f = {:.1} px, c = ({:.1}, {:.1}) px, height {:.2} m ({})", c.focal_px, c.cx_px, c.cy_px, c.height_m, n.camera_source)],
            vec!["replay steps from warped images".into(), n.image_steps.to_string()],
        ],
    );
    match &n.comparison {
        Some(cmp) => d.p(format!(
            "Logged vs recomputed perception (left and right lines within 30 m, {} frames): mean |Δy| {} m, largest {} m at {} s; {} frames over the {:.2} m threshold{}.",
            cmp.frames,
            f(cmp.mean_abs_diff_m, 3),
            f(cmp.max_abs_diff_m, 3),
            rel(r, cmp.time_of_max_ns),
            cmp.frames_over_threshold,
            cmp.threshold_m,
            if cmp.frames_over_threshold > 0 { " (a forensic finding)" } else { "" }
        )),
        None => d.p("The log carries no perception of its own to compare with."),
    }
    if n.image_vs_geometric_max_diff_m.is_some() {
        d.p(format!(
            "Image vs geometric re-perception, OpenPilot replay: max |deviation| {} m with geometric re-perception; the two replays' deviations differ by at most {} m over the drive, and on the {} benign frames by {} m at most, {} m on average.",
            of(n.openpilot_geometric_max_abs_deviation_m, 3),
            of(n.image_vs_geometric_max_diff_m, 3),
            n.image_vs_geometric_benign_frames,
            of(n.image_vs_geometric_benign_max_diff_m, 3),
            of(n.image_vs_geometric_benign_mean_diff_m, 3)
        ));
    }
}
