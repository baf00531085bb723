//! Simulated seconds per wall-clock second of closed-loop drives (perception, planner, MPC
//! at 20 Hz; plant at 100 Hz), with and without writing the log.
//! `cargo bench -p alc_sim --bench sim`

use alc_ingest::WireEncoding;
use alc_sim::{AttackSide, DrpAttack, PerceptionParams, RoadSpec, SimConfig, run, simulate_to_log};
use std::time::Instant;

fn main() {
    let dir = tempfile_dir();
    let cases = [
        ("straight benign, 192-point grid", SimConfig { duration_s: 60.0, seed: 1, ..Default::default() }),
        (
            "straight DRP attack, 192-point grid",
            SimConfig {
                duration_s: 60.0,
                seed: 1,
                attack: Some(DrpAttack::new(AttackSide::Left, 300.0, 38.0, 1.0)),
                ..Default::default()
            },
        ),
        (
            "curved benign, 96-point grid",
            SimConfig {
                road: RoadSpec::Curved { curvature_per_m: 1.0 / 2000.0 },
                duration_s: 60.0,
                seed: 1,
                perception: PerceptionParams { grid_m: PerceptionParams::grid_with_step(2.0), ..Default::default() },
                ..Default::default()
            },
        ),
    ];
    for (name, cfg) in cases {
        let t = Instant::now();
        run(&cfg, |_| Ok(())).expect("runs");
        let loop_s = t.elapsed().as_secs_f64();
        let path = dir.join("bench.mcap");
        let t = Instant::now();
        simulate_to_log(&cfg, &path, WireEncoding::Json).expect("writes");
        let log_s = t.elapsed().as_secs_f64();
        println!(
            "{name:38}: {:6.1} simulated s per wall s in the loop alone, {:6.1} writing a JSON log ({:.1} MB)",
            cfg.duration_s / loop_s,
            cfg.duration_s / log_s,
            std::fs::metadata(&path).map(|m| m.len() as f64 / 1e6).unwrap_or(0.0)
        );
    }
}

fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("alc-sim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp");
    d
}
