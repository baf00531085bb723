//! The report's plots (plotters, bitmap backend, DejaVu Sans embedded so the output does not
//! depend on the machine's fonts), encoded as PNG in memory.

use crate::error::ReportError;
use alc_analyze::{Analysis, Pipeline};
use alc_plan::{bound_points, BoundFit, BoundFitter};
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

pub const CONFIDENCE: PlotSpec = PlotSpec { file: "confidence.png", width: 1200, height: 500, title: "Perception confidence over time, attack windows shaded" };
pub const UNCERTAINTY_TIME: PlotSpec = PlotSpec { file: "uncertainty_time.png", width: 1200, height: 500, title: "σ_data, σ_model and σ_total (near range) over time" };
pub const UNCERTAINTY_DISTANCE: PlotSpec = PlotSpec { file: "uncertainty_distance.png", width: 1000, height: 600, title: "Uncertainty vs look-ahead distance: outside windows, in attack windows, attacked frames (ground truth)" };
pub const BOUNDED_LANES: PlotSpec = PlotSpec { file: "bounded_lanes.png", width: 1000, height: 700, title: "Uncertainty-bounded lanes vs the original prediction at the least confident frame" };
pub const DEVIATION: PlotSpec = PlotSpec { file: "deviation.png", width: 1200, height: 600, title: "Lateral deviation from the lane centre vs distance" };
pub const TRAJECTORY: PlotSpec = PlotSpec { file: "trajectory.png", width: 1200, height: 700, title: "Bird's-eye view of the trajectories" };

/// Every plot, in report order.
pub const ALL: [PlotSpec; 6] = [CONFIDENCE, UNCERTAINTY_TIME, UNCERTAINTY_DISTANCE, BOUNDED_LANES, DEVIATION, TRAJECTORY];

/// A rendered plot.
#[derive(Debug, Clone)]
pub struct Plot {
    pub spec: PlotSpec,
    pub png: Vec<u8>,
}

const FONT: &str = "sans-serif";
const WINDOW_FILL: RGBAColor = RGBAColor(220, 40, 40, 0.15);
const TRUTH_FILL: RGBAColor = RGBAColor(120, 120, 120, 0.18);
const ORANGE: RGBColor = RGBColor(230, 130, 0);
const GREEN_D: RGBColor = RGBColor(0, 140, 60);
const PURPLE: RGBColor = RGBColor(130, 60, 170);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

/// Why drawing failed: the plotting or encoding library's error.
type DrawError = Box<dyn std::error::Error + Send + Sync>;

fn plot_err(spec: &PlotSpec) -> impl Fn(DrawError) -> ReportError + '_ {
    move |source| ReportError::Plot { name: spec.file, source }
}

/// Renders into an RGB buffer and encodes it as PNG.
fn render(spec: &PlotSpec, draw: impl FnOnce(&Area<'_>) -> Result<(), DrawError>) -> Result<Plot, ReportError> {
    register_font();
    let (w, h) = (spec.width, spec.height);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(e).map_err(plot_err(spec))?;
        draw(&root).map_err(plot_err(spec))?;
        root.present().map_err(e).map_err(plot_err(spec))?;
    }
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::High);
        let mut writer = enc.write_header().map_err(e).map_err(plot_err(spec))?;
        writer.write_image_data(&buf).map_err(e).map_err(plot_err(spec))?;
    }
    Ok(Plot { spec: *spec, png: png_bytes })
}

fn e<E: std::error::Error + Send + Sync + 'static>(err: E) -> DrawError {
    Box::new(err)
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

/// Shades attack windows (red) and the ground-truth attack (grey band at the bottom) in time.
fn shade_time(chart: &mut Chart<'_, '_>, a: &Analysis, y: Range<f64>) -> Result<(), DrawError> {
    let r = &a.report;
    let band = y.start + (y.end - y.start) * 0.04;
    if let Some(d) = &r.detection {
        chart
            .draw_series(d.true_attack_intervals.iter().map(|(s, t)| Rectangle::new([(t_of(a, s.0), y.start), (t_of(a, t.0), band)], TRUTH_FILL.filled())))
            .map_err(e)?
            .label("attack active (ground truth)")
            .legend(|(x, yy)| Rectangle::new([(x, yy - 5), (x + 20, yy + 5)], TRUTH_FILL.filled()));
    }
    chart
        .draw_series(r.attack_windows.iter().map(|w| Rectangle::new([(t_of(a, w.start_time_ns.0), y.start), (t_of(a, w.end_time_ns.0), y.end)], WINDOW_FILL.filled())))
        .map_err(e)?
        .label("flagged attack window")
        .legend(|(x, yy)| Rectangle::new([(x, yy - 5), (x + 20, yy + 5)], WINDOW_FILL.filled()));
    Ok(())
}

