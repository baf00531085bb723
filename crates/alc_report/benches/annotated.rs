//! The cost of `annotated.mcap` against the analysis it annotates: a 20 s attacked drive with
//! camera frames (400 frames), analysed with every pipeline; the annotated file written in full
//! and without the camera frames. Best of three runs each.
//! `cargo bench -p alc_report --bench annotated`

use alc_analyze::{AnalyzeConfig, analyze};
use alc_ingest::WireEncoding;
use alc_report::{AnnotatedMcap, write_annotated};
use alc_sim::{AttackSide, DrpAttack, SimConfig, simulate_to_log};
use std::time::Instant;

fn best(mut f: impl FnMut()) -> f64 {
    (0..3)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("drive.mcap");
    let cfg = SimConfig {
        duration_s: 20.0,
        camera: true,
        attack: Some(DrpAttack::new(AttackSide::Left, 200.0, 38.0, 1.0)),
        seed: 41,
        ..SimConfig::default()
    };
    simulate_to_log(&cfg, &log, WireEncoding::Json).expect("simulates");
    let input = std::fs::metadata(&log).expect("log").len();
    let acfg = AnalyzeConfig::default();
    let mut a = None;
    let analysis =
        best(|| a = Some(analyze(&log, &acfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses")));
    let a = a.expect("analysed");
    println!(
        "input: 20 s drive, 400 frames, camera frames, {:.2} MB; analysis (every pipeline): {analysis:.3} s",
        input as f64 / 1e6
    );
    for (mode, name) in [(AnnotatedMcap::Full, "full"), (AnnotatedMcap::WithoutImages, "without images")] {
        let out = dir.path().join(name.replace(' ', "-"));
        std::fs::create_dir_all(&out).expect("dir");
        let t = best(|| {
            write_annotated(&a, &out, mode, &[]).expect("writes");
        });
        let size = std::fs::metadata(out.join("annotated.mcap")).expect("written").len();
        println!(
            "annotated.mcap, {name}: {t:.3} s ({:.1} % of the analysis), {:.2} MB",
            100.0 * t / analysis,
            size as f64 / 1e6
        );
    }
}
