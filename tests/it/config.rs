//! Configuration and pipeline names at the process boundary: the configuration a report
//! records runs the same analysis again, byte for byte; `simulate --stack` drives any pipeline
//! by the name `analyze` reports it under.

use crate::common::{bin, repo_root, scratch};
use alc_core::{Diagnostics, StreamRecord};
use alc_engine::Pipeline;
use alc_ingest::{Log, StreamOptions, read_streams};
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
            crate::common::text_without_dir(&first, f) == crate::common::text_without_dir(&second, f),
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

/// The flags, keys and defaults of docs/settings.md's first table.
fn settings_table() -> Vec<(String, String, String)> {
    let text = std::fs::read_to_string(repo_root().join("docs/settings.md")).expect("docs/settings.md");
    let section = text.split("## `analyze` and `audit`").nth(1).expect("the analysis section");
    let section = section.split("\n## ").next().unwrap_or_default();
    let cell = |c: &str| c.trim().trim_matches('`').replace("\\|", "|");
    section
        .lines()
        .filter(|l| l.starts_with("| `--"))
        .map(|l| {
            let cols: Vec<&str> = l.trim_matches('|').split(" | ").collect();
            let flag = cell(cols[0]).split_whitespace().next().unwrap_or_default().to_owned();
            (flag, cell(cols[1]), cell(cols[2]))
        })
        .collect()
}

#[test]
fn the_help_the_printed_configuration_and_the_settings_table_agree() {
    let rows = settings_table();
    assert!(rows.len() > 30, "{rows:?}");
    let defaults: toml::Table =
        String::from_utf8_lossy(&ok(bin().arg("config").output().expect("runs")).stdout).parse().expect("TOML");
    let printed: toml::Table =
        String::from_utf8_lossy(&ok(bin().args(["analyze", "--print-config"]).output().expect("runs")).stdout)
            .parse()
            .expect("TOML");
    assert_eq!(printed, defaults, "--print-config without flags prints the defaults");
    let help =
        String::from_utf8_lossy(&ok(bin().args(["analyze", "--help"]).output().expect("runs")).stdout).to_string();
    let help = help.split_whitespace().collect::<Vec<_>>().join(" ");
    for (flag, key, default) in &rows {
        assert!(help.contains(flag.as_str()), "`analyze --help` has no {flag}");
        assert!(
            help.contains(&format!("[default: {default}]")),
            "`analyze --help` does not show {flag}'s default {default}"
        );
        // Where the default configuration holds the key as a plain value, the table says it.
        let mut v = Some(toml::Value::Table(defaults.clone()));
        for seg in key.split('.') {
            v = v.and_then(|t| t.as_table().and_then(|t| t.get(seg)).cloned());
        }
        match v {
            Some(toml::Value::String(s)) => assert_eq!(&s, default, "{flag} ({key})"),
            Some(x @ (toml::Value::Float(_) | toml::Value::Integer(_) | toml::Value::Boolean(_))) => {
                assert_eq!(&x.to_string(), default, "{flag} ({key})")
            }
            _ => {}
        }
    }
    // A flag sets its key in what --print-config prints: one from each kind.
    for (args, key, want) in [
        (&["--enter-confidence", "0.8"][..], "detector.enter_confidence", "0.8"),
        (&["--bound-fit", "off"], "mitigation.bounds", "\"off\""),
        (&["--frame-source", "hold_best"], "mitigation.source.kind", "\"hold_best\""),
        (&["--no-reproject"], "mitigation.source.reproject", "false"),
        (&["--limit", "max_channels=12"], "limits.max_channels", "12"),
        (&["--topic", "pose=/odom"], "topics.pose", "\"/odom\""),
    ] {
        let out: toml::Table = String::from_utf8_lossy(
            &ok(bin().args(["analyze", "--print-config"]).args(args).output().expect("runs")).stdout,
        )
        .parse()
        .expect("TOML");
        let mut v = Some(toml::Value::Table(out));
        for seg in key.split('.') {
            v = v.and_then(|t| t.as_table().and_then(|t| t.get(seg)).cloned());
        }
        assert_eq!(v.map(|v| v.to_string()).as_deref(), Some(want), "{args:?} sets {key}");
    }
}

#[test]
fn no_static_mutable_state_or_environment_variable_decides_a_result() {
    // What an analysis depends on is its configuration and its input; run options travel as
    // arguments. Every process-wide mutable static and every environment variable the library
    // and CLI code reads is listed here, with why it decides no result.
    let allowed: [(&str, &str, &str); 4] = [
        ("crates/alc_perceive/src/runtime.rs", "env", "where the ONNX Runtime library is: it loads it"),
        ("crates/alc_report/src/staging.rs", "static", "a counter naming staging folders"),
        ("crates/alc_ingest/src/jsonschema.rs", "env", "a test's ALC_UPDATE_SCHEMAS"),
        ("cli/src/settings.rs", "env", "a test's ALC_UPDATE_DOCS"),
    ];
    let mut files = Vec::new();
    let mut dirs = vec![repo_root().join("cli/src")];
    for c in std::fs::read_dir(repo_root().join("crates")).expect("crates").flatten() {
        dirs.push(c.path().join("src"));
    }
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    let mut found = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(repo_root()).expect("in the repo").display().to_string();
        // The fuzz harness and the audit's signal flags are process plumbing, not analysis.
        if rel.starts_with("crates/alc_fuzz/") || rel == "cli/src/audit_run.rs" {
            continue;
        }
        let text = std::fs::read_to_string(f).expect("reads");
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or_default();
            let mutable_static = code.contains("static mut ")
                || (code.contains("static ") && ["Atomic", "RwLock", "Mutex", "Cell"].iter().any(|t| code.contains(t)));
            let env = code.contains("env::var");
            for (hit, kind) in [(mutable_static, "static"), (env, "env")] {
                if hit && !allowed.iter().any(|(file, k, _)| *file == rel && *k == kind) {
                    found.push(format!("{rel}:{}: {}", n + 1, line.trim()));
                }
            }
        }
    }
    assert!(found.is_empty(), "process-wide state or an environment read in library code: {found:#?}");
}
