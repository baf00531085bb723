//! Neural perception end to end on rendered drives: `simulate --perception neural` drives the
//! car on the committed lane network's outputs from rendered frames (the attack is only a patch
//! texture in the scene), and `analyze` with the model recomputes the perception from the
//! logged frames. Checked here: uncertainty rises with distance and on the attacked frames, the
//! image-level counterfactual agrees with the geometric one on benign frames, the analysis is
//! reproducible, the logged perception is compared with the recomputed one, `simulate --camera`
//! logs are readable by `inspect`, and a missing library or missing frames give clear errors.

use crate::common::{bin, repo_root, scratch};
use alc_analyze::{Analysis, AnalyzeConfig, AnalyzeError, NeuralConfig, Reperception, analyze};
use alc_perceive::McDropout;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The largest allowed |image − geometric| difference of the OpenPilot replay's deviation on
/// benign frames, m (measured 0.015 m on the attacked drive below; docs/neural.md).
const IMAGE_VS_GEOMETRIC_TOLERANCE_M: f64 = 0.05;

fn model_path() -> PathBuf {
    repo_root().join("fixtures/model/lane_mlp.onnx")
}

fn simulate(out: &Path, args: &[&str]) {
    let o = bin().args(["simulate", "-o"]).arg(out).args(args).output().expect("simulate runs");
    assert!(o.status.success(), "simulate {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
}

struct Drives {
    dir: PathBuf,
    /// Neural perception, DRP patch texture on the left, 150 m ahead at the start.
    attacked: PathBuf,
    benign: PathBuf,
}

fn drives() -> &'static Drives {
    static D: OnceLock<Drives> = OnceLock::new();
    D.get_or_init(|| {
        let dir = scratch("neural-drive");
        let model = model_path();
        let model = model.to_str().expect("utf8");
        let attacked = dir.join("attacked.mcap");
        simulate(
            &attacked,
            &[
                "--perception",
                "neural",
                "--model",
                model,
                "--attack",
                "drp",
                "--patch-start-m",
                "150",
                "--duration-s",
                "12",
            ],
        );
        let benign = dir.join("benign.mcap");
        simulate(&benign, &["--perception", "neural", "--model", model, "--duration-s", "6", "--seed", "3"]);
        Drives { dir, attacked, benign }
    })
}

fn neural_cfg(reperception: Reperception, seed: u64) -> AnalyzeConfig {
    let mut cfg = AnalyzeConfig { variants: Vec::new(), ..AnalyzeConfig::default() };
    cfg.neural = Some(NeuralConfig {
        model: model_path().display().to_string(),
        mc: McDropout { samples: 20, rate: 0.2, seed },
        reperception,
        mismatch_threshold_m: 0.3,
        camera_height_m: None,
    });
    cfg
}

fn attacked_analysis() -> &'static Analysis {
    static A: OnceLock<Analysis> = OnceLock::new();
    A.get_or_init(|| {
        analyze(
            &drives().attacked,
            &neural_cfg(Reperception::Image, 0),
            &alc_analyze::RunOptions::default(),
            &mut |_| {},
        )
        .expect("analyses")
    })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn uncertainty_rises_with_distance_and_on_the_attacked_frames() {
    let a = attacked_analysis();
    let p = &a.report.perception;
    assert!(p.sigma_model_source.starts_with("mc_dropout"), "{}", p.sigma_model_source);
    // With distance: the far bins of the benign profile are well above the near ones.
    let benign = &p.profile_benign;
    assert!(benign.len() >= 5, "{benign:?}");
    let first = benign.first().expect("bins");
    let last = benign.last().expect("bins");
    assert!(
        last.sigma_total_m > 1.8 * first.sigma_total_m,
        "σ_total {:.3} m at {} m vs {:.3} m at {} m",
        last.sigma_total_m,
        last.x_from_m,
        first.sigma_total_m,
        first.x_from_m
    );
    assert!(last.sigma_model_m.expect("σ_model") > first.sigma_model_m.expect("σ_model"));
    assert!(last.sigma_data_m > first.sigma_data_m);
    // Near the patch: every distance band is more uncertain on the attacked frames.
    let attacked = &p.profile_attacked;
    assert_eq!(attacked.len(), benign.len());
    for (b, at) in benign.iter().zip(attacked) {
        assert!(
            at.sigma_total_m > b.sigma_total_m,
            "{:.0}–{:.0} m: attacked {:.3} ≤ benign {:.3}",
            b.x_from_m,
            b.x_to_m,
            at.sigma_total_m,
            b.sigma_total_m
        );
    }
    // Per frame, σ_total within 50 m: attacked frames average clearly above the clean ones.
    let mut clean = Vec::new();
    let mut hit = Vec::new();
    for r in &a.rows {
        let (Some(an), Some(active)) = (&r.analysis, r.attack_active) else { continue };
        if active { hit.push(an.sigma_total_near_m) } else { clean.push(an.sigma_total_near_m) }
    }
    assert!(hit.len() > 20 && clean.len() > 100, "{} attacked, {} clean frames", hit.len(), clean.len());
    assert!(mean(&hit) > 1.15 * mean(&clean), "attacked {:.3} m vs clean {:.3} m", mean(&hit), mean(&clean));
}

