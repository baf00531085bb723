//! `audit` scaling with `--jobs`, as users run it: the binary auditing eight 20 s drives (four
//! benign, four attacked; every pipeline, all outputs), each log in a worker process of its own
//! (`alc_audit::run_local`), with 1 and 2 jobs. `cargo bench --bench audit`

use alc_ingest::WireEncoding;
use alc_sim::{AttackSide, DrpAttack, SimConfig, simulate_to_log};
use std::time::Instant;

fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    let logs = dir.path().join("logs");
    std::fs::create_dir_all(&logs).expect("mkdir");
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
        simulate_to_log(&cfg, &logs.join(format!("drive-{k}.mcap")), WireEncoding::Json).expect("simulates");
    }
    println!("input: 8 drives of 20 s at 20 Hz (400 frames each, 192-point perception), 4 attacked");
    let bin = env!("CARGO_BIN_EXE_alc-forensics");
    let mut base = None;
    for jobs in [1, 2] {
        let out = dir.path().join(format!("audit-{jobs}"));
        let t = Instant::now();
        let o = std::process::Command::new(bin)
            .arg("audit")
            .arg(&logs)
            .arg("-o")
            .arg(&out)
            .args(["--jobs", &jobs.to_string(), "--quiet"])
            .output()
            .expect("runs the binary");
        let wall = t.elapsed().as_secs_f64();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let speedup = base.map_or(1.0, |b: f64| b / wall);
        base.get_or_insert(wall);
        println!(
            "audit --jobs {jobs}: {wall:.2} s wall for 8 logs ({:.2} logs/s, {:.0} frames/s), speed-up {speedup:.2}x",
            8.0 / wall,
            3200.0 / wall
        );
    }
}
