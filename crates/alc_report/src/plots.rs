//! The report's plots (plotters, bitmap backend, DejaVu Sans embedded so the output does not
//! depend on the machine's fonts), encoded as PNG in memory.
//!
//! Drawn for an assessor: the ground-truth attack interval as a full-height band and the
//! flagged windows shaded in every time plot; every threshold the analysis used drawn (window
//! entry and exit, the mitigation's trigger, σ thresholds, the departure lines); a vertical
//! marker at each drawn pipeline's first departure; the Okabe–Ito colour-blind-safe palette
//! with a distinct dash pattern per pipeline; legends in a panel beside the data, never over
//! it; text of at least 16 px; a footer with the log's name, its sha256 prefix and the tool
//! version, repeated in the PNG's text chunks. What each plot drew (bands, thresholds,
//! markers) is returned with it as [`PlotNotes`], for the tests and for readers of the code.

use crate::error::ReportError;
use alc_analyze::{Analysis, Pipeline};
use alc_plan::{BoundFit, BoundFitter, bound_points};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::sync::Once;

/// One plot: file name under `plots/`, size, what it shows.
#[derive(Debug, Clone, Copy)]
pub struct PlotSpec {
    pub file: &'static str,
    pub width: u32,
    pub height: u32,
    pub title: &'static str,
}

pub const CONFIDENCE: PlotSpec =
    PlotSpec { file: "confidence.png", width: 1400, height: 560, title: "Perception confidence over time" };
pub const UNCERTAINTY_TIME: PlotSpec = PlotSpec {
    file: "uncertainty_time.png",
    width: 1400,
    height: 560,
    title: "σ_data, σ_model and σ_total (near range) over time",
};
pub const UNCERTAINTY_DISTANCE: PlotSpec = PlotSpec {
    file: "uncertainty_distance.png",
    width: 1400,
    height: 640,
    title: "Uncertainty vs look-ahead distance",
};
pub const BOUNDED_LANES: PlotSpec = PlotSpec {
    file: "bounded_lanes.png",
    width: 1400,
    height: 720,
    title: "Uncertainty-bounded lanes vs the original prediction at the least confident frame",
};
pub const DEVIATION: PlotSpec =
    PlotSpec { file: "deviation.png", width: 1400, height: 820, title: "Lateral deviation from the lane centre" };
pub const TRAJECTORY: PlotSpec =
    PlotSpec { file: "trajectory.png", width: 1400, height: 720, title: "Bird's-eye view of the trajectories" };

/// Every plot, in report order.
pub const ALL: [PlotSpec; 6] =
    [CONFIDENCE, UNCERTAINTY_TIME, UNCERTAINTY_DISTANCE, BOUNDED_LANES, DEVIATION, TRAJECTORY];

/// Smallest text on any plot, px.
pub const MIN_TEXT_PX: u32 = 16;
/// Width of the legend panel right of the data, px.
pub const LEGEND_PANEL_PX: u32 = 360;

/// A shaded time interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// `ground truth attack` or `attack window`.
    pub what: &'static str,
    pub from_s: f64,
    pub to_s: f64,
    /// Spans the plot's whole height.
    pub full_height: bool,
}

/// What a plot drew, beyond its data lines.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotNotes {
    /// Shaded intervals, seconds since the first frame.
    pub bands: Vec<Band>,
    /// Horizontal threshold lines: label, value (in the y unit).
    pub thresholds: Vec<(String, f64)>,
    /// Vertical markers: label (`first departure: <pipeline>`), time in s.
    pub markers: Vec<(String, f64)>,
    /// The legend entries, in the panel beside the data.
    pub legend: Vec<String>,
    /// The x axis: `time (s)`, `distance (m)`, …
    pub x_axis: Vec<&'static str>,
    /// The smallest font size used, px.
    pub min_font_px: u32,
    /// The footer's provenance line (also in the PNG's text chunks).
    pub footer: String,
}

/// A rendered plot.
#[derive(Debug, Clone)]
pub struct Plot {
    pub spec: PlotSpec,
    pub png: Vec<u8>,
    /// The same figure as SVG (`--plot-format svg`).
    pub svg: Option<String>,
    pub notes: PlotNotes,
}

const FONT: &str = "sans-serif";
const TEXT: u32 = 16;
const CAPTION: u32 = 22;

// Okabe & Ito's colour-blind-safe palette.
const OI_BLACK: RGBColor = RGBColor(0, 0, 0);
const OI_ORANGE: RGBColor = RGBColor(230, 159, 0);
const OI_SKY: RGBColor = RGBColor(86, 180, 233);
const OI_GREEN: RGBColor = RGBColor(0, 158, 115);
const OI_BLUE: RGBColor = RGBColor(0, 114, 178);
const OI_VERMILLION: RGBColor = RGBColor(213, 94, 0);
const OI_PURPLE: RGBColor = RGBColor(204, 121, 167);
const GREY: RGBColor = RGBColor(110, 110, 110);

const WINDOW_FILL: RGBAColor = RGBAColor(213, 94, 0, 0.13);
const TRUTH_FILL: RGBAColor = RGBAColor(0, 114, 178, 0.10);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

type Chart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

/// A plot's drawing, on any plotters backend (the bitmap for PNG, SVG).
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static;
}

/// Why drawing failed: the plotting or encoding library's error.
type DrawError = Box<dyn std::error::Error + Send + Sync>;

fn e<E: std::error::Error + Send + Sync + 'static>(err: E) -> DrawError {
    Box::new(err)
}

