//! `annotated.mcap`: the drive and its analysis in one file for Foxglove, checked with the
//! third-party Python `mcap` reader and the official `@foxglove/schemas` JSON Schemas
//! (tests/interop/annotated_check.py): the input's messages byte for byte, the added channels,
//! time order, schema validity, attachments and metadata; read back by `inspect`; written by
//! `audit` too; deterministic; off with `--no-annotated-mcap`.

use crate::common::{bin, python, repo_root, scratch};
use std::path::Path;
use std::process::Output;

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("runs")
}

fn schemas() -> std::path::PathBuf {
    let p = repo_root().join(".venv/foxglove-schemas-2.1.0.json");
    assert!(
        p.exists(),
        "the official Foxglove JSON Schemas: run `bash scripts/setup.sh` (it exports npm @foxglove/schemas 2.1.0 there)"
    );
    p
}

/// Runs the checker; its verdict and what it printed.
fn check(input: &Path, dir: &Path, skipped: Option<&str>) -> (bool, String) {
    let mut cmd = std::process::Command::new(python());
    cmd.arg(repo_root().join("tests/interop/annotated_check.py"))
        .arg(input)
        .arg(dir.join("annotated.mcap"))
        .arg(schemas())
        .arg(dir);
    if let Some(t) = skipped {
        cmd.arg(t);
    }
    let o = cmd.output().expect("python runs");
    (o.status.success(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

#[test]
fn the_annotated_file_holds_the_drive_and_its_analysis() {
    let dir = scratch("annotated");
    let log = dir.join("camera.mcap");
    let o = run(&[
        "simulate",
        "--camera",
        "--attack",
        "drp",
        "--patch-start-m",
        "40",
        "--duration-s",
        "4",
        "-o",
        log.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let full = dir.join("full");
    let o = run(&[
        "analyze",
        log.to_str().expect("utf8"),
        "-o",
        full.to_str().expect("utf8"),
        "--no-html",
        "--no-parquet",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (ok, out) = check(&log, &full, None);
    assert!(ok, "{out}");
    assert!(out.contains("\"log\": 2"), "one attack window: opened and closed: {out}");
    // The checker can fail: the annotated file of one log is not another's.
    let (ok, _) = check(&repo_root().join("fixtures/sim/straight-drp-left.mcap"), &full, None);
    assert!(!ok, "a mismatched input is caught");
    // Without the camera frames.
    let lean = dir.join("lean");
    let o = run(&[
        "analyze",
        log.to_str().expect("utf8"),
        "-o",
        lean.to_str().expect("utf8"),
        "--no-html",
        "--no-parquet",
        "--quiet",
        "--annotated-mcap",
        "without-images",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (ok, out) = check(&log, &lean, Some("/camera/front/image"));
    assert!(ok, "{out}");
    // Read back by inspect; the same bytes from the same input.
    let o = run(&["inspect", full.join("annotated.mcap").to_str().expect("utf8")]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("/alc_forensics/frames") && text.contains("foxglove.Log"), "{text}");
    let again = dir.join("again");
    let o = run(&[
        "analyze",
        log.to_str().expect("utf8"),
        "-o",
        again.to_str().expect("utf8"),
        "--no-html",
        "--no-parquet",
        "--quiet",
    ]);
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(full.join("annotated.mcap")).expect("reads"),
        std::fs::read(again.join("annotated.mcap")).expect("reads"),
        "deterministic"
    );
    // Off.
    let none = dir.join("none");
    let o = run(&[
        "analyze",
        log.to_str().expect("utf8"),
        "-o",
        none.to_str().expect("utf8"),
        "--no-html",
        "--no-parquet",
        "--no-plots",
        "--quiet",
        "--no-annotated-mcap",
    ]);
    assert!(o.status.success());
    assert!(!none.join("annotated.mcap").exists() && !none.join("foxglove-layout.json").exists());
}

#[test]
fn audit_writes_one_annotated_file_per_log() {
    let dir = scratch("annotated-audit");
    let out = dir.join("audit");
    let logs = [
        repo_root().join("fixtures/sim/straight-benign.mcap"),
        repo_root().join("fixtures/sim/straight-drp-left.mcap"),
    ];
    let mut args = vec!["audit".to_owned()];
    args.extend(logs.iter().map(|p| p.display().to_string()));
    args.extend(["-o", out.to_str().expect("utf8"), "--no-plots", "--no-parquet", "--quiet"].map(String::from));
    let o = bin().args(&args).output().expect("audit runs");
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", String::from_utf8_lossy(&o.stderr));
    let found: Vec<_> =
        walk(&out).into_iter().filter(|p| p.file_name().is_some_and(|n| n == "annotated.mcap")).collect();
    assert_eq!(found.len(), 2, "{found:?}");
    for p in &found {
        let input = logs
            .iter()
            .find(|l| {
                p.parent()
                    .and_then(|d| d.file_name())
                    .is_some_and(|d| d.to_string_lossy().contains(&*l.file_stem().expect("stem").to_string_lossy()))
            })
            .expect("its input");
        let (ok, out) = check(input, p.parent().expect("dir"), None);
        assert!(ok, "{}: {out}", p.display());
    }
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn a_bags_annotated_file_is_mcap_with_its_messages_decodable() {
    // ROS 1 and ROS 2 bags (written by the third-party `rosbags`): the copies keep their ros1 /
    // cdr encodings and message definitions, so the annotated MCAP decodes like the bag.
    let dir = scratch("annotated-bags");
    for bag in ["ros1-lz4.bag", "ros2-db3"] {
        let input = crate::common::interop_dir().join(bag);
        let out = dir.join(bag);
        let o = run(&[
            "analyze",
            input.to_str().expect("utf8"),
            "-o",
            out.to_str().expect("utf8"),
            "--no-html",
            "--no-parquet",
            "--no-plots",
            "--quiet",
        ]);
        assert!(o.status.success(), "{bag}: {}", String::from_utf8_lossy(&o.stderr));
        let inspect = |p: &Path| -> serde_json::Value {
            let o = run(&["inspect", p.to_str().expect("utf8"), "--json"]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            serde_json::from_slice(&o.stdout).expect("inspect --json")
        };
        let (src, ann) = (inspect(&input), inspect(&out.join("annotated.mcap")));
        let topics = |v: &serde_json::Value| -> Vec<(String, u64, u64)> {
            v["topics"]
                .as_array()
                .expect("topics")
                .iter()
                .map(|t| {
                    (
                        t["name"].as_str().unwrap_or_default().to_owned(),
                        t["count"].as_u64().unwrap_or(0),
                        t["decoded"].as_u64().unwrap_or(0),
                    )
                })
                .collect()
        };
        let (a, b) = (topics(&src), topics(&ann));
        for t in &a {
            assert!(b.contains(t), "{bag}: {t:?} copied and decoded as in the bag: {b:?}");
        }
        assert!(
            b.iter().all(|(_, count, decoded)| count == decoded),
            "{bag}: every message of the annotated file decodes: {b:?}"
        );
    }
}
