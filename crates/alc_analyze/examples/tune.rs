use alc_analyze::{analyze, AnalyzeConfig, Variant};
use alc_plan::{FrameSourceMode, MitigationConfig};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let hold: f64 = args[1].parse().unwrap();
    let w: f64 = args[2].parse().unwrap();
    let look: f64 = args[3].parse().unwrap();
    for path in &args[4..] {
        let mut cfg = AnalyzeConfig { variants: vec![Variant::NoCache], ..Default::default() };
        // Reuse the no-cache slot for the candidate: swap its source after deriving.
        cfg.mitigation = MitigationConfig { ..MitigationConfig::paper() };
        let mut a_cfg = cfg.clone();
        a_cfg.mitigation.source = if look > 0.0 { FrameSourceMode::HoldBest { lookback_s: look, max_hold_s: hold, weight: w } } else { FrameSourceMode::HoldBlend { max_hold_s: hold, weight: w } };
        a_cfg.variants = vec![];
        let a = analyze(path.as_ref(), &a_cfg, &mut |_| {}).expect("analyses");
        let r = &a.report;
        let m = r.pipelines.mitigated_replay.as_ref().unwrap();
        println!("{path}: hold {hold} w {w}: OP {:.3} cand {:.3} red {:.1} dep {}", r.pipelines.openpilot_replay.as_ref().unwrap().max_abs_deviation_m, m.max_abs_deviation_m, m.deviation_reduction_pct.unwrap_or(f64::NAN), m.lane_departure);
    }
}
