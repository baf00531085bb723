//! How good is the counterfactual? A replay claims "had the car run pipeline P, it would have
//! deviated d". The simulator can check that claim: for each attacked scenario the drive is
//! simulated with OpenPilot, every pipeline is replayed from that log (`analyze`), and the same
//! scenario is simulated again with P itself driving (`simulate --stack P`). Printed: per
//! pipeline the replay's error in max |deviation|, in the departure verdict and in the time of
//! departure, over the synthetic (DRP effect model) scenarios and the neural ones (the lane
//! network on rendered frames, image re-perception in the replays). Markdown, for docs/.
//! `cargo run --release -p alc_analyze --example counterfactual [-- --no-lateral-falloff] [--no-noise]`
//! (the options switch off two sources of the differences, for the analysis in
//! docs/counterfactual.md: the attack's fall-off with the camera's lateral distance from the
//! patch, and the synthetic perception's noise; the neural scenarios are then skipped).

use alc_analyze::{AnalyzeConfig, NeuralConfig, Pipeline, analyze};
use alc_ingest::WireEncoding;
use alc_sim::{
    AttackSide, DrpAttack, NeuralPerception, PerceptionParams, RoadSpec, SimConfig, SimSummary, run, simulate_to_log,
};
use std::collections::BTreeMap;
use std::path::PathBuf;

struct Scenario {
    label: String,
    sim: SimConfig,
}

/// One pipeline on one scenario: what the replay claimed and what the driven stack did.
struct Pair {
    replay_max_m: f64,
    driven_max_m: f64,
    replay_departs: bool,
    driven_departs: bool,
    /// Replay − driven time of the first departure, s (both depart).
    departure_dt_s: Option<f64>,
}

/// What the options switch off.
struct Probe {
    no_lateral_falloff: bool,
    no_noise: bool,
}

fn scenarios(model: &std::path::Path, probe: &Probe) -> (Vec<Scenario>, Vec<Scenario>) {
    let mut grid = PerceptionParams { grid_m: PerceptionParams::grid_with_step(2.0), ..Default::default() };
    if probe.no_noise {
        grid.error_scale = 0.0;
    }
    let attack = |side, start| {
        let mut a = DrpAttack::new(side, start, 38.0, 1.0);
        if probe.no_lateral_falloff {
            a.effect.lateral_falloff_m = f64::INFINITY;
        }
        a
    };
    let mut synthetic = Vec::new();
    let mut k = 0;
    for (road, name, speeds) in [
        (RoadSpec::Straight, "straight", vec![20.0, 29.0]),
        (RoadSpec::Curved { curvature_per_m: 1.0 / 2000.0 }, "curved R 2 km", vec![25.0]),
    ] {
        for &speed in &speeds {
            for side in [AttackSide::Left, AttackSide::Right] {
                for start in [40.0, 80.0, 120.0] {
                    k += 1;
                    synthetic.push(Scenario {
                        label: format!("{name}, {speed} m/s, {} patch at {start} m", side.name()),
                        sim: SimConfig {
                            road: road.clone(),
                            speed_mps: Some(speed),
                            duration_s: 12.0,
                            attack: Some(attack(side, start)),
                            perception: grid.clone(),
                            seed: 300 + k,
                            ..SimConfig::default()
                        },
                    });
                }
            }
        }
    }
    let mut neural = Vec::new();
    if probe.no_lateral_falloff || probe.no_noise {
        return (synthetic, neural);
    }
    for (i, side) in [AttackSide::Left, AttackSide::Right].into_iter().enumerate() {
        neural.push(Scenario {
            label: format!("neural, straight, 29 m/s, {} patch at 150 m", side.name()),
            sim: SimConfig {
                duration_s: 12.0,
                attack: Some(DrpAttack::new(side, 150.0, 38.0, 1.0)),
                neural: Some(NeuralPerception { model: model.to_owned(), mc: alc_perceive::McDropout::default() }),
                seed: 400 + i as u64,
                ..SimConfig::default()
            },
        });
    }
    (synthetic, neural)
}

fn driven(sim: &SimConfig, stack: Pipeline) -> SimSummary {
    run(&SimConfig { stack, ..sim.clone() }, |_| Ok(())).expect("drives")
}

