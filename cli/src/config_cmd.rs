//! `alc-forensics config`, and the configurations the commands run with: a file's
//! (`--config`) or the library's defaults, then the flags given ([`crate::settings`]).

use crate::args::{AnalysisArgs, ConfigArgs};
use crate::exit::{Failure, OK};
use crate::settings::{self, Given};
use alc_analyze::AnalyzeConfig;
use anyhow::{Context, anyhow};
use std::io::Write;
use std::path::Path;

/// The analysis configuration: the file's (`--config`) or the library's defaults, then every
/// flag the user gave; validated.
pub fn analysis_config(file: Option<&Path>, given: &Given) -> Result<AnalyzeConfig, Failure> {
    let cfg: AnalyzeConfig =
        settings::configure(settings::analysis(), file, given, AnalyzeConfig::from_toml).map_err(Failure::input)?;
    cfg.validate().map_err(Failure::input)?;
    Ok(cfg)
}

/// The configuration of `analyze` and `audit`.
pub fn config(a: &AnalysisArgs) -> Result<AnalyzeConfig, Failure> {
    analysis_config(a.config.config.as_deref(), &a.settings.0)
}

/// Prints a configuration as TOML (`--print-config`, `config`).
pub fn print_toml(text: Result<String, toml::ser::Error>) -> Result<u8, Failure> {
    let text = text.context("writing the configuration as TOML")?;
    std::io::stdout().lock().write_all(text.as_bytes()).context("writing the configuration")?;
    Ok(OK)
}

