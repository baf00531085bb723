//! The audit's summary outputs: the schema of `summary.json` in sync with its type, the fleet
//! figure drawing every departure of every log.

use alc_analyze::AnalyzeConfig;
use alc_audit::{AUDIT_SUMMARY, AuditOptions, audit_case, summarise, write_summary};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    // At run time: a binary built in another clone sharing the target dir keeps that clone's
    // compile-time path (and `ALC_UPDATE_SCHEMAS=1` would write there).
    let dir =
        std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    Path::new(&dir).join("../..")
}

fn fixture(name: &str) -> PathBuf {
    repo().join("fixtures/sim").join(name)
}

#[test]
fn the_summary_schema_matches_its_type() {
    let rel = format!("schemas/{}", AUDIT_SUMMARY.schema_file);
    let text = alc_report::contract::schema_of(AUDIT_SUMMARY);
    let path = repo().join(&rel);
    if std::env::var_os("ALC_UPDATE_SCHEMAS").is_some() {
        std::fs::write(&path, &text).expect("writes");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(committed == text, "{rel} is out of date; regenerate with ALC_UPDATE_SCHEMAS=1 cargo test -p alc_audit");
}

#[test]
fn the_fleet_figure_marks_every_departure_of_every_log() {
    let logs = [fixture("straight-benign.mcap"), fixture("straight-drp-left.mcap")];
    let dir = tempfile::tempdir().expect("tempdir");
    let mut opts = AuditOptions::new(AnalyzeConfig::default());
    opts.outputs =
        alc_report::OutputOptions { plots: false, parquet: false, html: false, annotated: None, ..Default::default() };
    let names = alc_audit::folder_names(&logs);
    let cases = logs.iter().zip(&names).map(|(l, n)| audit_case(l, n, dir.path(), &opts, &mut |_| {})).collect();
    let s = summarise(cases, Vec::new(), &opts);
    let files = write_summary(&s, dir.path()).expect("writes");
    assert!(files.contains(&dir.path().join("fleet.png")));
    let p = alc_audit::fleet(&s).expect("renders");
    let reader = png::Decoder::new(std::io::Cursor::new(p.png.clone())).read_info().expect("a valid PNG");
    assert_eq!((reader.info().width, reader.info().height), (alc_audit::FLEET.width, alc_audit::FLEET.height));
    // One marker per drive that left its lane: the attacked log's logged drive, OpenPilot and
    // mitigated replays; its best variant and the benign log's drives stay in.
    let departed: usize = s
        .cases
        .iter()
        .map(|c| {
            [c.logged_departure, c.openpilot_departure, c.mitigated_departure, c.best_departure]
                .iter()
                .filter(|d| **d == Some(true))
                .count()
        })
        .sum();
    assert_eq!(p.notes.markers.len(), departed, "{:?}", p.notes.markers);
    assert_eq!(departed, 3);
    assert!(p.notes.markers.iter().all(|(m, x)| m.contains("straight-drp-left") && *x == 1.0), "{:?}", p.notes.markers);
    let md = std::fs::read_to_string(dir.path().join("summary.md")).expect("summary.md");
    assert!(md.contains("(fleet.png)"));
}
