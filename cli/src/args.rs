//! Command-line arguments.
//!
//! Two kinds: **settings** (what an analysis or a drive is: every key of `AnalyzeConfig` and
//! `SimulateSettings`, one flag each, declared in [`crate::settings`]; no flag declares a default
//! of its own — a setting the user does not give keeps the configuration file's value, or the
//! library's default, which `--help` shows), and **command options** (what is written and how the
//! work runs: outputs, threads, audit policy, distribution), declared once here and flattened
//! into every command that takes them.

use crate::exit::Failure;
use crate::settings::{AnalysisSettings, InspectSettings, SimulationSettings};
use alc_engine::Pipeline;
use anyhow::Context;
use clap::{Args, CommandFactory, Parser, Subcommand};
use std::path::PathBuf;

/// Forensic analysis of automated lane centering (ALC) drive logs under adversarial attack.
#[derive(Debug, Parser)]
#[command(name = "alc-forensics", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Show what a drive log (MCAP, ROS 1 bag, ROS 2 bag directory) contains.
    #[command(
        after_long_help = "Examples:\n  alc-forensics inspect fixtures/sim/straight-drp-left.mcap\n  alc-forensics inspect ../shared/data/ros2_bag --json | jq .streams\n  alc-forensics inspect route.mcap --profile openpilot\n\nExit codes: 0 read (any damage is in the diagnostics), 2 not a readable log, 3 internal error."
    )]
    Inspect(InspectArgs),
    /// Analyse a drive log: per-frame confidence and uncertainty, attack windows, closed-loop
    /// counterfactual replays (OpenPilot, the paper's mitigation, variants); write the report.
    #[command(
        after_long_help = "Examples:\n  alc-forensics analyze fixtures/sim/straight-drp-left.mcap -o out/run\n  alc-forensics analyze drive.mcap -o out/run --variants hold-best --no-html --json\n  alc-forensics analyze neural.mcap --model fixtures/model/lane_mlp.onnx --enter-sigma-m 0.23 --sigma-trigger-m 0.23 -o out/neural\n  alc-forensics analyze drive.mcap --config out/run/config.toml -o out/run   # reproduce a report\n\nEvery setting is a key of the configuration file (docs/settings.md); a flag overrides the file.\n\nExit codes: 0 analysed, 2 usage error or unreadable input, 3 internal error."
    )]
    Analyze(AnalyzeArgs),
    /// Analyse many logs in parallel for CI: per-log reports, a summary, JUnit, a pass/fail policy.
    #[command(
        after_long_help = "Examples:\n  alc-forensics audit fixtures/sim -o out/audit --junit out/audit/junit.xml --fail-on attack\n  alc-forensics audit 'logs/**/*.mcap' -o out/audit --fail-on mitigated-departure --policy-pipeline hold-best\n  alc-forensics audit logs -o out/audit --fail-if 'ttlc<1.0' --fail-if 'mitigated.lateral-accel>3'\n\nExit codes: 0 every log read and none failed, 1 a log failed the policy, 4 a log unreadable or damaged, 5 both, 2 usage error."
    )]
    Audit(AuditArgs),
    /// Simulate a drive with any pipeline's stack in the loop and write it as a log.
    #[command(
        after_long_help = "Examples:\n  alc-forensics simulate -o benign.mcap\n  alc-forensics simulate --attack drp --attack-side left --patch-start-m 40 -o attacked.mcap\n  alc-forensics simulate --stack hold-best --attack drp -o defended.mcap\n  alc-forensics simulate --perception neural --model fixtures/model/lane_mlp.onnx --attack drp --patch-start-m 150 --duration-s 12 -o neural.mcap\n\nEvery setting is a key of the configuration file (docs/settings.md); a flag overrides the file."
    )]
    Simulate(SimulateArgs),
    /// Print a configuration as TOML (for `--config`): the defaults, or the configuration a
    /// report was made with.
    #[command(
        after_long_help = "Examples:\n  alc-forensics config > analysis.toml\n  alc-forensics config --from-report out/run/report.json > same.toml\n  alc-forensics config --simulate > drive.toml"
    )]
    Config(ConfigArgs),
    /// Print a shell completion script.
    #[command(
        after_long_help = "Examples:\n  alc-forensics completions bash > ~/.local/share/bash-completion/completions/alc-forensics\n  alc-forensics completions zsh > ~/.zfunc/_alc-forensics\n  alc-forensics completions fish > ~/.config/fish/completions/alc-forensics.fish"
    )]
    Completions(CompletionsArgs),
}

