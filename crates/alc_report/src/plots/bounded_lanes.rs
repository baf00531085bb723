//! The plot of the uncertainty-bounded lanes against the prediction at the least confident frame.

use super::draw::*;
use super::time::*;
use super::{Plot, PlotDef, PlotSpec};
use crate::error::ReportError;
use alc_analyze::Analysis;
use alc_plan::{BoundFit, BoundFitter, bound_points};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The registry entry ([`super::PLOTS`]).
pub const PLOT: PlotDef = PlotDef { spec: SPEC, render };

pub const SPEC: PlotSpec = PlotSpec {
    file: "bounded_lanes.png",
    width: 1400,
    height: 720,
    title: "Uncertainty-bounded lanes vs the original prediction at the least confident frame",
};

struct BoundedLanes<'a>(&'a Analysis);

impl Figure for BoundedLanes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        let Some(w) = &analysis.worst else {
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
        let row = analysis.rows.iter().find(|r| r.stamp == w.analysis.stamp_ns);
        let truth = row.filter(|r| r.attack_active.is_some()).and_then(|r| r.logged_deviation_m).map(|d| {
            let half = analysis.report.reference.lane_width_m / 2.0;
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
        let t = t_of(analysis, w.analysis.stamp_ns.0);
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
        let how = analysis.report.config.mitigation.bounds.unwrap_or(BoundFit::L1);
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

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &BoundedLanes(analysis), svg)
}
