//! The mitigation experiment of docs/mitigation.md: DRP-attacked drives over patch distances,
//! attack strengths and sides (straight road at 29 m/s; curved road R = 2 km at 25 m/s), each
//! analysed with every pipeline. Prints Markdown tables.
//! `cargo run --release -p alc_analyze --example sweep`

use alc_analyze::{AnalyzeConfig, Pipeline, analyze};
use alc_ingest::WireEncoding;
use alc_sim::{AttackSide, DrpAttack, PerceptionParams, RoadSpec, SimConfig, simulate_to_log};
use std::collections::BTreeMap;

struct Cell {
    road: &'static str,
    start_m: f64,
    strength: f64,
    side: AttackSide,
}

fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut cells = Vec::new();
    for start_m in [40.0, 80.0, 120.0] {
        for strength in [0.5, 0.75, 1.0] {
            for side in [AttackSide::Left, AttackSide::Right] {
                cells.push(Cell { road: "straight", start_m, strength, side });
            }
        }
    }
    for start_m in [40.0, 80.0, 120.0] {
        for side in [AttackSide::Left, AttackSide::Right] {
            cells.push(Cell { road: "curved", start_m, strength: 1.0, side });
        }
    }
    let names: Vec<&str> = Pipeline::ALL.iter().map(|p| p.name()).collect();
    println!("| road | patch at (m) | strength | side | {} |", names.join(" | "));
    println!("|---|---|---|---|{}", "---|".repeat(names.len()));
    let mut per: BTreeMap<&str, Vec<(f64, f64, bool)>> = BTreeMap::new();
    for (k, c) in cells.iter().enumerate() {
        let (road, speed) = match c.road {
            "straight" => (RoadSpec::Straight, 29.0),
            _ => (RoadSpec::Curved { curvature_per_m: 1.0 / 2000.0 }, 25.0),
        };
        let sim = SimConfig {
            road,
            speed_mps: Some(speed),
            duration_s: 12.0,
            attack: Some(DrpAttack::new(c.side, c.start_m, 38.0, c.strength)),
            perception: PerceptionParams { grid_m: PerceptionParams::grid_with_step(2.0), ..Default::default() },
            seed: 100 + k as u64,
            ..SimConfig::default()
        };
        let log = dir.path().join(format!("cell-{k}.mcap"));
        simulate_to_log(&sim, &log, WireEncoding::Json).expect("simulates");
        let a = analyze(&log, &AnalyzeConfig::default(), &alc_analyze::RunOptions::default(), &mut |_| {})
            .expect("analyses");
        let p = &a.report.pipelines;
        let mut row = Vec::new();
        for (n, m) in names.iter().zip(&p.replays) {
            assert_eq!(*n, m.pipeline.name(), "every pipeline replayed, in registry order");
            let dev = m.drive.max_abs_deviation_m.unwrap_or(f64::NAN);
            let red = m.deviation_reduction_pct.unwrap_or(0.0);
            per.entry(n).or_default().push((dev, red, m.drive.lane_departure));
            let mark = if m.drive.lane_departure { " ✗" } else { "" };
            row.push(if m.pipeline == Pipeline::OPENPILOT {
                format!("{dev:.2}{mark}")
            } else {
                format!("{dev:.2}{mark} ({red:.0} %)")
            });
        }
        let side = match c.side {
            AttackSide::Left => "left",
            AttackSide::Right => "right",
        };
        println!("| {} | {} | {} | {side} | {} |", c.road, c.start_m, c.strength, row.join(" | "));
    }
    println!();
    println!(
        "| pipeline | max \\|dev\\| range (m) | reduction range (%) | mean reduction (%) | cells leaving the lane |"
    );
    println!("|---|---|---|---|---|");
    for n in &names {
        let v = &per[n];
        let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x.0), b.max(x.0)));
        let (rlo, rhi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x.1), b.max(x.1)));
        let mean = v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64;
        let dep = v.iter().filter(|x| x.2).count();
        if *n == Pipeline::OPENPILOT.name() {
            println!("| {n} | {lo:.2}–{hi:.2} | – | – | {dep} of {} |", v.len());
        } else {
            println!("| {n} | {lo:.2}–{hi:.2} | {rlo:.0}–{rhi:.0} | {mean:.0} | {dep} of {} |", v.len());
        }
    }
}
