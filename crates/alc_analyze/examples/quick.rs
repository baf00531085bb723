use alc_analyze::{analyze, AnalyzeConfig};
fn main() {
    for path in std::env::args().skip(1) {
        let t = std::time::Instant::now();
        let a = analyze(path.as_ref(), &AnalyzeConfig::default(), &mut |_| {}).expect("analyses");
        let r = &a.report;
        println!("{path}: {} frames in {:.2}s, windows {:?}", a.rows.len(), t.elapsed().as_secs_f64(), r.attack_windows.iter().map(|w| ((w.start_time_ns.0 - r.input.start_time_ns.unwrap().0) as f64 * 1e-9, w.duration_s, w.min_confidence)).collect::<Vec<_>>());
        if let Some(d) = &r.detection { println!("  detection latency {:?} precision {:?} recall {:?} false {}", d.detection_latency_s, d.frame_precision, d.frame_recall, d.false_windows); }
        let show = |m: &alc_analyze::PipelineMetrics| println!("  {:22} max {:.3} dep {} red {:?} minv {:?} fails {} low {}", m.name, m.max_abs_deviation_m.unwrap_or(f64::NAN), m.lane_departure, m.deviation_reduction_pct.map(|x| (x * 10.0).round() / 10.0), m.min_speed_mps.map(|v| (v * 10.0).round() / 10.0), m.mpc_failures, m.low_confidence_frames);
        if let Some(m) = &r.pipelines.logged { show(m); }
        if let Some(m) = &r.pipelines.openpilot_replay { show(m); }
        if let Some(m) = &r.pipelines.mitigated_replay { show(m); }
        for m in r.pipelines.variants.values() { show(m); }
        for n in &r.notes { println!("  note: {n}"); }
    }
}
