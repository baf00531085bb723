//! The plots an assessor accepts: checked on what each plot drew ([`PlotNotes`]) against the
//! report — the ground-truth band spans the true attack interval at full height, every window
//! is shaded in every time plot, every threshold the analysis used is drawn, a marker sits at
//! each drawn pipeline's first departure — and on the PNGs (documented sizes, provenance in the
//! text chunks).

use alc_analyze::{AnalyzeConfig, Pipeline, analyze};
use alc_report::plots::{self, Plot, render_all};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/sim").join(name)
}

fn plot<'a>(all: &'a [Plot], file: &str) -> &'a Plot {
    all.iter().find(|p| p.spec.file == file).unwrap_or_else(|| panic!("{file} rendered"))
}

#[test]
fn time_plots_mark_the_truth_the_windows_the_thresholds_and_the_departures() {
    let named = |n: &str| Pipeline::from_name(n).expect("registered");
    let mut cfg = AnalyzeConfig { variants: vec![named("hold-best")], ..AnalyzeConfig::default() };
    cfg.detector.enter_sigma_m = Some(0.4);
    cfg.mitigation.sigma_trigger_m = Some(0.45);
    let a = analyze(&fixture("straight-drp-left.mcap"), &cfg, &alc_analyze::RunOptions::default(), &mut |_| {})
        .expect("analyses");
    let r = &a.report;
    let all = render_all(&a).expect("renders");
    let t0 = r.input.start_time_ns.expect("start");
    let truth: Vec<(f64, f64)> = r
        .detection
        .as_ref()
        .expect("ground truth")
        .true_attack_intervals
        .iter()
        .map(|(s, e)| (s.secs_since(t0), e.secs_since(t0)))
        .collect();
    let windows: Vec<(f64, f64)> =
        r.attack_windows.iter().map(|w| (w.start_time_ns.secs_since(t0), w.end_time_ns.secs_since(t0))).collect();
    assert!(!truth.is_empty() && !windows.is_empty());
    // Who departs, and when: the logged drive, the OpenPilot and mitigated replays; hold-best stays.
    let mut departs: Vec<(String, f64)> = Vec::new();
    if let Some(t) = r.pipelines.logged.as_ref().and_then(|m| m.first_departure_time_ns) {
        departs.push(("first departure: logged".into(), t.secs_since(t0)));
    }
    for p in ["openpilot", "mitigated", "hold-best"] {
        if let Some(t) = r.pipelines.replay(named(p)).and_then(|m| m.drive.first_departure_time_ns) {
            departs.push((format!("first departure: {p}"), t.secs_since(t0)));
        }
    }
    assert_eq!(departs.len(), 3, "{departs:?}");
    for file in ["confidence.png", "uncertainty_time.png", "deviation.png"] {
        let n = &plot(&all, file).notes;
        assert!(n.x_axis.contains(&"time (s)"), "{file}: {:?}", n.x_axis);
        let bands = |what: &str| -> Vec<(f64, f64)> {
            n.bands.iter().filter(|b| b.what == what && b.full_height).map(|b| (b.from_s, b.to_s)).collect()
        };
        assert_eq!(
            bands("ground truth attack"),
            truth,
            "{file}: the band spans the ground-truth interval, full height"
        );
        assert_eq!(bands("attack window"), windows, "{file}");
        let mut markers = n.markers.clone();
        markers.sort_by(|a, b| a.0.cmp(&b.0));
        let mut want = departs.clone();
        want.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(markers, want, "{file}: a marker at each first departure");
        assert!(n.min_font_px >= plots::MIN_TEXT_PX && !n.legend.is_empty());
        assert!(
            n.footer.contains("straight-drp-left.mcap")
                && n.footer.contains(&r.input.sha256[..12])
                && n.footer.contains("alc-forensics"),
            "{}",
            n.footer
        );
    }
    let has = |file: &str, value: f64| plot(&all, file).notes.thresholds.iter().any(|(_, v)| (v - value).abs() < 1e-12);
    let det = &r.config.detector;
    for v in [det.enter_confidence, det.exit_confidence, r.config.mitigation.conf_threshold] {
        assert!(
            has("confidence.png", v),
            "confidence threshold {v}: {:?}",
            plot(&all, "confidence.png").notes.thresholds
        );
    }
    for v in [0.4, 0.45] {
        assert!(
            has("uncertainty_time.png", v),
            "σ threshold {v}: {:?}",
            plot(&all, "uncertainty_time.png").notes.thresholds
        );
    }
    let thr = r.reference.departure_threshold_m;
    assert!(has("deviation.png", thr) && has("deviation.png", -thr));
    assert!(plot(&all, "deviation.png").notes.x_axis.contains(&"distance (m)"), "distance in a second panel");
    // The true lane lines beside the predicted ones, the ground truth being in the log.
    assert!(plot(&all, "bounded_lanes.png").notes.thresholds.iter().any(|(l, _)| l == "true left line"));
    assert!(
        plot(&all, "bounded_lanes.png").notes.legend.iter().any(|l| l.contains("bound"))
            && plot(&all, "bounded_lanes.png").notes.legend.iter().any(|l| l.contains("predicted"))
    );
}

