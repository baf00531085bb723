//! `audit` scaling with `--jobs`: eight 20 s drives (four benign, four attacked) analysed with
//! every pipeline and all outputs written, with 1 and 2 worker threads; and the cost of the
//! outputs of one analysis (Parquet, plots, Markdown, HTML).
//! `cargo bench -p alc_report --bench audit`

use alc_analyze::{AnalyzeConfig, analyze};
use alc_ingest::WireEncoding;
use alc_report::audit::{AuditOptions, run_audit};
use alc_report::{OutputOptions, write_outputs};
use alc_sim::{AttackSide, DrpAttack, SimConfig, simulate_to_log};
use std::time::Instant;

fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut logs = Vec::new();
    for k in 0..8u64 {
        let attack = (k % 2 == 1).then(|| {
            DrpAttack::new(
                if k % 4 == 1 { AttackSide::Left } else { AttackSide::Right },
                200.0 + 20.0 * k as f64,
                38.0,
                1.0,
            )
        });
        let cfg = SimConfig { duration_s: 20.0, attack, seed: 40 + k, ..SimConfig::default() };
        let path = dir.path().join(format!("drive-{k}.mcap"));
        simulate_to_log(&cfg, &path, WireEncoding::Json).expect("simulates");
        logs.push(path);
    }
    println!("input: 8 drives of 20 s at 20 Hz (400 frames each, 192-point perception), 4 attacked");
    let cfg = AnalyzeConfig::default();
    let a = analyze(&logs[1], &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let t = Instant::now();
    let out = dir.path().join("one");
    write_outputs(&a, &out, OutputOptions::default(), &alc_analyze::RunOptions::default()).expect("writes");
    println!(
        "outputs of one analysis (report.json, frames.parquet, 6 plots, report.md, report.html): {:.3} s",
        t.elapsed().as_secs_f64()
    );
    let mut base = None;
    for jobs in [1, 2] {
        let opts = AuditOptions { jobs, ..AuditOptions::new(cfg.clone()) };
        let t = Instant::now();
        let s = run_audit(&logs, vec![], &dir.path().join(format!("audit-{jobs}")), &opts, &|_| {}).expect("audits");
        let wall = t.elapsed().as_secs_f64();
        assert_eq!(s.ok, 8);
        let speedup = base.map_or(1.0, |b: f64| b / wall);
        base.get_or_insert(wall);
        println!(
            "audit --jobs {jobs}: {wall:.2} s wall for 8 logs ({:.2} logs/s, {:.0} frames/s), speed-up {speedup:.2}x",
            8.0 / wall,
            3200.0 / wall
        );
    }
}