fn draw_runs(chart: &mut Chart<'_, '_>, runs: Vec<Vec<(f64, f64)>>, style: ShapeStyle, label: &str) -> Result<(), DrawError> {
    let mut first = true;
    for run in runs {
        let s = chart.draw_series(LineSeries::new(run, style)).map_err(e)?;
        if first {
            s.label(label.to_owned()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            first = false;
        }
    }
    Ok(())
}

fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, pos: SeriesLabelPosition) -> Result<(), DrawError> {
    chart.configure_series_labels().position(pos).background_style(WHITE.mix(0.85)).border_style(BLACK.mix(0.5)).label_font((FONT, 14)).draw().map_err(e)
}

fn times(a: &Analysis) -> Range<f64> {
    let end = a.rows.last().map_or(1.0, |r| t_of(a, r.stamp.0));
    0.0..end.max(0.05)
}

fn confidence(a: &Analysis) -> Result<Plot, ReportError> {
    render(&CONFIDENCE, |root| {
        let x = times(a);
        let y = 0.0..1.05;
        let mut chart = ChartBuilder::on(root).caption(CONFIDENCE.title, (FONT, 20)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x.clone(), y.clone()).map_err(e)?;
        chart.configure_mesh().x_desc("time since first frame (s)").y_desc("confidence (lr_prob)").label_style((FONT, 14)).max_light_lines(2).draw().map_err(e)?;
        shade_time(&mut chart, a, y)?;
        let conf = runs(a.rows.iter().map(|r| (t_of(a, r.stamp.0), r.analysis.as_ref().map(|x| x.confidence))));
        draw_runs(&mut chart, conf, BLUE.stroke_width(2), "confidence")?;
        let det = &a.report.config.detector;
        let thr = a.report.config.mitigation.conf_threshold;
        draw_runs(&mut chart, vec![vec![(x.start, det.enter_confidence), (x.end, det.enter_confidence)]], RED.mix(0.8).stroke_width(1), &format!("window entry threshold {:.2}", det.enter_confidence))?;
        if (thr - det.enter_confidence).abs() > 1e-9 {
            draw_runs(&mut chart, vec![vec![(x.start, thr), (x.end, thr)]], ORANGE.stroke_width(1), &format!("mitigation threshold {thr:.2}"))?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}

fn uncertainty_time(a: &Analysis) -> Result<Plot, ReportError> {
    render(&UNCERTAINTY_TIME, |root| {
        let x = times(a);
        let vals = a.rows.iter().filter_map(|r| r.analysis.as_ref()).flat_map(|x| [x.sigma_data_near_m, x.sigma_total_near_m, x.sigma_model_near_m.unwrap_or(0.0)]);
        let hi = span(vals, 0.08, 0.0..1.0).end;
        let y = 0.0..hi;
        let mut chart = ChartBuilder::on(root).caption(UNCERTAINTY_TIME.title, (FONT, 20)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x, y.clone()).map_err(e)?;
        chart.configure_mesh().x_desc("time since first frame (s)").y_desc("mean std within 50 m (m)").label_style((FONT, 14)).max_light_lines(2).draw().map_err(e)?;
        shade_time(&mut chart, a, y)?;
        let series = |f: fn(&alc_detect::FrameAnalysis) -> Option<f64>| runs(a.rows.iter().map(|r| (t_of(a, r.stamp.0), r.analysis.as_ref().and_then(f))));
        draw_runs(&mut chart, series(|x| Some(x.sigma_data_near_m)), BLUE.stroke_width(2), "σ_data")?;
        let model = series(|x| x.sigma_model_near_m);
        if model.is_empty() {
            draw_runs(&mut chart, Vec::new(), GREEN_D.stroke_width(2), "σ_model (unavailable)")?;
        } else {
            draw_runs(&mut chart, model, GREEN_D.stroke_width(2), "σ_model")?;
        }
        draw_runs(&mut chart, series(|x| Some(x.sigma_total_near_m)), BLACK.stroke_width(2), "σ_total")?;
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    })
}

fn uncertainty_distance(a: &Analysis) -> Result<Plot, ReportError> {
    render(&UNCERTAINTY_DISTANCE, |root| {
        let p = &a.report.perception;
        let mid = |b: &alc_detect::ProfileBin| 0.5 * (b.x_from_m + b.x_to_m);
        let all = p.profile_benign.iter().chain(&p.profile_windows).chain(&p.profile_attacked);
        let x = span(all.clone().flat_map(|b| [b.x_from_m, b.x_to_m]), 0.0, 0.0..200.0);
        let y = 0.0..span(all.flat_map(|b| [b.sigma_total_m, b.sigma_data_m]), 0.08, 0.0..1.0).end;
        let mut chart = ChartBuilder::on(root).caption(UNCERTAINTY_DISTANCE.title, (FONT, 18)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x, y).map_err(e)?;
        chart.configure_mesh().x_desc("look-ahead distance (m)").y_desc("mean std (m)").label_style((FONT, 14)).max_light_lines(2).draw().map_err(e)?;
        let sets = [(&p.profile_benign, "outside windows", 0), (&p.profile_windows, "attack windows", 1), (&p.profile_attacked, "attacked (ground truth)", 2)];
        for (bins, tag, kind) in sets {
            if bins.is_empty() {
                continue;
            }
            let style = |c: RGBColor| match kind {
                0 => c.stroke_width(2),
                1 => c.mix(0.55).stroke_width(3),
                _ => c.mix(0.35).stroke_width(5),
            };
            draw_runs(&mut chart, runs(bins.iter().map(|b| (mid(b), Some(b.sigma_data_m)))), style(BLUE), &format!("σ_data, {tag}"))?;
            let model = runs(bins.iter().map(|b| (mid(b), b.sigma_model_m)));
            if !model.is_empty() {
                draw_runs(&mut chart, model, style(GREEN_D), &format!("σ_model, {tag}"))?;
            }
            draw_runs(&mut chart, runs(bins.iter().map(|b| (mid(b), Some(b.sigma_total_m)))), style(BLACK), &format!("σ_total, {tag}"))?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    })
}

fn bounded_lanes(a: &Analysis) -> Result<Plot, ReportError> {
    render(&BOUNDED_LANES, |root| {
        let Some(w) = &a.worst else {
            return root.draw(&Text::new("no analysable frame", (40, 40), (FONT, 20))).map_err(e);
        };
        let f = &w.frame;
        let xs: Vec<f64> = f.x_m.iter().map(|&v| f64::from(v)).collect();
        let l_mu: Vec<f64> = f.left.y_m.iter().map(|&v| f64::from(v)).collect();
        let r_mu: Vec<f64> = f.right.y_m.iter().map(|&v| f64::from(v)).collect();
        let l_b = bound_points(&f.left, 1.0);
        let r_b = bound_points(&f.right, -1.0);
        let x = span(xs.iter().copied(), 0.0, 0.0..200.0);
        let y = span(l_mu.iter().chain(&r_mu).chain(&l_b).chain(&r_b).copied().chain([2.5, -2.5]), 0.05, -3.0..3.0);
        let t = t_of(a, w.analysis.stamp_ns.0);
        let caption = format!("Least confident frame (t = {t:.2} s, confidence {:.3})", w.analysis.confidence);
        let mut chart = ChartBuilder::on(root).caption(caption, (FONT, 18)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x.clone(), y).map_err(e)?;
        chart.configure_mesh().x_desc("distance ahead (m)").y_desc("lateral offset, +left (m)").label_style((FONT, 14)).max_light_lines(2).draw().map_err(e)?;
        let pts = |ys: &[f64]| vec![xs.iter().copied().zip(ys.iter().copied()).collect::<Vec<_>>()];
        // The σ_total band around each predicted line.
        for (mu, b, c) in [(&l_mu, &l_b, BLUE), (&r_mu, &r_b, RED)] {
            let mut poly: Vec<(f64, f64)> = xs.iter().zip(mu.iter()).zip(b.iter()).map(|((&x, &m), &bb)| (x, m + (m - bb))).collect();
            poly.extend(xs.iter().zip(b.iter()).rev().map(|(&x, &bb)| (x, bb)));
            chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.12).filled()))).map_err(e)?;
        }
        draw_runs(&mut chart, pts(&l_mu), BLUE.stroke_width(2), "left line, predicted (μ, band ±σ_total)")?;
        draw_runs(&mut chart, pts(&r_mu), RED.stroke_width(2), "right line, predicted")?;
        let mut fitter = BoundFitter::default();
        let offset = alc_plan::CAMERA_OFFSET_M;
        let fine: Vec<f64> = (0..=200).map(|i| x.start + (x.end - x.start) * f64::from(i) / 200.0).collect();
        let curve = |p: alc_core::Cubic| vec![fine.iter().map(|&x| (x, p.eval(x))).collect::<Vec<_>>()];
        // The fit the paper's method is configured with (L1 when its bounds are switched off).
        let how = a.report.config.mitigation.bounds.unwrap_or(BoundFit::L1);
        if let (Ok(lb), Ok(rb)) = (fitter.fit(&f.x_m, &l_b, &f.left.std_m, how), fitter.fit(&f.x_m, &r_b, &f.right.std_m, how)) {
            draw_runs(&mut chart, curve(lb), BLUE.mix(0.9).stroke_width(3), "left bound μ−σ_total, L1 fit")?;
            draw_runs(&mut chart, curve(rb), RED.mix(0.9).stroke_width(3), "right bound μ+σ_total, L1 fit")?;
        }
        if let Some(plan) = &w.analysis.plan {
            // OpenPilot's polys include the camera offset; the points above are in the camera frame.
            draw_runs(&mut chart, curve(plan.l_poly.offset(-offset)), BLUE.mix(0.5).stroke_width(1), "left line, OpenPilot fit")?;
            draw_runs(&mut chart, curve(plan.r_poly.offset(-offset)), RED.mix(0.5).stroke_width(1), "right line, OpenPilot fit")?;
            draw_runs(&mut chart, curve(plan.d_poly.offset(-offset)), BLACK.stroke_width(2), "OpenPilot desired path")?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}

/// The pipelines drawn in the comparison plots: column, label, colour.
fn compared(a: &Analysis) -> Vec<(usize, String, RGBColor)> {
    let mut v = Vec::new();
    if let Some(i) = a.pipeline_index(Pipeline::OPENPILOT) {
        v.push((i, "openpilot replay".to_owned(), RED));
    }
    if let Some(i) = a.pipeline_index(Pipeline::MITIGATED) {
        v.push((i, "mitigated replay (the paper's method)".to_owned(), BLUE));
    }
    if let Some(best) = &a.report.best_mitigation
        && best.pipeline != Pipeline::MITIGATED
        && let Some(i) = a.pipeline_index(best.pipeline)
    {
        v.push((i, format!("{} replay (best variant)", best.pipeline), GREEN_D));
    }
    v
}

fn deviation(a: &Analysis) -> Result<Plot, ReportError> {
    render(&DEVIATION, |root| {
        let x = span(a.rows.iter().map(|r| r.s_m), 0.0, 0.0..100.0);
        let thr = a.report.reference.departure_threshold_m;
        let pipes = compared(a);
        let vals = a.rows.iter().flat_map(|r| {
            let mut v = vec![r.logged_deviation_m.unwrap_or(0.0)];
            v.extend(pipes.iter().filter_map(|(i, _, _)| r.pipelines[*i].map(|p| p.deviation_m)));
            v
        });
        let y = span(vals.chain([thr * 1.15, -thr * 1.15]), 0.05, -1.0..1.0);
        let mut chart = ChartBuilder::on(root).caption(DEVIATION.title, (FONT, 20)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x.clone(), y.clone()).map_err(e)?;
        chart.configure_mesh().x_desc("logged distance travelled (m)").y_desc("deviation from lane centre, +left (m)").label_style((FONT, 14)).max_light_lines(2).draw().map_err(e)?;
        let s_at = |stamp: i64| a.rows.iter().find(|r| r.stamp.0 >= stamp).or(a.rows.last()).map_or(0.0, |r| r.s_m);
        chart
            .draw_series(a.report.attack_windows.iter().map(|w| Rectangle::new([(s_at(w.start_time_ns.0), y.start), (s_at(w.end_time_ns.0), y.end)], WINDOW_FILL.filled())))
            .map_err(e)?
            .label("flagged attack window")
            .legend(|(x, yy)| Rectangle::new([(x, yy - 5), (x + 20, yy + 5)], WINDOW_FILL.filled()));
        for sign in [1.0, -1.0] {
            let label = if sign > 0.0 { format!("lane departure (±{thr:.3} m)") } else { String::new() };
            let line = vec![vec![(x.start, sign * thr), (x.end, sign * thr)]];
            if sign > 0.0 {
                draw_runs(&mut chart, line, PURPLE.stroke_width(1), &label)?;
            } else {
                chart.draw_series(LineSeries::new(line.into_iter().flatten(), PURPLE.stroke_width(1))).map_err(e)?;
            }
        }
        draw_runs(&mut chart, runs(a.rows.iter().map(|r| (r.s_m, r.logged_deviation_m))), BLACK.stroke_width(2), "logged drive")?;
        for (i, label, c) in &pipes {
            draw_runs(&mut chart, runs(a.rows.iter().map(|r| (r.s_m, r.pipelines[*i].map(|p| p.deviation_m)))), c.stroke_width(2), label)?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}

fn trajectory(a: &Analysis) -> Result<Plot, ReportError> {
    render(&TRAJECTORY, |root| {
        // A local frame: origin at the first logged pose, x along the first heading (from the
        // first two distinct logged points), so the drive runs left to right.
        let track: Vec<(f64, f64)> = a.rows.iter().filter_map(|r| r.logged_x_m.zip(r.logged_y_m)).collect();
        let Some(&(x0, y0)) = track.first() else {
            return root.draw(&Text::new("no logged pose: nothing to draw", (40, 40), (FONT, 20))).map_err(e);
        };
        let heading = track.iter().find(|p| (p.0 - x0).hypot(p.1 - y0) > 5.0).map_or(0.0, |p| (p.1 - y0).atan2(p.0 - x0));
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
        let y = span(all.iter().map(|p| p.1).chain(centre.iter().flat_map(|p| [p.1 + half, p.1 - half])), 0.08, -3.0..3.0);
        let mut chart = ChartBuilder::on(root).caption(TRAJECTORY.title, (FONT, 20)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x, y).map_err(e)?;
        chart.configure_mesh().x_desc("along the initial heading (m)").y_desc("left of the start (m, exaggerated)").label_style((FONT, 14)).max_light_lines(2).draw().map_err(e)?;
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
            draw_runs(&mut chart, vec![edge(1.0)], RGBColor(90, 90, 90).stroke_width(2), "lane edges")?;
            chart.draw_series(LineSeries::new(edge(-1.0), RGBColor(90, 90, 90).stroke_width(2))).map_err(e)?;
            draw_runs(&mut chart, vec![centre.clone()], RGBColor(160, 160, 160).stroke_width(1), "lane centre")?;
        }
        draw_runs(&mut chart, vec![track.iter().copied().map(local).collect()], BLACK.stroke_width(2), "logged drive")?;
        for (i, label, col) in &pipes {
            let pts: Vec<(f64, Option<f64>)> = a.rows.iter().map(|r| r.pipelines[*i].map_or((f64::NAN, None), |p| { let q = local((p.x_m, p.y_m)); (q.0, Some(q.1)) })).collect();
            draw_runs(&mut chart, runs(pts), col.stroke_width(2), label)?;
        }
        let windows: Vec<(f64, f64)> = a
            .rows
            .iter()
            .filter(|r| r.window.is_some())
            .filter_map(|r| r.logged_x_m.zip(r.logged_y_m).map(local))
            .collect();
        if !windows.is_empty() {
            chart
                .draw_series(windows.iter().map(|&p| Circle::new(p, 3, WINDOW_FILL.mix(4.0).filled())))
                .map_err(e)?
                .label("logged pose in an attack window")
                .legend(|(x, y)| Circle::new((x + 10, y), 3, WINDOW_FILL.mix(4.0).filled()));
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}

/// Renders every plot.
pub fn render_all(a: &Analysis) -> Result<Vec<Plot>, ReportError> {
    Ok(vec![confidence(a)?, uncertainty_time(a)?, uncertainty_distance(a)?, bounded_lanes(a)?, deviation(a)?, trajectory(a)?])
}