/// `alc-forensics config [--from-report REPORT.json | --simulate]`.
pub fn run_config(a: &ConfigArgs) -> Result<u8, Failure> {
    if a.simulate {
        return print_toml(alc_sim::SimulateSettings::default().to_toml());
    }
    let cfg = match &a.from_report {
        None => AnalyzeConfig::default(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading `{}`", path.display()))
                .map_err(Failure::input)?;
            let report: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("`{}` is not JSON", path.display()))
                .map_err(Failure::input)?;
            let version = report.get("report_version").and_then(|v| v.as_str()).unwrap_or("?");
            if version != alc_analyze::REPORT_VERSION {
                return Err(Failure::input(anyhow!(
                    "`{}` is a report of format {version}; this tool reads the configuration of format {} reports",
                    path.display(),
                    alc_analyze::REPORT_VERSION
                )));
            }
            let config = report
                .get("config")
                .cloned()
                .ok_or_else(|| Failure::input(anyhow!("`{}` has no `config`", path.display())))?;
            serde_json::from_value(config)
                .with_context(|| format!("the configuration in `{}`", path.display()))
                .map_err(Failure::input)?
        }
    };
    print_toml(cfg.to_toml())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::{Cli, Command};
    use alc_analyze::{NeuralConfig, Pipeline};
    use alc_plan::{BoundFit, FrameSourceMode};
    use clap::Parser;

    fn analysis_args(extra: &[&str]) -> AnalysisArgs {
        let mut argv = vec!["alc-forensics", "analyze", "drive.mcap", "-o", "out"];
        argv.extend_from_slice(extra);
        match Cli::try_parse_from(argv).expect("parses").command {
            Command::Analyze(a) => a.analysis,
            other => panic!("analyze: {other:?}"),
        }
    }

    #[test]
    fn without_flags_the_configuration_is_the_librarys_default() {
        assert_eq!(config(&analysis_args(&[])).expect("valid"), AnalyzeConfig::default());
    }

    #[test]
    fn a_configuration_file_is_kept_where_no_flag_is_given() {
        // Every setting away from its default: a flag with a default of its own would
        // overwrite one of them.
        let mut want = AnalyzeConfig::default();
        want.topics.insert("perception".into(), "/lanes".into());
        want.detector = alc_analyze::DetectorConfig {
            enter_confidence: 0.8,
            exit_confidence: 0.85,
            enter_sigma_m: Some(0.2),
            min_duration_s: 0.3,
            merge_gap_s: 0.2,
            intent_sigma_factor: 1.5,
        };
        want.mitigation.conf_threshold = 0.7;
        want.mitigation.sigma_trigger_m = Some(0.25);
        want.mitigation.source = FrameSourceMode::Cache { size: 4, reproject: false };
        want.mitigation.bounds = Some(BoundFit::Wls);
        want.mitigation.speed_adaptation = Some(alc_plan::SpeedAdaptation { alpha_max_mps2: 1.5, v_min_mps: 18.0 });
        want.variants = vec![Pipeline::from_name("hold-best").expect("registered")];
        want.replay = alc_replay::ReplayConfig {
            plant: alc_control::PlantModel::KinematicBicycle,
            mpc_mode: alc_control::MpcMode::CONVERGE,
            mapping: alc_replay::FrameMapping::SameTime,
            history_s: 12.0,
        };
        want.lane_width_m = 3.4;
        want.departure_threshold_m = Some(0.6);
        want.profile_bin_m = 5.0;
        want.neural = Some(NeuralConfig {
            mc: alc_perceive::McDropout { samples: 8, rate: 0.1, seed: 3 },
            reperception: alc_analyze::Reperception::Geometric,
            mismatch_threshold_m: 0.4,
            camera_height_m: Some(1.3),
            ..NeuralConfig::new("m.onnx".into())
        });
        want.limits.max_channels = 50;
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cfg.toml");
        std::fs::write(&path, want.to_toml().expect("toml")).expect("writes");
        let file = path.to_str().expect("utf8");
        let got = config(&analysis_args(&["--config", file])).expect("valid");
        assert_eq!(got, want);
        // A flag overrides the file, and only where it is given.
        let got = config(&analysis_args(&["--config", file, "--enter-confidence", "0.6", "--mc-samples", "4"]))
            .expect("valid");
        assert_eq!(got.detector.enter_confidence, 0.6);
        assert_eq!(got.detector.exit_confidence, 0.85);
        assert_eq!(got.neural.as_ref().expect("neural").mc, alc_perceive::McDropout { samples: 4, rate: 0.1, seed: 3 });
        assert_eq!(got.limits.max_channels, 50);
    }

    #[test]
    fn flags_set_what_they_name() {
        let got = config(&analysis_args(&[
            "--variants",
            "hold-best,no-cache",
            "--cache-size",
            "5",
            "--no-reproject",
            "--bound-fit",
            "wls",
            "--mpc",
            "converge",
            "--departure-threshold-m",
            "0.5",
            "--limit",
            "max_channels=20",
            "--topic",
            "pose=/odom",
        ]))
        .expect("valid");
        assert_eq!(
            got.variants.iter().map(|p| p.name()).collect::<Vec<_>>(),
            ["no-cache", "hold-best"],
            "registry order"
        );
        assert_eq!(got.mitigation.source, FrameSourceMode::Cache { size: 5, reproject: false });
        assert_eq!(got.mitigation.bounds, Some(BoundFit::Wls));
        assert_eq!(got.replay.mpc_mode, alc_control::MpcMode::CONVERGE);
        assert_eq!(got.departure_threshold_m, Some(0.5));
        assert_eq!(got.limits.max_channels, 20);
        assert_eq!(got.topics.get("pose").map(String::as_str), Some("/odom"));
        assert!(config(&analysis_args(&["--variants", "none"])).expect("valid").variants.is_empty());
        assert_eq!(
            config(&analysis_args(&["--variants", "all"])).expect("valid").variants,
            AnalyzeConfig::default().variants
        );
        let e = config(&analysis_args(&["--mc-samples", "5"])).expect_err("needs --model");
        assert!(format!("{:#}", e.error).contains("--model"), "{:#}", e.error);
        let hold = config(&analysis_args(&["--frame-source", "hold_best", "--max-hold-s", "2"])).expect("valid");
        assert_eq!(hold.mitigation.source, FrameSourceMode::HoldBest { lookback_s: 1.0, max_hold_s: 2.0, weight: 0.9 });
        let e = config(&analysis_args(&["--frame-source", "current", "--cache-size", "3"])).expect_err("no cache");
        assert!(format!("{:#}", e.error).contains("--cache-size"), "{:#}", e.error);
        assert_eq!(
            config(&analysis_args(&["--sigma-trigger-m", "0.23"])).expect("valid").mitigation.sigma_trigger_m,
            Some(0.23)
        );
        assert_eq!(
            config(&analysis_args(&["--speed-adaptation", "off"])).expect("valid").mitigation.speed_adaptation,
            None
        );
        let file_has_one = AnalyzeConfig {
            mitigation: alc_plan::MitigationConfig { sigma_trigger_m: Some(0.3), ..Default::default() },
            ..AnalyzeConfig::default()
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cfg.toml");
        std::fs::write(&path, file_has_one.to_toml().expect("toml")).expect("writes");
        assert_eq!(
            config(&analysis_args(&["--config", path.to_str().expect("utf8"), "--sigma-trigger-m", "off"]))
                .expect("valid")
                .mitigation
                .sigma_trigger_m,
            None,
            "`off` turns it off"
        );
        assert!(config(&analysis_args(&["--sigma-trigger-m=-1"])).is_err(), "must be positive");
        for bad in [&["--sigma-trigger-m", "high"][..], &["--limit", "max_chanels=3"], &["--topic", "nostream"]] {
            let mut argv = vec!["alc-forensics", "analyze", "x.mcap", "-o", "d"];
            argv.extend_from_slice(bad);
            assert!(Cli::try_parse_from(argv).is_err(), "{bad:?}");
        }
    }
}
