//! The binary at the process boundary: help, completions, topic mapping, exit codes.

use crate::common::{bin, interop_dir, repo_root, scratch};
use serde_json::Value as J;

fn stream_topic(report: &J, stream: &str) -> Option<(String, String)> {
    report["streams"].as_array()?.iter().find(|s| s["stream"] == stream).map(|s| {
        (s["topic"].as_str().unwrap_or_default().to_owned(), s["matched_by"].as_str().unwrap_or_default().to_owned())
    })
}

#[test]
fn every_subcommand_has_help() {
    let out = bin().arg("--help").output().expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let subcommands: Vec<String> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        // Wrapped descriptions continue with deeper indentation.
        .filter(|l| !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .filter(|c| c != "help")
        .collect();
    for want in ["inspect", "analyze", "audit", "simulate", "completions"] {
        assert!(subcommands.contains(&want.to_owned()), "{want}: {text}");
    }
    for sub in subcommands {
        let out = bin().args([&sub, "--help"]).output().expect("runs");
        assert!(out.status.success(), "{sub} --help");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage: alc-forensics"), "{sub}");
    }
}

#[test]
fn completions_for_each_shell() {
    for shell in ["bash", "zsh", "fish", "powershell", "elvish"] {
        let out = bin().args(["completions", shell]).output().expect("runs");
        assert!(out.status.success(), "{shell}");
        let script = String::from_utf8_lossy(&out.stdout);
        assert!(script.contains("alc-forensics") && script.contains("inspect"), "{shell}");
    }
    assert_eq!(bin().args(["completions", "nope"]).output().expect("runs").status.code(), Some(2));
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(bin().output().expect("runs").status.code(), Some(2));
    assert_eq!(bin().arg("frobnicate").output().expect("runs").status.code(), Some(2));
    let log = interop_dir().join("json.mcap");
    let out = bin().args(["inspect", "--topic", "camera=/x"]).arg(&log).output().expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown stream `camera`") && err.contains("perception"), "{err}");
}

#[test]
fn topics_remap_from_the_command_line_and_a_config_file() {
    let log = interop_dir().join("cdr.mcap");
    let inspect = |args: &[&str]| -> J {
        let out = bin().arg("inspect").arg("--json").args(args).arg(&log).output().expect("runs");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).expect("json")
    };
    let default = inspect(&[]);
    assert_eq!(stream_topic(&default, "pose"), Some(("/alc/pose".into(), "default_topic".into())));
    let remapped = inspect(&["--topic", "pose=/alc/odom"]);
    assert_eq!(stream_topic(&remapped, "pose"), Some(("/alc/odom".into(), "config".into())));
    let odom = remapped["streams"].as_array().expect("s").iter().find(|s| s["stream"] == "pose").expect("pose");
    assert_eq!(odom["valid"], 3, "Odometry maps onto the pose stream");

    let dir = scratch("cli-config");
    let config = dir.join("alc.toml");
    std::fs::write(&config, "[topics]\npose = \"/alc/odom\"\n").expect("write");
    let from_file = inspect(&["--config", config.to_str().expect("utf8")]);
    assert_eq!(stream_topic(&from_file, "pose"), Some(("/alc/odom".into(), "config".into())));
    // The command line wins over the file.
    let both = inspect(&["--config", config.to_str().expect("utf8"), "--topic", "pose=/alc/pose"]);
    assert_eq!(stream_topic(&both, "pose"), Some(("/alc/pose".into(), "config".into())));

    std::fs::write(&config, "[topics]\nposes = \"/x\"\n").expect("write");
    let out = bin().args(["inspect", "--config"]).arg(&config).arg(&log).output().expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown stream `poses`"));
}

#[test]
fn human_output_names_streams_integrity_and_diagnostics() {
    let out = bin().arg("inspect").arg(interop_dir().join("ros2-mcap")).output().expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "format      ros2-bag",
        "/alc/perception",
        "perception",
        "CRC 0 verified, 1 absent",
        "crc_absent",
        "complete    yes",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

#[test]
fn bundled_fixture_is_what_the_generator_writes() {
    let committed = std::fs::read(repo_root().join("fixtures/interop/cdr.mcap")).expect("bundled fixture");
    let generated = std::fs::read(interop_dir().join("cdr.mcap")).expect("generated");
    assert!(
        committed == generated,
        "fixtures/interop/cdr.mcap drifted from tests/interop/generate.py; regenerate with scripts/regen-fixtures.sh"
    );
}

#[test]
fn broken_pipe_is_not_an_error() {
    use std::io::Read;
    use std::process::Stdio;
    let mut child = bin()
        .arg("inspect")
        .arg(interop_dir().join("ros1-bz2.bag"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let status = child.wait().expect("wait");
    let mut err = String::new();
    child.stderr.take().expect("stderr").read_to_string(&mut err).expect("read");
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
