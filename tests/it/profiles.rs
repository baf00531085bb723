//! Profile files (`--profile FILE.toml`, docs/profiles.md): a stack that logs lane perception and
//! vehicle state in its own ROS 2 messages (fixtures/profiles/, offsets and steering positive to
//! the right), written by the third-party `rosbags` writer (tests/interop/custom_profile.py),
//! is read through the profile as the canonical log of the same drive is — with the message
//! definitions from the bag, or, where the bag carries none, from the `.msg` files the profile
//! names.

use crate::common::{bin, repo_root, run_python, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn profile() -> PathBuf {
    repo_root().join("fixtures/profiles/lane_stack.toml")
}

/// The drive as lane_stack's bags, written once per test binary.
fn bags() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("profile-bags");
        run_python(
            "tests/interop/custom_profile.py",
            &[&repo_root().join("fixtures/sim/straight-drp-left.mcap"), &dir],
        );
        dir
    })
}

fn analyze(log: &Path, out: &Path, extra: &[&str]) -> (std::process::Output, Value) {
    let o = bin()
        .arg("analyze")
        .arg(log)
        .args(["--no-plots", "--no-html", "--no-parquet", "--no-annotated-mcap", "--quiet", "-o"])
        .arg(out)
        .args(extra)
        .output()
        .expect("runs");
    let report = std::fs::read_to_string(out.join("report.json"))
        .map(|t| serde_json::from_str(&t).expect("JSON"))
        .unwrap_or(Value::Null);
    (o, report)
}

#[test]
fn a_stacks_own_messages_read_through_a_profile_give_the_canonical_logs_analysis() {
    let dir = scratch("profiles-analyze");
    let (o, canonical) = analyze(&repo_root().join("fixtures/sim/straight-drp-left.mcap"), &dir.join("canonical"), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let profile = profile();
    for bag in ["with-defs-db3", "with-defs-mcap", "no-defs-db3", "no-defs-mcap"] {
        let (o, r) = analyze(&bags().join(bag), &dir.join(bag), &["--profile", profile.to_str().expect("utf8")]);
        assert!(o.status.success(), "{bag}: {}", String::from_utf8_lossy(&o.stderr));
        for key in ["attack_windows", "detection", "pipelines", "best_mitigation", "deviation_reduction_pct"] {
            assert_eq!(r[key], canonical[key], "{bag}: {key}");
        }
        let streams: Vec<(&str, &str)> = r["streams"]
            .as_array()
            .expect("streams")
            .iter()
            .map(|s| (s["stream"].as_str().unwrap_or(""), s["matched_by"].as_str().unwrap_or("")))
            .collect();
        assert!(
            streams.contains(&("perception", "profile")) && streams.contains(&("vehicle_state", "profile")),
            "{bag}: {streams:?}"
        );
        let notes: Vec<&str> =
            r["diagnostics"].as_array().expect("diagnostics").iter().filter_map(|d| d["message"].as_str()).collect();
        assert!(notes.iter().any(|n| n.contains("profile `lane_stack`") && n.contains("sha256")), "{bag}: {notes:?}");
        // The configuration names the profile file, and reproduces the report.
        assert_eq!(r["config"]["log_profile"].as_str(), profile.to_str());
    }
    // Without the profile the stack's own messages are no stream: nothing to analyse; and a
    // bag without definitions cannot even decode them.
    let (o, _) = analyze(&bags().join("with-defs-db3"), &dir.join("none"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("perception"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin().arg("inspect").arg(bags().join("no-defs-db3")).arg("--json").output().expect("runs");
    let r: Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let lanes = r["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .find(|t| t["name"] == "/lane_stack/lanes")
        .expect("listed")
        .clone();
    assert_eq!(lanes["decoded"].as_u64(), Some(0), "{lanes}");
}

#[test]
fn a_profile_file_with_a_mistake_is_refused_by_name() {
    let dir = scratch("profiles-bad");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[[streams]]\nstream = \"perception\"\ntopic = \"/x\"\n[streams.fields]\n\"left.why\" = \"y\"\n",
    )
    .expect("writes");
    let o = bin().arg("inspect").arg(bags().join("with-defs-db3")).arg("--profile").arg(&bad).output().expect("runs");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml") && err.contains("`left.why` is not a field"), "{err}");
    let o = bin()
        .arg("inspect")
        .arg(bags().join("with-defs-db3"))
        .args(["--profile", "lane-stack"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("FILE.toml"), "{}", String::from_utf8_lossy(&o.stderr));
}
