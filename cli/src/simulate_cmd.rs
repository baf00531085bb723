//! `alc-forensics simulate`.

use crate::args::SimulateArgs;
use crate::exit::{Failure, OK};
use crate::settings;
use alc_sim::{SimError, SimulateSettings, T0, simulate_to_log};
use anyhow::Context;
use std::io::Write;

/// The drive's settings: the file's (`--config`) or the library's defaults, then every flag the
/// user gave.
pub fn settings(a: &SimulateArgs) -> Result<SimulateSettings, Failure> {
    settings::configure(settings::simulation(), a.config.config.as_deref(), &a.settings.0, SimulateSettings::from_toml)
        .map_err(Failure::input)
}

/// The drive: [`settings`], checked together.
#[cfg(test)]
fn config(a: &SimulateArgs) -> Result<alc_sim::SimConfig, Failure> {
    Ok(settings(a)?.to_config().map_err(Failure::input)?.0)
}

pub fn run(a: &SimulateArgs) -> Result<u8, Failure> {
    let settings = settings(a)?;
    if a.print_config {
        return crate::config_cmd::print_toml(settings.to_toml());
    }
    let (cfg, encoding) = settings.to_config().map_err(Failure::input)?;
    let Some(output) = &a.output else {
        return Err(Failure::input(anyhow::anyhow!("simulate needs -o LOG.mcap")));
    };
    let summary = simulate_to_log(&cfg, output, encoding).map_err(|e| match e {
        SimError::Write(w) => Failure::input(anyhow::Error::new(w).context(format!("writing `{}`", output.display()))),
        other => Failure::input(other),
    })?;
    let rel = |t: alc_core::TimeNs| t.secs_since(T0);
    let report = alc_report::contract::SimulateSummary {
        output: output.display().to_string(),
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
            output.display(),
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
    use alc_sim::{DrpAttack, RoadSpec, SimConfig};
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
