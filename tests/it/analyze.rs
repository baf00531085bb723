//! The analysis on the bundled fixtures, checked against their manifest (fixtures/sim):
//! benign drives give no window and stay centred in every replay; attacked drives are flagged
//! within 0.5 s of the patch coming into view, the OpenPilot replay leaves the lane like the
//! logged drive, and the best mitigation keeps the car in its lane.

use crate::common::repo_root;
use alc_analyze::{Analysis, AnalyzeConfig, DriveMetrics, Pipeline, analyze};
use std::sync::OnceLock;

#[derive(serde::Deserialize)]
struct Manifest {
    fixtures: Vec<Expected>,
}

#[derive(serde::Deserialize)]
struct Expected {
    name: String,
    file: String,
    attack_present: bool,
    patch_in_view_s: Option<f64>,
    openpilot_leaves_lane: bool,
    frames: u64,
}

/// Every fixture analysed once (all variants), shared by the tests of this binary.
fn analyses() -> &'static [(Expected, Analysis)] {
    static ALL: OnceLock<Vec<(Expected, Analysis)>> = OnceLock::new();
    ALL.get_or_init(|| {
        let text = std::fs::read_to_string(repo_root().join("fixtures/sim/manifest.json")).expect("manifest");
        let manifest: Manifest = serde_json::from_str(&text).expect("manifest parses");
        manifest
            .fixtures
            .into_iter()
            .map(|e| {
                let a = analyze(
                    &repo_root().join(&e.file),
                    &AnalyzeConfig::default(),
                    &alc_analyze::RunOptions::default(),
                    &mut |_| {},
                )
                .unwrap_or_else(|err| panic!("{}: {err}", e.name));
                (e, a)
            })
            .collect()
    })
}

fn max_dev(m: Option<&DriveMetrics>, what: &str) -> f64 {
    m.and_then(|m| m.max_abs_deviation_m).unwrap_or_else(|| panic!("{what} has a max deviation"))
}

fn replay<'a>(a: &'a Analysis, name: &str) -> &'a alc_analyze::ReplayMetrics {
    let p = Pipeline::from_name(name).expect("a registered pipeline");
    a.report.pipelines.replay(p).unwrap_or_else(|| panic!("{name} replayed"))
}

fn secs(a: &Analysis, t: alc_core::TimeNs) -> f64 {
    t.secs_since(a.report.input.start_time_ns.expect("start"))
}

#[test]
fn benign_drives_have_no_window_and_every_replay_stays_centred() {
    for (e, a) in analyses().iter().filter(|(e, _)| !e.attack_present) {
        let r = &a.report;
        assert_eq!(r.perception.frames, e.frames, "{}", e.name);
        assert!(r.attack_windows.is_empty(), "{}: {:?}", e.name, r.attack_windows);
        assert!(r.diagnostics.is_empty(), "{}: {:?}", e.name, r.diagnostics);
        assert_eq!(r.pipelines.replays.len(), Pipeline::ALL.len(), "{}: every pipeline replayed", e.name);
        for m in &r.pipelines.replays {
            assert!(
                m.drive.max_abs_deviation_m.expect("dev") < 0.2,
                "{}: {} {:?}",
                e.name,
                m.pipeline,
                m.drive.max_abs_deviation_m
            );
            assert_eq!(m.low_confidence_frames, 0, "{}: {} engaged on a benign drive", e.name, m.pipeline);
        }
        let d = r.detection.as_ref().expect("ground truth in the log");
        assert_eq!(d.false_windows, 0);
    }
}

#[test]
fn attacks_are_flagged_within_half_a_second_of_the_patch_coming_into_view() {
    for (e, a) in analyses().iter().filter(|(e, _)| e.attack_present) {
        let r = &a.report;
        let onset = e.patch_in_view_s.expect("attacked fixtures have an onset");
        let d = r.detection.as_ref().expect("ground truth");
        let (truth_start, truth_end) = d.true_attack_intervals[0];
        let w = r
            .attack_windows
            .iter()
            .find(|w| w.start_time_ns < truth_end && w.end_time_ns > truth_start)
            .unwrap_or_else(|| panic!("{}: no window overlaps the attack", e.name));
        let start = secs(a, w.start_time_ns);
        assert!(
            start >= onset - 1e-9 && start <= onset + 0.5,
            "{}: window at {start:.2} s, patch in view at {onset:.2} s",
            e.name
        );
        assert!(w.min_confidence < 0.9);
        assert_eq!(d.false_windows, 0, "{}", e.name);
        assert!(d.detection_latency_s[0].expect("detected") <= 0.5);
        assert!(d.frame_recall.expect("recall") > 0.8, "{}: recall {:?}", e.name, d.frame_recall);
    }
}