/// A line's look: colour, width, dash (`None`: solid; `Some((dash, gap))` px).
#[derive(Debug, Clone, Copy)]
struct Pen {
    color: RGBColor,
    width: u32,
    dash: Option<(u32, u32)>,
}

const fn pen(color: RGBColor, width: u32, dash: Option<(u32, u32)>) -> Pen {
    Pen { color, width, dash }
}

/// What the legend panel lists.
enum Key {
    Line(Pen),
    Fill(RGBAColor),
    Dot(RGBColor),
}

/// The drawing state of one plot: its notes and its legend.
struct Canvas {
    notes: PlotNotes,
    keys: Vec<(String, Key)>,
}

impl Canvas {
    fn key(&mut self, label: &str, k: Key) {
        if !label.is_empty() && !self.keys.iter().any(|(l, _)| l == label) {
            self.keys.push((label.to_owned(), k));
            self.notes.legend.push(label.to_owned());
        }
    }

    /// Draws runs of points with `p`, listing `label` once.
    fn lines<DB: DrawingBackend>(
        &mut self,
        chart: &mut Chart<'_, DB>,
        runs: Vec<Vec<(f64, f64)>>,
        p: Pen,
        label: &str,
    ) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let style = p.color.stroke_width(p.width);
        for run in runs {
            match p.dash {
                None => {
                    chart.draw_series(LineSeries::new(run, style)).map_err(e)?;
                }
                Some((dash, gap)) => {
                    chart.draw_series(DashedLineSeries::new(run, dash, gap, style)).map_err(e)?;
                }
            }
        }
        self.key(label, Key::Line(p));
        Ok(())
    }

    fn threshold<DB: DrawingBackend>(
        &mut self,
        chart: &mut Chart<'_, DB>,
        x: &Range<f64>,
        value: f64,
        p: Pen,
        label: String,
    ) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        self.lines(chart, vec![vec![(x.start, value), (x.end, value)]], p, &label)?;
        self.notes.thresholds.push((label, value));
        Ok(())
    }

    /// The legend panel: one row per entry, beside the data.
    fn draw_legend<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let row = 30;
        let mut y = 70;
        let font = (FONT, TEXT).into_font();
        for (label, k) in &self.keys {
            match k {
                Key::Line(p) => {
                    let style = p.color.stroke_width(p.width.max(2));
                    match p.dash {
                        None => area.draw(&PathElement::new(vec![(8, y), (48, y)], style)).map_err(e)?,
                        Some((d, g)) => {
                            let mut x = 8;
                            while x < 48 {
                                let x1 = (x + d as i32).min(48);
                                area.draw(&PathElement::new(vec![(x, y), (x1, y)], style)).map_err(e)?;
                                x = x1 + g as i32;
                            }
                        }
                    }
                }
                Key::Fill(c) => area.draw(&Rectangle::new([(8, y - 9), (48, y + 9)], c.filled())).map_err(e)?,
                Key::Dot(c) => area.draw(&Circle::new((28, y), 5, c.filled())).map_err(e)?,
            }
            // Long labels wrap at the panel's width.
            let mut line = String::new();
            let mut lines = Vec::new();
            for word in label.split(' ') {
                if !line.is_empty() && line.chars().count() + word.chars().count() > 30 {
                    lines.push(std::mem::take(&mut line));
                }
                if !line.is_empty() {
                    line.push(' ');
                }
                line.push_str(word);
            }
            lines.push(line);
            for (i, l) in lines.iter().enumerate() {
                area.draw(&Text::new(l.clone(), (58, y - 9 + i as i32 * 20), font.clone())).map_err(e)?;
            }
            y += row + 20 * (lines.len() as i32 - 1);
        }
        Ok(())
    }
}

/// Where a plot comes from: the footer line and the PNG text chunks.
struct Provenance {
    footer: String,
    source: String,
    software: String,
    comment: String,
}

impl Provenance {
    fn of(a: &Analysis) -> Provenance {
        let r = &a.report;
        let name = std::path::Path::new(&r.input.path)
            .file_name()
            .map_or_else(|| r.input.path.clone(), |n| n.to_string_lossy().into_owned());
        Provenance {
            footer: format!(
                "{name} · sha256 {} · {} · report {}",
                &r.input.sha256[..r.input.sha256.len().min(12)],
                r.tool,
                r.report_version
            ),
            source: r.input.path.clone(),
            software: r.tool.clone(),
            comment: format!("input sha256 {}; report format {}", r.input.sha256, r.report_version),
        }
    }
}

/// Lays a plot out on `root`: the data area left, the legend panel right, the footer below.
fn lay_out<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &PlotSpec,
    fig: &impl Figure,
    cv: &mut Canvas,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let (w, h) = (spec.width, spec.height);
    root.fill(&WHITE).map_err(e)?;
    let (main, foot) = root.split_vertically(h - 30);
    let (data, panel) = main.split_horizontally(w - LEGEND_PANEL_PX);
    fig.draw(&data, cv)?;
    cv.draw_legend(&panel)?;
    foot.draw(&Text::new(cv.notes.footer.clone(), (12, 6), (FONT, TEXT).into_font().color(&GREY))).map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

fn render(a: &Analysis, spec: &PlotSpec, fig: &impl Figure, svg: bool) -> Result<Plot, ReportError> {
    render_with(&Provenance::of(a), spec, fig, svg)
}

