//! `alc-forensics simulate`.

use crate::args::{AttackArg, EncodingArg, MpcArg, PerceptionArg, PlantArg, RoadArg, SideArg, SimulateArgs};
use crate::exit::{Failure, OK};
use alc_ingest::WireEncoding;
use alc_sim::{AttackSide, DrpAttack, PerceptionParams, RoadSpec, SimConfig, SimError, T0, simulate_to_log};
use anyhow::Context;
use std::io::Write;

/// The simulation's configuration: the library's defaults, then every flag the user gave.
pub fn config(a: &SimulateArgs) -> Result<SimConfig, Failure> {
    let mut cfg = SimConfig::default();
    if let Some(road) = &a.road {
        cfg.road = match road {
            RoadArg::Straight => RoadSpec::Straight,
            RoadArg::Curved => {
                RoadSpec::Curved { curvature_per_m: a.curvature_per_m.unwrap_or(RoadSpec::DEFAULT_CURVATURE_PER_M) }
            }
            // A recorded trace follows its CAN speed unless a speed is given.
            RoadArg::Comma2k19(dir) => {
                cfg.speed_mps = None;
                RoadSpec::Comma2k19 { dir: dir.clone() }
            }
        };
    }
    if a.curvature_per_m.is_some() && !matches!(cfg.road, RoadSpec::Curved { .. }) {
        return Err(Failure::input(anyhow::anyhow!("--curvature-per-m applies to --road curved")));
    }
    if a.speed_mps.is_some() {
        cfg.speed_mps = a.speed_mps;
    }
    set(&mut cfg.duration_s, a.duration_s);
    set(&mut cfg.lane_width_m, a.lane_width_m);
    set(&mut cfg.start_offset_m, a.start_offset_m);
    set(&mut cfg.seed, a.seed);
    if let Some(step) = a.grid_step_m {
        if !(step > 0.0 && step <= 64.0) {
            return Err(Failure::input(anyhow::anyhow!("--grid-step-m {step} is not in (0, 64]")));
        }
        cfg.perception.grid_m = PerceptionParams::grid_with_step(step);
    }
    let attack_given = a.attack_side.is_some()
        || a.patch_start_m.is_some()
        || a.patch_length_m.is_some()
        || a.attack_strength.is_some();
    let attack = if a.patch_texture.is_some() && a.attack.is_none() { Some(AttackArg::Drp) } else { a.attack };
    match attack {
        Some(AttackArg::Drp) => {
            let d = DrpAttack::default();
            let side = match a.attack_side {
                Some(SideArg::Left) => AttackSide::Left,
                Some(SideArg::Right) => AttackSide::Right,
                None => d.side,
            };
            let mut attack = DrpAttack::new(
                side,
                a.patch_start_m.unwrap_or(d.patch_start_m),
                a.patch_length_m.unwrap_or(d.patch_length_m),
                a.attack_strength.unwrap_or(d.strength),
            );
            if let Some(path) = &a.patch_texture {
                let (texture, _) = alc_sim::PatchTexture::load(path, alc_sim::PatchTexture::DEFAULT_TEXEL_M)
                    .map_err(Failure::input)?;
                if let Some(len) = a.patch_length_m
                    && (len - texture.length_m()).abs() > texture.texel_m / 2.0
                {
                    return Err(Failure::input(anyhow::anyhow!(
                        "`{}` covers {:.2} m of road, --patch-length-m says {len} m",
                        path.display(),
                        texture.length_m()
                    )));
                }
                attack.patch_length_m = texture.length_m();
                attack.patch_width_m = texture.width_m();
                attack.texture = Some(std::sync::Arc::new(texture));
            }
            cfg.attack = Some(attack);
        }
        Some(AttackArg::None) | None if attack_given || a.patch_texture.is_some() => {
            return Err(Failure::input(anyhow::anyhow!(
                "--attack-side, --patch-start-m, --patch-length-m, --attack-strength and --patch-texture need --attack drp"
            )));
        }
        Some(AttackArg::None) | None => cfg.attack = None,
    }
    if let Some(p) = a.plant {
        cfg.plant = p.model();
    }
    if let Some(m) = a.mpc {
        cfg.mpc_mode = m.mode();
    }
    if let Some(s) = a.stack {
        cfg.stack = s.0;
    }
    if a.conf_threshold.is_some() || a.sigma_trigger_m.is_some() {
        if matches!(cfg.stack.stack(&cfg.mitigation), alc_engine::StackKind::OpenPilot) {
            return Err(Failure::input(anyhow::anyhow!(
                "--conf-threshold and --sigma-trigger-m set a mitigating stack; --stack {} does not mitigate",
                cfg.stack.name()
            )));
        }
        set(&mut cfg.mitigation.conf_threshold, a.conf_threshold);
        if let Some(t) = a.sigma_trigger_m {
            cfg.mitigation.sigma_trigger_m = t.0;
        }
    }
    cfg.camera = a.camera;
    match a.perception {
        Some(PerceptionArg::Neural) => {
            let model = a.neural.model.clone().ok_or_else(|| {
                Failure::input(anyhow::anyhow!(
                    "--perception neural needs --model MODEL.onnx (e.g. fixtures/model/lane_mlp.onnx)"
                ))
            })?;
            let mc = a.neural.apply(alc_perceive::McDropout::default());
            if !(0.0..1.0).contains(&mc.rate) {
                return Err(Failure::input(anyhow::anyhow!("--dropout-rate {} is not in [0, 1)", mc.rate)));
            }
            if mc.samples == 1 || mc.samples > 1000 {
                return Err(Failure::input(anyhow::anyhow!(
                    "--mc-samples {} must be 0 (no model uncertainty) or 2..1000",
                    mc.samples
                )));
            }
            cfg.neural = Some(alc_sim::NeuralPerception { model, mc });
        }
        Some(PerceptionArg::Synthetic) | None if a.neural.model.is_some() || a.neural.any_mc() => {
            return Err(Failure::input(anyhow::anyhow!(
                "--model, --mc-samples, --dropout-rate and --mc-seed need --perception neural"
            )));
        }
        Some(PerceptionArg::Synthetic) | None => {}
    }
    Ok(cfg)
}

