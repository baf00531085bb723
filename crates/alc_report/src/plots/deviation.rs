//! The plot of the lateral deviation from the lane centre over time and distance.

use super::draw::*;
use super::time::*;
use super::{Plot, PlotDef, PlotSpec};
use crate::error::ReportError;
use alc_analyze::Analysis;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The registry entry ([`super::PLOTS`]).
pub const PLOT: PlotDef = PlotDef { spec: SPEC, render };

pub const SPEC: PlotSpec =
    PlotSpec { file: "deviation.png", width: 1400, height: 820, title: "Lateral deviation from the lane centre" };

struct Deviation<'a>(&'a Analysis);

impl Figure for Deviation<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        let thr = analysis.report.reference.departure_threshold_m;
        let pipes = compared(analysis);
        let vals: Vec<f64> = analysis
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
        let (top, bottom) = root.split_vertically((SPEC.height - 30) * 62 / 100);
        let x = times(analysis);
        cv.notes.x_axis.push("time (s)");
        let mut chart_t = chart(
            &top,
            "Lateral deviation from the lane centre over time",
            x.clone(),
            y.clone(),
            "time since first frame (s)",
            "deviation, +left (m)",
        )?;
        shade_time(&mut chart_t, cv, analysis, &y)?;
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
                runs(analysis.rows.iter().map(|r| (t_of(analysis, r.stamp.0), r.pipelines[*i].map(|p| p.deviation_m)))),
                *p,
                label,
            )?;
        }
        cv.lines(
            &mut chart_t,
            runs(analysis.rows.iter().map(|r| (t_of(analysis, r.stamp.0), r.logged_deviation_m))),
            LOGGED,
            "logged drive (drawn on top)",
        )?;
        departure_markers(&mut chart_t, cv, analysis, &y)?;
        // The same over the logged distance.
        let xs = span(analysis.rows.iter().map(|r| r.s_m), 0.0, 0.0..100.0);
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
                runs(analysis.rows.iter().map(|r| (r.s_m, r.pipelines[*i].map(|p| p.deviation_m)))),
                *p,
                label,
            )?;
        }
        cv.lines(
            &mut chart_s,
            runs(analysis.rows.iter().map(|r| (r.s_m, r.logged_deviation_m))),
            LOGGED,
            "logged drive (drawn on top)",
        )?;
        Ok(())
    }
}

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &Deviation(analysis), svg)
}
