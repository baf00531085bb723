//! `alc-forensics simulate`.

use crate::args::{AttackArg, EncodingArg, MpcArg, PerceptionArg, PlantArg, RoadArg, SideArg, SimulateArgs};
use crate::exit::{Failure, OK};
use alc_control::{MpcMode, PlantModel};
use alc_ingest::WireEncoding;
use alc_sim::{simulate_to_log, AttackSide, DrpAttack, PerceptionParams, RoadSpec, SimConfig, SimError, T0};
use anyhow::Context;
use std::io::Write;

fn config(a: &SimulateArgs) -> Result<SimConfig, Failure> {
    let road = match &a.road {
        RoadArg::Straight => RoadSpec::Straight,
        RoadArg::Curved => RoadSpec::Curved { curvature_per_m: a.curvature_per_m },
        RoadArg::Comma2k19(dir) => RoadSpec::Comma2k19 { dir: dir.clone() },
    };
    let speed_mps = match (&a.road, a.speed_mps) {
        (RoadArg::Comma2k19(_), v) => v,
        (_, v) => Some(v.unwrap_or(29.0)),
    };
    if !(a.grid_step_m > 0.0 && a.grid_step_m <= 64.0) {
        return Err(Failure::input(anyhow::anyhow!("--grid-step-m {} is not in (0, 64]", a.grid_step_m)));
    }
    let attack = match a.attack {
        AttackArg::None => None,
        AttackArg::Drp => {
            let side = match a.attack_side {
                SideArg::Left => AttackSide::Left,
                SideArg::Right => AttackSide::Right,
            };
            Some(DrpAttack::new(side, a.patch_start_m, a.patch_length_m, a.attack_strength))
        }
    };
    Ok(SimConfig {
        road,
        lane_width_m: a.lane_width_m,
        speed_mps,
        duration_s: a.duration_s,
        attack,
        seed: a.seed,
        perception: PerceptionParams { grid_m: PerceptionParams::grid_with_step(a.grid_step_m), ..Default::default() },
        plant: match a.plant {
            PlantArg::DynamicBicycle => PlantModel::DynamicBicycle,
            PlantArg::KinematicBicycle => PlantModel::KinematicBicycle,
        },
        vehicle: alc_control::VehicleParams::rav4(),
        mpc_mode: match a.mpc {
            MpcArg::Rti => MpcMode::Rti,
            MpcArg::Converge => MpcMode::Converge { max_iter: 10, tol: 1e-6 },
        },
        start_offset_m: a.start_offset_m,
        camera: a.camera,
        neural: match a.perception {
            PerceptionArg::Synthetic => None,
            PerceptionArg::Neural => {
                let model = a.neural.model.clone().ok_or_else(|| Failure::input(anyhow::anyhow!("--perception neural needs --model MODEL.onnx (e.g. fixtures/model/lane_mlp.onnx)")))?;
                Some(alc_sim::NeuralPerception { model, mc: a.neural.mc()? })
            }
        },
    })
}

pub fn run(a: &SimulateArgs) -> Result<u8, Failure> {
    let cfg = config(a)?;
    let encoding = match a.encoding {
        EncodingArg::Json => WireEncoding::Json,
        EncodingArg::Cdr => WireEncoding::Cdr,
    };
    let summary = simulate_to_log(&cfg, &a.output, encoding).map_err(|e| match e {
        SimError::Config(_) | SimError::Data { .. } => Failure::input(e),
        SimError::Write(w) => Failure::input(anyhow::Error::new(w).context("writing the log")),
    })?;
    let rel = |t: alc_core::TimeNs| (t.0 - T0.0) as f64 * 1e-9;
    let report = serde_json::json!({
        "output": a.output.display().to_string(),
        "frames": summary.frames,
        "max_abs_offset_m": summary.max_abs_offset_m,
        "offset_at_max_m": summary.offset_at_max_m,
        "time_of_max_s": rel(summary.time_of_max),
        "attack_onset_s": summary.attack_onset.map(rel),
        "first_departure_s": summary.first_departure.map(rel),
        "mpc_failures": summary.mpc_failures,
    });
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report).context("summary")?).context("writing the summary")?;
    } else {
        let dep = summary.first_departure.map_or_else(|| "stays in its lane".to_owned(), |t| format!("leaves its lane at {:.2} s", rel(t)));
        let onset = summary.attack_onset.map_or_else(String::new, |t| format!(", attack acts from {:.2} s", rel(t)));
        writeln!(out, "wrote {} ({} frames): max |offset| {:.3} m at {:.2} s, {dep}{onset}", a.output.display(), summary.frames, summary.max_abs_offset_m, rel(summary.time_of_max)).context("writing the summary")?;
    }
    Ok(OK)
}
