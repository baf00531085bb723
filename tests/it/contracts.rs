//! The machine contracts: every JSON output validates against its closed, versioned schema
//! (checked with the third-party `jsonschema` package), carries its format name and version,
//! seconds beside every nanosecond time and no float noise; misspelt fields and out-of-range
//! values are rejected by the schemas.

use crate::common::{bin, python, repo_root, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn validate(schema: &str, docs: &[PathBuf], invalid: bool) -> String {
    let mut cmd = std::process::Command::new(python());
    cmd.arg(repo_root().join("tests/interop/validate_json.py")).arg(repo_root().join("schemas").join(schema));
    if invalid {
        cmd.arg("--invalid");
    }
    let o = cmd.args(docs).output().expect("python runs");
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{schema}: {text}");
    text
}

fn stdout_to(path: &Path, args: &[&str]) -> PathBuf {
    let o = bin().current_dir(repo_root()).args(args).output().expect("runs");
    assert!(o.status.success() || o.status.code() == Some(1), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(path, &o.stdout).expect("writes");
    path.to_owned()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("reads")).expect("JSON")
}

#[test]
fn every_json_output_validates_against_its_schema() {
    let dir = scratch("contracts");
    let run = dir.join("run");
    let analyze = stdout_to(
        &dir.join("analyze.json"),
        &[
            "analyze",
            "fixtures/sim/straight-drp-left.mcap",
            "--quiet",
            "--json",
            "--no-plots",
            "--no-html",
            "-o",
            run.to_str().expect("utf8"),
        ],
    );
    let inspect: Vec<PathBuf> =
        ["fixtures/sim/straight-drp-left.mcap", "fixtures/sim/curved-drp-right.mcap", "fixtures/interop/cdr.mcap"]
            .iter()
            .enumerate()
            .map(|(i, log)| stdout_to(&dir.join(format!("inspect-{i}.json")), &["inspect", "--json", log]))
            .collect();
    let simulate = stdout_to(
        &dir.join("simulate.json"),
        &["simulate", "--duration-s", "1", "--json", "-o", dir.join("s.mcap").to_str().expect("utf8")],
    );
    let audit_out = dir.join("audit");
    let audit = stdout_to(
        &dir.join("audit.json"),
        &[
            "audit",
            "fixtures/sim/straight-benign.mcap",
            "fixtures/sim/straight-drp-left.mcap",
            "--quiet",
            "--json",
            "--no-plots",
            "--no-html",
            "--fail-on",
            "attack",
            "--fail-if",
            "ttlc<1",
            "-o",
            audit_out.to_str().expect("utf8"),
        ],
    );
    // Fresh outputs and every committed example.
    let mut reports = vec![run.join("report.json"), audit_out.join("straight-drp-left/report.json")];
    for e in std::fs::read_dir(repo_root().join("reports")).expect("reports/") {
        let p = e.expect("entry").path().join("report.json");
        if p.is_file() {
            reports.push(p);
        }
    }
    assert!(reports.len() >= 10, "{reports:?}");
    validate("report.schema.json", &reports, false);
    validate("analyze-summary.schema.json", std::slice::from_ref(&analyze), false);
    validate("inspect.schema.json", &inspect, false);
    validate("simulate-summary.schema.json", std::slice::from_ref(&simulate), false);
    validate(
        "summary.schema.json",
        &[audit.clone(), audit_out.join("summary.json"), repo_root().join("reports/summary.json")],
        false,
    );
    // Each names its format and version, and the report's version is the report's.
    for (doc, name) in [
        (&reports[0], "alc-forensics.report"),
        (&analyze, "alc-forensics.analyze-summary"),
        (&inspect[0], "alc-forensics.inspect"),
        (&simulate, "alc-forensics.simulate-summary"),
        (&audit, "alc-forensics.audit-summary"),
    ] {
        let v = json(doc);
        assert_eq!(v["format_name"], name, "{}", doc.display());
        assert!(v["format_version"].as_str().is_some_and(|s| !s.is_empty()));
    }
    let r = json(&reports[0]);
    assert_eq!(r["format_version"], r["report_version"]);
    // Seconds beside nanoseconds, from the start of the log.
    let w = &r["attack_windows"][0];
    let t0 = r["input"]["start_time_ns"].as_i64().expect("start");
    assert!(
        (w["start_time_s"].as_f64().expect("seconds") - (w["start_time_ns"].as_i64().expect("ns") - t0) as f64 / 1e9)
            .abs()
            < 1e-9
    );
}

#[test]
fn the_schemas_reject_misspelt_fields_and_out_of_range_values() {
    let dir = scratch("contracts-negative");
    let report = json(&repo_root().join("reports/straight-drp-left/report.json"));
    let summary = json(&repo_root().join("reports/summary.json"));
    let mutate = |name: &str, base: &Value, f: &dyn Fn(&mut Value)| {
        let mut v = base.clone();
        f(&mut v);
        let p = dir.join(format!("{name}.json"));
        std::fs::write(&p, serde_json::to_string(&v).expect("JSON")).expect("writes");
        p
    };
    let bad_reports = [
        mutate("misspelt-top", &report, &|v| {
            v["atack_windows"] = Value::Array(vec![]);
        }),
        mutate("misspelt-nested", &report, &|v| {
            v["attack_windows"][0]["min_confidnce"] = 0.5.into();
        }),
        mutate("banana-version", &report, &|v| v["report_version"] = "banana".into()),
        mutate("future-format", &report, &|v| v["format_version"] = "9.9".into()),
        mutate("confidence-7", &report, &|v| v["attack_windows"][0]["min_confidence"] = 7.into()),
        mutate("threshold-negative", &report, &|v| v["config"]["detector"]["enter_confidence"] = (-0.1).into()),
        mutate("recall-over-1", &report, &|v| v["detection"]["frame_recall"] = 1.5.into()),
        mutate("wrong-format", &report, &|v| v["format_name"] = "alc-forensics.inspect".into()),
    ];
    let out = validate("report.schema.json", &bad_reports, true);
    assert_eq!(out.matches("rejected as expected").count(), bad_reports.len(), "{out}");
    let bad_summaries = [
        mutate("summary-misspelt", &summary, &|v| v["cases"][0]["stauts"] = "ok".into()),
        mutate("summary-status", &summary, &|v| v["cases"][0]["status"] = "fine".into()),
        mutate("summary-policy", &summary, &|v| v["fail_on"] = serde_json::json!(["everything"])),
    ];
    let out = validate("summary.schema.json", &bad_summaries, true);
    assert_eq!(out.matches("rejected as expected").count(), bad_summaries.len(), "{out}");
}