/// Renders into an RGB buffer and encodes it as PNG with the provenance in its text chunks;
/// with `svg`, draws the same figure as SVG too (the provenance in its `<desc>`).
fn render_with(prov: &Provenance, spec: &PlotSpec, fig: &impl Figure, svg: bool) -> Result<Plot, ReportError> {
    register_font();
    let err = |source| ReportError::Plot { name: spec.file, source };
    let (w, h) = (spec.width, spec.height);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let fresh = || Canvas {
        notes: PlotNotes { min_font_px: TEXT, footer: prov.footer.clone(), ..Default::default() },
        keys: Vec::new(),
    };
    let mut canvas = fresh();
    lay_out(&BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(), spec, fig, &mut canvas).map_err(err)?;
    let svg_text = if svg {
        let mut text = String::new();
        lay_out(&SVGBackend::with_string(&mut text, (w, h)).into_drawing_area(), spec, fig, &mut fresh())
            .map_err(err)?;
        let desc = format!(
            "<desc>{}; {}; {}</desc>",
            xml_escape(&prov.source),
            xml_escape(&prov.software),
            xml_escape(&prov.comment)
        );
        Some(match text.find('>') {
            Some(i) => format!("{}{desc}{}", &text[..=i], &text[i + 1..]),
            None => text,
        })
    } else {
        None
    };
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        // tEXt is Latin-1: the title (σ) goes in an iTXt chunk, other characters become '?'.
        let latin1 = |s: &str| s.chars().map(|c| if u32::from(c) < 256 { c } else { '?' }).collect::<String>();
        enc.add_itxt_chunk("Title".to_owned(), spec.title.to_owned()).map_err(e).map_err(err)?;
        for (k, v) in
            [("Source", prov.source.clone()), ("Software", prov.software.clone()), ("Comment", prov.comment.clone())]
        {
            enc.add_text_chunk(k.to_owned(), latin1(&v)).map_err(e).map_err(err)?;
        }
        let mut writer = enc.write_header().map_err(e).map_err(err)?;
        writer.write_image_data(&buf).map_err(e).map_err(err)?;
    }
    Ok(Plot { spec: *spec, png: png_bytes, svg: svg_text, notes: canvas.notes })
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Splits a series into runs of finite points (gaps where a value is missing).
fn runs(points: impl IntoIterator<Item = (f64, Option<f64>)>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (x, y) in points {
        match y.filter(|v| v.is_finite()) {
            Some(y) if x.is_finite() => out.last_mut().map_or((), |r| r.push((x, y))),
            _ => {
                if out.last().is_some_and(|r| !r.is_empty()) {
                    out.push(Vec::new());
                }
            }
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// A range covering the values with a margin; a fallback when there are none.
fn span(values: impl IntoIterator<Item = f64>, margin: f64, fallback: Range<f64>) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return fallback;
    }
    let pad = ((hi - lo) * margin).max(1e-3);
    (lo - pad)..(hi + pad)
}

fn t_of(a: &Analysis, stamp: i64) -> f64 {
    let t0 = a.rows.first().map_or(alc_core::TimeNs(0), |r| r.stamp);
    alc_core::TimeNs(stamp).secs_since(t0)
}

fn times(a: &Analysis) -> Range<f64> {
    let end = a.rows.last().map_or(1.0, |r| t_of(a, r.stamp.0));
    0.0..end.max(0.05)
}

fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: Range<f64>,
    y: Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, DB>, DrawError>
where
    DB::ErrorType: 'static,
{
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(52)
        .y_label_area_size(76)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, TEXT))
        .axis_desc_style((FONT, TEXT))
        .max_light_lines(2)
        .draw()
        .map_err(e)?;
    Ok(c)
}

/// The ground-truth attack (full-height band) and the flagged windows, in time.
fn shade_time<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    cv: &mut Canvas,
    a: &Analysis,
    y: &Range<f64>,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let r = &a.report;
    if let Some(d) = &r.detection {
        for (s, t) in &d.true_attack_intervals {
            let (from, to) = (t_of(a, s.0), t_of(a, t.0));
            chart
                .draw_series(std::iter::once(Rectangle::new([(from, y.start), (to, y.end)], TRUTH_FILL.filled())))
                .map_err(e)?;
            cv.notes.bands.push(Band { what: "ground truth attack", from_s: from, to_s: to, full_height: true });
        }
        if !d.true_attack_intervals.is_empty() {
            cv.key("attack active (ground truth)", Key::Fill(TRUTH_FILL));
        }
    }
    for w in &r.attack_windows {
        let (from, to) = (t_of(a, w.start_time_ns.0), t_of(a, w.end_time_ns.0));
        chart
            .draw_series(std::iter::once(Rectangle::new([(from, y.start), (to, y.end)], WINDOW_FILL.filled())))
            .map_err(e)?;
        cv.notes.bands.push(Band { what: "attack window", from_s: from, to_s: to, full_height: true });
    }
    if !r.attack_windows.is_empty() {
        cv.key("flagged attack window", Key::Fill(WINDOW_FILL));
    }
    Ok(())
}

/// The drawn pipelines: column, label, pen. Logged solid black; OpenPilot vermillion solid;
/// the paper's method blue, long dashes; the best variant green, short dashes.
fn compared(a: &Analysis) -> Vec<(usize, String, Pen)> {
    let mut v = Vec::new();
    if let Some(i) = a.pipeline_index(Pipeline::OPENPILOT) {
        v.push((i, "openpilot replay".to_owned(), pen(OI_VERMILLION, 3, None)));
    }
    if let Some(i) = a.pipeline_index(Pipeline::MITIGATED) {
        v.push((i, "mitigated replay (the paper's method)".to_owned(), pen(OI_BLUE, 3, Some((14, 7)))));
    }
    if let Some(best) = &a.report.best_mitigation
        && best.pipeline != Pipeline::MITIGATED
        && let Some(i) = a.pipeline_index(best.pipeline)
    {
        v.push((i, format!("{} replay (best variant)", best.pipeline), pen(OI_GREEN, 3, Some((5, 5)))));
    }
    v
}