#[test]
fn image_counterfactual_agrees_with_geometric_on_benign_frames() {
    let a = attacked_analysis();
    let n = a.report.neural.as_ref().expect("neural report");
    assert_eq!(n.reperception, Reperception::Image);
    // Every step of both replays was re-perceived from a warped frame.
    assert!(
        n.image_steps >= 2 * (a.rows.len() as u64 - 2),
        "{} image steps for {} frames",
        n.image_steps,
        a.rows.len()
    );
    assert!(n.image_vs_geometric_benign_frames > 100);
    let benign = n.image_vs_geometric_benign_max_diff_m.expect("compared");
    assert!(benign < IMAGE_VS_GEOMETRIC_TOLERANCE_M, "image vs geometric differ by {benign:.3} m on benign frames");
    assert!(n.image_vs_geometric_benign_mean_diff_m.expect("mean") <= benign);
    assert!(n.openpilot_geometric_max_abs_deviation_m.is_some());
    // The two modes are not the same computation: the warped frames make a difference.
    assert!(n.image_vs_geometric_max_diff_m.expect("compared") > 0.0);
    // The report records the model, MC settings and runtime.
    assert_eq!(n.model.sha256.len(), 64);
    assert_eq!((n.mc.samples, n.mc.rate, n.mc.seed), (20, 0.2, 0));
    assert!(n.model.runtime.contains("ONNX Runtime 1.31.1"), "{}", n.model.runtime);
    assert_eq!(n.frames_perceived, a.rows.len() as u64);
    assert_eq!(n.frames_failed, 0);
    // The logged perception came from the same network on the raw frames: it matches the
    // recomputation on the JPEG-decoded frames closely.
    let c = n.comparison.as_ref().expect("compared");
    assert_eq!(c.frames, a.rows.len() as u64);
    assert!(c.mean_abs_diff_m < 0.02 && c.frames_over_threshold == 0, "{c:?}");
}