#[test]
fn the_openpilot_replay_reproduces_the_logged_drive() {
    // The log was made by the same stack on the same plant: re-perceiving the logged frames
    // from the replayed pose must give back the logged drive, benign or attacked.
    for (e, a) in analyses() {
        let r = &a.report;
        let logged = max_dev(r.pipelines.logged.as_ref(), "logged");
        let op_m = replay(a, "openpilot");
        let op = op_m.drive.max_abs_deviation_m.expect("dev");
        // The two deviations are measured against different references (the ground truth's
        // per-frame offset, the centre line rebuilt from it), which agree to a few mm.
        assert!((op - logged).abs() < 0.01, "{}: replay {op:.3} m vs logged {logged:.3} m", e.name);
        let from_logged = op_m.max_abs_deviation_from_logged_m.expect("distance from the logged track");
        // Measured against the logged track resampled every 0.5 m (its chords cut the corners
        // between the logged poses by up to about a millimetre while the car swerves): 1 mm is
        // that reference's resolution; the poses themselves match exactly (tests/it/replay_timing.rs).
        assert!(from_logged < 1e-3, "{}: the replay strays {from_logged:.3e} m from the logged track", e.name);
        assert_eq!(op_m.drive.lane_departure, e.openpilot_leaves_lane, "{}", e.name);
        assert_eq!(r.pipelines.logged.as_ref().expect("logged").lane_departure, e.openpilot_leaves_lane);
        assert_eq!(op_m.mpc_failures, 0);
        assert_eq!(
            op_m.mpc_outcomes.get(&alc_control::MpcStatus::Solved).copied(),
            Some(e.frames),
            "{}: {:?}",
            e.name,
            op_m.mpc_outcomes
        );
    }
}

#[test]
fn the_best_mitigation_keeps_the_attacked_car_in_its_lane() {
    for (e, a) in analyses().iter().filter(|(e, _)| e.attack_present) {
        let r = &a.report;
        let op = max_dev(Some(&replay(a, "openpilot").drive), "openpilot");
        let threshold = r.reference.departure_threshold_m;
        assert!((threshold - 0.735).abs() < 1e-9, "(3.6 m − 2.13 m)/2: {threshold}");
        assert!(op > threshold, "{}: the attack makes OpenPilot leave the lane ({op:.3} m)", e.name);
        // The paper's method, faithfully: it reduces the deviation (but, on this stack, not
        // enough: docs/mitigation.md).
        let paper = replay(a, "mitigated");
        let paper_max = paper.drive.max_abs_deviation_m.expect("dev");
        assert!(paper_max < op, "{}", e.name);
        assert!(
            paper.deviation_reduction_pct.expect("reduction") > 10.0,
            "{}: {:?}",
            e.name,
            paper.deviation_reduction_pct
        );
        assert!(
            paper.drive.min_speed_mps.expect("speed") < a.rows[0].logged_speed_mps.expect("speed") - 1.0,
            "speed adaptation slowed the car"
        );
        // The requirement: the best mitigation keeps the car in its lane, with at least the
        // reduction the paper claims as its floor (55 %). How much better than that it does is
        // not bounded: a better mitigation passes.
        let best = r.best_mitigation.as_ref().expect("a best mitigation");
        assert!(
            !best.lane_departure && best.max_abs_deviation_m < threshold,
            "{}: {} leaves the lane ({:.3} m)",
            e.name,
            best.pipeline,
            best.max_abs_deviation_m
        );
        let red = best.deviation_reduction_pct.expect("reduction");
        assert!(red >= 55.0, "{}: {} reduction {red:.1} % below the paper's 55 %", e.name, best.pipeline);
        assert!(best.pipeline.role().mitigates(), "ablations do not compete");
        // Ablations do what they remove: without bounds or speed adaptation, no better than
        // the method.
        for v in ["no-bounds", "no-speed-adaptation"] {
            assert!(replay(a, v).drive.max_abs_deviation_m.expect("dev") > paper_max - 0.02, "{}: {v}", e.name);
        }
    }
}

