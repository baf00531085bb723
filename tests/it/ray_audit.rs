//! The distributed audit: `audit --plan` / `--only-case` / `--merge`, and the Ray driver of
//! python/ (`alc-forensics-ray`) on a local Ray cluster it starts (`ray.init(num_cpus=2)`),
//! against the local `audit` of the same inputs.

use crate::common::{bin, python, repo_root, scratch};
use std::path::Path;
use std::process::Command;

const ARGS: [&str; 4] = ["--fail-on", "departure", "--fail-if", "mitigated.ttlc<1.0"];

fn local_audit(out: &Path, inputs: &[&str]) -> i32 {
    let o = bin()
        .current_dir(repo_root())
        .arg("audit")
        .args(inputs)
        .args(ARGS)
        .args(["--quiet", "--jobs", "2", "-o"])
        .arg(out)
        .arg("--junit")
        .arg(out.join("junit.xml"))
        .output()
        .expect("runs");
    o.status.code().expect("exit code")
}

fn ray_audit(out: &Path, inputs: &[&str], driver: &[&str]) -> (i32, String) {
    let o = Command::new(python())
        .current_dir(repo_root())
        .env("PYTHONPATH", repo_root().join("python"))
        .env("RAY_ADDRESS", "")
        .args(["-m", "alc_forensics_ray", "--bin", env!("CARGO_BIN_EXE_alc-forensics"), "--num-cpus", "2"])
        .args(driver)
        .args(inputs)
        .args(ARGS)
        .arg("-o")
        .arg(out)
        .arg("--junit")
        .arg(out.join("junit.xml"))
        .output()
        .expect("python runs");
    (o.status.code().expect("exit code"), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// JUnit without its wall times (`time="…"`) and with the output directory replaced.
fn junit_without_times(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("junit.xml")).expect("junit");
    let text = text.replace(&dir.to_string_lossy().into_owned(), "DIR");
    let mut out = String::new();
    let mut rest = text.as_str();
    while let Some(i) = rest.find(" time=\"") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 7..];
        rest = after.find('"').map_or("", |j| &after[j + 1..]);
    }
    out + rest
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary")).expect("JSON")
}

#[test]
fn the_ray_audit_is_the_local_audit_and_survives_a_killed_worker() {
    let root = scratch("ray-audit");
    let local = root.join("local");
    let want = local_audit(&local, &["fixtures/sim"]);
    assert_eq!(want, 1, "the attacked fixtures fail the departure policy");
    // One worker is SIGKILLed as it starts its first task: Ray must retry that task.
    let marker = root.join("marker");
    std::fs::create_dir_all(&marker).expect("mkdir");
    let dist = root.join("ray");
    let (code, stderr) =
        ray_audit(&dist, &["fixtures/sim"], &["--kill-one-worker-for-test", marker.to_str().expect("utf-8")]);
    assert!(marker.join("worker-killed").is_file(), "no worker was killed: {stderr}");
    assert_eq!(code, want, "{stderr}");
    for f in ["summary.json", "summary.md", "summary.parquet", "fleet.png"] {
        assert!(
            std::fs::read(local.join(f)).expect("local") == std::fs::read(dist.join(f)).expect("ray"),
            "{f} differs from the local audit's"
        );
    }
    assert_eq!(junit_without_times(&local), junit_without_times(&dist));
    let s = summary(&dist);
    assert_eq!(
        (s["logs"].as_u64(), s["errors"].as_u64()),
        (Some(6), Some(0)),
        "every log analysed, the killed one's task included"
    );
    // Each log's report is the local one (same analysis, one thread per task).
    for case in s["cases"].as_array().expect("cases") {
        let folder = case["output_dir"].as_str().expect("folder");
        assert!(
            std::fs::read(local.join(folder).join("report.json")).expect("local")
                == std::fs::read(dist.join(folder).join("report.json")).expect("ray"),
            "{folder}"
        );
    }
    // Progress on the terminal: one line per log.
    assert_eq!(stderr.lines().filter(|l| l.starts_with('[') && l.contains("/6] ")).count(), 6, "{stderr}");

    // A per-log timeout: the task is stopped and its log is an error case with the reason.
    let slow = root.join("timeout");
    let (code, stderr) = ray_audit(
        &slow,
        &["fixtures/sim/straight-benign.mcap", "fixtures/sim/curved-benign.mcap"],
        &["--task-timeout-s", "0.01"],
    );
    assert_eq!(code, 4, "{stderr}");
    let s = summary(&slow);
    assert_eq!((s["logs"].as_u64(), s["errors"].as_u64()), (Some(2), Some(2)));
    for case in s["cases"].as_array().expect("cases") {
        assert!(case["error"].as_str().is_some_and(|e| e.contains("timed out after 0.01 s")), "{case}");
    }
}

#[test]
fn merge_without_a_case_reports_the_log_as_an_error() {
    let out = scratch("merge-missing").join("out");
    let audit = |extra: &[&str]| {
        bin()
            .current_dir(repo_root())
            .args(["audit", "fixtures/sim/straight-benign.mcap", "fixtures/sim/straight-drp-left.mcap", "-o"])
            .arg(&out)
            .args(extra)
            .output()
            .expect("runs")
    };
    // Merging before planning: a clear error naming the plan file, usage exit code.
    let o = audit(&["--merge"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("audit-plan.json"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = audit(&["--plan"]);
    assert!(o.status.success());
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("the plan on stdout");
    assert_eq!(plan["logs"][1]["folder"], "straight-drp-left");
    // Only the first log's task ran.
    assert!(audit(&["--only-case", "0", "--quiet"]).status.success());
    let o = audit(&["--only-case", "7"]);
    assert_eq!(o.status.code(), Some(2), "an index the plan does not have");
    let o = audit(&["--merge", "--json"]);
    assert_eq!(o.status.code(), Some(4), "a log without a result is an error");
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(s["cases"][0]["status"], "ok");
    assert_eq!(s["cases"][1]["status"], "error");
    assert!(s["cases"][1]["error"].as_str().is_some_and(|e| e.contains("gave no result")), "{s}");
    // The driver's reason, where it gave one.
    std::fs::write(out.join("audit-task-failures.json"), r#"{"1": "timed out after 5 s"}"#).expect("writes");
    let s: serde_json::Value = serde_json::from_slice(&audit(&["--merge", "--json"]).stdout).expect("JSON");
    assert_eq!(s["cases"][1]["error"], "not analysed: timed out after 5 s");
}