/// The command line.
pub fn command() -> clap::Command {
    Cli::command()
}

/// `--config FILE.toml`.
#[derive(Debug, Args, Clone, Default)]
pub struct ConfigFile {
    /// A configuration file (TOML; any subset of the settings, an unknown key refused by name;
    /// print one with `alc-forensics config`). Flags override it. `inspect` uses an analysis
    /// configuration's `[topics]`, `log_profile` and `[limits]`.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The log: an .mcap file, a ROS 1 .bag, a ROS 2 bag directory (or a .db3 file).
    pub log: PathBuf,
    /// Print one JSON object on stdout instead of the human summary.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub config: ConfigFile,
    #[command(flatten)]
    pub settings: InspectSettings,
}

/// What an analysis writes.
#[derive(Debug, Args, Clone, Default)]
pub struct OutputArgs {
    /// Do not render the PNG plots (the reports then have none).
    #[arg(long)]
    pub no_plots: bool,
    /// Plot formats: `png` (always written: the HTML embeds them) and `svg` beside them, e.g.
    /// `--plot-format png,svg`.
    #[arg(long, value_enum, value_delimiter = ',', value_name = "LIST")]
    pub plot_format: Option<Vec<alc_report::PlotFormat>>,
    /// Do not write frames.parquet.
    #[arg(long)]
    pub no_parquet: bool,
    /// Do not write report.html.
    #[arg(long)]
    pub no_html: bool,
    /// Do not write annotated.mcap (the input and its analysis in one file, for Foxglove).
    #[arg(long, conflicts_with = "annotated_mcap")]
    pub no_annotated_mcap: bool,
    /// What annotated.mcap holds of the input: `full` (every message; the default) or
    /// `without-images` (every message but the camera frames).
    #[arg(long, value_enum, value_name = "WHAT")]
    pub annotated_mcap: Option<alc_report::AnnotatedMcap>,
}

impl OutputArgs {
    /// The outputs asked for.
    pub fn options(&self) -> alc_report::OutputOptions {
        let annotated = (!self.no_annotated_mcap).then(|| self.annotated_mcap.unwrap_or_default());
        let svg = self.plot_format.as_ref().is_some_and(|f| f.contains(&alc_report::PlotFormat::Svg));
        alc_report::OutputOptions {
            plots: !self.no_plots,
            parquet: !self.no_parquet,
            html: !self.no_html,
            svg,
            annotated,
            ..alc_report::OutputOptions::default()
        }
    }
}

/// How an analysis runs (none of these changes a result).
#[derive(Debug, Args, Clone, Default)]
pub struct RunArgs {
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Threads one analysis uses (the outputs are the same for any count) [default: every CPU;
    /// in `audit`, the CPUs shared among the jobs].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
    /// Replays that decide alike do not share their work (slower; the outputs are the same —
    /// for checking exactly that).
    #[arg(long)]
    pub no_replay_sharing: bool,
}

impl RunArgs {
    /// How one analysis runs: `--threads` (else `default_threads`), `--no-replay-sharing`.
    pub fn options(&self, default_threads: usize) -> alc_analyze::RunOptions {
        alc_analyze::RunOptions {
            threads: self.threads.map_or(default_threads, |n| n as usize).max(1),
            share_replays: !self.no_replay_sharing,
        }
    }
}

/// Everything `analyze` and `audit` share: the configuration, the settings, the outputs, the run.
#[derive(Debug, Args, Clone)]
pub struct AnalysisArgs {
    #[command(flatten)]
    pub config: ConfigFile,
    /// Print the effective configuration as TOML (usable with `--config`) and exit.
    #[arg(long)]
    pub print_config: bool,
    #[command(flatten)]
    pub outputs: OutputArgs,
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub settings: AnalysisSettings,
}

#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// The log: an .mcap file, a ROS 1 .bag, a ROS 2 bag directory (or a .db3 file).
    #[arg(required_unless_present = "print_config")]
    pub log: Option<PathBuf>,
    /// Output directory (report.json, frames.parquet, report.md, report.html, plots/).
    #[arg(short = 'o', long = "output", value_name = "DIR", required_unless_present = "print_config")]
    pub output: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub analysis: AnalysisArgs,
}

