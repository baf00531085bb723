//! Configuration and pipeline names at the process boundary: the configuration a report
//! records runs the same analysis again, byte for byte; `simulate --stack` drives any pipeline
//! by the name `analyze` reports it under.

mod common;

use alc_core::{Diagnostics, StreamRecord};
use alc_engine::Pipeline;
use alc_ingest::{Log, StreamOptions, read_streams};
use common::{bin, repo_root, scratch};
use std::ops::ControlFlow;
use std::path::Path;
use std::process::Output;

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn a_reports_configuration_reproduces_the_report_byte_for_byte() {
    let dir = scratch("config-round-trip");
    let log = repo_root().join("fixtures/sim/curved-drp-right.mcap");
    let first = dir.join("first");
    // Settings away from the defaults, from flags.
    ok(bin()
        .arg("analyze")
        .arg(&log)
        .arg("-o")
        .arg(&first)
        .args([
            "--variants",
            "hold-best,no-bounds",
            "--cache-size",
            "5",
            "--bound-fit",
            "wls",
            "--alpha-max",
            "2.0",
            "--enter-sigma-m",
            "0.4",
            "--departure-threshold-m",
            "0.7",
            "--no-plots",
            "--no-parquet",
            "--quiet",
        ])
        .output()
        .expect("runs"));
    // report.json → config.toml → the same analysis.
    let toml =
        ok(bin().args(["config", "--from-report"]).arg(first.join("report.json")).output().expect("runs")).stdout;
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, &toml).expect("writes");
    let second = dir.join("second");
    ok(bin()
        .arg("analyze")
        .arg(&log)
        .arg("-o")
        .arg(&second)
        .arg("--config")
        .arg(&cfg)
        .args(["--no-plots", "--no-parquet", "--quiet"])
        .output()
        .expect("runs"));
    // The reports name their own directory (in their reproduce command); otherwise the same.
    for f in ["report.json", "report.md", "report.html"] {
        assert!(
            common::text_without_dir(&first, f) == common::text_without_dir(&second, f),
            "{f} differs between the flag run and the config-file run"
        );
    }
    // --print-config says the same as the report.
    let printed = ok(bin().args(["analyze", "--print-config", "--config"]).arg(&cfg).output().expect("runs")).stdout;
    assert_eq!(String::from_utf8_lossy(&printed), String::from_utf8_lossy(&toml));
    // The defaults print and read back; an unknown key is refused by name, exit 2.
    let defaults = ok(bin().arg("config").output().expect("runs")).stdout;
    assert!(
        String::from_utf8_lossy(&defaults).contains("conf_threshold = 0.9"),
        "{}",
        String::from_utf8_lossy(&defaults)
    );
    std::fs::write(&cfg, "[detector]\nenter_confidense = 0.5\n").expect("writes");
    let o =
        bin().arg("analyze").arg(&log).arg("-o").arg(dir.join("bad")).arg("--config").arg(&cfg).output().expect("runs");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("enter_confidense") && err.contains("config.toml"), "{err}");
}

/// The stack a simulated log says drove it, and its logged plans' desired paths at 10 m.
fn stack_and_plans(path: &Path) -> (String, Vec<f64>) {
    let mut log = Log::open(path, &alc_core::Limits::DEFAULT).expect("opens");
    let mut diags = Diagnostics::default();
    let mut plans = Vec::new();
    let summary = read_streams(&mut log, &StreamOptions::default(), &mut diags, |ev| {
        if let StreamRecord::Plan(p) = ev.record {
            plans.push(alc_core::Cubic(p.d_poly).eval(10.0));
        }
        ControlFlow::Continue(())
    })
    .expect("reads");
    let prov = summary.read.metadata.iter().find(|m| m.name == "alc_forensics.provenance").expect("provenance");
    (prov.entries["stack"].clone(), plans)
}

#[test]
fn simulate_drives_every_pipeline_by_its_name() {
    let dir = scratch("simulate-stack");
    let scenario =
        ["--duration-s", "6", "--grid-step-m", "4", "--attack", "drp", "--patch-start-m", "60", "--seed", "4"];
    let sim = |out: &Path, extra: &[&str]| {
        ok(bin().arg("simulate").args(scenario).args(extra).arg("-o").arg(out).arg("--json").output().expect("runs"))
    };
    // The default stack is OpenPilot: naming it changes nothing, to the byte.
    let (plain, named) = (dir.join("plain.mcap"), dir.join("openpilot.mcap"));
    sim(&plain, &[]);
    sim(&named, &["--stack", "openpilot"]);
    assert!(
        std::fs::read(&plain).expect("plain") == std::fs::read(&named).expect("named"),
        "--stack openpilot is the default"
    );
    let (_, op_plans) = stack_and_plans(&plain);
    for p in Pipeline::ALL {
        let out = dir.join(format!("{p}.mcap"));
        let o = sim(&out, &["--stack", p.name()]);
        let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        assert_eq!(summary["stack"], p.name());
        let (stack, plans) = stack_and_plans(&out);
        assert_eq!(stack, p.name(), "the log records the stack that drove it");
        assert_eq!(plans.len(), op_plans.len());
        // Its /alc/plan is that stack's: the mitigated stacks plan differently once the attack
        // lowers the confidence.
        let differs = plans.iter().zip(&op_plans).any(|(a, b)| (a - b).abs() > 1e-6);
        assert_eq!(differs, p != Pipeline::OPENPILOT, "{p}");
    }
}
