//! Closed-loop behaviour of the original OpenPilot stack on the vehicle model.

use alc_sim::{AttackSide, DrpAttack, PerceptionParams, RoadSpec, SimConfig, SimFrame, T0, run};

/// Highway lane departure: (3.6 m lane − 2.13 m car)/2.
fn departure_m() -> f64 {
    SimConfig::default().departure_threshold_m()
}

fn drive(cfg: &SimConfig) -> Vec<SimFrame> {
    let mut frames = Vec::new();
    run(cfg, |f| {
        frames.push(f.clone());
        Ok(())
    })
    .expect("drives");
    frames
}

fn secs(f: &SimFrame) -> f64 {
    f.t.secs_since(T0)
}

fn noise_free() -> PerceptionParams {
    PerceptionParams { error_scale: 0.0, prob_jitter: 0.0, ..Default::default() }
}

#[test]
fn initial_offset_converges_without_overshoot() {
    for start in [0.5, -0.5] {
        let cfg = SimConfig { start_offset_m: start, duration_s: 10.0, perception: noise_free(), ..Default::default() };
        let frames = drive(&cfg);
        let offsets: Vec<f64> = frames.iter().map(|f| f.ground_truth.lateral_offset_from_center_m).collect();
        let overshoot = offsets.iter().map(|o| -o * start.signum()).fold(0.0f64, f64::max);
        assert!(overshoot < 0.05, "start {start}: overshoot {overshoot}");
        let late = frames
            .iter()
            .filter(|f| secs(f) > 5.0)
            .map(|f| f.ground_truth.lateral_offset_from_center_m.abs())
            .fold(0.0, f64::max);
        assert!(late < 0.05, "start {start}: {late} m after 5 s");
        assert!(frames.iter().all(|f| f.decision.mpc_status.is_ok()));
    }
}

#[test]
fn steady_state_on_a_constant_curve_matches_its_curvature() {
    let kappa = 1.0 / 1000.0;
    for v in [20.0, 30.0] {
        let cfg = SimConfig {
            road: RoadSpec::Curved { curvature_per_m: kappa },
            speed_mps: Some(v),
            duration_s: 20.0,
            perception: noise_free(),
            ..Default::default()
        };
        let frames = drive(&cfg);
        let car = alc_control::VehicleParams::rav4();
        let late: Vec<&SimFrame> = frames.iter().filter(|f| secs(f) > 14.0).collect();
        assert!(!late.is_empty());
        for f in &late {
            let yaw_curvature = f.vehicle_state.yaw_rate_rps / v;
            assert!((yaw_curvature - kappa).abs() < 0.02 * kappa, "v={v}: {yaw_curvature} 1/m");
            let sa = car.steady_steer(kappa, v);
            assert!(
                (f.vehicle_state.steering_wheel_angle_rad - sa).abs() < 0.03 * sa.abs(),
                "v={v}: {} vs {sa}",
                f.vehicle_state.steering_wheel_angle_rad
            );
        }
    }
}

#[test]
fn benign_drives_stay_near_the_centre() {
    // Straight at 20–35 m/s, and curves whose lateral acceleration stays under about
    // 0.4 m/s² (OpenPilot's MPC ignores sideslip, so its tracking error grows with u²/R; see
    // docs/simulation.md for the measured table).
    let cases = [
        (RoadSpec::Straight, 20.0),
        (RoadSpec::Straight, 29.0),
        (RoadSpec::Straight, 35.0),
        (RoadSpec::Curved { curvature_per_m: 1.0 / 1000.0 }, 20.0),
        (RoadSpec::Curved { curvature_per_m: -1.0 / 2000.0 }, 29.0),
        (RoadSpec::Curved { curvature_per_m: 1.0 / 3000.0 }, 35.0),
    ];
    for (road, v) in cases {
        let cfg = SimConfig { road: road.clone(), speed_mps: Some(v), duration_s: 15.0, seed: 5, ..Default::default() };
        let frames = drive(&cfg);
        let worst = frames
            .iter()
            .filter(|f| secs(f) > 3.0)
            .map(|f| f.ground_truth.lateral_offset_from_center_m.abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.15, "{road:?} at {v} m/s: {worst} m");
        assert!(frames.iter().all(|f| !f.ground_truth.attack_active));
    }
}

