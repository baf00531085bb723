//! Frames per second of `analyze --model` (the committed lane network, MC dropout T = 20,
//! p = 0.2) on a 20 s, 20 Hz rendered drive (400 JPEG frames), against the paper's 20 Hz
//! camera. Three configurations: perception only (T = 20, geometric re-perception in the two
//! replays), the default (image re-perception: each replay step warps the frame and runs the
//! network again, plus the geometric OpenPilot check), and the default with the 7 variants.
//! The analysis runs on the default threads (every CPU: the replays' network runs spread over one
//! session per thread).
//! `cargo bench -p alc_analyze --bench neural`

mod common;

use alc_analyze::{AnalyzeConfig, NeuralConfig, Pipeline, Reperception, analyze};
use alc_ingest::WireEncoding;
use alc_perceive::{GrayImage, LaneModel, McDropout};
use alc_sim::{AttackSide, DrpAttack, NeuralPerception, SimConfig, simulate_to_log};
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/model/lane_mlp.onnx");
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("neural-20s.mcap");
    let mc = McDropout { samples: 20, rate: 0.2, seed: 0 };
    let sim = SimConfig {
        duration_s: 20.0,
        attack: Some(DrpAttack::new(AttackSide::Left, 250.0, 38.0, 1.0)),
        neural: Some(NeuralPerception { model: model.clone(), mc }),
        seed: 7,
        ..SimConfig::default()
    };
    let t0 = Instant::now();
    simulate_to_log(&sim, &log, WireEncoding::Json).expect("simulates");
    let sim_s = t0.elapsed().as_secs_f64();
    let size = std::fs::metadata(&log).map_or(0, |m| m.len());
    println!(
        "input: 20 s rendered drive, 400 frames 160x80 JPEG, patch at 250 m, MCAP {:.2} MB (simulate --perception neural: {sim_s:.2} s wall, {:.0} frames/s)",
        size as f64 / 1e6,
        400.0 / sim_s
    );

    // The network alone, per frame.
    let mut m = LaneModel::load(&model).expect("model");
    let img = GrayImage { width: 160, height: 80, pixels: (0..160 * 80).map(|i| (i % 251) as u8).collect() };
    for t in [0usize, 20] {
        let mc = McDropout { samples: t, ..mc };
        let n = 200;
        let t0 = Instant::now();
        for k in 0..n {
            m.perceive(&img, &mc, k).expect("perceives");
        }
        let per = t0.elapsed().as_secs_f64() / n as f64;
        println!("network per frame (T = {t:2}): {:.2} ms ({:.0} frames/s)", per * 1e3, 1.0 / per);
    }

    let neural =
        |reperception| Some(NeuralConfig { mc, reperception, ..NeuralConfig::new(model.display().to_string()) });
    for (label, reperception, variants) in [
        ("perception only, geometric replays", Reperception::Geometric, vec![]),
        ("image re-perception, 2 replays + check", Reperception::Image, vec![]),
        ("image re-perception, 2 replays + 7 variants", Reperception::Image, Pipeline::variants().collect()),
    ] {
        let cfg = AnalyzeConfig { variants, neural: neural(reperception), ..AnalyzeConfig::default() };
        let (cpu, wall) = common::median_run(3, || {
            let a = analyze(&log, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
            assert_eq!(a.rows.len(), 400);
        });
        println!(
            "analyze --model, T = 20 ({label:44}): median CPU {cpu:.2} s, wall {wall:.2} s, {:.0} frames/s ({:.1}x the 20 Hz camera)",
            400.0 / wall,
            400.0 / wall / 20.0
        );
    }
}
