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

//!
//! Every plot is one module with its [`PlotSpec`] and its drawing, and one line in [`PLOTS`];
//! the toolkit they share is [`draw`].

use crate::error::ReportError;
use alc_analyze::Analysis;

mod bounded_lanes;
mod confidence;
mod deviation;
pub mod draw;
#[cfg(test)]
mod test_probe;
mod time;
mod trajectory;
mod uncertainty_distance;
mod uncertainty_time;

/// One plot: file name under `plots/`, size, what it shows.
#[derive(Debug, Clone, Copy)]
pub struct PlotSpec {
    pub file: &'static str,
    pub width: u32,
    pub height: u32,
    pub title: &'static str,
}

/// A plot of the report: its spec and how it is drawn from an analysis (with its SVG when asked).
#[derive(Debug, Clone, Copy)]
pub struct PlotDef {
    pub spec: PlotSpec,
    pub render: fn(&Analysis, bool) -> Result<Plot, ReportError>,
}

/// Every plot of the report, in report order. Adding a plot: one module with its `PLOT`, and
/// its line here.
pub const PLOTS: &[PlotDef] = &[
    confidence::PLOT,
    uncertainty_time::PLOT,
    uncertainty_distance::PLOT,
    bounded_lanes::PLOT,
    deviation::PLOT,
    trajectory::PLOT,
    #[cfg(test)]
    test_probe::PLOT,
];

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

/// Renders every plot.
pub fn render_all(analysis: &Analysis) -> Result<Vec<Plot>, ReportError> {
    render_all_as(analysis, false)
}

/// Renders every plot, with its SVG when `svg`.
pub fn render_all_as(analysis: &Analysis, svg: bool) -> Result<Vec<Plot>, ReportError> {
    render_all_on(analysis, svg, 1)
}

/// Every plot, rendered on up to `threads` threads (plot k on thread k mod `threads`); the
/// plots come back in their fixed order whatever the count.
pub fn render_all_on(analysis: &Analysis, svg: bool, threads: usize) -> Result<Vec<Plot>, ReportError> {
    let mut workers = vec![(); threads.clamp(1, PLOTS.len())];
    alc_core::par::map_on_states(&mut workers, PLOTS, |_, p| (p.render)(analysis, svg)).into_iter().collect()
}
