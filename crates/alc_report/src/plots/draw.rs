//! The plotting toolkit every figure is drawn with: the embedded font, the Okabe–Ito palette,
//! pens with dash patterns, the canvas that keeps the legend beside the data and records what
//! was drawn ([`PlotNotes`](super::PlotNotes)), the provenance footer and PNG text chunks, the
//! PNG and SVG encodings. A figure implements [`Figure`]; [`render_with`] makes a [`Plot`](super::Plot) of it.

use super::{LEGEND_PANEL_PX, Plot, PlotNotes, PlotSpec};
use crate::error::ReportError;
use alc_analyze::Analysis;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::sync::Once;

pub const FONT: &str = "sans-serif";
pub const TEXT: u32 = 16;
pub const CAPTION: u32 = 22;

// Okabe & Ito's colour-blind-safe palette.
pub const OI_BLACK: RGBColor = RGBColor(0, 0, 0);
pub const OI_ORANGE: RGBColor = RGBColor(230, 159, 0);
pub const OI_SKY: RGBColor = RGBColor(86, 180, 233);
pub const OI_GREEN: RGBColor = RGBColor(0, 158, 115);
pub const OI_BLUE: RGBColor = RGBColor(0, 114, 178);
pub const OI_VERMILLION: RGBColor = RGBColor(213, 94, 0);
pub const OI_PURPLE: RGBColor = RGBColor(204, 121, 167);
pub const GREY: RGBColor = RGBColor(110, 110, 110);

pub const WINDOW_FILL: RGBAColor = RGBAColor(213, 94, 0, 0.13);
pub const TRUTH_FILL: RGBAColor = RGBAColor(0, 114, 178, 0.10);

pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

pub type Chart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

/// A plot's drawing, on any plotters backend (the bitmap for PNG, SVG).
pub trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static;
}

/// Why drawing failed: the plotting or encoding library's error.
pub type DrawError = Box<dyn std::error::Error + Send + Sync>;

pub fn e<E: std::error::Error + Send + Sync + 'static>(err: E) -> DrawError {
    Box::new(err)
}

/// A line's look: colour, width, dash (`None`: solid; `Some((dash, gap))` px).
#[derive(Debug, Clone, Copy)]
pub struct Pen {
    pub color: RGBColor,
    pub width: u32,
    pub dash: Option<(u32, u32)>,
}

pub const fn pen(color: RGBColor, width: u32, dash: Option<(u32, u32)>) -> Pen {
    Pen { color, width, dash }
}

/// What the legend panel lists.
#[derive(Debug, Clone, Copy)]
pub enum Key {
    Line(Pen),
    Fill(RGBAColor),
    Dot(RGBColor),
}

/// The drawing state of one plot: its notes and its legend.
#[derive(Debug)]
pub struct Canvas {
    pub notes: PlotNotes,
    pub keys: Vec<(String, Key)>,
}

impl Canvas {
    pub fn key(&mut self, label: &str, k: Key) {
        if !label.is_empty() && !self.keys.iter().any(|(l, _)| l == label) {
            self.keys.push((label.to_owned(), k));
            self.notes.legend.push(label.to_owned());
        }
    }

    /// Draws runs of points with `p`, listing `label` once.
    pub fn lines<DB: DrawingBackend>(
        &mut self,
        chart: &mut Chart<'_, DB>,
        runs: Vec<Vec<(f64, f64)>>,
        p: Pen,
        label: &str,
    ) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let style = p.color.stroke_width(p.width);
        for run in runs {
            match p.dash {
                None => {
                    chart.draw_series(LineSeries::new(run, style)).map_err(e)?;
                }
                Some((dash, gap)) => {
                    chart.draw_series(DashedLineSeries::new(run, dash, gap, style)).map_err(e)?;
                }
            }
        }
        self.key(label, Key::Line(p));
        Ok(())
    }

    pub fn threshold<DB: DrawingBackend>(
        &mut self,
        chart: &mut Chart<'_, DB>,
        x: &Range<f64>,
        value: f64,
        p: Pen,
        label: String,
    ) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        self.lines(chart, vec![vec![(x.start, value), (x.end, value)]], p, &label)?;
        self.notes.thresholds.push((label, value));
        Ok(())
    }

    /// The legend panel: one row per entry, beside the data.
    pub fn draw_legend<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let row = 30;
        let mut y = 70;
        let font = (FONT, TEXT).into_font();
        for (label, k) in &self.keys {
            match k {
                Key::Line(p) => {
                    let style = p.color.stroke_width(p.width.max(2));
                    match p.dash {
                        None => area.draw(&PathElement::new(vec![(8, y), (48, y)], style)).map_err(e)?,
                        Some((d, g)) => {
                            let mut x = 8;
                            while x < 48 {
                                let x1 = (x + d as i32).min(48);
                                area.draw(&PathElement::new(vec![(x, y), (x1, y)], style)).map_err(e)?;
                                x = x1 + g as i32;
                            }
                        }
                    }
                }
                Key::Fill(c) => area.draw(&Rectangle::new([(8, y - 9), (48, y + 9)], c.filled())).map_err(e)?,
                Key::Dot(c) => area.draw(&Circle::new((28, y), 5, c.filled())).map_err(e)?,
            }
            // Long labels wrap at the panel's width.
            let mut line = String::new();
            let mut lines = Vec::new();
            for word in label.split(' ') {
                if !line.is_empty() && line.chars().count() + word.chars().count() > 30 {
                    lines.push(std::mem::take(&mut line));
                }
                if !line.is_empty() {
                    line.push(' ');
                }
                line.push_str(word);
            }
            lines.push(line);
            for (i, l) in lines.iter().enumerate() {
                area.draw(&Text::new(l.clone(), (58, y - 9 + i as i32 * 20), font.clone())).map_err(e)?;
            }
            y += row + 20 * (lines.len() as i32 - 1);
        }
        Ok(())
    }
}