/// The logged drive: thin black, drawn over the replays so an exact replay (OpenPilot's, on
/// its own logs) shows as a black line inside the coloured one instead of hiding it.
const LOGGED: Pen = pen(OI_BLACK, 1, None);

/// A vertical marker at the first departure of the logged drive and each drawn pipeline.
fn departure_markers<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    cv: &mut Canvas,
    a: &Analysis,
    y: &Range<f64>,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let r = &a.report;
    let mut marks: Vec<(String, f64, Pen)> = Vec::new();
    if let Some(t) = r.pipelines.logged.as_ref().and_then(|m| m.first_departure_time_ns) {
        marks.push(("logged".into(), t_of(a, t.0), LOGGED));
    }
    for (i, _, p) in compared(a) {
        let pl = a.pipelines[i];
        if let Some(t) = r.pipelines.replay(pl).and_then(|m| m.drive.first_departure_time_ns) {
            marks.push((pl.name().to_owned(), t_of(a, t.0), p));
        }
    }
    for (name, t, p) in marks {
        let style = p.color.stroke_width(2);
        chart.draw_series(DashedLineSeries::new(vec![(t, y.start), (t, y.end)], 3, 4, style)).map_err(e)?;
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (t, y.end - (y.end - y.start) * 0.03),
                7,
                p.color.filled(),
            )))
            .map_err(e)?;
        cv.notes.markers.push((format!("first departure: {name}"), t));
    }
    if !cv.notes.markers.is_empty() {
        cv.key("▼ first lane departure (dotted, the pipeline's colour)", Key::Line(pen(GREY, 2, Some((3, 4)))));
    }
    Ok(())
}

struct Confidence<'a>(&'a Analysis);

impl Figure for Confidence<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let a = self.0;
        let x = times(a);
        let y = 0.0..1.05;
        cv.notes.x_axis.push("time (s)");
        let mut chart =
            chart(root, CONFIDENCE.title, x.clone(), y.clone(), "time since first frame (s)", "confidence (lr_prob)")?;
        shade_time(&mut chart, cv, a, &y)?;
        let conf = runs(a.rows.iter().map(|r| (t_of(a, r.stamp.0), r.analysis.as_ref().map(|x| x.confidence))));
        cv.lines(&mut chart, conf, pen(OI_BLUE, 2, None), "confidence")?;
        let det = &a.report.config.detector;
        cv.threshold(
            &mut chart,
            &x,
            det.enter_confidence,
            pen(OI_VERMILLION, 2, Some((10, 5))),
            format!("window entry: confidence < {:.2}", det.enter_confidence),
        )?;
        cv.threshold(
            &mut chart,
            &x,
            det.exit_confidence,
            pen(OI_ORANGE, 2, Some((4, 4))),
            format!("window exit: confidence > {:.2}", det.exit_confidence),
        )?;
        let thr = a.report.config.mitigation.conf_threshold;
        cv.threshold(
            &mut chart,
            &x,
            thr,
            pen(OI_PURPLE, 2, Some((2, 6))),
            format!("mitigation engages: confidence < {thr:.2}"),
        )?;
        departure_markers(&mut chart, cv, a, &y)
    }
}

fn confidence(a: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render(a, &CONFIDENCE, &Confidence(a), svg)
}

struct UncertaintyTime<'a>(&'a Analysis);

impl Figure for UncertaintyTime<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let a = self.0;
        let x = times(a);
        let det = &a.report.config.detector;
        let trig = a.report.config.mitigation.sigma_trigger_m;
        let vals = a
            .rows
            .iter()
            .filter_map(|r| r.analysis.as_ref())
            .flat_map(|x| [x.sigma_data_near_m, x.sigma_total_near_m, x.sigma_model_near_m.unwrap_or(0.0)]);
        let hi = span(vals.chain(det.enter_sigma_m).chain(trig), 0.08, 0.0..1.0).end;
        let y = 0.0..hi;
        cv.notes.x_axis.push("time (s)");
        let mut chart = chart(
            root,
            UNCERTAINTY_TIME.title,
            x.clone(),
            y.clone(),
            "time since first frame (s)",
            "mean std within 50 m (m)",
        )?;
        shade_time(&mut chart, cv, a, &y)?;
        let series = |f: fn(&alc_detect::FrameAnalysis) -> Option<f64>| {
            runs(a.rows.iter().map(|r| (t_of(a, r.stamp.0), r.analysis.as_ref().and_then(f))))
        };
        cv.lines(&mut chart, series(|x| Some(x.sigma_data_near_m)), pen(OI_SKY, 3, Some((10, 5))), "σ_data")?;
        let model = series(|x| x.sigma_model_near_m);
        let label = if model.is_empty() { "σ_model (unavailable: not drawn)" } else { "σ_model" };
        cv.lines(&mut chart, model, pen(OI_GREEN, 3, Some((4, 4))), label)?;
        cv.lines(&mut chart, series(|x| Some(x.sigma_total_near_m)), pen(OI_BLACK, 2, None), "σ_total")?;
        if let Some(s) = det.enter_sigma_m {
            cv.threshold(
                &mut chart,
                &x,
                s,
                pen(OI_VERMILLION, 2, Some((10, 5))),
                format!("window entry: σ_total > {s:.2} m"),
            )?;
        }
        if let Some(s) = trig {
            cv.threshold(
                &mut chart,
                &x,
                s,
                pen(OI_PURPLE, 2, Some((2, 6))),
                format!("mitigation engages: σ_total > {s:.2} m"),
            )?;
        }
        departure_markers(&mut chart, cv, a, &y)
    }
}

