//! The replay's clock against the log's: a long drive made by OpenPilot, replayed with
//! OpenPilot, must re-perceive at every step the frame of its own time and place, and drive
//! the logged trajectory.
//!
//! Regression test for two timing faults an independent re-implementation found: the
//! same-place frame lookup compared the logged distance (chords between logged poses, which
//! include sideslip) with the replay's speed × time, and from about 4.5 s into a drive picked
//! the frame before; and the actuator applied commands one tick early (see the engine's
//! step-response test).

use crate::common::scratch;
use alc_analyze::{AnalyzeConfig, analyze};
use alc_sim::{RoadSpec, SimConfig, simulate_to_log};

#[test]
fn a_replay_of_a_long_drive_re_perceives_its_own_frame_at_every_step() {
    // 60 s on a curve at 25 m/s: sideslip throughout.
    let dir = scratch("replay-timing");
    let log = dir.join("long.mcap");
    let sim = SimConfig {
        road: RoadSpec::Curved { curvature_per_m: 1.0 / 1500.0 },
        speed_mps: Some(25.0),
        duration_s: 60.0,
        seed: 21,
        perception: alc_sim::PerceptionParams {
            grid_m: alc_sim::PerceptionParams::grid_with_step(4.0),
            ..Default::default()
        },
        ..SimConfig::default()
    };
    simulate_to_log(&sim, &log, alc_ingest::WireEncoding::Cdr).expect("simulates");
    let cfg = AnalyzeConfig { variants: Vec::new(), ..AnalyzeConfig::default() };
    let a = analyze(&log, &cfg, &alc_analyze::RunOptions::default(), &mut |_| {}).expect("analyses");
    assert_eq!(a.rows.len(), 1200);
    let op = a.pipeline_index(alc_analyze::Pipeline::OPENPILOT).expect("openpilot replayed");
    let mut worst_pose = 0.0f64;
    let mut worst_cmd = 0.0f64;
    for row in &a.rows {
        let p = row.pipelines[op].expect("every frame replayed");
        assert_eq!(p.used_frame, row.index, "frame {} re-perceived frame {}", row.index, p.used_frame);
        let (x, y) = (row.logged_x_m.expect("pose"), row.logged_y_m.expect("pose"));
        worst_pose = worst_pose.max((p.x_m - x).hypot(p.y_m - y));
        worst_cmd = worst_cmd.max((p.steer_cmd_rad - row.logged_steer_cmd_rad.expect("control")).abs());
    }
    // Same stack, same plant, same clock: the replay is the logged drive up to the rounding of
    // the logged values (f32 lane points, the pose's quaternion).
    assert!(worst_pose < 1e-6, "replay strays {worst_pose:.3e} m from the logged track");
    assert!(worst_cmd < 1e-6, "replayed steering commands differ by {worst_cmd:.3e} rad");
}