fn set<T>(field: &mut T, given: Option<T>) {
    if let Some(v) = given {
        *field = v;
    }
}

/// The library's defaults of the simulate flags, for their help texts.
pub fn help_defaults() -> Vec<(&'static str, String)> {
    let d = SimConfig::default();
    let attack = DrpAttack::default();
    let mc = alc_perceive::McDropout::default();
    let step = d.perception.grid_m.get(1).zip(d.perception.grid_m.first()).map_or(0.0, |(b, a)| b - a);
    vec![
        (
            "road",
            match d.road {
                RoadSpec::Straight => "straight".to_owned(),
                RoadSpec::Curved { .. } => "curved".to_owned(),
                RoadSpec::Comma2k19 { .. } => "comma2k19".to_owned(),
            },
        ),
        ("curvature_per_m", RoadSpec::DEFAULT_CURVATURE_PER_M.to_string()),
        (
            "speed_mps",
            d.speed_mps.map_or_else(|| "the recorded speed".to_owned(), |v| format!("{v} on synthetic roads")),
        ),
        ("duration_s", d.duration_s.to_string()),
        ("lane_width_m", d.lane_width_m.to_string()),
        ("start_offset_m", d.start_offset_m.to_string()),
        ("attack", if d.attack.is_some() { "drp".to_owned() } else { "none".to_owned() }),
        ("attack_side", attack.side.name().to_owned()),
        ("patch_start_m", attack.patch_start_m.to_string()),
        ("patch_length_m", attack.patch_length_m.to_string()),
        ("attack_strength", attack.strength.to_string()),
        ("seed", d.seed.to_string()),
        ("grid_step_m", step.to_string()),
        ("plant", PlantArg::name_of(d.plant).to_owned()),
        ("mpc", MpcArg::name_of(d.mpc_mode).to_owned()),
        ("stack", d.stack.name().to_owned()),
        ("conf_threshold", d.mitigation.conf_threshold.to_string()),
        (
            "sigma_trigger_m",
            d.mitigation.sigma_trigger_m.map_or_else(|| "off: confidence only".to_owned(), |v| v.to_string()),
        ),
        ("encoding", "json".to_owned()),
        ("perception", if d.neural.is_some() { "neural".to_owned() } else { "synthetic".to_owned() }),
        ("mc_samples", mc.samples.to_string()),
        ("dropout_rate", mc.rate.to_string()),
        ("mc_seed", mc.seed.to_string()),
    ]
}

