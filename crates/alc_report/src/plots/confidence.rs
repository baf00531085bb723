//! The plot of the perception's confidence over time, with the windows and the thresholds.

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
    PlotSpec { file: "confidence.png", width: 1400, height: 560, title: "Perception confidence over time" };

struct Confidence<'a>(&'a Analysis);

impl Figure for Confidence<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        let x = times(analysis);
        let y = 0.0..1.05;
        cv.notes.x_axis.push("time (s)");
        let mut chart =
            chart(root, SPEC.title, x.clone(), y.clone(), "time since first frame (s)", "confidence (lr_prob)")?;
        shade_time(&mut chart, cv, analysis, &y)?;
        let conf =
            runs(analysis.rows.iter().map(|r| (t_of(analysis, r.stamp.0), r.analysis.as_ref().map(|x| x.confidence))));
        cv.lines(&mut chart, conf, pen(OI_BLUE, 2, None), "confidence")?;
        let det = &analysis.report.config.detector;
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
        let thr = analysis.report.config.mitigation.conf_threshold;
        cv.threshold(
            &mut chart,
            &x,
            thr,
            pen(OI_PURPLE, 2, Some((2, 6))),
            format!("mitigation engages: confidence < {thr:.2}"),
        )?;
        departure_markers(&mut chart, cv, analysis, &y)
    }
}

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &Confidence(analysis), svg)
}
