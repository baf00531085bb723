//! Command-line arguments.
//!
//! No flag declares a default of its own: a setting the user does not give keeps the value of
//! the configuration file (`--config`) or, without one, the library's default. Help texts show
//! the library's defaults ([`command`] adds them from the config types), so they cannot drift.

use crate::exit::Failure;
use alc_engine::{DEFS, Pipeline};
use alc_ingest::TopicMap;
use anyhow::Context;
use clap::builder::PossibleValue;
use clap::{Args, CommandFactory, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::sync::OnceLock;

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
        after_long_help = "Examples:\n  alc-forensics analyze fixtures/sim/straight-drp-left.mcap -o out/run\n  alc-forensics analyze drive.mcap -o out/run --variants hold-best --no-html --json\n  alc-forensics analyze neural.mcap --model fixtures/model/lane_mlp.onnx --enter-sigma-m 0.23 --sigma-trigger-m 0.23 -o out/neural\n  alc-forensics analyze drive.mcap --config out/run/config.toml -o out/run   # reproduce a report\n\nExit codes: 0 analysed, 2 usage error or unreadable input, 3 internal error."
    )]
    Analyze(AnalyzeArgs),
    /// Analyse many logs in parallel for CI: per-log reports, a summary, JUnit, a pass/fail policy.
    #[command(
        after_long_help = "Examples:\n  alc-forensics audit fixtures/sim -o out/audit --junit out/audit/junit.xml --fail-on attack\n  alc-forensics audit 'logs/**/*.mcap' -o out/audit --fail-on mitigated-departure --policy-pipeline hold-best\n  alc-forensics audit logs -o out/audit --fail-if 'ttlc<1.0' --fail-if 'mitigated.lateral-accel>3'\n\nExit codes: 0 every log read and none failed, 1 a log failed the policy, 4 a log unreadable or damaged, 5 both, 2 usage error."
    )]
    Audit(AuditArgs),
    /// Simulate a drive with any pipeline's stack in the loop and write it as a log.
    #[command(
        after_long_help = "Examples:\n  alc-forensics simulate -o benign.mcap\n  alc-forensics simulate --attack drp --attack-side left --patch-start-m 40 -o attacked.mcap\n  alc-forensics simulate --stack hold-best --attack drp -o defended.mcap\n  alc-forensics simulate --perception neural --model fixtures/model/lane_mlp.onnx --attack drp --patch-start-m 150 --duration-s 12 -o neural.mcap"
    )]
    Simulate(SimulateArgs),
    /// Print an analysis configuration as TOML (for `analyze --config`): the defaults, or the
    /// configuration a report was made with.
    #[command(
        after_long_help = "Examples:\n  alc-forensics config > analysis.toml\n  alc-forensics config --from-report out/run/report.json > same.toml"
    )]
    Config(ConfigArgs),
    /// Print a shell completion script.
    #[command(
        after_long_help = "Examples:\n  alc-forensics completions bash > ~/.local/share/bash-completion/completions/alc-forensics\n  alc-forensics completions zsh > ~/.zfunc/_alc-forensics\n  alc-forensics completions fish > ~/.config/fish/completions/alc-forensics.fish"
    )]
    Completions(CompletionsArgs),
}

/// The command line with the library's defaults in the help texts.
pub fn command() -> clap::Command {
    let analysis = crate::analyze_cmd::help_defaults();
    let simulate = crate::simulate_cmd::help_defaults();
    Cli::command()
        .mut_subcommand("analyze", |c| with_defaults(c, &analysis))
        .mut_subcommand("audit", |c| with_defaults(c, &analysis))
        .mut_subcommand("simulate", |c| with_defaults(c, &simulate))
}

