//! Calibration tables of the simulator (the figures in docs/simulation.md):
//! 1. the DRP effect model against DRP's reported effect on OpenPilot — time from the attack's
//!    onset to lane departure and the maximum deviation, over speeds, sides, strengths and
//!    patch positions;
//! 2. benign lane keeping of the OpenPilot stack on straight roads and curves.
//!
//! `cargo run --release -p alc_sim --example calibrate`

use alc_sim::{AttackSide, DrpAttack, RoadSpec, SimConfig, T0, run};

fn rel(t: alc_core::TimeNs) -> f64 {
    t.secs_since(T0)
}

fn main() {
    println!("## Attack: departure after onset (s) / max |deviation| (m), straight road, seed 1\n");
    println!("| speed m/s | side | strength | patch 40 m | patch 80 m | patch 120 m |");
    println!("|---|---|---|---|---|---|");
    for speed in [20.0, 29.0, 35.0] {
        for side in [AttackSide::Left, AttackSide::Right] {
            for strength in [1.0, 0.6, 0.3] {
                let mut cells = Vec::new();
                for patch in [40.0, 80.0, 120.0] {
                    let cfg = SimConfig {
                        speed_mps: Some(speed),
                        duration_s: 12.0,
                        seed: 1,
                        attack: Some(DrpAttack::new(side, patch, 38.0, strength)),
                        ..Default::default()
                    };
                    let s = run(&cfg, |_| Ok(())).expect("runs");
                    let onset = s.attack_onset.map(rel).unwrap_or(f64::NAN);
                    let toward = s.offset_at_max_m.signum() == side.sign();
                    let dep = s.first_departure.map_or("stays".to_owned(), |d| format!("{:.2} s", rel(d) - onset));
                    cells.push(format!(
                        "{dep} / {:.2}{}{}",
                        s.max_abs_offset_m,
                        if toward { "" } else { " (away!)" },
                        if s.mpc_failures > 0 { format!(" ({} MPC failures)", s.mpc_failures) } else { String::new() }
                    ));
                }
                println!("| {speed} | {} | {strength} | {} |", side.name(), cells.join(" | "));
            }
        }
    }
    println!("\n## Benign: max |offset from centre| after 3 s (m), 20 s drives, seed 1\n");
    println!("| road | 20 m/s | 29 m/s | 35 m/s |");
    println!("|---|---|---|---|");
    for (name, road) in [
        ("straight", RoadSpec::Straight),
        ("curve R = 3000 m", RoadSpec::Curved { curvature_per_m: 1.0 / 3000.0 }),
        ("curve R = 2000 m", RoadSpec::Curved { curvature_per_m: 1.0 / 2000.0 }),
        ("curve R = −2000 m (right)", RoadSpec::Curved { curvature_per_m: -1.0 / 2000.0 }),
        ("curve R = 1000 m", RoadSpec::Curved { curvature_per_m: 1.0 / 1000.0 }),
        ("curve R = 800 m", RoadSpec::Curved { curvature_per_m: 1.0 / 800.0 }),
    ] {
        let mut cells = Vec::new();
        for v in [20.0, 29.0, 35.0] {
            let cfg =
                SimConfig { road: road.clone(), speed_mps: Some(v), duration_s: 20.0, seed: 1, ..Default::default() };
            let mut worst: f64 = 0.0;
            run(&cfg, |f| {
                if rel(f.t) > 3.0 {
                    worst = worst.max(f.ground_truth.lateral_offset_from_center_m.abs());
                }
                Ok(())
            })
            .expect("runs");
            cells.push(format!("{worst:.3}"));
        }
        println!("| {name} | {} |", cells.join(" | "));
    }
}
