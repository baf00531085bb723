//! The analysis outputs: schema and column docs in sync with the types, the Parquet table
//! readable and consistent with the report, the plots valid PNGs of the documented sizes, the
//! HTML self-contained, everything identical across runs.

use alc_analyze::{AnalyzeConfig, Pipeline, Report, analyze};
use alc_report::table::{declared_columns, dtype_of, frames_doc, read_parquet};
use alc_report::{OutputOptions, plots, report_json, report_schema, write_outputs};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    // At run time: a binary built in another clone sharing the target dir keeps that clone's
    // compile-time path (and `ALC_UPDATE_SCHEMAS=1` would write there).
    let dir =
        std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    Path::new(&dir).join("../..")
}

/// Compares a committed generated file with its generator; `ALC_UPDATE_SCHEMAS=1` rewrites it.
fn check_generated(rel: &str, text: &str) {
    let path = repo().join(rel);
    if std::env::var_os("ALC_UPDATE_SCHEMAS").is_some() {
        std::fs::write(&path, text).expect("writes");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(committed == text, "{rel} is out of date; regenerate with ALC_UPDATE_SCHEMAS=1 cargo test -p alc_report");
}

#[test]
fn report_schema_and_column_docs_match_the_types() {
    // Every format's schema, report.schema.json among them.
    for f in alc_report::contract::ALL {
        check_generated(&format!("schemas/{}", f.schema_file), &alc_report::contract::schema_of(f));
    }
    check_generated("schemas/frames.md", &frames_doc());
    let schema: serde_json::Value = serde_json::from_str(&report_schema()).expect("JSON");
    let required: Vec<&str> =
        schema["required"].as_array().expect("required").iter().filter_map(|v| v.as_str()).collect();
    for key in ["report_version", "input", "config", "diagnostics", "attack_windows", "pipelines"] {
        assert!(required.contains(&key), "{key} is required by the schema");
    }
}

fn fixture(name: &str) -> PathBuf {
    repo().join("fixtures/sim").join(name)
}

fn config() -> AnalyzeConfig {
    let named = |n: &str| Pipeline::from_name(n).expect("registered");
    AnalyzeConfig { variants: vec![named("no-cache"), named("hold-best")], ..AnalyzeConfig::default() }
}

#[test]
fn outputs_are_complete_consistent_and_deterministic() {
    let log = fixture("straight-drp-left.mcap");
    let a = analyze(&log, &config(), &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let dir = tempfile::tempdir().expect("tempdir");
    let written =
        write_outputs(&a, dir.path(), OutputOptions::default(), &alc_analyze::RunOptions::default()).expect("writes");
    for f in ["report.json", "frames.parquet", "report.md", "report.html"] {
        assert!(written.files.contains(&dir.path().join(f)), "{f} written");
    }

    // report.json reads back into the typed report, which writes the same text (its floats
    // are written at 15 significant digits, so the reading is the written report's).
    let text = std::fs::read_to_string(dir.path().join("report.json")).expect("reads");
    let back: Report = serde_json::from_str(&text).expect("report.json parses as a Report");
    assert_eq!(report_json(&back).expect("json"), text);
    assert_eq!(back.pipelines.replays.len(), a.report.pipelines.replays.len());
    assert_eq!(back.report_version, alc_analyze::REPORT_VERSION);
    assert_eq!(back.input.sha256.len(), 64);

    // frames.parquet: the declared columns with the declared types, one row per frame, and
    // the same maxima as the report.
    let df = read_parquet(&dir.path().join("frames.parquet")).expect("reads back");
    assert_eq!(df.height(), a.rows.len());
    assert_eq!(df.height() as u64, a.report.perception.frames);
    // Its metadata says what wrote it, from which input, on which clock.
    let file = std::fs::File::open(dir.path().join("frames.parquet")).expect("opens");
    let mut reader = <polars::prelude::ParquetReader<_> as polars::prelude::SerReader<_>>::new(file);
    let meta = reader.get_metadata().expect("metadata").clone();
    let kv: std::collections::BTreeMap<String, String> = meta
        .key_value_metadata()
        .iter()
        .flatten()
        .filter_map(|k| k.value.clone().map(|v| (k.key.clone(), v)))
        .collect();
    assert_eq!(kv.get("alc_forensics.input_sha256"), Some(&a.report.input.sha256), "{kv:?}");
    assert_eq!(kv.get("alc_forensics.report_version").map(String::as_str), Some(alc_analyze::REPORT_VERSION));
    assert!(
        kv.get("alc_forensics.tool").is_some_and(|t| t.starts_with("alc-forensics "))
            && kv.get("alc_forensics.clock").is_some_and(|c| c.contains("Unix epoch")),
        "{kv:?}"
    );
    let declared = declared_columns(&a.pipelines);
    let names: Vec<String> = df.get_column_names().iter().map(|n| n.to_string()).collect();
    assert_eq!(names, declared.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>());
    for (name, ty) in &declared {
        assert_eq!(df.column(name).expect("column").dtype(), &dtype_of(*ty), "{name}");
    }
    let floats = |col: &str| -> Vec<f64> {
        let ca = df.column(col).expect("column").f64().expect("f64").clone();
        (0..ca.len()).filter_map(|i| ca.get(i)).collect()
    };
    let max_abs = |col: &str| floats(col).into_iter().map(f64::abs).fold(0.0, f64::max);
    let r = &a.report.pipelines;
    let close = |x: f64, y: Option<f64>| (x - y.expect("metric")).abs() < 1e-12;
    for m in &r.replays {
        // The column carries the pipeline's own name (`hold-best.deviation_m`).
        assert!(close(max_abs(&format!("{}.deviation_m", m.pipeline)), m.drive.max_abs_deviation_m), "{}", m.pipeline);
    }
    assert!(names.contains(&"hold-best.deviation_m".to_owned()));
    // The per-frame criticality columns carry the report's figures: the smallest TTLC over
    // the frames inside the lane, and the frames outside it (20 Hz frames, 0.05 s each).
    let opt = |col: &str| -> Vec<Option<f64>> {
        let ca = df.column(col).expect("column").f64().expect("f64").clone();
        (0..ca.len()).map(|i| ca.get(i)).collect()
    };
    let threshold = a.report.reference.departure_threshold_m;
    for m in &r.replays {
        let (ttlc, dev) = (opt(&format!("{}.ttlc_s", m.pipeline)), opt(&format!("{}.deviation_m", m.pipeline)));
        let inside_min = ttlc
            .iter()
            .zip(&dev)
            .filter_map(|(t, d)| t.filter(|_| d.is_some_and(|d| d.abs() <= threshold)))
            .fold(None, |acc: Option<f64>, t| Some(acc.map_or(t, |a| a.min(t))));
        assert_eq!(inside_min, m.drive.criticality.min_ttlc_s, "{}", m.pipeline);
        let outside = dev.iter().skip(1).filter(|d| d.is_some_and(|d| d.abs() > threshold)).count() as f64 * 0.05;
        assert!(
            (outside - m.drive.criticality.time_outside_lane_s.expect("a centre")).abs() < 1e-6,
            "{}: {outside}",
            m.pipeline
        );
        assert_eq!(m.drive.lane_departure, outside > 0.0);
        let accel =
            opt(&format!("{}.lateral_accel_mps2", m.pipeline)).into_iter().flatten().map(f64::abs).fold(0.0, f64::max);
        assert!((accel - m.drive.criticality.max_abs_lateral_accel_mps2.expect("moves")).abs() < 1e-12);
    }
    assert!(close(max_abs("logged_deviation_m"), r.logged.as_ref().and_then(|m| m.max_abs_deviation_m)));
    let min_conf = floats("confidence").into_iter().fold(1.0, f64::min);
    assert!((min_conf - a.report.perception.confidence.expect("stats").min).abs() < 1e-12);
    let windows = df.column("attack_window").expect("column").u32().expect("u32").clone();
    let in_window = (0..windows.len()).filter(|&i| windows.get(i).is_some()).count() as u64;
    assert_eq!(in_window, a.report.attack_windows.iter().map(|w| w.frames).sum::<u64>());

    // Plots: valid PNGs of the documented sizes.
    for spec in plots::PLOTS.iter().map(|p| p.spec) {
        let bytes = std::fs::read(dir.path().join("plots").join(spec.file)).expect("plot written");
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let reader = decoder.read_info().expect("a valid PNG");
        let info = reader.info();
        assert_eq!((info.width, info.height), (spec.width, spec.height), "{}", spec.file);
    }

    // The HTML is self-contained; the Markdown links the plots.
    let html = std::fs::read_to_string(dir.path().join("report.html")).expect("reads");
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), plots::PLOTS.len());
    assert!(!html.contains("src=\"plots/") && !html.contains("http://") && !html.contains("https://"));
    let md = std::fs::read_to_string(dir.path().join("report.md")).expect("reads");
    for spec in plots::PLOTS.iter().map(|p| p.spec) {
        assert!(md.contains(&format!("(plots/{})", spec.file)), "{}", spec.file);
    }
    assert!(md.contains("hold-best") && md.contains("attack window"));

    // Determinism: a second run gives byte-identical outputs.
    let again = analyze(&log, &config(), &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let dir2 = tempfile::tempdir().expect("tempdir");
    write_outputs(&again, dir2.path(), OutputOptions::default(), &alc_analyze::RunOptions::default()).expect("writes");
    assert_eq!(report_json(&again.report).expect("json"), text);
    // The reports name their own directory in the reproduce command; otherwise the same.
    for f in ["report.md", "report.html"] {
        let text = |d: &Path| {
            std::fs::read_to_string(d.join(f)).expect("reads").replace(&d.to_string_lossy().into_owned(), "DIR")
        };
        assert_eq!(text(dir.path()), text(dir2.path()), "{f} differs between runs");
    }
    for f in ["config.toml", "frames.parquet", "plots/deviation.png", "plots/bounded_lanes.png", "annotated.mcap"] {
        assert!(
            std::fs::read(dir.path().join(f)).expect("reads") == std::fs::read(dir2.path().join(f)).expect("reads"),
            "{f} differs between runs"
        );
    }
}

#[test]
fn outputs_can_be_limited() {
    let a = analyze(
        &fixture("straight-benign.mcap"),
        &AnalyzeConfig { variants: vec![], ..AnalyzeConfig::default() },
        &alc_analyze::RunOptions::default(),
        &mut |_| {},
    )
    .expect("analyses");
    let dir = tempfile::tempdir().expect("tempdir");
    write_outputs(
        &a,
        dir.path(),
        OutputOptions { plots: false, parquet: false, markdown: true, html: false, svg: false, annotated: None },
        &alc_analyze::RunOptions::default(),
    )
    .expect("writes");
    assert!(dir.path().join("report.json").exists() && dir.path().join("report.md").exists());
    assert!(
        !dir.path().join("plots").exists()
            && !dir.path().join("frames.parquet").exists()
            && !dir.path().join("report.html").exists()
            && !dir.path().join("annotated.mcap").exists()
    );
    let md = std::fs::read_to_string(dir.path().join("report.md")).expect("reads");
    assert!(md.contains("No attack window"));
    assert!(!md.contains("](plots/"));
}
