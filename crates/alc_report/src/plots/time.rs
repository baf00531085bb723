//! What the analysis plots over time share: the time axis, the attack bands, the pipelines
//! compared and their departure markers.

use super::Band;
use super::draw::*;
use alc_analyze::{Analysis, Pipeline};
use plotters::prelude::*;
use std::ops::Range;

pub(super) fn t_of(analysis: &Analysis, stamp: i64) -> f64 {
    let t0 = analysis.rows.first().map_or(alc_core::TimeNs(0), |r| r.stamp);
    alc_core::TimeNs(stamp).secs_since(t0)
}

pub(super) fn times(analysis: &Analysis) -> Range<f64> {
    let end = analysis.rows.last().map_or(1.0, |r| t_of(analysis, r.stamp.0));
    0.0..end.max(0.05)
}

/// The ground-truth attack (full-height band) and the flagged windows, in time.
pub(super) fn shade_time<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    cv: &mut Canvas,
    analysis: &Analysis,
    y: &Range<f64>,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let r = &analysis.report;
    if let Some(d) = &r.detection {
        for (s, t) in &d.true_attack_intervals {
            let (from, to) = (t_of(analysis, s.0), t_of(analysis, t.0));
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
        let (from, to) = (t_of(analysis, w.start_time_ns.0), t_of(analysis, w.end_time_ns.0));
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
pub(super) fn compared(analysis: &Analysis) -> Vec<(usize, String, Pen)> {
    let mut v = Vec::new();
    if let Some(i) = analysis.pipeline_index(Pipeline::OPENPILOT) {
        v.push((i, "openpilot replay".to_owned(), pen(OI_VERMILLION, 3, None)));
    }
    if let Some(i) = analysis.pipeline_index(Pipeline::MITIGATED) {
        v.push((i, "mitigated replay (the paper's method)".to_owned(), pen(OI_BLUE, 3, Some((14, 7)))));
    }
    if let Some(best) = &analysis.report.best_mitigation
        && best.pipeline != Pipeline::MITIGATED
        && let Some(i) = analysis.pipeline_index(best.pipeline)
    {
        v.push((i, format!("{} replay (best variant)", best.pipeline), pen(OI_GREEN, 3, Some((5, 5)))));
    }
    v
}

/// The logged drive: thin black, drawn over the replays so an exact replay (OpenPilot's, on
/// its own logs) shows as a black line inside the coloured one instead of hiding it.
pub(super) const LOGGED: Pen = pen(OI_BLACK, 1, None);

/// A vertical marker at the first departure of the logged drive and each drawn pipeline.
pub(super) fn departure_markers<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    cv: &mut Canvas,
    analysis: &Analysis,
    y: &Range<f64>,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let r = &analysis.report;
    let mut marks: Vec<(String, f64, Pen)> = Vec::new();
    if let Some(t) = r.pipelines.logged.as_ref().and_then(|m| m.first_departure_time_ns) {
        marks.push(("logged".into(), t_of(analysis, t.0), LOGGED));
    }
    for (i, _, p) in compared(analysis) {
        let pl = analysis.pipelines[i];
        if let Some(t) = r.pipelines.replay(pl).and_then(|m| m.drive.first_departure_time_ns) {
            marks.push((pl.name().to_owned(), t_of(analysis, t.0), p));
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