fn measure(s: &Scenario, cfg: &AnalyzeConfig, dir: &std::path::Path, out: &mut BTreeMap<Pipeline, Vec<Pair>>) {
    let log = dir.join("op.mcap");
    simulate_to_log(&s.sim, &log, WireEncoding::Cdr).expect("simulates");
    let a = analyze(&log, cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    let threshold = a.report.reference.departure_threshold_m;
    assert!((threshold - s.sim.departure_threshold_m()).abs() < 1e-12, "replay and drive judge departure alike");
    let mut cells = Vec::new();
    for m in &a.report.pipelines.replays {
        let d = driven(&s.sim, m.pipeline);
        let t_replay = m.drive.first_departure_time_ns;
        let pair = Pair {
            replay_max_m: m.drive.max_abs_deviation_m.expect("deviation"),
            driven_max_m: d.max_abs_offset_m,
            replay_departs: m.drive.lane_departure,
            driven_departs: d.first_departure.is_some(),
            departure_dt_s: t_replay.zip(d.first_departure).map(|(r, d)| r.secs_since(d)),
        };
        if matches!(m.pipeline.name(), "openpilot" | "mitigated" | "hold-best") {
            let mark = |b: bool| if b { " ✗" } else { "" };
            cells.push(format!(
                "{:.3}{} / {:.3}{}",
                pair.replay_max_m,
                mark(pair.replay_departs),
                pair.driven_max_m,
                mark(pair.driven_departs)
            ));
        }
        out.entry(m.pipeline).or_default().push(pair);
    }
    println!("| {} | {} |", s.label, cells.join(" | "));
}

fn summary(title: &str, per: &BTreeMap<Pipeline, Vec<Pair>>) {
    println!("\n{title}\n");
    println!(
        "| pipeline | scenarios | mean \\|Δ max dev\\| (m) | largest \\|Δ max dev\\| (m) | mean Δ (replay − driven, m) | verdict agrees | departure time Δ, mean / largest (s) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (p, v) in per {
        let errs: Vec<f64> = v.iter().map(|x| x.replay_max_m - x.driven_max_m).collect();
        let mean_abs = errs.iter().map(|e| e.abs()).sum::<f64>() / errs.len() as f64;
        let largest = errs.iter().map(|e| e.abs()).fold(0.0, f64::max);
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let agree = v.iter().filter(|x| x.replay_departs == x.driven_departs).count();
        let dts: Vec<f64> = v.iter().filter_map(|x| x.departure_dt_s).collect();
        let dt = if dts.is_empty() {
            "–".to_owned()
        } else {
            format!(
                "{:+.2} / {:.2}",
                dts.iter().sum::<f64>() / dts.len() as f64,
                dts.iter().map(|d| d.abs()).fold(0.0, f64::max)
            )
        };
        println!("| `{p}` | {} | {mean_abs:.3} | {largest:.3} | {mean:+.3} | {agree} of {} | {dt} |", v.len(), v.len());
    }
}

fn main() {
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/model/lane_mlp.onnx");
    let dir = tempfile::tempdir().expect("tempdir");
    let args: Vec<String> = std::env::args().skip(1).collect();
    let probe = Probe {
        no_lateral_falloff: args.iter().any(|a| a == "--no-lateral-falloff"),
        no_noise: args.iter().any(|a| a == "--no-noise"),
    };
    let (synthetic, neural) = scenarios(&model, &probe);
    println!("Each cell: the replay's max |deviation| / the driven stack's (m), ✗ = leaves the lane.\n");
    println!("| scenario (synthetic perception, DRP effect model) | openpilot | mitigated | hold-best |");
    println!("|---|---|---|---|");
    let mut per = BTreeMap::new();
    for s in &synthetic {
        measure(s, &AnalyzeConfig::default(), dir.path(), &mut per);
    }
    let mut per_neural = BTreeMap::new();
    println!(
        "\n| scenario (lane network on rendered frames, image re-perception) | openpilot | mitigated | hold-best |"
    );
    println!("|---|---|---|---|");
    let cfg =
        AnalyzeConfig { neural: Some(NeuralConfig::new(model.display().to_string())), ..AnalyzeConfig::default() };
    for s in &neural {
        measure(s, &cfg, dir.path(), &mut per_neural);
    }
    summary(&format!("Synthetic perception, {} scenarios:", synthetic.len()), &per);
    summary(&format!("Neural perception, {} scenarios:", neural.len()), &per_neural);
}