#[test]
fn pngs_have_the_documented_sizes_and_carry_their_provenance() {
    let a = analyze(
        &fixture("curved-benign.mcap"),
        &AnalyzeConfig { variants: vec![], ..AnalyzeConfig::default() },
        &alc_analyze::RunOptions::default(),
        &mut |_| {},
    )
    .expect("analyses");
    let all = render_all(&a).expect("renders");
    assert_eq!(all.len(), plots::PLOTS.len());
    for p in &all {
        let reader = png::Decoder::new(std::io::Cursor::new(p.png.clone())).read_info().expect("a valid PNG");
        let info = reader.info();
        assert_eq!((info.width, info.height), (p.spec.width, p.spec.height), "{}", p.spec.file);
        let text: Vec<(String, String)> =
            info.uncompressed_latin1_text.iter().map(|t| (t.keyword.clone(), t.text.clone())).collect();
        let get = |k: &str| text.iter().find(|(kk, _)| kk == k).map(|(_, v)| v.clone()).unwrap_or_default();
        assert!(get("Software").starts_with("alc-forensics"), "{text:?}");
        assert!(
            get("Source").ends_with("curved-benign.mcap") && get("Comment").contains(&a.report.input.sha256),
            "{text:?}"
        );
        // No attack in a benign drive: no band, no departure marker.
        assert!(p.notes.bands.is_empty() && p.notes.markers.is_empty(), "{}: {:?}", p.spec.file, p.notes);
    }
}

#[test]
fn svgs_are_the_same_figures_at_the_documented_sizes() {
    let a = analyze(
        &fixture("straight-drp-left.mcap"),
        &AnalyzeConfig { variants: vec![], ..AnalyzeConfig::default() },
        &alc_analyze::RunOptions::default(),
        &mut |_| {},
    )
    .expect("analyses");
    let png_only = render_all(&a).expect("renders");
    let both = plots::render_all_as(&a, true).expect("renders");
    for (p, q) in png_only.iter().zip(&both) {
        assert!(p.svg.is_none());
        assert_eq!(p.png, q.png, "{}: the PNG does not change with the SVG", p.spec.file);
        assert_eq!(p.notes, q.notes);
        let svg = q.svg.as_deref().expect("an SVG");
        let head = &svg[..svg.find('>').expect("a root element")];
        assert!(
            head.starts_with("<svg")
                && head.contains(&format!("width=\"{}\"", q.spec.width))
                && head.contains(&format!("height=\"{}\"", q.spec.height)),
            "{}: {head}",
            q.spec.file
        );
        assert!(
            svg.contains(&format!("<desc>{}", a.report.input.path)) && svg.contains(&a.report.input.sha256),
            "{}: provenance",
            q.spec.file
        );
        assert!(svg.trim_end().ends_with("</svg>"));
    }
}