fn uncertainty_time(a: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render(a, &UNCERTAINTY_TIME, &UncertaintyTime(a), svg)
}

struct UncertaintyDistance<'a>(&'a Analysis);

impl Figure for UncertaintyDistance<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let a = self.0;
        let p = &a.report.perception;
        let mid = |b: &alc_detect::ProfileBin| 0.5 * (b.x_from_m + b.x_to_m);
        let all = p.profile_benign.iter().chain(&p.profile_windows).chain(&p.profile_attacked);
        let x = span(all.clone().flat_map(|b| [b.x_from_m, b.x_to_m]), 0.0, 0.0..200.0);
        let y = 0.0..span(all.flat_map(|b| [b.sigma_total_m, b.sigma_data_m]), 0.08, 0.0..1.0).end;
        cv.notes.x_axis.push("distance ahead (m)");
        let mut chart = chart(root, UNCERTAINTY_DISTANCE.title, x, y, "look-ahead distance (m)", "mean std (m)")?;
        // The quantity by colour, the frame set by dash.
        let sets = [
            (&p.profile_benign, "outside windows", None),
            (&p.profile_windows, "in attack windows", Some((12, 6))),
            (&p.profile_attacked, "attacked (ground truth)", Some((3, 5))),
        ];
        for (bins, tag, dash) in sets {
            if bins.is_empty() {
                continue;
            }
            cv.lines(
                &mut chart,
                runs(bins.iter().map(|b| (mid(b), Some(b.sigma_data_m)))),
                pen(OI_SKY, 3, dash),
                &format!("σ_data, {tag}"),
            )?;
            let model = runs(bins.iter().map(|b| (mid(b), b.sigma_model_m)));
            if !model.is_empty() {
                cv.lines(&mut chart, model, pen(OI_GREEN, 3, dash), &format!("σ_model, {tag}"))?;
            }
            cv.lines(
                &mut chart,
                runs(bins.iter().map(|b| (mid(b), Some(b.sigma_total_m)))),
                pen(OI_BLACK, 2, dash),
                &format!("σ_total, {tag}"),
            )?;
        }
        Ok(())
    }
}

fn uncertainty_distance(a: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render(a, &UNCERTAINTY_DISTANCE, &UncertaintyDistance(a), svg)
}

struct BoundedLanes<'a>(&'a Analysis);

impl Figure for BoundedLanes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let a = self.0;
        let Some(w) = &a.worst else {
            return root.draw(&Text::new("no analysable frame", (40, 40), (FONT, CAPTION))).map_err(e);
        };
        let f = &w.frame;
        let xs: Vec<f64> = f.x_m.iter().map(|&v| f64::from(v)).collect();
        let l_mu: Vec<f64> = f.left.y_m.iter().map(|&v| f64::from(v)).collect();
        let r_mu: Vec<f64> = f.right.y_m.iter().map(|&v| f64::from(v)).collect();
        let l_b = bound_points(&f.left, 1.0);
        let r_b = bound_points(&f.right, -1.0);
        // The true lane lines at this frame, where the log has ground truth: the car's offset
        // from the centre and the lane width, projected straight ahead (the camera frame's y).
        let row = a.rows.iter().find(|r| r.stamp == w.analysis.stamp_ns);
        let truth = row.filter(|r| r.attack_active.is_some()).and_then(|r| r.logged_deviation_m).map(|d| {
            let half = a.report.reference.lane_width_m / 2.0;
            (half - d - alc_plan::CAMERA_OFFSET_M, -half - d - alc_plan::CAMERA_OFFSET_M)
        });
        let x = span(xs.iter().copied(), 0.0, 0.0..200.0);
        let y = span(
            l_mu.iter()
                .chain(&r_mu)
                .chain(&l_b)
                .chain(&r_b)
                .copied()
                .chain([2.5, -2.5])
                .chain(truth.map_or(vec![], |(l, r)| vec![l, r])),
            0.05,
            -3.0..3.0,
        );
        let t = t_of(a, w.analysis.stamp_ns.0);
        let caption = format!("Least confident frame (t = {t:.2} s, confidence {:.3})", w.analysis.confidence);
        cv.notes.x_axis.push("distance ahead (m)");
        let mut chart = chart(root, &caption, x.clone(), y, "distance ahead (m)", "lateral offset, +left (m)")?;
        let pts = |ys: &[f64]| vec![xs.iter().copied().zip(ys.iter().copied()).collect::<Vec<_>>()];
        // The σ_total band around each predicted line.
        for (mu, b, c) in [(&l_mu, &l_b, OI_BLUE), (&r_mu, &r_b, OI_VERMILLION)] {
            let mut poly: Vec<(f64, f64)> =
                xs.iter().zip(mu.iter()).zip(b.iter()).map(|((&x, &m), &bb)| (x, m + (m - bb))).collect();
            poly.extend(xs.iter().zip(b.iter()).rev().map(|(&x, &bb)| (x, bb)));
            chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.12).filled()))).map_err(e)?;
        }
        cv.key("±σ_total around each predicted line", Key::Fill(RGBAColor(0, 114, 178, 0.12)));
        if let Some((l, r)) = truth {
            cv.lines(
                &mut chart,
                vec![vec![(x.start, l), (x.end.min(60.0), l)], vec![(x.start, r), (x.end.min(60.0), r)]],
                pen(OI_BLACK, 4, None),
                "true lane lines (ground truth, straight ahead)",
            )?;
            cv.notes.thresholds.push(("true left line".into(), l));
            cv.notes.thresholds.push(("true right line".into(), r));
        }
        cv.lines(&mut chart, pts(&l_mu), pen(OI_BLUE, 2, None), "left line, predicted (μ)")?;
        cv.lines(&mut chart, pts(&r_mu), pen(OI_VERMILLION, 2, None), "right line, predicted (μ)")?;
        let mut fitter = BoundFitter::default();
        let offset = alc_plan::CAMERA_OFFSET_M;
        let fine: Vec<f64> = (0..=200).map(|i| x.start + (x.end - x.start) * f64::from(i) / 200.0).collect();
        let curve = |p: alc_core::Cubic| vec![fine.iter().map(|&x| (x, p.eval(x))).collect::<Vec<_>>()];
        // The fit the paper's method is configured with (L1 when its bounds are switched off).
        let how = a.report.config.mitigation.bounds.unwrap_or(BoundFit::L1);
        if let (Ok(lb), Ok(rb)) =
            (fitter.fit(&f.x_m, &l_b, &f.left.std_m, how), fitter.fit(&f.x_m, &r_b, &f.right.std_m, how))
        {
            cv.lines(&mut chart, curve(lb), pen(OI_BLUE, 3, Some((12, 6))), "left bound μ−σ_total (fit)")?;
            cv.lines(&mut chart, curve(rb), pen(OI_VERMILLION, 3, Some((12, 6))), "right bound μ+σ_total (fit)")?;
        }
        if let Some(plan) = &w.analysis.plan {
            // OpenPilot's polys include the camera offset; the points above are in the camera frame.
            cv.lines(
                &mut chart,
                curve(plan.l_poly.offset(-offset)),
                pen(OI_SKY, 2, Some((3, 4))),
                "left line, OpenPilot fit",
            )?;
            cv.lines(
                &mut chart,
                curve(plan.r_poly.offset(-offset)),
                pen(OI_ORANGE, 2, Some((3, 4))),
                "right line, OpenPilot fit",
            )?;
            cv.lines(
                &mut chart,
                curve(plan.d_poly.offset(-offset)),
                pen(OI_BLACK, 2, Some((8, 4))),
                "OpenPilot desired path",
            )?;
        }
        Ok(())
    }
}