/// Where a plot comes from: the footer line and the PNG text chunks.
#[derive(Debug, Clone)]
pub struct Provenance {
    pub footer: String,
    pub source: String,
    pub software: String,
    pub comment: String,
}

impl Provenance {
    pub fn of(analysis: &Analysis) -> Provenance {
        let r = &analysis.report;
        let name = std::path::Path::new(&r.input.path)
            .file_name()
            .map_or_else(|| r.input.path.clone(), |n| n.to_string_lossy().into_owned());
        Provenance {
            // Drawn as text: a control character would draw as a box, or act in an SVG reader.
            footer: format!(
                "{} · sha256 {} · {} · report {}",
                alc_core::escape::terminal(&name),
                &r.input.sha256[..r.input.sha256.len().min(12)],
                r.tool,
                r.report_version
            ),
            source: r.input.path.clone(),
            software: r.tool.clone(),
            comment: format!("input sha256 {}; report format {}", r.input.sha256, r.report_version),
        }
    }
}

/// Lays a plot out on `root`: the data area left, the legend panel right, the footer below.
pub fn lay_out<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &PlotSpec,
    fig: &impl Figure,
    cv: &mut Canvas,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let (w, h) = (spec.width, spec.height);
    root.fill(&WHITE).map_err(e)?;
    let (main, foot) = root.split_vertically(h - 30);
    let (data, panel) = main.split_horizontally(w - LEGEND_PANEL_PX);
    fig.draw(&data, cv)?;
    cv.draw_legend(&panel)?;
    foot.draw(&Text::new(cv.notes.footer.clone(), (12, 6), (FONT, TEXT).into_font().color(&GREY))).map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

pub fn render_analysis(
    analysis: &Analysis,
    spec: &PlotSpec,
    fig: &impl Figure,
    svg: bool,
) -> Result<Plot, ReportError> {
    render_with(&Provenance::of(analysis), spec, fig, svg)
}

/// Renders into an RGB buffer and encodes it as PNG with the provenance in its text chunks;
/// with `svg`, draws the same figure as SVG too (the provenance in its `<desc>`).
pub fn render_with(prov: &Provenance, spec: &PlotSpec, fig: &impl Figure, svg: bool) -> Result<Plot, ReportError> {
    register_font();
    let err = |source| ReportError::Plot { name: spec.file, source };
    let (w, h) = (spec.width, spec.height);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let fresh = || Canvas {
        notes: PlotNotes { min_font_px: TEXT, footer: prov.footer.clone(), ..Default::default() },
        keys: Vec::new(),
    };
    let mut canvas = fresh();
    lay_out(&BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(), spec, fig, &mut canvas).map_err(err)?;
    let svg_text = if svg {
        let mut text = String::new();
        lay_out(&SVGBackend::with_string(&mut text, (w, h)).into_drawing_area(), spec, fig, &mut fresh())
            .map_err(err)?;
        let desc = format!(
            "<desc>{}; {}; {}</desc>",
            alc_core::escape::xml(&prov.source),
            alc_core::escape::xml(&prov.software),
            alc_core::escape::xml(&prov.comment)
        );
        Some(match text.find('>') {
            Some(i) => format!("{}{desc}{}", &text[..=i], &text[i + 1..]),
            None => text,
        })
    } else {
        None
    };
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        // tEXt is Latin-1 without control characters: the title (σ) goes in an iTXt chunk;
        // controls become visible escapes, other characters '?'.
        let latin1 = |s: &str| {
            alc_core::escape::terminal(s).chars().map(|c| if u32::from(c) < 256 { c } else { '?' }).collect::<String>()
        };
        enc.add_itxt_chunk("Title".to_owned(), spec.title.to_owned()).map_err(e).map_err(err)?;
        for (k, v) in
            [("Source", prov.source.clone()), ("Software", prov.software.clone()), ("Comment", prov.comment.clone())]
        {
            enc.add_text_chunk(k.to_owned(), latin1(&v)).map_err(e).map_err(err)?;
        }
        let mut writer = enc.write_header().map_err(e).map_err(err)?;
        writer.write_image_data(&buf).map_err(e).map_err(err)?;
    }
    Ok(Plot { spec: *spec, png: png_bytes, svg: svg_text, notes: canvas.notes })
}

/// Splits a series into runs of finite points (gaps where a value is missing).
pub fn runs(points: impl IntoIterator<Item = (f64, Option<f64>)>) -> Vec<Vec<(f64, f64)>> {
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
pub fn span(values: impl IntoIterator<Item = f64>, margin: f64, fallback: Range<f64>) -> Range<f64> {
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

pub fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: Range<f64>,
    y: Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, DB>, DrawError>
where
    DB::ErrorType: 'static,
{
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(52)
        .y_label_area_size(76)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, TEXT))
        .axis_desc_style((FONT, TEXT))
        .max_light_lines(2)
        .draw()
        .map_err(e)?;
    Ok(c)
}