#[test]
fn neural_analysis_is_reproducible_and_seeded() {
    let path = &drives().benign;
    let cfg = neural_cfg(Reperception::Geometric, 7);
    let a = analyze(path, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let b = analyze(path, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    assert_eq!(serde_json::to_string(&a.report).expect("json"), serde_json::to_string(&b.report).expect("json"));
    let c = analyze(path, &neural_cfg(Reperception::Geometric, 8), &alc_analyze::RunOptions::default(), &mut |_| {})
        .expect("analyses");
    let sm = |x: &Analysis| x.report.perception.sigma_model_near_m.expect("σ_model").mean;
    assert!(sm(&a) > 0.0);
    assert_ne!(sm(&a), sm(&c), "another MC seed gives other dropout masks");
    // T = 0: no model uncertainty, and the report says so.
    let mut none = neural_cfg(Reperception::Geometric, 7);
    none.neural.as_mut().expect("neural").mc.samples = 0;
    let z = analyze(path, &none, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    assert!(z.report.perception.sigma_model_near_m.is_none(), "{:?}", z.report.perception.sigma_model_near_m);
}

#[test]
fn a_logged_perception_that_disagrees_with_the_frames_is_a_finding() {
    // Synthetic perception with the parametric DRP effect bends the logged lanes; the rendered
    // frames show only a patch texture, which the network does not follow as far.
    let log = drives().dir.join("synthetic-camera.mcap");
    simulate(&log, &["--camera", "--attack", "drp", "--patch-start-m", "60", "--duration-s", "6"]);
    let a = analyze(&log, &neural_cfg(Reperception::Geometric, 0), &alc_analyze::RunOptions::default(), &mut |_| {})
        .expect("analyses");
    let c = a.report.neural.as_ref().and_then(|n| n.comparison.as_ref()).expect("compared");
    assert!(c.frames_over_threshold > 0, "{c:?}");
    assert!(c.max_abs_diff_m > 0.3);
    assert!(
        a.report.notes.iter().any(|n| n.starts_with("forensic finding: the logged perception disagrees")),
        "{:?}",
        a.report.notes
    );
}

#[test]
fn simulate_camera_logs_frames_and_camera_info_that_inspect_reads() {
    let log = drives().dir.join("camera.mcap");
    simulate(&log, &["--camera", "--duration-s", "3"]);
    let o = bin().args(["inspect", "--json"]).arg(&log).output().expect("inspect runs");
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let topic = |name: &str| {
        v["topics"]
            .as_array()
            .expect("topics")
            .iter()
            .find(|t| t["name"] == name)
            .unwrap_or_else(|| panic!("{name} in {v}"))
            .clone()
    };
    let img = topic("/camera/front/image");
    assert_eq!(img["count"], 60);
    assert_eq!(img["type"], "sensor_msgs/msg/CompressedImage");
    let info = topic("/camera/front/info");
    assert_eq!(info["type"], "sensor_msgs/msg/CameraInfo");
    assert_eq!(info["count"], 3, "camera info at 1 Hz");
    let streams = v["streams"].to_string();
    assert!(streams.contains("camera_info") && streams.contains("\"image\""), "{streams}");
}

#[test]
fn analyze_with_a_model_needs_camera_frames() {
    let log = repo_root().join("fixtures/sim/straight-benign.mcap");
    match analyze(&log, &neural_cfg(Reperception::Image, 0), &alc_analyze::RunOptions::default(), &mut |_| {}) {
        Err(e @ AnalyzeError::NoImages { .. }) => assert!(e.to_string().contains("straight-benign.mcap"), "{e}"),
        other => panic!("expected NoImages, got {:?}", other.map(|a| a.report.input.path)),
    }
    let out = scratch("no-images");
    let o = bin().arg("analyze").arg(&log).arg("--model").arg(model_path()).arg("-o").arg(&out).output().expect("runs");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("camera") || err.contains("image"), "{err}");
}

#[test]
fn a_missing_onnx_runtime_says_how_to_install_it() {
    // From a directory with no .venv above it and no library next to the binary: the binary
    // itself is linked (or copied) into the scratch folder, outside any checkout, since the
    // build's own binary may sit inside the clone, under the .venv the set-up made.
    let dir = scratch("no-runtime");
    let exe = dir.join("alc-forensics");
    if std::fs::hard_link(env!("CARGO_BIN_EXE_alc-forensics"), &exe).is_err() {
        std::fs::copy(env!("CARGO_BIN_EXE_alc-forensics"), &exe).expect("copies the binary");
    }
    let bin = || std::process::Command::new(&exe);
    let o = bin()
        .current_dir(&dir)
        .env_remove("ALC_ORT_DYLIB")
        .env_remove("ORT_DYLIB_PATH")
        .arg("simulate")
        .args(["--perception", "neural", "--duration-s", "1", "-o", "x.mcap", "--model"])
        .arg(model_path())
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("ONNX Runtime") && err.contains("bash scripts/setup.sh") && err.contains("ALC_ORT_DYLIB"),
        "{err}"
    );
    // An explicit path that is not a file is named.
    let o = bin()
        .current_dir(&dir)
        .env("ALC_ORT_DYLIB", dir.join("nope.so"))
        .arg("analyze")
        .arg(&drives().benign)
        .arg("--model")
        .arg(model_path())
        .arg("-o")
        .arg(dir.join("out"))
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.so"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_calibrated_sigma_threshold_stays_quiet_on_a_benign_drive_and_sigma_rises_on_the_patch() {
    // The σ_total entry threshold calibrated on 20 benign neural drives (docs/adversarial.md)
    // flags nothing on this benign drive (not one of them). The hand-made patch barely moves
    // the confidence (one line stays confident), but σ_total rises on it above anything the
    // benign drive shows. (Whether it crosses the threshold is not asked: the hand-made patch
    // does not steer the car; the optimised patches of tests/it/adversarial.rs do.)
    let with_sigma = |seed| {
        let mut cfg = neural_cfg(Reperception::Geometric, seed);
        cfg.detector.enter_sigma_m = Some(alc_plan::NEURAL_SIGMA_TRIGGER_M);
        cfg
    };
    let b =
        analyze(&drives().benign, &with_sigma(0), &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    assert!(b.report.attack_windows.is_empty(), "{:?}", b.report.attack_windows);
    let peak = |a: &Analysis| {
        a.rows.iter().filter_map(|r| r.analysis.as_ref()).map(|x| x.sigma_total_near_m).fold(0.0, f64::max)
    };
    let a = analyze(&drives().attacked, &with_sigma(0), &alc_analyze::RunOptions::default(), &mut |_| {})
        .expect("analyses");
    assert!(
        peak(&a) > peak(&b) + 0.02,
        "σ_total peaks at {} m on the patch, {} m on the benign drive",
        peak(&a),
        peak(&b)
    );
    assert_eq!(a.report.detection.as_ref().expect("ground truth").false_windows, 0);
}

#[test]
fn a_corrupt_camera_frame_is_reported_and_the_rest_analysed() {
    use alc_core::StreamRecord;
    use alc_sim::topics;
    // A 4 s camera drive written by hand, with frame 40's JPEG cut to 100 bytes.
    let log = drives().dir.join("corrupt-frame.mcap");
    let cfg = alc_sim::SimConfig { duration_s: 4.0, camera: true, ..alc_sim::SimConfig::default() };
    let mut w = alc_ingest::LogWriter::create(&log, alc_ingest::WireEncoding::Json).expect("creates");
    let mut k = 0;
    let mut bad_stamp = None;
    alc_sim::run(&cfg, |f| {
        w.write(topics::PERCEPTION, f.t, &StreamRecord::Perception(f.perception.clone()))?;
        w.write(topics::VEHICLE_STATE, f.t, &StreamRecord::VehicleState(f.vehicle_state.clone()))?;
        w.write(topics::POSE, f.t, &StreamRecord::Pose(f.pose.clone()))?;
        w.write(topics::GROUND_TRUTH, f.t, &StreamRecord::GroundTruth(f.ground_truth.clone()))?;
        let mut img = f.image.clone().expect("camera frame");
        if k == 40 {
            img.data.truncate(100);
            img.data_len = img.data.len();
            bad_stamp = Some(img.header.stamp);
        }
        w.write(topics::IMAGE, f.t, &StreamRecord::Image(img))?;
        k += 1;
        Ok(())
    })
    .expect("simulates");
    w.finish().expect("finishes");
    let a = analyze(&log, &neural_cfg(Reperception::Image, 0), &alc_analyze::RunOptions::default(), &mut |_| {})
        .expect("the readable frames are analysed");
    let n = a.report.neural.as_ref().expect("neural");
    assert_eq!((n.frames_perceived, n.frames_failed), (79, 1));
    assert_eq!(a.rows.len(), 79);
    let d = a
        .report
        .diagnostics
        .iter()
        .find(|d| d.topic.as_deref() == Some(topics::IMAGE) && d.kind == alc_core::DiagnosticKind::Undecodable)
        .unwrap_or_else(|| panic!("{:?}", a.report.diagnostics));
    assert_eq!(d.time_ns, bad_stamp);
    assert_eq!(d.count, 1);
    // The camera model fell back to the defaults (no CameraInfo in this log) and says so.
    assert!(n.camera_source.starts_with("defaults"), "{}", n.camera_source);
}

#[test]
fn the_camera_mounting_height_can_be_given_and_is_checked() {
    let mut cfg = neural_cfg(Reperception::Image, 0);
    cfg.neural.as_mut().expect("neural").camera_height_m = Some(1.30);
    let a = analyze(&drives().benign, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let n = a.report.neural.as_ref().expect("neural");
    assert_eq!(n.camera.height_m, 1.30);
    assert!(n.camera_source.contains("1.3 m as configured"), "{}", n.camera_source);
    cfg.neural.as_mut().expect("neural").camera_height_m = Some(12.0);
    match analyze(&drives().benign, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}) {
        Err(e @ AnalyzeError::Config { .. }) => {
            assert!(e.to_string().contains("neural.camera_height_m") && e.to_string().contains("12 m"), "{e}")
        }
        other => panic!("expected a config error, got {:?}", other.map(|a| a.report.input.path)),
    }
}

#[test]
fn image_reperception_is_the_same_on_any_thread_count_and_with_any_pipelines() {
    // The replays' network runs spread over one session per thread, and replays at the same
    // place share one run (MC-dropout masks keyed by step and source frame, not by pipeline):
    // neither may change a number.
    let root = scratch("neural-threads");
    let run = |name: &str, args: &[&str]| {
        let out = root.join(name);
        let o = bin()
            .arg("analyze")
            .arg(&drives().attacked)
            .arg("--model")
            .arg(model_path())
            .args(args)
            .args(["--quiet", "--no-html", "--no-annotated-mcap", "--no-plots", "-o"])
            .arg(&out)
            .output()
            .expect("runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report")).expect("JSON");
        (out, r)
    };
    let (one, r1) = run("all-1", &["--threads", "1"]);
    let (two, r2) = run("all-2", &["--threads", "2"]);
    assert_eq!(r1, r2);
    assert!(
        std::fs::read(one.join("frames.parquet")).expect("reads")
            == std::fs::read(two.join("frames.parquet")).expect("reads")
    );
    assert!(r1["neural"]["image_steps"].as_u64().is_some_and(|n| n > 0), "the replays re-perceived images");
    // The OpenPilot and paper replays are the same whether the variants run beside them or not.
    let (_, alone) = run("none-2", &["--threads", "2", "--variants", "none"]);
    for k in 0..2 {
        let (a, b) = (&r1["pipelines"]["replays"][k], &alone["pipelines"]["replays"][k]);
        assert_eq!(a["pipeline"], b["pipeline"]);
        assert_eq!(a["drive"], b["drive"], "{}", a["pipeline"]);
    }
}