/// `--fail-if RULE`.
fn parse_metric_rule(s: &str) -> Result<alc_audit::MetricRule, String> {
    s.parse()
}

#[derive(Debug, Args)]
pub struct AuditArgs {
    /// Logs: files, directories (searched for .mcap, .bag, .db3 and ROS 2 bag directories), globs.
    /// (With `--only-case` or `--merge` the plan lists the logs: inputs are not needed.)
    #[arg(required_unless_present_any = ["print_config", "only_case", "merge"], value_name = "PATH")]
    pub inputs: Vec<std::ffi::OsString>,
    /// Output directory: one folder per log, summary.parquet, summary.md, summary.json.
    #[arg(short = 'o', long = "output", value_name = "DIR", required_unless_present = "print_config")]
    pub output: Option<PathBuf>,
    /// Logs analysed in parallel [default: the number of CPUs].
    #[arg(short, long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Write JUnit XML here (one test case per log).
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Fail a log when this happens (repeatable).
    #[arg(long, value_enum, value_name = "RULE")]
    pub fail_on: Vec<alc_audit::FailOn>,
    /// Fail a log when a criticality metric crosses a threshold (repeatable):
    /// `[PIPELINE.]METRIC<VALUE` or `>VALUE`, the logged drive unless a replayed pipeline is
    /// named. Metrics: ttlc (s), time-outside (s), distance-outside (m), max-deviation (m),
    /// lateral-accel (m/s²), lateral-jerk (m/s³), steering-angle (°), steering-rate (°/s),
    /// min-speed (m/s). E.g. `--fail-if 'ttlc<1.0' --fail-if 'mitigated.lateral-accel>3'`.
    #[arg(long, value_name = "RULE", value_parser = parse_metric_rule)]
    pub fail_if: Vec<alc_audit::MetricRule>,
    /// The pipeline `--fail-on mitigated-departure` judges [default: mitigated].
    #[arg(long, value_enum, value_name = "PIPELINE")]
    pub policy_pipeline: Option<Pipeline>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Distributed audit, step 1: expand the inputs into DIR/audit-plan.json (the logs and
    /// their output folders) and print it; nothing is analysed.
    #[arg(long, conflicts_with_all = ["only_case", "merge"])]
    pub plan: bool,
    /// Distributed audit, step 2 (one task per log): analyse log INDEX of DIR/audit-plan.json
    /// into its folder and write its judged case (audit-case.json) there.
    #[arg(long, value_name = "INDEX", conflicts_with = "merge")]
    pub only_case: Option<usize>,
    /// Distributed audit, step 3: gather every case of DIR/audit-plan.json into the summary,
    /// JUnit and exit code a local audit of the same inputs gives (a log without a case is an
    /// error case, with the reason in DIR/audit-task-failures.json where the driver gave one).
    #[arg(long)]
    pub merge: bool,
    /// Keep the logs whose complete output folders in DIR match the input's SHA-256 and this
    /// configuration (from an interrupted or earlier run); analyse the rest.
    #[arg(long, conflicts_with_all = ["plan", "only_case", "merge"])]
    pub resume: bool,
    /// Stop a log's analysis after this long and report it as an error case with how far it
    /// read, so that one pathological log cannot stall the batch.
    #[arg(long, value_name = "SECONDS", value_parser = parse_timeout, conflicts_with_all = ["plan", "only_case", "merge"])]
    pub timeout_per_log: Option<f64>,
    /// A worker of a local audit: report progress lines on stderr for the driver's timeout
    /// message (the audit passes it to its workers).
    #[arg(long, hide = true, requires = "only_case")]
    pub progress_lines: bool,
    #[command(flatten)]
    pub analysis: AnalysisArgs,
}

fn parse_timeout(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v.is_finite() && v < 1e9 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of seconds")),
    }
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Output log (MCAP).
    #[arg(short = 'o', long = "output", value_name = "LOG.mcap", required_unless_present = "print_config")]
    pub output: Option<PathBuf>,
    /// Print the drive's summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub config: ConfigFile,
    /// Print the effective settings as TOML (usable with `--config`) and exit.
    #[arg(long)]
    pub print_config: bool,
    #[command(flatten)]
    pub settings: SimulationSettings,
}