#[test]
fn the_report_agrees_with_its_rows() {
    for (e, a) in analyses() {
        let r = &a.report;
        assert_eq!(a.rows.len() as u64, r.perception.frames);
        // Every frame in a window is marked with it, and only those.
        for row in &a.rows {
            let w = r.attack_windows.iter().position(|w| w.contains(row.stamp));
            assert_eq!(row.window, w, "{}", e.name);
        }
        for m in &r.pipelines.replays {
            let idx = a.pipeline_index(m.pipeline).expect("a column per replay");
            let max =
                a.rows.iter().filter_map(|row| row.pipelines[idx].map(|p| p.deviation_m.abs())).fold(0.0, f64::max);
            assert!((max - max_dev(Some(&m.drive), m.pipeline.name())).abs() < 1e-12, "{}: {}", e.name, m.pipeline);
            assert_eq!(m.mpc_outcomes.values().sum::<u64>(), m.drive.frames, "every step's outcome counted");
        }
    }
}

#[test]
fn replays_that_follow_their_leader_give_the_outputs_of_replays_on_their_own() {
    // The variants follow `mitigated` while they would decide alike and fork where they first
    // differ (alc_replay::Following); --no-replay-sharing turns that off. Attacked and benign
    // drives, one and two threads (a leader copied to both): every output the same bytes.
    let root = crate::common::scratch("sharing");
    let run = |log: &str, threads: &str, share: bool| {
        let out = root.join(format!("{}-{threads}-{share}", log.replace('/', "_")));
        let mut cmd = crate::common::bin();
        cmd.current_dir(crate::common::repo_root()).args([
            "analyze",
            log,
            "--threads",
            threads,
            "--quiet",
            "--no-html",
        ]);
        if !share {
            cmd.arg("--no-replay-sharing");
        }
        let o = cmd.arg("-o").arg(&out).output().expect("runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    for log in [
        "fixtures/sim/straight-drp-left.mcap",
        "fixtures/sim/comma2k19-drp-left.mcap",
        "fixtures/sim/curved-benign.mcap",
    ] {
        let alone = run(log, "1", false);
        for threads in ["1", "2"] {
            let shared = run(log, threads, true);
            for f in ["frames.parquet", "annotated.mcap", "plots/deviation.png"] {
                assert!(
                    std::fs::read(alone.join(f)).expect("reads") == std::fs::read(shared.join(f)).expect("reads"),
                    "{log}: {f} differs with shared replays on {threads} thread(s)"
                );
            }
            assert_eq!(
                crate::common::text_without_dir(&alone, "report.json"),
                crate::common::text_without_dir(&shared, "report.json"),
                "{log}"
            );
        }
    }
}

#[test]
fn the_outputs_are_byte_identical_for_any_thread_count() {
    let root = crate::common::scratch("threads");
    let run = |n: &str| {
        let out = root.join(format!("t{n}"));
        let o = crate::common::bin()
            .current_dir(crate::common::repo_root())
            .args(["analyze", "fixtures/sim/curved-drp-right.mcap", "--threads", n, "--quiet", "--no-html", "-o"])
            .arg(&out)
            .output()
            .expect("runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let one = run("1");
    for n in ["2", "5"] {
        let other = run(n);
        for f in ["report.json", "frames.parquet", "annotated.mcap", "plots/deviation.png", "config.toml"] {
            assert!(
                std::fs::read(one.join(f)).expect("reads") == std::fs::read(other.join(f)).expect("reads"),
                "{f} differs between --threads 1 and --threads {n}"
            );
        }
        // report.md names its own directory in the reproduce command; otherwise the same.
        assert_eq!(
            crate::common::text_without_dir(&one, "report.md"),
            crate::common::text_without_dir(&other, "report.md")
        );
    }
    // Nine replays ran (OpenPilot, the paper's method, seven variants).
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("report.json")).expect("reads")).expect("JSON");
    assert_eq!(r["pipelines"]["replays"].as_array().map(Vec::len), Some(9));
    let o = crate::common::bin().args(["analyze", "x.mcap", "-o", "x", "--threads", "0"]).output().expect("runs");
    assert_eq!(o.status.code(), Some(2), "0 threads is a usage error");
}
