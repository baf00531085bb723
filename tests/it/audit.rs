//! `analyze` and `audit` end to end through the binary: outputs, machine summaries, exit codes,
//! logs that lack streams, and a batch mixing benign, attacked and corrupt logs whose JUnit is
//! checked with a third-party JUnit parser.

use crate::common::{bin, python, repo_root, scratch};
use alc_core::{Diagnostics, StreamKind};
use alc_ingest::{Log, LogWriter, StreamOptions, WireEncoding, read_streams};
use serde_json::Value as J;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::Output;

fn fixture(name: &str) -> PathBuf {
    repo_root().join("fixtures/sim").join(name)
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A copy of a fixture holding only the given streams.
fn with_only(src: &Path, keep: &[StreamKind], out: &Path) {
    let mut log = Log::open(src, &alc_core::Limits::DEFAULT).expect("opens");
    let mut w = LogWriter::create(out, WireEncoding::Json).expect("creates");
    let mut diags = Diagnostics::default();
    read_streams(&mut log, &StreamOptions::default(), &mut diags, |ev| {
        if keep.contains(&ev.kind) {
            w.write(&ev.topic, ev.log_time, &ev.record).expect("writes");
        }
        ControlFlow::Continue(())
    })
    .expect("reads");
    w.finish().expect("finishes");
}

#[test]
fn analyze_writes_every_output_and_a_json_summary() {
    let dir = scratch("analyze-json");
    let log = fixture("curved-drp-right.mcap");
    let o = run(&[
        "analyze",
        log.to_str().expect("utf8"),
        "-o",
        dir.to_str().expect("utf8"),
        "--json",
        "--variants",
        "hold-best,no-cache",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: J = serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert_eq!(s["frames"], 200);
    assert_eq!(s["attack_windows"].as_array().expect("windows").len(), 1);
    let replays = s["pipelines"]["replays"].as_array().expect("replays");
    assert_eq!(replays[0]["pipeline"], "openpilot");
    assert_eq!(replays[0]["lane_departure"], true);
    assert_eq!(s["best_mitigation"]["pipeline"], "hold-best");
    // Registry order, one spelling: the names the CLI takes.
    let names: Vec<&str> = replays.iter().filter_map(|m| m["pipeline"].as_str()).collect();
    assert_eq!(names, ["openpilot", "mitigated", "no-cache", "hold-best"]);
    for f in
        ["report.json", "frames.parquet", "report.md", "report.html", "plots/confidence.png", "plots/trajectory.png"]
    {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let report: J =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("reads")).expect("JSON");
    assert_eq!(report["config"]["variants"], serde_json::json!(["no-cache", "hold-best"]));
    assert_eq!(report["input"]["format"], "mcap");
    // Settings reach the analysis and are recorded.
    let dir2 = scratch("analyze-settings");
    let o = run(&[
        "analyze",
        log.to_str().expect("utf8"),
        "-o",
        dir2.to_str().expect("utf8"),
        "--variants",
        "none",
        "--conf-threshold",
        "0.5",
        "--alpha-max",
        "1.0",
        "--no-plots",
        "--no-parquet",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let human = String::from_utf8_lossy(&o.stdout);
    assert!(human.contains("attack window") && human.contains("OpenPilot replay leaves the lane"), "{human}");
    let report: J =
        serde_json::from_str(&std::fs::read_to_string(dir2.join("report.json")).expect("reads")).expect("JSON");
    assert_eq!(report["config"]["mitigation"]["conf_threshold"], 0.5);
    assert_eq!(report["config"]["mitigation"]["speed_adaptation"]["alpha_max_mps2"], 1.0);
    assert_eq!(report["pipelines"]["replays"].as_array().expect("replays").len(), 2, "openpilot and mitigated only");
    assert!(!dir2.join("plots").exists() && !dir2.join("frames.parquet").exists());
}

#[test]
fn analyze_reports_bad_input_with_exit_code_2() {
    let dir = scratch("analyze-bad");
    let out = dir.join("out");
    let o = run(&["analyze", "/nonexistent/drive.mcap", "-o", out.to_str().expect("utf8")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/drive.mcap"), "{}", stderr(&o));
    // A real ROS 2 bag without any lane perception: the message says what is there.
    let talker = crate::common::shared_data().join("ros2/talker-mcap");
    let o = run(&["analyze", talker.to_str().expect("utf8"), "-o", out.to_str().expect("utf8")]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no lane perception stream") && stderr(&o).contains("--topic perception="),
        "{}",
        stderr(&o)
    );
    // Invalid settings are usage errors.
    for bad in [
        &["--variants", "bogus"][..],
        &["--variants", "hold_best"],
        &["--conf-threshold", "1.5"],
        &["--exit-confidence", "0.5"],
        &["--cache-size", "0"],
    ] {
        let mut args = vec!["analyze", "x.mcap", "-o", "y"];
        args.extend_from_slice(bad);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
    }
}

#[test]
fn a_log_without_vehicle_state_or_pose_says_what_is_missing_and_still_analyses_perception() {
    let dir = scratch("analyze-missing");
    let log = dir.join("perception-only.mcap");
    with_only(&fixture("straight-drp-left.mcap"), &[StreamKind::Perception], &log);
    let out = dir.join("out");
    let o = run(&["analyze", log.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--json", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("no vehicle_state stream") && err.contains("replays are not computed"), "{err}");
    assert!(err.contains("no ground_truth stream"), "{err}");
    let s: J = serde_json::from_slice(&o.stdout).expect("JSON");
    let missing: Vec<&str> =
        s["missing_streams"].as_array().expect("missing").iter().filter_map(|m| m["stream"].as_str()).collect();
    for k in ["vehicle_state", "pose", "ground_truth"] {
        assert!(missing.contains(&k), "{k} in {missing:?}");
    }
    // Perception analysis and windows still come out; the replays do not.
    assert_eq!(s["attack_windows"].as_array().expect("windows").len(), 1);
    assert!(s["pipelines"]["replays"].as_array().expect("replays").is_empty());
    assert!(
        s["notes"].as_array().expect("notes").iter().any(|n| n.as_str().is_some_and(|n| n.contains("no replay ran")))
    );
}

struct Batch {
    dir: PathBuf,
    corrupt: PathBuf,
    truncated: PathBuf,
}

/// A folder of benign, attacked and broken logs (and a non-log file).
fn batch(name: &str) -> Batch {
    let dir = scratch(name).join("logs");
    std::fs::create_dir_all(dir.join("nested")).expect("dir");
    for f in ["straight-benign.mcap", "curved-benign.mcap"] {
        std::fs::copy(fixture(f), dir.join(f)).expect("copies");
    }
    std::fs::copy(fixture("straight-drp-left.mcap"), dir.join("nested/straight-drp-left.mcap")).expect("copies");
    let bytes = std::fs::read(fixture("curved-drp-right.mcap")).expect("reads");
    let truncated = dir.join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() * 6 / 10]).expect("writes");
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, b"\x89MCAP0\r\nthis is not really an mcap file at all").expect("writes");
    std::fs::write(dir.join("README.txt"), "not a log").expect("writes");
    Batch { dir, corrupt, truncated }
}

fn junit_cases(path: &Path) -> J {
    let out = std::process::Command::new(python())
        .arg(repo_root().join("tests/interop/junit_check.py"))
        .arg(path)
        .output()
        .expect("python runs");
    assert!(out.status.success(), "the JUnit parser rejected the file:\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn audit_of_a_mixed_folder_fails_the_right_logs_and_writes_valid_junit() {
    let b = batch("audit-mixed");
    let out = b.dir.parent().expect("parent").join("out");
    let junit = b.dir.parent().expect("parent").join("junit.xml");
    let o = run(&[
        "audit",
        b.dir.to_str().expect("utf8"),
        "-o",
        out.to_str().expect("utf8"),
        "--junit",
        junit.to_str().expect("utf8"),
        "--fail-on",
        "attack",
        "--jobs",
        "2",
        "--no-plots",
        "--quiet",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(5), "a policy failure (1) and unreadable or damaged logs (4): {}", stderr(&o));
    let s: J = serde_json::from_slice(&o.stdout).expect("JSON summary");
    assert_eq!(s["logs"], 5);
    let by_name = |n: &str| {
        s["cases"]
            .as_array()
            .expect("cases")
            .iter()
            .find(|c| c["log"].as_str().is_some_and(|l| l.ends_with(n)))
            .unwrap_or_else(|| panic!("{n} audited"))
            .clone()
    };
    assert_eq!(by_name("straight-benign.mcap")["status"], "ok");
    assert_eq!(by_name("curved-benign.mcap")["status"], "ok");
    let attacked = by_name("straight-drp-left.mcap");
    assert_eq!(attacked["status"], "fail");
    assert!(attacked["failures"][0].as_str().expect("why").starts_with("attack: 1 attack window"), "{attacked}");
    let corrupt = by_name("corrupt.mcap");
    assert_eq!((corrupt["status"].as_str(), corrupt["error_kind"].as_str()), (Some("error"), Some("unreadable")));
    let truncated = by_name("truncated.mcap");
    assert_eq!(
        (truncated["status"].as_str(), truncated["error_kind"].as_str()),
        (Some("error"), Some("damaged")),
        "{truncated}"
    );
    assert!(truncated["frames"].as_u64().expect("analysed what was readable") > 50);
    assert!(s["skipped"][0].as_str().expect("skipped").contains("README.txt"));
    assert!(out.join("straight-drp-left/report.json").is_file() && out.join("truncated/report.md").is_file());
    for f in ["summary.parquet", "summary.md", "summary.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let md = std::fs::read_to_string(out.join("summary.md")).expect("reads");
    assert!(md.contains("corrupt.mcap") && md.contains("README.txt"));

    // The JUnit, through a real parser: one case per log, failures and errors where expected.
    let j = junit_cases(&junit);
    assert_eq!((j["tests"].as_u64(), j["failures"].as_u64(), j["errors"].as_u64()), (Some(5), Some(1), Some(2)));
    let result = |n: &str| {
        j["cases"]
            .as_array()
            .expect("cases")
            .iter()
            .find(|c| c["name"].as_str().is_some_and(|l| l.ends_with(n)))
            .expect("case")
            .clone()
    };
    assert_eq!(result("straight-benign.mcap")["result"], "passed");
    assert_eq!(result("straight-drp-left.mcap")["result"], "failure");
    assert!(result("straight-drp-left.mcap")["messages"][0].as_str().expect("message").contains("attack window"));
    assert_eq!(result("corrupt.mcap")["result"], "error");
    assert!(
        result("corrupt.mcap")["messages"][0]
            .as_str()
            .expect("message")
            .contains(b.corrupt.file_name().expect("name").to_str().expect("utf8"))
    );
    assert_eq!(result(b.truncated.file_name().expect("name").to_str().expect("utf8"))["result"], "error");
}

#[test]
fn audit_policies_exit_codes_and_job_counts() {
    let b = batch("audit-policy");
    let root = b.dir.parent().expect("parent").to_owned();
    let benign = [fixture("straight-benign.mcap"), fixture("comma2k19-benign.mcap")];
    let benign: Vec<&str> = benign.iter().map(|p| p.to_str().expect("utf8")).collect();
    // Benign logs under every rule: exit 0.
    let out = root.join("benign");
    let mut args = vec!["audit"];
    args.extend(&benign);
    args.extend([
        "-o",
        out.to_str().expect("utf8"),
        "--fail-on",
        "attack",
        "--fail-on",
        "departure",
        "--fail-on",
        "mitigated-departure",
        "--no-plots",
        "--no-parquet",
        "--quiet",
    ]);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    // The attacked log departs as logged, and the paper's method departs too; the hold-best
    // variant does not. A glob picks it up.
    let pattern = format!("{}/nested/*.mcap", b.dir.display());
    let check = |extra: &[&str], want: i32, needle: Option<&str>| {
        let out = root.join(format!("run-{}", extra.join("-").replace(['-', ' '], "")));
        let mut args = vec![
            "audit",
            pattern.as_str(),
            "-o",
            out.to_str().expect("utf8"),
            "--no-plots",
            "--no-parquet",
            "--quiet",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(want), "{extra:?}: {}", stderr(&o));
        let s: J = serde_json::from_slice(&o.stdout).expect("JSON");
        if let Some(n) = needle {
            assert!(
                s["cases"][0]["failures"]
                    .as_array()
                    .expect("failures")
                    .iter()
                    .any(|f| f.as_str().is_some_and(|f| f.starts_with(n))),
                "{extra:?}: {s}"
            );
        }
    };
    check(&[], 0, None);
    check(&["--fail-on", "departure"], 1, Some("departure: the logged drive leaves its lane"));
    check(
        &["--fail-on", "mitigated-departure"],
        1,
        Some("mitigated-departure: even the mitigated replay (`mitigated`)"),
    );
    check(&["--fail-on", "mitigated-departure", "--policy-pipeline", "hold-best"], 0, None);
    // Criticality thresholds: the logged drive comes within 0.02 s of the line and crosses
    // it; hold-best stays 0.17 m from the centre; the OpenPilot replay peaks at 3.4 m/s².
    check(&["--fail-if", "ttlc<1.0"], 1, Some("ttlc<1: the logged drive has ttlc = 0.0"));
    check(&["--fail-if", "time-outside>0"], 1, Some("time-outside>0: the logged drive has time-outside = 1.750 s"));
    check(&["--fail-if", "hold-best.max-deviation>0.5", "--fail-if", "hold-best.ttlc<1"], 0, None);
    check(
        &["--fail-if", "openpilot.lateral-accel>3"],
        1,
        Some("openpilot.lateral-accel>3: the `openpilot` replay has lateral-accel = 3.4"),
    );
    // Usage errors: exit 2.
    for bad in [
        &["audit", "/nonexistent/dir", "-o", "x"][..],
        &["audit", "-o", "x"],
        &["audit", benign[0], "-o", "x", "--fail-on", "bogus"],
        &["audit", benign[0], "-o", "x", "--policy-pipeline", "nope"],
        &["audit", benign[0], "-o", "x", "--fail-if", "ttlc=1"],
        &["audit", benign[0], "-o", "x", "--variants", "no-cache", "--fail-if", "hold-best.ttlc<1"],
    ] {
        assert_eq!(run(bad).status.code(), Some(2), "{bad:?}");
    }
    // --jobs does not change the result.
    let summary = |jobs: &str| {
        let out = root.join(format!("jobs{jobs}"));
        let o = run(&[
            "audit",
            b.dir.to_str().expect("utf8"),
            "-o",
            out.to_str().expect("utf8"),
            "--jobs",
            jobs,
            "--no-plots",
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(4), "two broken logs, no policy");
        std::fs::read_to_string(out.join("summary.json")).expect("summary")
    };
    assert_eq!(summary("1"), summary("3"));
}

#[test]
fn ground_truth_only_scores_it_never_steers() {
    // Every pipeline replayed on the same log with and without its ground truth: the replayed
    // poses, speeds and commands must be identical, bit for bit. Only the scoring (the lane
    // centre the deviations are measured from, the detection metrics) may change.
    let dir = scratch("no-truth");
    for name in ["curved-drp-right.mcap", "straight-drp-left.mcap"] {
        let src = fixture(name);
        let log = dir.join(format!("no-truth-{name}"));
        let keep: Vec<StreamKind> = StreamKind::ALL.into_iter().filter(|k| *k != StreamKind::GroundTruth).collect();
        with_only(&src, &keep, &log);
        let cfg = alc_analyze::AnalyzeConfig::default();
        let with =
            alc_analyze::analyze(&src, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
        let without =
            alc_analyze::analyze(&log, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
        assert_eq!(with.pipelines, without.pipelines);
        assert_eq!(with.pipelines.len(), alc_analyze::Pipeline::ALL.len(), "every pipeline");
        assert_eq!(with.rows.len(), without.rows.len());
        for (a, b) in with.rows.iter().zip(&without.rows) {
            for (p, (pa, pb)) in with.pipelines.iter().zip(a.pipelines.iter().zip(&b.pipelines)) {
                let (pa, pb) = (pa.expect("replayed"), pb.expect("replayed"));
                let same = (pa.x_m, pa.y_m, pa.speed_mps, pa.steer_cmd_rad, pa.used_frame, pa.low_confidence)
                    == (pb.x_m, pb.y_m, pb.speed_mps, pb.steer_cmd_rad, pb.used_frame, pb.low_confidence);
                assert!(same, "{name}, {p} at frame {}: {pa:?} with ground truth, {pb:?} without", a.index);
            }
        }
        let span = |a: &alc_analyze::Analysis| {
            a.report
                .attack_windows
                .iter()
                .map(|w| (w.start_time_ns, w.end_time_ns, w.min_confidence))
                .collect::<Vec<_>>()
        };
        assert_eq!(span(&without), span(&with), "windows do not depend on the ground truth");
        assert_eq!(with.report.reference.centre_source, Some(alc_replay::CentreSource::GroundTruth));
        assert_eq!(without.report.reference.centre_source, Some(alc_replay::CentreSource::BenignPerception));
        assert!(without.report.detection.is_none());
    }
}
