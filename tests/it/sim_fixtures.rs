//! The simulated fixtures: each is what its generator command writes (byte for byte), its
//! manifest entry is what the log shows, and the logged plan is what OpenPilot's planner
//! computes from the logged perception.

use crate::common::{bin, repo_root, scratch};
use alc_core::{Diagnostics, StreamRecord, TimeNs};
use alc_ingest::{Log, MetadataRecord, StreamOptions, read_streams};
use alc_plan::OpenPilotPlanner;
use serde_json::Value as J;
use std::ops::ControlFlow;
use std::path::Path;

fn json(path: &Path) -> J {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json")
}

fn records(path: &Path) -> (Vec<(TimeNs, StreamRecord)>, Vec<MetadataRecord>) {
    let mut log = Log::open(path, &alc_core::Limits::DEFAULT).expect("open");
    let mut diags = Diagnostics::default();
    let mut out = Vec::new();
    let summary = read_streams(&mut log, &StreamOptions::default(), &mut diags, |ev| {
        out.push((ev.log_time, ev.record));
        ControlFlow::Continue(())
    })
    .expect("reads");
    assert!(!diags.has_damage(), "{}: {:?}", path.display(), diags.entries());
    (out, summary.read.metadata)
}

#[test]
fn fixtures_are_what_their_generator_writes() {
    let root = repo_root();
    let specs = json(&root.join("fixtures/sim/specs.json"));
    let dir = scratch("sim-fixtures");
    for spec in specs["fixtures"].as_array().expect("fixtures") {
        let name = spec["name"].as_str().expect("name");
        let args: Vec<&str> = spec["args"].as_array().expect("args").iter().map(|a| a.as_str().expect("arg")).collect();
        let out = dir.join(format!("{name}.mcap"));
        let run = bin().current_dir(&root).arg("simulate").args(&args).arg("-o").arg(&out).output().expect("runs");
        assert!(run.status.success(), "{name}: {}", String::from_utf8_lossy(&run.stderr));
        let committed = std::fs::read(root.join(format!("fixtures/sim/{name}.mcap"))).expect("committed fixture");
        assert!(
            committed == std::fs::read(&out).expect("generated"),
            "fixtures/sim/{name}.mcap drifted from its generator; run scripts/regen-fixtures.sh"
        );
    }
}

#[test]
fn manifest_outcomes_are_what_the_logs_show() {
    let root = repo_root();
    let manifest = json(&root.join("fixtures/sim/manifest.json"));
    let entries = manifest["fixtures"].as_array().expect("fixtures");
    assert_eq!(entries.len(), 6);
    for e in entries {
        let name = e["name"].as_str().expect("name");
        let (recs, metadata) = records(&root.join(e["file"].as_str().expect("file")));
        let start = recs.first().expect("records").0;
        let rel = |t: TimeNs| (t.secs_since(start) * 1000.0).round() / 1000.0;
        let truth: Vec<_> = recs
            .iter()
            .filter_map(|(_, r)| if let StreamRecord::GroundTruth(g) = r { Some(g) } else { None })
            .collect();
        assert_eq!(truth.len() as u64, e["frames"].as_u64().expect("frames"), "{name}");
        let onset = truth.iter().find(|g| g.attack_active).map(|g| rel(g.header.stamp));
        assert_eq!(onset, e["patch_in_view_s"].as_f64(), "{name}: attack onset");
        assert_eq!(onset.is_some(), e["attack_present"].as_bool().expect("present"), "{name}");
        let departure = truth
            .iter()
            .find(|g| {
                g.lateral_offset_from_center_m.abs()
                    > alc_world::departure_threshold_m(g.lane_width_m, alc_control::VehicleParams::rav4().width_m)
            })
            .map(|g| rel(g.header.stamp));
        assert_eq!(departure, e["first_departure_s"].as_f64(), "{name}: departure");
        assert_eq!(departure.is_some(), e["openpilot_leaves_lane"].as_bool().expect("leaves"), "{name}");
        if let Some(side) = e["attack_side"].as_str() {
            let worst = truth
                .iter()
                .map(|g| g.lateral_offset_from_center_m)
                .fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a });
            assert_eq!(worst > 0.0, side == "left", "{name}: leaves towards the attack side");
        }
        let attack_meta = metadata.iter().find(|m| m.name == "alc_forensics.attack").expect("attack metadata");
        assert_eq!(attack_meta.entries["kind"], if onset.is_some() { "drp" } else { "none" }, "{name}");
        let prov = metadata.iter().find(|m| m.name == "alc_forensics.provenance").expect("provenance");
        assert_eq!(prov.entries["plant"], "dynamic-bicycle", "{name}: the log says which plant was used");
    }
}

/// `/alc/plan` equals what OpenPilot's planner computes from `/alc/perception` and the logged
/// speed, re-derived frame by frame from the log alone.
#[test]
fn logged_plan_is_rederived_from_logged_perception() {
    for name in ["straight-drp-left", "curved-drp-right", "comma2k19-benign"] {
        let (recs, _) = records(&repo_root().join(format!("fixtures/sim/{name}.mcap")));
        let mut planner = OpenPilotPlanner::default();
        let mut speed = None;
        let mut perception = std::collections::BTreeMap::new();
        let mut checked = 0;
        for (_, r) in &recs {
            match r {
                StreamRecord::VehicleState(v) => speed = Some((v.header.stamp, v.speed_mps)),
                StreamRecord::Perception(p) => {
                    perception.insert(p.header.stamp, p.clone());
                }
                StreamRecord::Plan(plan) => {
                    let frame = perception.get(&plan.header.stamp).expect("the plan's frame is logged before it");
                    let (t, v) = speed.expect("speed logged first");
                    assert_eq!(t, plan.header.stamp);
                    let re = planner.plan(frame, v).expect("plans");
                    let close = |a: &[f64; 4], b: &[f64; 4]| {
                        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + y.abs()))
                    };
                    assert!(
                        close(&re.d_poly.0, &plan.d_poly),
                        "{name} at {}: {:?} vs {:?}",
                        plan.header.stamp,
                        re.d_poly,
                        plan.d_poly
                    );
                    assert!(
                        close(&re.l_poly.0, &plan.l_poly)
                            && close(&re.r_poly.0, &plan.r_poly)
                            && close(&re.p_poly.0, &plan.p_poly)
                    );
                    assert!(
                        (re.lr_prob - plan.confidence).abs() < 1e-9
                            && (re.lane_width_m - plan.lane_width_m).abs() < 1e-9
                    );
                    assert_eq!((re.l_prob, re.r_prob), (plan.l_prob, plan.r_prob));
                    checked += 1;
                }
                _ => {}
            }
        }
        assert!(checked >= 200, "{name}: {checked} plans");
    }
}
