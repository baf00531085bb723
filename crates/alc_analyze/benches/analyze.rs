//! Frames per second through the analysis (perception analysis, windows, the replays) for a
//! 60 s, 20 Hz attacked drive (1,200 frames), with the replays on 1 and on 2 threads
//! (`alc_analyze::RunOptions::threads`, `--threads`). Target: under 1 s of CPU on one thread.
//! `cargo bench -p alc_analyze --bench analyze`
//!
//! CPU time is the main thread's from /proc/self/schedstat (all of it with one thread; with
//! more, the wall time is the figure that counts).

mod common;

use alc_analyze::{AnalyzeConfig, Pipeline, analyze};
use alc_ingest::WireEncoding;
use alc_sim::{AttackSide, DrpAttack, PerceptionParams, SimConfig, simulate_to_log};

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
    println!(
        "input: 60 s straight drive at 29 m/s, DRP patch at 800 m, 192-point perception, JSON MCAP {:.1} MB",
        size as f64 / 1e6
    );
    for (label, variants) in
        [("openpilot + mitigated", vec![]), ("openpilot + mitigated + 7 variants", Pipeline::variants().collect())]
    {
        let cfg = AnalyzeConfig { variants, ..AnalyzeConfig::default() };
        let mut walls = Vec::new();
        for threads in [1, 2] {
            let run = alc_analyze::RunOptions::with_threads(threads);
            let (cpu, wall) = common::median_run(5, || {
                let a = analyze(&log, &cfg, &run, &mut |_| {}).expect("analyses");
                assert_eq!(a.rows.len(), 1200);
            });
            println!(
                "analyze ({label:34}, {threads} thread{}): median main-thread CPU {cpu:.3} s, wall {wall:.3} s, {:.0} frames/s of wall ({:.0}x real time), {:.0} us/frame",
                if threads == 1 { "" } else { "s" },
                1200.0 / wall,
                60.0 / wall,
                wall / 1200.0 * 1e6
            );
            walls.push(wall);
        }
        println!("analyze ({label:34}): 2 threads {:.2}x the speed of 1", walls[0] / walls[1]);
    }
}
