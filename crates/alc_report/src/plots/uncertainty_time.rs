//! The plot of σ_data, σ_model and σ_total (near range) over time.

use super::draw::*;
use super::time::*;
use super::{Plot, PlotDef, PlotSpec};
use crate::error::ReportError;
use alc_analyze::Analysis;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The registry entry ([`super::PLOTS`]).
pub const PLOT: PlotDef = PlotDef { spec: SPEC, render };

pub const SPEC: PlotSpec = PlotSpec {
    file: "uncertainty_time.png",
    width: 1400,
    height: 560,
    title: "σ_data, σ_model and σ_total (near range) over time",
};

struct UncertaintyTime<'a>(&'a Analysis);

impl Figure for UncertaintyTime<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        let x = times(analysis);
        let det = &analysis.report.config.detector;
        let trig = analysis.report.config.mitigation.sigma_trigger_m;
        let vals = analysis
            .rows
            .iter()
            .filter_map(|r| r.analysis.as_ref())
            .flat_map(|x| [x.sigma_data_near_m, x.sigma_total_near_m, x.sigma_model_near_m.unwrap_or(0.0)]);
        let hi = span(vals.chain(det.enter_sigma_m).chain(trig), 0.08, 0.0..1.0).end;
        let y = 0.0..hi;
        cv.notes.x_axis.push("time (s)");
        let mut chart =
            chart(root, SPEC.title, x.clone(), y.clone(), "time since first frame (s)", "mean std within 50 m (m)")?;
        shade_time(&mut chart, cv, analysis, &y)?;
        let series = |f: fn(&alc_detect::FrameAnalysis) -> Option<f64>| {
            runs(analysis.rows.iter().map(|r| (t_of(analysis, r.stamp.0), r.analysis.as_ref().and_then(f))))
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
        departure_markers(&mut chart, cv, analysis, &y)
    }
}

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &UncertaintyTime(analysis), svg)
}
