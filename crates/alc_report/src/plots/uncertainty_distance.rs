//! The plot of uncertainty against the look-ahead distance.

use super::draw::*;
use super::{Plot, PlotDef, PlotSpec};
use crate::error::ReportError;
use alc_analyze::Analysis;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The registry entry ([`super::PLOTS`]).
pub const PLOT: PlotDef = PlotDef { spec: SPEC, render };

pub const SPEC: PlotSpec = PlotSpec {
    file: "uncertainty_distance.png",
    width: 1400,
    height: 640,
    title: "Uncertainty vs look-ahead distance",
};

struct UncertaintyDistance<'a>(&'a Analysis);

impl Figure for UncertaintyDistance<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        let p = &analysis.report.perception;
        let mid = |b: &alc_detect::ProfileBin| 0.5 * (b.x_from_m + b.x_to_m);
        let all = p.profile_benign.iter().chain(&p.profile_windows).chain(&p.profile_attacked);
        let x = span(all.clone().flat_map(|b| [b.x_from_m, b.x_to_m]), 0.0, 0.0..200.0);
        let y = 0.0..span(all.flat_map(|b| [b.sigma_total_m, b.sigma_data_m]), 0.08, 0.0..1.0).end;
        cv.notes.x_axis.push("distance ahead (m)");
        let mut chart = chart(root, SPEC.title, x, y, "look-ahead distance (m)", "mean std (m)")?;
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

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &UncertaintyDistance(analysis), svg)
}
