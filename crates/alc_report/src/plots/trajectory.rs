//! The plot of the bird's-eye view of the trajectories.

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
    PlotSpec { file: "trajectory.png", width: 1400, height: 720, title: "Bird's-eye view of the trajectories" };

struct Trajectory<'a>(&'a Analysis);

impl Figure for Trajectory<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        // A local frame: origin at the first logged pose, x along the first heading (from the
        // first two distinct logged points), so the drive runs left to right.
        let track: Vec<(f64, f64)> = analysis.rows.iter().filter_map(|r| r.logged_x_m.zip(r.logged_y_m)).collect();
        let Some(&(x0, y0)) = track.first() else {
            return root.draw(&Text::new("no logged pose: nothing to draw", (40, 40), (FONT, CAPTION))).map_err(e);
        };
        let heading =
            track.iter().find(|p| (p.0 - x0).hypot(p.1 - y0) > 5.0).map_or(0.0, |p| (p.1 - y0).atan2(p.0 - x0));
        let (c, s) = (heading.cos(), heading.sin());
        let local = |(x, y): (f64, f64)| ((x - x0) * c + (y - y0) * s, -(x - x0) * s + (y - y0) * c);
        let centre: Vec<(f64, f64)> = analysis.centre.iter().copied().map(local).collect();
        let pipes = compared(analysis);
        let mut all: Vec<(f64, f64)> = track.iter().copied().map(local).collect();
        for (i, _, _) in &pipes {
            all.extend(analysis.rows.iter().filter_map(|r| r.pipelines[*i].map(|p| local((p.x_m, p.y_m)))));
        }
        let x = span(all.iter().map(|p| p.0), 0.01, 0.0..100.0);
        // Only the part of the centre line beside the drive.
        let centre: Vec<(f64, f64)> = centre.into_iter().filter(|p| x.contains(&p.0)).collect();
        let half = analysis.lane_width_m / 2.0;
        let y =
            span(all.iter().map(|p| p.1).chain(centre.iter().flat_map(|p| [p.1 + half, p.1 - half])), 0.08, -3.0..3.0);
        cv.notes.x_axis.push("along the initial heading (m)");
        let mut chart =
            chart(root, SPEC.title, x, y, "along the initial heading (m)", "left of the start (m, exaggerated)")?;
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
        let windows: Vec<(f64, f64)> = analysis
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
            let pts: Vec<(f64, Option<f64>)> = analysis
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

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &Trajectory(analysis), svg)
}
