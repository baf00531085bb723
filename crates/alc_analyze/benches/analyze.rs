//! Frames per second through the analysis (perception analysis, windows, both replays), on
//! one core, for a 60 s, 20 Hz attacked drive (1,200 frames). Target: under 1 s of CPU.
//! `cargo bench -p alc_analyze --bench analyze`
//!
//! CPU time is the main thread's from /proc/self/schedstat (the analysis is single-threaded).

mod common;

use alc_analyze::{analyze, AnalyzeConfig, Pipeline};
use alc_ingest::WireEncoding;
use alc_sim::{simulate_to_log, AttackSide, DrpAttack, PerceptionParams, SimConfig};


fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("drive-60s.mcap");
    let cfg = SimConfig {
        duration_s: 60.0,
        attack: Some(DrpAttack::new(AttackSide::Left, 800.0, 38.0, 1.0)),
        perception: PerceptionParams::default(),
        seed: 7,
        ..SimConfig::default()
    };
    simulate_to_log(&cfg, &log, WireEncoding::Json).expect("simulates");
    let size = std::fs::metadata(&log).map_or(0, |m| m.len());
    println!("input: 60 s straight drive at 29 m/s, DRP patch at 800 m, 192-point perception, JSON MCAP {:.1} MB", size as f64 / 1e6);
    for (label, variants) in [("openpilot + mitigated", vec![]), ("openpilot + mitigated + 7 variants", Pipeline::variants().collect())] {
        let cfg = AnalyzeConfig { variants, ..AnalyzeConfig::default() };
        let (cpu, wall) = common::median_run(5, || {
            let a = analyze(&log, &cfg, &mut |_| {}).expect("analyses");
            assert_eq!(a.rows.len(), 1200);
        });
        println!("analyze ({label:34}): median CPU {cpu:.3} s, wall {wall:.3} s, {:.0} frames/s ({:.0}x real time), {:.0} us/frame", 1200.0 / cpu, 60.0 / cpu, cpu / 1200.0 * 1e6);
    }
}