fn bounded_lanes(a: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render(a, &BOUNDED_LANES, &BoundedLanes(a), svg)
}

struct Deviation<'a>(&'a Analysis);

impl Figure for Deviation<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let a = self.0;
        let thr = a.report.reference.departure_threshold_m;
        let pipes = compared(a);
        let vals: Vec<f64> = a
            .rows
            .iter()
            .flat_map(|r| {
                let mut v = vec![r.logged_deviation_m.unwrap_or(0.0)];
                v.extend(pipes.iter().filter_map(|(i, _, _)| r.pipelines[*i].map(|p| p.deviation_m)));
                v
            })
            .collect();
        let y = span(vals.iter().copied().chain([thr * 1.15, -thr * 1.15]), 0.05, -1.0..1.0);
        // Time above (every time in the report is in seconds), distance below.
        let (top, bottom) = root.split_vertically((DEVIATION.height - 30) * 62 / 100);
        let x = times(a);
        cv.notes.x_axis.push("time (s)");
        let mut chart_t = chart(
            &top,
            "Lateral deviation from the lane centre over time",
            x.clone(),
            y.clone(),
            "time since first frame (s)",
            "deviation, +left (m)",
        )?;
        shade_time(&mut chart_t, cv, a, &y)?;
        for sign in [1.0, -1.0] {
            cv.lines(
                &mut chart_t,
                vec![vec![(x.start, sign * thr), (x.end, sign * thr)]],
                pen(OI_PURPLE, 2, Some((2, 5))),
                &format!("lane departure: |deviation| > {thr:.3} m"),
            )?;
        }
        cv.notes.thresholds.push((format!("lane departure +{thr:.3} m"), thr));
        cv.notes.thresholds.push((format!("lane departure −{thr:.3} m"), -thr));
        for (i, label, p) in &pipes {
            cv.lines(
                &mut chart_t,
                runs(a.rows.iter().map(|r| (t_of(a, r.stamp.0), r.pipelines[*i].map(|p| p.deviation_m)))),
                *p,
                label,
            )?;
        }
        cv.lines(
            &mut chart_t,
            runs(a.rows.iter().map(|r| (t_of(a, r.stamp.0), r.logged_deviation_m))),
            LOGGED,
            "logged drive (drawn on top)",
        )?;
        departure_markers(&mut chart_t, cv, a, &y)?;
        // The same over the logged distance.
        let xs = span(a.rows.iter().map(|r| r.s_m), 0.0, 0.0..100.0);
        cv.notes.x_axis.push("distance (m)");
        let mut chart_s = chart(
            &bottom,
            "… and over the logged distance travelled",
            xs.clone(),
            y.clone(),
            "logged distance travelled (m)",
            "deviation (m)",
        )?;
        for sign in [1.0, -1.0] {
            chart_s
                .draw_series(DashedLineSeries::new(
                    vec![(xs.start, sign * thr), (xs.end, sign * thr)],
                    2,
                    5,
                    OI_PURPLE.stroke_width(2),
                ))
                .map_err(e)?;
        }
        for (i, label, p) in &pipes {
            cv.lines(
                &mut chart_s,
                runs(a.rows.iter().map(|r| (r.s_m, r.pipelines[*i].map(|p| p.deviation_m)))),
                *p,
                label,
            )?;
        }
        cv.lines(
            &mut chart_s,
            runs(a.rows.iter().map(|r| (r.s_m, r.logged_deviation_m))),
            LOGGED,
            "logged drive (drawn on top)",
        )?;
        Ok(())
    }
}