fn with_defaults(mut cmd: clap::Command, defaults: &[(&'static str, String)]) -> clap::Command {
    for (id, value) in defaults {
        cmd = cmd.mut_arg(*id, |a| {
            let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
            a.help(format!("{help} [default: {value}]"))
        });
    }
    cmd
}

/// Topic mapping options of `inspect`.
#[derive(Debug, Args, Clone, Default)]
pub struct TopicArgs {
    /// TOML configuration file; its `[topics]` table maps streams to topics and its `[limits]`
    /// bound what a read accepts (docs/reliability.md); an `analyze` configuration file works:
    /// its other tables are not used here.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Map a stream to a topic, e.g. `--topic perception=/cam/lanes` (repeatable). Streams:
    /// perception, vehicle_state, pose, control, plan, ground_truth, image, camera_info.
    #[arg(long = "topic", value_name = "STREAM=TOPIC")]
    pub topics: Vec<String>,
    /// Which log layouts are read: `auto` (the canonical streams, and OpenPilot's converter
    /// layouts where recognisable), `canonical`, or `openpilot` (cereal events by topic name).
    #[arg(long, value_name = "PROFILE", value_parser = parse_profile)]
    pub profile: Option<alc_ingest::LogProfile>,
}

/// `--profile`'s values.
pub fn parse_profile(s: &str) -> Result<alc_ingest::LogProfile, String> {
    alc_ingest::LogProfile::parse(s).ok_or_else(|| format!("`{s}` is not a profile: auto, canonical or openpilot"))
}

/// `--fail-if RULE`.
pub fn parse_metric_rule(s: &str) -> Result<alc_report::audit::MetricRule, String> {
    s.parse()
}

impl TopicArgs {
    /// The topic map: defaults, then the config file, then `--topic` specs.
    pub fn topic_map(&self) -> Result<TopicMap, Failure> {
        let mut map = match &self.config {
            Some(path) => TopicMap::from_toml_file(path).map_err(Failure::input)?,
            None => TopicMap::default(),
        };
        for spec in &self.topics {
            map.apply_spec(spec).map_err(Failure::input)?;
        }
        if let Some(p) = self.profile {
            map.set_profile(p);
        }
        Ok(map)
    }
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The log: an .mcap file, a ROS 1 .bag, a ROS 2 bag directory (or a .db3 file).
    pub log: PathBuf,
    /// Print one JSON object on stdout instead of the human summary.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub topics: TopicArgs,
}

/// A number, or `off`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffOrF64(pub Option<f64>);

impl std::str::FromStr for OffOrF64 {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "off" {
            return Ok(OffOrF64(None));
        }
        s.parse::<f64>().map(|v| OffOrF64(Some(v))).map_err(|_| format!("`{s}` is neither a number nor `off`"))
    }
}

/// A pipeline of the registry, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PipelineArg(pub Pipeline);

static PIPELINE_ARGS: [PipelineArg; DEFS.len()] = {
    let mut out = [PipelineArg(Pipeline::OPENPILOT); DEFS.len()];
    let mut i = 0;
    while i < DEFS.len() {
        out[i] = PipelineArg(Pipeline::ALL[i]);
        i += 1;
    }
    out
};

impl ValueEnum for PipelineArg {
    fn value_variants<'a>() -> &'a [Self] {
        &PIPELINE_ARGS
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0.name()).help(self.0.def().what))
    }
}

/// One entry of `--variants`: every variant, none, or one by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VariantArg {
    All,
    None,
    Only(Pipeline),
}

impl ValueEnum for VariantArg {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: OnceLock<Vec<VariantArg>> = OnceLock::new();
        ALL.get_or_init(|| {
            [VariantArg::All, VariantArg::None].into_iter().chain(Pipeline::variants().map(VariantArg::Only)).collect()
        })
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(match self {
            VariantArg::All => PossibleValue::new("all").help("every variant"),
            VariantArg::None => PossibleValue::new("none").help("only openpilot and mitigated"),
            VariantArg::Only(p) => PossibleValue::new(p.name()).help(p.def().what),
        })
    }
}

