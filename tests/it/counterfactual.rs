//! The counterfactual checked against the stack actually driving: on every attacked fixture,
//! each pipeline's replay (from the OpenPilot log) must give the same lane-departure verdict as
//! `simulate --stack P` on the same scenario, and the same max |deviation| within 0.05 m.
//!
//! The tolerance comes from the measured validity table (docs/counterfactual.md,
//! `cargo run --release -p alc_analyze --example counterfactual`): over 18 attacked synthetic
//! scenarios the largest replay error of any pipeline is 0.040 m (mean 0.000–0.007 m per
//! pipeline); 0.05 m covers it and is 7 % of the 0.735 m departure threshold. A departure time
//! may differ by a frame or two (0.05 s measured).

use crate::common::{bin, repo_root, scratch};
use alc_analyze::{AnalyzeConfig, analyze};
use serde_json::Value as J;

#[test]
fn every_replayed_pipeline_agrees_with_the_same_stack_driving() {
    let root = repo_root();
    let specs: J = serde_json::from_str(&std::fs::read_to_string(root.join("fixtures/sim/specs.json")).expect("specs"))
        .expect("json");
    let dir = scratch("counterfactual");
    let mut checked = 0;
    for spec in specs["fixtures"].as_array().expect("fixtures") {
        let name = spec["name"].as_str().expect("name");
        let args: Vec<&str> = spec["args"].as_array().expect("args").iter().map(|a| a.as_str().expect("arg")).collect();
        if !args.contains(&"drp") {
            continue;
        }
        let a = analyze(
            &root.join(format!("fixtures/sim/{name}.mcap")),
            &AnalyzeConfig::default(),
            &alc_analyze::RunOptions::default(),
            &mut |_| {},
        )
        .expect("analyses");
        let t0 = a.report.input.start_time_ns.expect("start");
        for m in &a.report.pipelines.replays {
            let out = dir.join(format!("{name}-{}.mcap", m.pipeline));
            let o = bin()
                .current_dir(&root)
                .arg("simulate")
                .args(&args)
                .args(["--stack", m.pipeline.name(), "--json", "-o"])
                .arg(&out)
                .output()
                .expect("runs");
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let driven: J = serde_json::from_slice(&o.stdout).expect("summary");
            let driven_max = driven["max_abs_offset_m"].as_f64().expect("max");
            let replay_max = m.drive.max_abs_deviation_m.expect("deviation");
            let driven_departs = !driven["first_departure_s"].is_null();
            assert_eq!(
                m.drive.lane_departure, driven_departs,
                "{name}, {}: replay departs {} but the stack driving departs {driven_departs}",
                m.pipeline, m.drive.lane_departure
            );
            assert!(
                (replay_max - driven_max).abs() <= 0.05,
                "{name}, {}: replay {replay_max:.3} m, driven {driven_max:.3} m",
                m.pipeline
            );
            if let (Some(t), Some(d)) = (m.drive.first_departure_time_ns, driven["first_departure_s"].as_f64()) {
                let dt = t.secs_since(t0) - d;
                assert!(dt.abs() <= 0.1 + 1e-9, "{name}, {}: departure {dt:+.2} s off", m.pipeline);
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 3 * alc_analyze::Pipeline::ALL.len(), "three attacked fixtures, every pipeline");
}