pub fn run(a: &SimulateArgs) -> Result<u8, Failure> {
    let cfg = config(a)?;
    let encoding = match a.encoding {
        Some(EncodingArg::Cdr) => WireEncoding::Cdr,
        Some(EncodingArg::Json) | None => WireEncoding::Json,
    };
    let summary = simulate_to_log(&cfg, &a.output, encoding).map_err(|e| match e {
        SimError::Write(w) => {
            Failure::input(anyhow::Error::new(w).context(format!("writing `{}`", a.output.display())))
        }
        other => Failure::input(other),
    })?;
    let rel = |t: alc_core::TimeNs| t.secs_since(T0);
    let report = alc_report::contract::SimulateSummary {
        output: a.output.display().to_string(),
        stack: cfg.stack.name().to_owned(),
        frames: summary.frames as u64,
        max_abs_offset_m: summary.max_abs_offset_m,
        offset_at_max_m: summary.offset_at_max_m,
        time_of_max_s: rel(summary.time_of_max),
        attack_onset_s: summary.attack_onset.map(rel),
        first_departure_s: summary.first_departure.map(rel),
        mpc_failures: summary.mpc_failures as u64,
    };
    let report = alc_report::contract::to_contract(
        alc_report::contract::SIMULATE_SUMMARY,
        serde_json::to_value(&report).context("summary")?,
        None,
    );
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report).context("summary")?)
            .context("writing the summary")?;
    } else {
        let dep = summary
            .first_departure
            .map_or_else(|| "stays in its lane".to_owned(), |t| format!("leaves its lane at {:.2} s", rel(t)));
        let onset = summary.attack_onset.map_or_else(String::new, |t| format!(", attack acts from {:.2} s", rel(t)));
        writeln!(
            out,
            "wrote {} ({} frames): max |offset| {:.3} m at {:.2} s, {dep}{onset}",
            a.output.display(),
            summary.frames,
            summary.max_abs_offset_m,
            rel(summary.time_of_max)
        )
        .context("writing the summary")?;
    }
    Ok(OK)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::{Cli, Command};
    use clap::Parser;

    fn simulate_args(extra: &[&str]) -> SimulateArgs {
        let mut argv = vec!["alc-forensics", "simulate", "-o", "x.mcap"];
        argv.extend_from_slice(extra);
        match Cli::try_parse_from(argv).expect("parses").command {
            Command::Simulate(a) => a,
            other => panic!("simulate: {other:?}"),
        }
    }

    #[test]
    fn without_flags_the_simulation_is_the_librarys_default() {
        assert_eq!(config(&simulate_args(&[])).expect("valid"), SimConfig::default());
        // `--attack drp` alone is the default patch.
        let attacked = config(&simulate_args(&["--attack", "drp"])).expect("valid");
        assert_eq!(attacked.attack, Some(DrpAttack::default()));
        let stacked = config(&simulate_args(&["--stack", "hold-best"])).expect("valid");
        assert_eq!(
            stacked,
            SimConfig {
                stack: alc_engine::Pipeline::from_name("hold-best").expect("registered"),
                ..SimConfig::default()
            }
        );
        assert!(config(&simulate_args(&["--patch-start-m", "30"])).is_err(), "needs --attack drp");
        let curved = config(&simulate_args(&["--road", "curved"])).expect("valid");
        assert_eq!(curved.road, RoadSpec::Curved { curvature_per_m: RoadSpec::DEFAULT_CURVATURE_PER_M });
    }

    #[test]
    fn mitigation_flags_set_a_mitigating_stack() {
        let got =
            config(&simulate_args(&["--stack", "hold-best", "--sigma-trigger-m", "0.23", "--conf-threshold", "0.8"]))
                .expect("valid");
        assert_eq!((got.mitigation.sigma_trigger_m, got.mitigation.conf_threshold), (Some(0.23), 0.8));
        assert_eq!(
            config(&simulate_args(&["--stack", "mitigated", "--sigma-trigger-m", "off"]))
                .expect("valid")
                .mitigation
                .sigma_trigger_m,
            None
        );
        assert!(config(&simulate_args(&["--sigma-trigger-m", "0.23"])).is_err(), "openpilot does not mitigate");
        assert!(
            config(&simulate_args(&["--stack", "mitigated", "--conf-threshold", "1.5"]))
                .and_then(|c| alc_sim::run(&c, |_| Ok(())).map_err(Failure::input))
                .is_err(),
            "out of range"
        );
    }
}