fn deviation(a: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render(a, &DEVIATION, &Deviation(a), svg)
}

struct Trajectory<'a>(&'a Analysis);

impl Figure for Trajectory<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let a = self.0;
        // A local frame: origin at the first logged pose, x along the first heading (from the
        // first two distinct logged points), so the drive runs left to right.
        let track: Vec<(f64, f64)> = a.rows.iter().filter_map(|r| r.logged_x_m.zip(r.logged_y_m)).collect();
        let Some(&(x0, y0)) = track.first() else {
            return root.draw(&Text::new("no logged pose: nothing to draw", (40, 40), (FONT, CAPTION))).map_err(e);
        };
        let heading =
            track.iter().find(|p| (p.0 - x0).hypot(p.1 - y0) > 5.0).map_or(0.0, |p| (p.1 - y0).atan2(p.0 - x0));
        let (c, s) = (heading.cos(), heading.sin());
        let local = |(x, y): (f64, f64)| ((x - x0) * c + (y - y0) * s, -(x - x0) * s + (y - y0) * c);
        let centre: Vec<(f64, f64)> = a.centre.iter().copied().map(local).collect();
        let pipes = compared(a);
        let mut all: Vec<(f64, f64)> = track.iter().copied().map(local).collect();
        for (i, _, _) in &pipes {
            all.extend(a.rows.iter().filter_map(|r| r.pipelines[*i].map(|p| local((p.x_m, p.y_m)))));
        }
        let x = span(all.iter().map(|p| p.0), 0.01, 0.0..100.0);
        // Only the part of the centre line beside the drive.
        let centre: Vec<(f64, f64)> = centre.into_iter().filter(|p| x.contains(&p.0)).collect();
        let half = a.lane_width_m / 2.0;
        let y =
            span(all.iter().map(|p| p.1).chain(centre.iter().flat_map(|p| [p.1 + half, p.1 - half])), 0.08, -3.0..3.0);
        cv.notes.x_axis.push("along the initial heading (m)");
        let mut chart =
            chart(root, TRAJECTORY.title, x, y, "along the initial heading (m)", "left of the start (m, exaggerated)")?;
        if !centre.is_empty() {
            // Lane edges: the centre shifted by half a lane along its normal.
            let edge = |side: f64| -> Vec<(f64, f64)> {
                centre
                    .windows(2)
                    .map(|w| {
                        let (dx, dy) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
                        let n = dx.hypot(dy).max(1e-9);
                        (w[0].0 - side * half * dy / n, w[0].1 + side * half * dx / n)
                    })
                    .collect()
            };
            cv.lines(&mut chart, vec![edge(1.0), edge(-1.0)], pen(GREY, 3, None), "lane edges")?;
            cv.lines(&mut chart, vec![centre.clone()], pen(GREY, 1, Some((6, 6))), "lane centre")?;
        }
        let windows: Vec<(f64, f64)> = a
            .rows
            .iter()
            .filter(|r| r.window.is_some())
            .filter_map(|r| r.logged_x_m.zip(r.logged_y_m).map(local))
            .collect();
        if !windows.is_empty() {
            chart.draw_series(windows.iter().map(|&p| Circle::new(p, 4, OI_ORANGE.filled()))).map_err(e)?;
            cv.key("logged pose in an attack window", Key::Dot(OI_ORANGE));
        }
        for (i, label, p) in &pipes {
            let pts: Vec<(f64, Option<f64>)> = a
                .rows
                .iter()
                .map(|r| {
                    r.pipelines[*i].map_or((f64::NAN, None), |q| {
                        let q = local((q.x_m, q.y_m));
                        (q.0, Some(q.1))
                    })
                })
                .collect();
            cv.lines(&mut chart, runs(pts), *p, label)?;
        }
        cv.lines(&mut chart, vec![track.iter().copied().map(local).collect()], LOGGED, "logged drive (drawn on top)")?;
        Ok(())
    }
}

fn trajectory(a: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render(a, &TRAJECTORY, &Trajectory(a), svg)
}

/// Renders every plot.
pub fn render_all(a: &Analysis) -> Result<Vec<Plot>, ReportError> {
    render_all_as(a, false)
}

/// Renders every plot, with its SVG when `svg`.
pub fn render_all_as(a: &Analysis, svg: bool) -> Result<Vec<Plot>, ReportError> {
    render_all_on(a, svg, 1)
}

/// Every plot, rendered on up to `threads` threads (plot k on thread k mod `threads`); the
/// plots come back in their fixed order whatever the count.
pub fn render_all_on(a: &Analysis, svg: bool, threads: usize) -> Result<Vec<Plot>, ReportError> {
    type Render = fn(&Analysis, bool) -> Result<Plot, ReportError>;
    const ALL: [Render; 6] = [confidence, uncertainty_time, uncertainty_distance, bounded_lanes, deviation, trajectory];
    let mut workers = vec![(); threads.clamp(1, ALL.len())];
    alc_core::par::map_on_states(&mut workers, &ALL, |_, render| render(a, svg)).into_iter().collect()
}