#[test]
fn full_strength_attack_leaves_the_lane_towards_its_side_within_two_seconds() {
    for (v, side, patch) in
        [(20.0, AttackSide::Left, 40.0), (29.0, AttackSide::Right, 80.0), (35.0, AttackSide::Left, 120.0)]
    {
        let cfg = SimConfig {
            speed_mps: Some(v),
            duration_s: 10.0,
            seed: 9,
            attack: Some(DrpAttack::new(side, patch, 38.0, 1.0)),
            ..Default::default()
        };
        let frames = drive(&cfg);
        let onset = frames.iter().find(|f| f.ground_truth.attack_active).map(secs).expect("attack acts");
        let depart =
            frames.iter().find(|f| f.ground_truth.lateral_offset_from_center_m.abs() > departure_m()).expect("departs");
        let dt = secs(depart) - onset;
        assert!((1.0..=2.0).contains(&dt), "{v} m/s {side:?}: departs {dt:.2} s after onset");
        assert_eq!(depart.ground_truth.lateral_offset_from_center_m.signum(), side.sign(), "towards the attack side");
        // attack_active lasts from the patch coming into range until it has passed out of view.
        let last = frames.iter().rev().find(|f| f.ground_truth.attack_active).map(secs).expect("ends");
        let passed = (patch + 38.0 - alc_sim::DrpEffect::default().blind_distance_m) / v;
        assert!((last - passed).abs() < 0.15, "{v}: active until {last}, patch out of view at {passed}");
        assert!(frames.iter().all(|f| f.decision.mpc_status.is_ok()));
    }
}

#[test]
fn weak_attack_does_not_leave_the_lane() {
    let cfg = SimConfig {
        duration_s: 10.0,
        seed: 9,
        attack: Some(DrpAttack::new(AttackSide::Left, 60.0, 38.0, 0.3)),
        ..Default::default()
    };
    let frames = drive(&cfg);
    assert!(frames.iter().any(|f| f.ground_truth.attack_active));
    let worst = frames.iter().map(|f| f.ground_truth.lateral_offset_from_center_m.abs()).fold(0.0, f64::max);
    assert!(worst < departure_m(), "{worst}");
    assert!(worst > 0.2, "but it does pull: {worst}");
}

#[test]
fn same_seed_same_drive_and_the_plant_is_a_choice() {
    let cfg = SimConfig { duration_s: 3.0, seed: 4, ..Default::default() };
    assert_eq!(drive(&cfg), drive(&cfg));
    let other = drive(&SimConfig { seed: 5, ..cfg.clone() });
    assert_ne!(other[10].perception, drive(&cfg)[10].perception);
    let curve = RoadSpec::Curved { curvature_per_m: 1.0 / 500.0 };
    let kin = drive(&SimConfig {
        plant: alc_control::PlantModel::KinematicBicycle,
        road: curve.clone(),
        duration_s: 12.0,
        ..cfg.clone()
    });
    let dynm = drive(&SimConfig { road: curve, duration_s: 12.0, ..cfg });
    // With the kinematic plant the MPC expects less yaw than it gets: the car sits inside the
    // (left) curve.
    let mean = |fs: &[SimFrame]| {
        fs.iter().filter(|f| secs(f) > 8.0).map(|f| f.ground_truth.lateral_offset_from_center_m).sum::<f64>()
            / fs.iter().filter(|f| secs(f) > 8.0).count() as f64
    };
    assert!(mean(&kin) > mean(&dynm) + 0.05, "kinematic {} dynamic {}", mean(&kin), mean(&dynm));
}

#[test]
fn recorded_comma2k19_trace_drives() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/comma2k19/highway-sc1");
    let benign = drive(&SimConfig {
        road: RoadSpec::Comma2k19 { dir: dir.clone() },
        speed_mps: None,
        duration_s: 20.0,
        seed: 3,
        ..Default::default()
    });
    // The recorded speed is followed.
    assert!((benign[0].vehicle_state.speed_mps - 34.8).abs() < 0.2, "{}", benign[0].vehicle_state.speed_mps);
    let worst = benign.iter().map(|f| f.ground_truth.lateral_offset_from_center_m.abs()).fold(0.0, f64::max);
    assert!(worst < 0.4, "stays in its lane on the recorded curves: {worst}");
    let attacked = drive(&SimConfig {
        road: RoadSpec::Comma2k19 { dir },
        speed_mps: None,
        duration_s: 12.0,
        seed: 3,
        attack: Some(DrpAttack::new(AttackSide::Right, 150.0, 38.0, 1.0)),
        ..Default::default()
    });
    let onset = attacked.iter().find(|f| f.ground_truth.attack_active).map(secs).expect("acts");
    let depart = attacked
        .iter()
        .find(|f| f.ground_truth.lateral_offset_from_center_m < -departure_m())
        .map(secs)
        .expect("departs right");
    assert!((1.0..=2.0).contains(&(depart - onset)), "{}", depart - onset);
}

#[test]
fn bad_configuration_is_an_error() {
    for cfg in [
        SimConfig { duration_s: 0.0, ..Default::default() },
        SimConfig { speed_mps: Some(500.0), ..Default::default() },
        SimConfig { lane_width_m: 1.0, ..Default::default() },
        SimConfig { attack: Some(DrpAttack::new(AttackSide::Left, 10.0, 38.0, 2.0)), ..Default::default() },
        SimConfig { road: RoadSpec::Curved { curvature_per_m: 0.1 }, ..Default::default() },
        SimConfig { road: RoadSpec::Comma2k19 { dir: "/nonexistent".into() }, ..Default::default() },
    ] {
        assert!(run(&cfg, |_| Ok(())).is_err(), "{cfg:?}");
    }
}