#[derive(Debug, Args)]
pub struct ConfigArgs {
    /// Print the configuration this `report.json` was made with (otherwise the defaults).
    #[arg(long, value_name = "REPORT.json", conflicts_with = "simulate")]
    pub from_report: Option<PathBuf>,
    /// Print `simulate`'s settings instead of the analysis configuration.
    #[arg(long)]
    pub simulate: bool,
}

#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to generate completions for.
    pub shell: clap_complete::Shell,
}

/// Writes the completion script for `shell` to stdout.
pub fn completions(shell: clap_complete::Shell) -> Result<u8, Failure> {
    let mut cmd = command();
    let mut out = Vec::new();
    clap_complete::generate(shell, &mut cmd, "alc-forensics", &mut out);
    use std::io::Write;
    std::io::stdout().write_all(&out).context("writing completions")?;
    Ok(crate::exit::OK)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    fn long_help(name: &str) -> String {
        let mut cmd = command();
        cmd.find_subcommand_mut(name).expect(name).render_long_help().to_string()
    }

    #[test]
    fn the_help_shows_the_librarys_defaults_and_the_command_is_consistent() {
        command().debug_assert();
        let help = long_help("analyze");
        let d = alc_analyze::AnalyzeConfig::default();
        assert!(help.contains(&format!("[default: {}]", d.detector.enter_confidence)), "{help}");
        assert!(help.contains(&format!("[default: {:?}]", d.mitigation.speed_adaptation.expect("on").v_min_mps)));
        assert!(help.contains("hold-best") && help.contains("beyond the paper"), "the pipeline names are listed");
        let help = long_help("simulate");
        assert!(help.contains(&format!("[default: {:?}]", alc_sim::SimConfig::default().duration_s)), "{help}");
    }

    /// Every argument of every command, with its command path, and whether it has help text.
    fn undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for a in cmd.get_arguments() {
            let id = a.get_id().as_str();
            if matches!(id, "help" | "version") {
                continue;
            }
            if a.get_help().is_none_or(|h| h.to_string().trim().is_empty()) {
                out.push(format!("{path} --{}", a.get_long().unwrap_or(id)));
            }
        }
        for sub in cmd.get_subcommands() {
            undocumented(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_flag_has_help_text_and_every_command_examples() {
        let cmd = command();
        let mut missing = Vec::new();
        undocumented(&cmd, "alc-forensics", &mut missing);
        assert!(missing.is_empty(), "arguments without help: {missing:?}");
        for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
            let examples = sub.get_after_long_help().map(|h| h.to_string()).unwrap_or_default();
            assert!(
                examples.contains("Examples:") && examples.contains(&format!("alc-forensics {}", sub.get_name())),
                "`{}` has no examples in --help",
                sub.get_name()
            );
        }
    }

    #[test]
    fn pipeline_values_are_the_registry_names() {
        let names: Vec<String> = Pipeline::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value())
            .map(|p| p.get_name().to_owned())
            .collect();
        assert_eq!(names, Pipeline::ALL.map(|p| p.name().to_owned()).to_vec());
        let reg = crate::settings::simulation();
        let parse = |argv: &[&str]| Cli::try_parse_from(argv.iter().copied());
        let Command::Simulate(s) =
            parse(&["alc-forensics", "simulate", "--stack", "hold-best", "-o", "x.mcap"]).expect("parses").command
        else {
            panic!("simulate")
        };
        let stack = reg.by_flag("stack").expect("--stack");
        assert_eq!(s.settings.0.0, [(stack, vec![toml::Value::String("hold-best".into())])]);
        assert!(parse(&["alc-forensics", "simulate", "--stack", "hold_best", "-o", "x.mcap"]).is_err());
    }
}