/// The audit's fleet figure.
pub const FLEET: PlotSpec = PlotSpec {
    file: "fleet.png",
    width: 1400,
    height: 820,
    title: "Fleet: per-log minimum confidence and maximum deviation per pipeline",
};

/// The fleet figure of an audit: per log, the minimum confidence (top) and the max |deviation|
/// of the logged drive, the OpenPilot replay, the paper's method and the best variant
/// (bottom), a filled marker where that drive left its lane, a hollow one where it stayed.
pub fn fleet(s: &crate::audit::AuditSummary) -> Result<Plot, ReportError> {
    fleet_as(s, false)
}

/// The fleet figure, with its SVG when `svg`.
pub fn fleet_as(s: &crate::audit::AuditSummary, svg: bool) -> Result<Plot, ReportError> {
    let prov = Provenance {
        footer: format!("audit of {} logs · {}", s.logs, s.tool),
        source: format!("{} logs", s.logs),
        software: s.tool.clone(),
        comment: format!("{} ok, {} failed, {} errors", s.ok, s.failed, s.errors),
    };
    render_with(&prov, &FLEET, &Fleet(s), svg)
}

struct Fleet<'a>(&'a crate::audit::AuditSummary);

impl Figure for Fleet<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let s = self.0;
        let n = s.cases.len().max(1) as f64;
        let x = -0.5..(n - 0.5);
        let name = |i: usize| {
            s.cases.get(i).map_or_else(String::new, |c| {
                std::path::Path::new(&c.log)
                    .file_stem()
                    .map_or_else(|| c.log.clone(), |f| f.to_string_lossy().into_owned())
            })
        };
        let (top, bottom) = root.split_vertically((FLEET.height - 30) * 40 / 100);
        cv.notes.x_axis.push("log");
        let label_x =
            |v: &f64| if (v - v.round()).abs() < 1e-9 && *v >= 0.0 { name(v.round() as usize) } else { String::new() };
        let mut c1 = ChartBuilder::on(&top)
            .caption("Minimum confidence per log", (FONT, CAPTION))
            .margin(14)
            .x_label_area_size(30)
            .y_label_area_size(76)
            .build_cartesian_2d(x.clone(), 0.0..1.05)
            .map_err(e)?;
        c1.configure_mesh()
            .x_labels(s.cases.len().max(1))
            .x_label_formatter(&label_x)
            .y_desc("min confidence")
            .label_style((FONT, TEXT))
            .axis_desc_style((FONT, TEXT))
            .draw()
            .map_err(e)?;
        c1.draw_series(
            s.cases
                .iter()
                .enumerate()
                .filter_map(|(i, c)| c.min_confidence.map(|m| Circle::new((i as f64, m), 7, OI_PURPLE.filled()))),
        )
        .map_err(e)?;
        cv.key("minimum confidence (top)", Key::Dot(OI_PURPLE));
        let devs: Vec<f64> = s
            .cases
            .iter()
            .flat_map(|c| {
                [
                    c.logged_max_abs_deviation_m,
                    c.openpilot_max_abs_deviation_m,
                    c.mitigated_max_abs_deviation_m,
                    c.best_max_abs_deviation_m,
                ]
            })
            .flatten()
            .collect();
        let y = 0.0..span(devs, 0.08, 0.0..1.0).end.max(1.0);
        let mut c2 = ChartBuilder::on(&bottom)
            .caption("Maximum |deviation| per log and pipeline (filled: left the lane)", (FONT, CAPTION))
            .margin(14)
            .x_label_area_size(52)
            .y_label_area_size(76)
            .build_cartesian_2d(x, y)
            .map_err(e)?;
        c2.configure_mesh()
            .x_labels(s.cases.len().max(1))
            .x_label_formatter(&label_x)
            .y_desc("max |deviation| (m)")
            .label_style((FONT, TEXT))
            .axis_desc_style((FONT, TEXT))
            .draw()
            .map_err(e)?;
        type Get = fn(&crate::audit::AuditCase) -> (Option<f64>, Option<bool>);
        let series: [(&str, RGBColor, f64, Get); 4] = [
            ("logged drive", OI_BLACK, -0.24, |c| (c.logged_max_abs_deviation_m, c.logged_departure)),
            ("openpilot replay", OI_VERMILLION, -0.08, |c| (c.openpilot_max_abs_deviation_m, c.openpilot_departure)),
            ("mitigated replay (the paper's method)", OI_BLUE, 0.08, |c| {
                (c.mitigated_max_abs_deviation_m, c.mitigated_departure)
            }),
            ("best variant", OI_GREEN, 0.24, |c| (c.best_max_abs_deviation_m, c.best_departure)),
        ];
        for (label, color, dx, get) in series {
            for (i, c) in s.cases.iter().enumerate() {
                let (Some(d), departs) = get(c) else { continue };
                let at = (i as f64 + dx, d);
                if departs == Some(true) {
                    c2.draw_series(std::iter::once(TriangleMarker::new(at, 9, color.filled()))).map_err(e)?;
                    cv.notes.markers.push((format!("departure: {label}: {}", name(i)), i as f64));
                } else {
                    c2.draw_series(std::iter::once(Circle::new(at, 7, color.stroke_width(2)))).map_err(e)?;
                }
            }
            cv.key(label, Key::Dot(color));
        }
        cv.key("▲ filled: left the lane; ○ stayed in it", Key::Line(pen(GREY, 1, None)));
        Ok(())
    }
}