/// Analysis settings shared by `analyze` and `audit` (the defaults and their reasons:
/// docs/mitigation.md). Each overrides the configuration file's value.
#[derive(Debug, Args, Clone)]
pub struct AnalysisArgs {
    /// The analysis configuration (TOML: any of `[topics]`, `[detector]`, `[mitigation]`,
    /// `variants`, `[replay]`, `[neural]`, …; print one with `alc-forensics config`). Flags
    /// override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Map a stream to a topic, e.g. `--topic perception=/cam/lanes` (repeatable). Streams:
    /// perception, vehicle_state, pose, control, plan, ground_truth, image, camera_info.
    #[arg(long = "topic", value_name = "STREAM=TOPIC")]
    pub topics: Vec<String>,
    /// Which log layouts are read: `auto` (the canonical streams, and OpenPilot's converter
    /// layouts where recognisable), `canonical`, or `openpilot` (cereal events by topic name).
    #[arg(long, value_name = "PROFILE", value_parser = parse_profile)]
    pub profile: Option<alc_ingest::LogProfile>,
    /// Pipelines to replay besides openpilot and mitigated: `all`, `none`, or a comma-separated list.
    #[arg(long, value_enum, value_delimiter = ',', value_name = "LIST")]
    pub variants: Option<Vec<VariantArg>>,
    /// Attack window: opens below this confidence.
    #[arg(long, value_name = "CONF")]
    pub enter_confidence: Option<f64>,
    /// Attack window: closes above this confidence (hysteresis).
    #[arg(long, value_name = "CONF")]
    pub exit_confidence: Option<f64>,
    /// Attack window: also opens when the near-range total std exceeds this, m.
    #[arg(long, value_name = "M")]
    pub enter_sigma_m: Option<f64>,
    /// Attack window: windows shorter than this are dropped, s.
    #[arg(long, value_name = "S")]
    pub min_window_s: Option<f64>,
    /// Attack window: windows closer than this are merged, s.
    #[arg(long, value_name = "S")]
    pub merge_gap_s: Option<f64>,
    /// Mitigation: confidence below which the mitigation engages (`conf_threshold`).
    #[arg(long, value_name = "CONF")]
    pub conf_threshold: Option<f64>,
    /// Mitigation: also engage when the near-range σ_total exceeds this, m, or `off`
    /// (`sigma_trigger_m`; 0.23 for the committed lane network, from benign drives).
    #[arg(long, value_name = "M|off")]
    pub sigma_trigger_m: Option<OffOrF64>,
    /// Mitigation: deceleration of the speed adaptation (`α_max`), m/s².
    #[arg(long, value_name = "MPS2")]
    pub alpha_max: Option<f64>,
    /// Mitigation: lowest speed the adaptation slows to (`v_min`), m/s.
    #[arg(long, value_name = "MPS")]
    pub v_min: Option<f64>,
    /// Mitigation: frames in the state cache (k).
    #[arg(long, value_name = "K")]
    pub cache_size: Option<usize>,
    /// Mitigation: use cached frames as they were, without re-projecting them for the ego motion.
    #[arg(long)]
    pub no_reproject: bool,
    /// Mitigation: how the uncertainty bounds are fitted.
    #[arg(long, value_enum)]
    pub bound_fit: Option<BoundFitArg>,
    /// |deviation| from the lane centre beyond which the car has left its lane, m.
    #[arg(long, value_name = "M")]
    pub departure_threshold_m: Option<f64>,
    /// Lane width where the log gives none (the reconstructed centre, the departure threshold), m.
    #[arg(long, value_name = "M")]
    pub lane_width_m: Option<f64>,
    /// Which logged frame a replay step re-perceives.
    #[arg(long, value_enum)]
    pub frame_mapping: Option<FrameMappingArg>,
    /// The vehicle model the replays drive.
    #[arg(long, value_enum)]
    pub plant: Option<PlantArg>,
    /// How the lateral MPC solves each step.
    #[arg(long, value_enum)]
    pub mpc: Option<MpcArg>,
    /// Do not render the PNG plots (the reports then have none).
    #[arg(long)]
    pub no_plots: bool,
    /// Plot formats: `png` (always written: the HTML embeds them) and `svg` beside them, e.g.
    /// `--plot-format png,svg`.
    #[arg(long, value_enum, value_delimiter = ',', value_name = "LIST")]
    pub plot_format: Option<Vec<PlotFormatArg>>,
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
    pub annotated_mcap: Option<AnnotatedArg>,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Threads one analysis steps its replays on (the outputs are the same for any count)
    /// [default: every CPU; in `audit`, the CPUs shared among the jobs].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
    #[command(flatten)]
    pub neural: NeuralArgs,
    /// With `--model`: how replays re-perceive a logged frame from the replayed pose — warp its
    /// camera image and run the network (`image`), or move the lane points (`geometric`).
    #[arg(long, value_enum)]
    pub reperception: Option<ReperceptionArg>,
    /// With `--model`: a logged-vs-recomputed perception difference above this (m, mean over
    /// the lines within 30 m) is reported as a finding.
    #[arg(long, value_name = "M")]
    pub mismatch_threshold_m: Option<f64>,
    /// With `--model`: the camera's mounting height above the road, m (CameraInfo does not carry it).
    #[arg(long, value_name = "M")]
    pub camera_height_m: Option<f64>,
    /// Print the effective configuration as TOML (usable with `--config`) and exit.
    #[arg(long)]
    pub print_config: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReperceptionArg {
    Image,
    Geometric,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PerceptionArg {
    /// The synthetic perception with the DRP effect model.
    Synthetic,
    /// The lane network on rendered frames (`--model`).
    Neural,
}

/// The lane network and its Monte Carlo dropout (`analyze --model`, `simulate --perception neural`).
#[derive(Debug, Args, Clone)]
pub struct NeuralArgs {
    /// The lane network (ONNX with dropout mask inputs, e.g. fixtures/model/lane_mlp.onnx).
    #[arg(long, value_name = "MODEL.onnx")]
    pub model: Option<PathBuf>,
    /// Monte Carlo dropout samples T per frame (batched in one inference; 0: no model uncertainty).
    #[arg(long, value_name = "T")]
    pub mc_samples: Option<usize>,
    /// Dropout rate p of the Monte Carlo samples.
    #[arg(long, value_name = "P")]
    pub dropout_rate: Option<f64>,
    /// Seed of the dropout masks.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    pub mc_seed: Option<u64>,
}

impl NeuralArgs {
    /// `mc` with the given settings applied.
    pub fn apply(&self, mut mc: alc_perceive::McDropout) -> alc_perceive::McDropout {
        if let Some(t) = self.mc_samples {
            mc.samples = t;
        }
        if let Some(p) = self.dropout_rate {
            mc.rate = p;
        }
        if let Some(s) = self.mc_seed {
            mc.seed = s;
        }
        mc
    }

    /// Whether a Monte Carlo setting was given.
    pub fn any_mc(&self) -> bool {
        self.mc_samples.is_some() || self.dropout_rate.is_some() || self.mc_seed.is_some()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BoundFitArg {
    /// Weighted L1 (the paper's), an LP solved by clarabel.
    L1,
    /// Weighted least squares.
    Wls,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FrameMappingArg {
    /// The logged frame taken where the replayed car is along the logged track (speed
    /// adaptation then sees the patch later).
    SameDistance,
    /// The logged frame at the same time.
    SameTime,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FailOnArg {
    /// An attack window was flagged.
    Attack,
    /// The logged drive left its lane.
    Departure,
    /// Even the mitigated counterfactual (`--policy-pipeline`) leaves the lane.
    MitigatedDeparture,
}

#[derive(Debug, Args)]
pub struct AuditArgs {
    /// Logs: files, directories (searched for .mcap, .bag, .db3 and ROS 2 bag directories), globs.
    /// (With `--only-case` or `--merge` the plan lists the logs: inputs are not needed.)
    #[arg(required_unless_present_any = ["print_config", "only_case", "merge"], value_name = "PATH")]
    pub inputs: Vec<String>,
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
    pub fail_on: Vec<FailOnArg>,
    /// Fail a log when a criticality metric crosses a threshold (repeatable):
    /// `[PIPELINE.]METRIC<VALUE` or `>VALUE`, the logged drive unless a replayed pipeline is
    /// named. Metrics: ttlc (s), time-outside (s), distance-outside (m), max-deviation (m),
    /// lateral-accel (m/s²), lateral-jerk (m/s³), steering-angle (°), steering-rate (°/s),
    /// min-speed (m/s). E.g. `--fail-if 'ttlc<1.0' --fail-if 'mitigated.lateral-accel>3'`.
    #[arg(long, value_name = "RULE", value_parser = parse_metric_rule)]
    pub fail_if: Vec<alc_report::audit::MetricRule>,
    /// The pipeline `--fail-on mitigated-departure` judges [default: mitigated].
    #[arg(long, value_enum, value_name = "PIPELINE")]
    pub policy_pipeline: Option<PipelineArg>,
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
pub struct ConfigArgs {
    /// Print the configuration this `report.json` was made with (otherwise the defaults).
    #[arg(long, value_name = "REPORT.json")]
    pub from_report: Option<PathBuf>,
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

/// Which road to drive.
#[derive(Debug, Clone, PartialEq)]
pub enum RoadArg {
    Straight,
    Curved,
    Comma2k19(PathBuf),
}

impl std::str::FromStr for RoadArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "straight" => Ok(RoadArg::Straight),
            "curved" => Ok(RoadArg::Curved),
            _ => match s.strip_prefix("comma2k19:") {
                Some(p) if !p.is_empty() => Ok(RoadArg::Comma2k19(PathBuf::from(p))),
                _ => Err("expected straight, curved or comma2k19:PATH".into()),
            },
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AttackArg {
    /// A benign drive.
    None,
    /// The Dirty Road Patch.
    Drp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SideArg {
    Left,
    Right,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EncodingArg {
    Json,
    Cdr,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PlantArg {
    /// OpenPilot's dynamic single-track model (plant and MPC agree).
    DynamicBicycle,
    /// The DRP evaluation's kinematic bicycle.
    KinematicBicycle,
}

impl PlantArg {
    pub fn model(self) -> alc_control::PlantModel {
        match self {
            PlantArg::DynamicBicycle => alc_control::PlantModel::DynamicBicycle,
            PlantArg::KinematicBicycle => alc_control::PlantModel::KinematicBicycle,
        }
    }

    /// The flag's spelling of a plant.
    pub fn name_of(m: alc_control::PlantModel) -> &'static str {
        m.name()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MpcArg {
    /// One Gauss-Newton iteration per step, as OpenPilot.
    Rti,
    /// Iterate each step to convergence (at most 10 iterations, tolerance 1e-6 rad/s).
    Converge,
}

impl MpcArg {
    pub fn mode(self) -> alc_control::MpcMode {
        match self {
            MpcArg::Rti => alc_control::MpcMode::Rti,
            MpcArg::Converge => alc_control::MpcMode::CONVERGE,
        }
    }

    /// The flag's spelling of a mode.
    pub fn name_of(m: alc_control::MpcMode) -> &'static str {
        match m {
            alc_control::MpcMode::Rti => "rti",
            alc_control::MpcMode::Converge { .. } => "converge",
        }
    }
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Road: straight, curved, or comma2k19:PATH (a comma2k19 segment directory).
    #[arg(long, value_name = "ROAD")]
    pub road: Option<RoadArg>,
    /// Curvature of the `curved` road, 1/m (+left).
    #[arg(long, allow_negative_numbers = true, value_name = "PER_M")]
    pub curvature_per_m: Option<f64>,
    /// Speed, m/s. On a recorded trace the recorded CAN speed is followed unless this is given.
    #[arg(long, value_name = "MPS")]
    pub speed_mps: Option<f64>,
    /// Length of the drive, s.
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// Width of the lane, m.
    #[arg(long, value_name = "M")]
    pub lane_width_m: Option<f64>,
    /// Initial offset from the lane centre, m (+left).
    #[arg(long, allow_negative_numbers = true, value_name = "M")]
    pub start_offset_m: Option<f64>,
    /// The attack on the drive.
    #[arg(long, value_enum)]
    pub attack: Option<AttackArg>,
    /// The side the patch pulls the car towards.
    #[arg(long, value_enum)]
    pub attack_side: Option<SideArg>,
    /// Road distance from the start position to the patch's near edge, m.
    #[arg(long, value_name = "M")]
    pub patch_start_m: Option<f64>,
    /// Length of the patch along the road, m.
    #[arg(long, value_name = "M")]
    pub patch_length_m: Option<f64>,
    /// Attack strength 0..1.
    #[arg(long, value_name = "K")]
    pub attack_strength: Option<f64>,
    /// Draw this patch texture (a grey PNG, e.g. fixtures/patches/*.png, with its JSON sidecar)
    /// over the patch's footprint instead of the hand-made patch; implies `--attack drp`, and
    /// the footprint is the texture's size.
    #[arg(long, value_name = "PNG")]
    pub patch_texture: Option<PathBuf>,
    /// Seed of everything random in the drive (perception noise, scene).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Spacing of the perception grid (0..191 m), m; OpenPilot: 1.
    #[arg(long, value_name = "M")]
    pub grid_step_m: Option<f32>,
    /// The vehicle model.
    #[arg(long, value_enum)]
    pub plant: Option<PlantArg>,
    /// How the lateral MPC solves each step.
    #[arg(long, value_enum)]
    pub mpc: Option<MpcArg>,
    /// The stack that drives the car: any pipeline `analyze` replays, by the same name.
    #[arg(long, value_enum, value_name = "PIPELINE")]
    pub stack: Option<PipelineArg>,
    /// A mitigating stack: confidence below which it engages (`conf_threshold`).
    #[arg(long, value_name = "CONF")]
    pub conf_threshold: Option<f64>,
    /// A mitigating stack: also engage when the near-range σ_total exceeds this, m, or `off`
    /// (`sigma_trigger_m`; 0.23 for the committed lane network, from benign drives).
    #[arg(long, value_name = "M|off")]
    pub sigma_trigger_m: Option<OffOrF64>,
    /// Message encoding of the log (camera frames are always CDR).
    #[arg(long, value_enum)]
    pub encoding: Option<EncodingArg>,
    /// Render the front camera: JPEG frames on /camera/front/image and /camera/front/info.
    #[arg(long)]
    pub camera: bool,
    /// What the car perceives with: the synthetic perception (with the DRP effect model), or a
    /// lane network on the rendered frames (`--model`; the attack is then the patch in the scene).
    #[arg(long, value_enum)]
    pub perception: Option<PerceptionArg>,
    #[command(flatten)]
    pub neural: NeuralArgs,
    /// Output log (MCAP).
    #[arg(short = 'o', long = "output", value_name = "LOG.mcap")]
    pub output: PathBuf,
    /// Print the drive's summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_in_the_help_is_an_argument_and_the_command_is_consistent() {
        // `mut_arg` on an unknown id panics: building the command checks every id.
        command().debug_assert();
        let mut cmd = command();
        let help = cmd.find_subcommand_mut("analyze").expect("analyze").render_long_help().to_string();
        let d = alc_analyze::AnalyzeConfig::default();
        assert!(help.contains(&format!("[default: {}]", d.detector.enter_confidence)), "{help}");
        assert!(
            help.contains(&format!("[default: {}]", d.mitigation.speed_adaptation.expect("on").v_min_mps)),
            "{help}"
        );
        assert!(help.contains("hold-best") && help.contains("beyond the paper"), "the pipeline names are listed");
        let help = cmd.find_subcommand_mut("simulate").expect("simulate").render_long_help().to_string();
        assert!(help.contains(&format!("[default: {}]", alc_sim::SimConfig::default().duration_s)), "{help}");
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
        let names: Vec<String> = PipelineArg::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value())
            .map(|p| p.get_name().to_owned())
            .collect();
        assert_eq!(names, Pipeline::ALL.map(|p| p.name().to_owned()).to_vec());
        let parsed =
            Cli::try_parse_from(["alc-forensics", "simulate", "--stack", "hold-best", "-o", "x.mcap"]).expect("parses");
        let Command::Simulate(s) = parsed.command else { panic!("simulate") };
        assert_eq!(s.stack.map(|p| p.0.name()), Some("hold-best"));
        assert!(Cli::try_parse_from(["alc-forensics", "simulate", "--stack", "hold_best", "-o", "x.mcap"]).is_err());
    }
}

/// `--plot-format`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlotFormatArg {
    Png,
    Svg,
}

/// `--annotated-mcap`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AnnotatedArg {
    Full,
    WithoutImages,
}

impl From<AnnotatedArg> for alc_report::AnnotatedMcap {
    fn from(a: AnnotatedArg) -> Self {
        match a {
            AnnotatedArg::Full => alc_report::AnnotatedMcap::Full,
            AnnotatedArg::WithoutImages => alc_report::AnnotatedMcap::WithoutImages,
        }
    }
}
