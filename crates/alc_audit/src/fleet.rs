//! The audit's fleet figure (`fleet.png`, in summary.md), drawn with the report's plotting
//! toolkit.

use crate::case::AuditCase;
use crate::summary::AuditSummary;
use alc_report::plots::draw::*;
use alc_report::plots::{Plot, PlotSpec};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The audit's fleet figure.
pub const FLEET: PlotSpec = PlotSpec {
    file: "fleet.png",
    width: 1400,
    height: 820,
    title: "Fleet: per-log minimum confidence and maximum deviation per pipeline",
};

/// The fleet figure of an audit: per log, the minimum confidence (top) and the max |deviation|
/// of the logged drive, the OpenPilot replay, the paper's method and the best variant
/// (bottom), a filled marker where that drive left its lane, a hollow one where it stayed.
pub fn fleet(s: &AuditSummary) -> Result<Plot, alc_report::ReportError> {
    fleet_as(s, false)
}

/// The fleet figure, with its SVG when `svg`.
pub fn fleet_as(s: &AuditSummary, svg: bool) -> Result<Plot, alc_report::ReportError> {
    let prov = Provenance {
        footer: format!("audit of {} logs · {}", s.logs, s.tool),
        source: format!("{} logs", s.logs),
        software: s.tool.clone(),
        comment: format!("{} ok, {} failed, {} errors", s.ok, s.failed, s.errors),
    };
    render_with(&prov, &FLEET, &Fleet(s), svg)
}

struct Fleet<'a>(&'a AuditSummary);

impl Figure for Fleet<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, cv: &mut Canvas) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let s = self.0;
        let n = s.cases.len().max(1) as f64;
        let x = -0.5..(n - 0.5);
        let name = |i: usize| {
            s.cases.get(i).map_or_else(String::new, |c| {
                std::path::Path::new(&c.log)
                    .file_stem()
                    .map_or_else(|| c.log.clone(), |f| f.to_string_lossy().into_owned())
            })
        };
        let (top, bottom) = root.split_vertically((FLEET.height - 30) * 40 / 100);
        cv.notes.x_axis.push("log");
        let label_x =
            |v: &f64| if (v - v.round()).abs() < 1e-9 && *v >= 0.0 { name(v.round() as usize) } else { String::new() };
        let mut c1 = ChartBuilder::on(&top)
            .caption("Minimum confidence per log", (FONT, CAPTION))
            .margin(14)
            .x_label_area_size(30)
            .y_label_area_size(76)
            .build_cartesian_2d(x.clone(), 0.0..1.05)
            .map_err(e)?;
        c1.configure_mesh()
            .x_labels(s.cases.len().max(1))
            .x_label_formatter(&label_x)
            .y_desc("min confidence")
            .label_style((FONT, TEXT))
            .axis_desc_style((FONT, TEXT))
            .draw()
            .map_err(e)?;
        c1.draw_series(
            s.cases
                .iter()
                .enumerate()
                .filter_map(|(i, c)| c.min_confidence.map(|m| Circle::new((i as f64, m), 7, OI_PURPLE.filled()))),
        )
        .map_err(e)?;
        cv.key("minimum confidence (top)", Key::Dot(OI_PURPLE));
        let devs: Vec<f64> = s
            .cases
            .iter()
            .flat_map(|c| {
                [
                    c.logged_max_abs_deviation_m,
                    c.openpilot_max_abs_deviation_m,
                    c.mitigated_max_abs_deviation_m,
                    c.best_max_abs_deviation_m,
                ]
            })
            .flatten()
            .collect();
        let y = 0.0..span(devs, 0.08, 0.0..1.0).end.max(1.0);
        let mut c2 = ChartBuilder::on(&bottom)
            .caption("Maximum |deviation| per log and pipeline (filled: left the lane)", (FONT, CAPTION))
            .margin(14)
            .x_label_area_size(52)
            .y_label_area_size(76)
            .build_cartesian_2d(x, y)
            .map_err(e)?;
        c2.configure_mesh()
            .x_labels(s.cases.len().max(1))
            .x_label_formatter(&label_x)
            .y_desc("max |deviation| (m)")
            .label_style((FONT, TEXT))
            .axis_desc_style((FONT, TEXT))
            .draw()
            .map_err(e)?;
        type Get = fn(&AuditCase) -> (Option<f64>, Option<bool>);
        let series: [(&str, RGBColor, f64, Get); 4] = [
            ("logged drive", OI_BLACK, -0.24, |c| (c.logged_max_abs_deviation_m, c.logged_departure)),
            ("openpilot replay", OI_VERMILLION, -0.08, |c| (c.openpilot_max_abs_deviation_m, c.openpilot_departure)),
            ("mitigated replay (the paper's method)", OI_BLUE, 0.08, |c| {
                (c.mitigated_max_abs_deviation_m, c.mitigated_departure)
            }),
            ("best variant", OI_GREEN, 0.24, |c| (c.best_max_abs_deviation_m, c.best_departure)),
        ];
        for (label, color, dx, get) in series {
            for (i, c) in s.cases.iter().enumerate() {
                let (Some(d), departs) = get(c) else { continue };
                let at = (i as f64 + dx, d);
                if departs == Some(true) {
                    c2.draw_series(std::iter::once(TriangleMarker::new(at, 9, color.filled()))).map_err(e)?;
                    cv.notes.markers.push((format!("departure: {label}: {}", name(i)), i as f64));
                } else {
                    c2.draw_series(std::iter::once(Circle::new(at, 7, color.stroke_width(2)))).map_err(e)?;
                }
            }
            cv.key(label, Key::Dot(color));
        }
        cv.key("▲ filled: left the lane; ○ stayed in it", Key::Line(pen(GREY, 1, None)));
        Ok(())
    }
}
