//! The report opens with its verdict and ends with the command that reproduces it: the
//! verdict's figures are the report's own, and the command rewrites every file byte for byte.

use crate::common::{bin, files_under, repo_root, scratch};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    files_under(dir)
        .into_iter()
        .map(|f| (f.to_string_lossy().into_owned(), std::fs::read(dir.join(&f)).expect("reads")))
        .collect()
}

fn section<'a>(md: &'a str, heading: &str) -> &'a str {
    let start = md.find(&format!("## {heading}\n")).unwrap_or_else(|| panic!("no {heading} section"));
    let rest = &md[start + heading.len() + 4..];
    &rest[..rest.find("\n## ").unwrap_or(rest.len())]
}

#[test]
fn the_verdict_comes_first_with_the_lead_time_and_every_pipelines_outcome() {
    let out = scratch("verdict").join("straight-drp-left");
    let o = bin()
        .current_dir(repo_root())
        .args([
            "analyze",
            "fixtures/sim/straight-drp-left.mcap",
            "--quiet",
            "--no-html",
            "--no-plots",
            "--no-annotated-mcap",
            "-o",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report.json")).expect("JSON");
    // The verdict is the first section.
    let first = md.find("\n## ").map(|i| &md[i + 4..]).unwrap_or_default();
    assert!(first.starts_with("Verdict\n"), "{}", &md[..300.min(md.len())]);
    let v = section(&md, "Verdict");
    // Detected, when (relative and UTC: the simulator's clock is the epoch), the lead time to
    // the departure: 1.40 s on this drive (the figure the issue quotes), from report.json.
    let t0 = r["input"]["start_time_ns"].as_i64().expect("start");
    let start = r["attack_windows"][0]["start_time_ns"].as_i64().expect("window");
    let dep = r["pipelines"]["logged"]["first_departure_time_ns"].as_i64().expect("departs");
    let lead = (dep - start) as f64 / 1e9;
    assert!((lead - 1.40).abs() < 1e-9, "{lead}");
    assert!(
        v.contains("**Attack detected: yes.**")
            && v.contains(&format!("{:.2} s (2023-11-14T22:13:2", (start - t0) as f64 / 1e9)),
        "{v}"
    );
    assert!(v.contains(&format!("the first flag came **{lead:.2} s before** it")), "{v}");
    assert!(
        v.contains("(`mitigated`) **would not** have kept the car in its lane")
            && v.contains("`hold-best` (beyond the paper), **would have kept it in the lane**"),
        "{v}"
    );
    // One row per pipeline, with its criticality figures.
    for p in r["pipelines"]["replays"].as_array().expect("replays") {
        let name = p["pipeline"].as_str().expect("name");
        let row = v
            .lines()
            .find(|l| l.starts_with(&format!("| `{name}` |")))
            .unwrap_or_else(|| panic!("no row for {name}: {v}"));
        let ttlc = p["criticality"]["min_ttlc_s"].as_f64().expect("ttlc");
        assert!(row.contains(&format!("| {ttlc:.2} |")), "{row}");
        assert!(
            row.contains(if p["lane_departure"].as_bool().expect("verdict") { "| **no** |" } else { "| yes |" }),
            "{row}"
        );
    }
    // A glossary defines the metrics; nothing the verdict uses is left undefined.
    let g = section(&md, "Glossary");
    for term in [
        "frame precision",
        "frame recall",
        "detection latency",
        "lead time",
        "TTLC",
        "a_lat",
        "jerk",
        "σ_total",
        "lane departure",
    ] {
        assert!(g.contains(&format!("| {term} |")), "{term} is not defined");
    }
}

#[test]
fn the_neural_example_says_the_mitigation_never_engaged_and_why() {
    let md =
        std::fs::read_to_string(repo_root().join("reports/neural-drp-left/report.md")).expect("the committed example");
    let v = section(&md, "Verdict");
    assert!(
        v.contains("**never engaged**")
            && v.contains("engage on confidence < 0.90")
            && v.contains("no mitigation took place"),
        "{v}"
    );
}

#[test]
fn the_reproduce_command_rewrites_every_file_byte_for_byte() {
    let out = scratch("reproduce").join("run");
    // Non-default settings, to show the command carries them (through config.toml).
    let o = bin()
        .current_dir(repo_root())
        .args([
            "analyze",
            "fixtures/sim/curved-drp-right.mcap",
            "--variants",
            "hold-best",
            "--enter-confidence",
            "0.85",
            "--annotated-mcap",
            "without-images",
            "--plot-format",
            "png,svg",
            "--quiet",
            "-o",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = files(&out);
    for f in [
        "report.json",
        "report.md",
        "report.html",
        "frames.parquet",
        "config.toml",
        "annotated.mcap",
        "plots/deviation.png",
        "plots/deviation.svg",
    ] {
        assert!(before.contains_key(f), "{f} written: {:?}", before.keys());
    }
    let md = String::from_utf8(before["report.md"].clone()).expect("utf8");
    let cmd =
        section(&md, "Reproduce").lines().skip_while(|l| !l.starts_with("```")).nth(1).expect("the command").to_owned();
    let words: Vec<&str> = cmd.split_whitespace().collect();
    assert_eq!(words[0], "alc-forensics", "{cmd}");
    assert!(
        cmd.contains("--annotated-mcap without-images")
            && cmd.contains("--plot-format png,svg")
            && cmd.contains("--config"),
        "{cmd}"
    );
    // Everything but the config goes; the command rewrites it all.
    for f in before.keys().filter(|f| *f != "config.toml") {
        std::fs::remove_file(out.join(f)).expect("removes");
    }
    let o = bin().current_dir(repo_root()).args(&words[1..]).arg("--quiet").output().expect("runs");
    assert!(o.status.success(), "{cmd}: {}", String::from_utf8_lossy(&o.stderr));
    let after = files(&out);
    assert_eq!(before.keys().collect::<Vec<_>>(), after.keys().collect::<Vec<_>>());
    for (f, bytes) in &before {
        assert!(after[f] == *bytes, "{f} differs after `{cmd}`");
    }
}
