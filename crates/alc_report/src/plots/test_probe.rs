//! A test-only plot, registered exactly as CONTRIBUTING.md's recipe says: this module and one
//! line in [`super::PLOTS`]. It draws the vehicle speed over time; the tests check that the
//! registry alone makes it a plot of every report (rendered at its size with its provenance,
//! written under plots/, embedded in the report).

use super::draw::*;
use super::time::*;
use super::{Plot, PlotDef, PlotSpec};
use crate::error::ReportError;
use alc_analyze::Analysis;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The registry entry.
pub const PLOT: PlotDef = PlotDef { spec: SPEC, render };

pub const SPEC: PlotSpec =
    PlotSpec { file: "test_probe.png", width: 800, height: 400, title: "Speed over time (test)" };

struct Speed<'a>(&'a Analysis);

impl Figure for Speed<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let analysis = self.0;
        let pts: Vec<(f64, Option<f64>)> =
            analysis.rows.iter().map(|r| (t_of(analysis, r.stamp.0), r.logged_speed_mps)).collect();
        let y = span(pts.iter().filter_map(|p| p.1), 0.1, 0.0..40.0);
        cv.notes.x_axis.push("time (s)");
        let mut chart = chart(root, SPEC.title, times(analysis), y, "time since first frame (s)", "speed (m/s)")?;
        cv.lines(&mut chart, runs(pts), pen(OI_BLUE, 2, None), "speed")
    }
}

fn render(analysis: &Analysis, svg: bool) -> Result<Plot, ReportError> {
    render_analysis(analysis, &SPEC, &Speed(analysis), svg)
}

#[cfg(test)]
mod tests {
    use crate::{OutputOptions, write_outputs};
    use alc_analyze::{AnalyzeConfig, RunOptions, analyze};

    #[test]
    fn a_plot_registered_by_the_recipe_is_a_plot_of_every_report() {
        let log = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/sim/straight-benign.mcap");
        let cfg = AnalyzeConfig { variants: vec![], ..AnalyzeConfig::default() };
        let a = analyze(&log, &cfg, &RunOptions::with_threads(2), &mut |_| {}).expect("analyses");
        let all = super::super::render_all(&a).expect("renders");
        let p = all.iter().find(|p| p.spec.file == "test_probe.png").expect("rendered by the registry");
        let reader = png::Decoder::new(std::io::Cursor::new(p.png.clone())).read_info().expect("a PNG");
        assert_eq!((reader.info().width, reader.info().height), (800, 400));
        assert!(p.notes.legend.iter().any(|l| l == "speed") && p.notes.footer.contains("straight-benign"));
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("out");
        let opts = OutputOptions { parquet: false, annotated: None, ..OutputOptions::default() };
        write_outputs(&a, &out, opts, &RunOptions::with_threads(2)).expect("writes");
        assert!(out.join("plots/test_probe.png").is_file());
        let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
        assert!(md.contains("plots/test_probe.png"), "embedded in the report");
    }
}
