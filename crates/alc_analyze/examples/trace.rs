use alc_analyze::{analyze, AnalyzeConfig};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let a = analyze(args[1].as_ref(), &AnalyzeConfig::default(), &mut |_| {}).expect("analyses");
    let p = a.pipeline_names.iter().position(|n| n == &args[2]).expect("pipeline");
    let t0 = a.rows[0].stamp.0;
    for r in a.rows.iter().step_by(2) {
        let pr = r.pipelines[p];
        let c = r.analysis.as_ref().map_or(f64::NAN, |x| x.confidence);
        println!("t={:5.2} conf={:.3} win={:?} gt={:?} logged={:+.3} {}={:+.3} low={} v={:.1} d10={:+.2} used={}", (r.stamp.0 - t0) as f64 * 1e-9, c, r.window, r.attack_active, r.logged_deviation_m.unwrap_or(f64::NAN), args[2], pr.map_or(f64::NAN, |x| x.deviation_m), pr.map_or(false, |x| x.low_confidence), pr.map_or(0.0, |x| x.speed_mps), pr.map_or(f64::NAN, |x| x.desired_y_m[0]), pr.map_or(0, |x| x.used_frame));
    }
}
