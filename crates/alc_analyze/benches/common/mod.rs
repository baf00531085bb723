//! Timing shared by the analysis benches.

use std::time::Instant;

/// CPU time of this thread so far, ns (/proc/thread-self/schedstat), if the kernel says.
fn cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}

/// Runs `f` `runs` times and returns the median run's (CPU s, wall s), ordered by CPU time;
/// CPU falls back to wall time where schedstat is unavailable.
pub fn median_run(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut times: Vec<(f64, f64)> = (0..runs)
        .map(|_| {
            let (c0, t0) = (cpu_ns(), Instant::now());
            f();
            let wall = t0.elapsed().as_secs_f64();
            (cpu_ns().zip(c0).map_or(wall, |(c1, c0)| (c1 - c0) as f64 * 1e-9), wall)
        })
        .collect();
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    times[times.len() / 2]
}
