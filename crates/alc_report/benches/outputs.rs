//! The cost of the outputs of one analysis (report.json, Parquet, plots, Markdown, HTML) of a
//! 20 s attacked drive. `cargo bench -p alc_report --bench outputs`

use alc_analyze::{AnalyzeConfig, analyze};
use alc_ingest::WireEncoding;
use alc_report::{OutputOptions, write_outputs};
use alc_sim::{AttackSide, DrpAttack, SimConfig, simulate_to_log};
use std::time::Instant;

fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    let attack = DrpAttack::new(AttackSide::Left, 220.0, 38.0, 1.0);
    let sim = SimConfig { duration_s: 20.0, attack: Some(attack), seed: 41, ..SimConfig::default() };
    let log = dir.path().join("drive.mcap");
    simulate_to_log(&sim, &log, WireEncoding::Json).expect("simulates");
    println!("input: a 20 s attacked drive at 20 Hz (400 frames, 192-point perception)");
    let cfg = AnalyzeConfig::default();
    let a = analyze(&log, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let t = Instant::now();
    let out = dir.path().join("one");
    write_outputs(&a, &out, OutputOptions::default(), &alc_analyze::RunOptions::default()).expect("writes");
    println!(
        "outputs of one analysis (report.json, frames.parquet, 6 plots, report.md, report.html): {:.3} s",
        t.elapsed().as_secs_f64()
    );
}
