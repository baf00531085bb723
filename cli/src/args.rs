//! Command-line arguments.

use crate::exit::Failure;
use alc_ingest::TopicMap;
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
    Inspect(InspectArgs),
    /// Analyse a drive log: per-frame confidence and uncertainty, attack windows, closed-loop
    /// counterfactual replays (OpenPilot, the paper's mitigation, variants); write the report.
    Analyze(AnalyzeArgs),
    /// Analyse many logs in parallel for CI: per-log reports, a summary, JUnit, a pass/fail policy.
    Audit(AuditArgs),
    /// Simulate a drive with OpenPilot's lane centering in the loop and write it as a log.
    Simulate(SimulateArgs),
    /// Print a shell completion script.
    Completions(CompletionsArgs),
}

/// Topic mapping options shared by every command that reads logs.
#[derive(Debug, Args, Clone, Default)]
pub struct TopicArgs {
    /// TOML configuration file; its `[topics]` table maps streams to topics.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Map a stream to a topic, e.g. `--topic perception=/cam/lanes` (repeatable). Streams:
    /// perception, vehicle_state, pose, control, plan, ground_truth, image, camera_info.
    #[arg(long = "topic", value_name = "STREAM=TOPIC")]
    pub topics: Vec<String>,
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

/// Analysis settings shared by `analyze` and `audit` (defaults: docs/mitigation.md).
#[derive(Debug, Args, Clone)]
pub struct AnalysisArgs {
    #[command(flatten)]
    pub topics: TopicArgs,
    /// Extra pipelines to replay besides OpenPilot and the paper's method: `all`, `none`, or a
    /// comma-separated list of no-cache, no-speed-adaptation, no-bounds, literal-alg2,
    /// centred-bounds, hold-blend, hold-best.
    #[arg(long, default_value = "all", value_name = "LIST")]
    pub variants: String,
    /// Attack window: opens below this confidence.
    #[arg(long, default_value_t = 0.9, value_name = "CONF")]
    pub enter_confidence: f64,
    /// Attack window: closes above this confidence (hysteresis).
    #[arg(long, default_value_t = 0.95, value_name = "CONF")]
    pub exit_confidence: f64,
    /// Attack window: also opens when the near-range total std exceeds this, m.
    #[arg(long, value_name = "M")]
    pub enter_sigma_m: Option<f64>,
    /// Attack window: windows shorter than this are dropped, s.
    #[arg(long, default_value_t = 0.1, value_name = "S")]
    pub min_window_s: f64,
    /// Attack window: windows closer than this are merged, s.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub merge_gap_s: f64,
    /// Mitigation: confidence below which the mitigation engages (`conf_threshold`).
    #[arg(long, default_value_t = 0.9, value_name = "CONF")]
    pub conf_threshold: f64,
    /// Mitigation: deceleration of the speed adaptation (`α_max`), m/s².
    #[arg(long, default_value_t = 2.5, value_name = "MPS2")]
    pub alpha_max: f64,
    /// Mitigation: lowest speed the adaptation slows to (`v_min`), m/s.
    #[arg(long, default_value_t = 15.0, value_name = "MPS")]
    pub v_min: f64,
    /// Mitigation: frames in the state cache (k).
    #[arg(long, default_value_t = 7, value_name = "K")]
    pub cache_size: usize,
    /// Mitigation: use cached frames as they were, without re-projecting them for the ego motion.
    #[arg(long)]
    pub no_reproject: bool,
    /// Mitigation: how the uncertainty bounds are fitted.
    #[arg(long, value_enum, default_value = "l1")]
    pub bound_fit: BoundFitArg,
    /// |deviation| from the lane centre beyond which the car has left its lane, m.
    #[arg(long, default_value_t = 0.735, value_name = "M")]
    pub departure_threshold_m: f64,
    /// Lane width assumed when the centre is reconstructed from perception, m.
    #[arg(long, default_value_t = 3.6, value_name = "M")]
    pub lane_width_m: f64,
    /// Which logged frame a replay step re-perceives.
    #[arg(long, value_enum, default_value = "same-distance")]
    pub frame_mapping: FrameMappingArg,
    #[arg(long, value_enum, default_value = "dynamic-bicycle")]
    pub plant: PlantArg,
    #[arg(long, value_enum, default_value = "rti")]
    pub mpc: MpcArg,
    /// Do not render the PNG plots (the reports then have none).
    #[arg(long)]
    pub no_plots: bool,
    /// Do not write frames.parquet.
    #[arg(long)]
    pub no_parquet: bool,
    /// Do not write report.html.
    #[arg(long)]
    pub no_html: bool,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    #[command(flatten)]
    pub neural: NeuralArgs,
    /// With `--model`: how replays re-perceive a logged frame from the replayed pose — warp its
    /// camera image and run the network (`image`), or move the lane points (`geometric`).
    #[arg(long, value_enum, default_value = "image")]
    pub reperception: ReperceptionArg,
    /// With `--model`: a logged-vs-recomputed perception difference above this (m, mean over
    /// the lines within 30 m) is reported as a finding.
    #[arg(long, default_value_t = 0.3, value_name = "M")]
    pub mismatch_threshold_m: f64,
    /// With `--model`: the camera's mounting height above the road, m (CameraInfo does not
    /// carry it; default: the simulator's 1.22 m).
    #[arg(long, value_name = "M")]
    pub camera_height_m: Option<f64>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ReperceptionArg {
    Image,
    Geometric,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PerceptionArg {
    Synthetic,
    Neural,
}

/// The lane network and its Monte Carlo dropout (`analyze --model`, `simulate --perception neural`).
#[derive(Debug, Args, Clone)]
pub struct NeuralArgs {
    /// The lane network (ONNX with dropout mask inputs, e.g. fixtures/model/lane_mlp.onnx).
    #[arg(long, value_name = "MODEL.onnx")]
    pub model: Option<PathBuf>,
    /// Monte Carlo dropout samples T per frame (batched in one inference).
    #[arg(long, default_value_t = 20, value_name = "T")]
    pub mc_samples: usize,
    /// Dropout rate p of the Monte Carlo samples.
    #[arg(long, default_value_t = 0.2, value_name = "P")]
    pub dropout_rate: f64,
    /// Seed of the dropout masks.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub mc_seed: u64,
}

impl NeuralArgs {
    pub fn mc(&self) -> Result<alc_perceive::McDropout, Failure> {
        if !(0.0..1.0).contains(&self.dropout_rate) {
            return Err(Failure::input(anyhow::anyhow!("--dropout-rate {} is not in [0, 1)", self.dropout_rate)));
        }
        if self.mc_samples == 1 || self.mc_samples > 1000 {
            return Err(Failure::input(anyhow::anyhow!("--mc-samples {} must be 0 (no model uncertainty) or 2..1000", self.mc_samples)));
        }
        Ok(alc_perceive::McDropout { samples: self.mc_samples, rate: self.dropout_rate, seed: self.mc_seed })
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BoundFitArg {
    /// Weighted L1 (the paper's), an LP solved by clarabel.
    L1,
    /// Weighted least squares.
    Wls,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FrameMappingArg {
    /// The logged frame at the same travelled distance (speed adaptation then sees the patch later).
    SameDistance,
    /// The logged frame at the same time.
    SameTime,
}

#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// The log: an .mcap file, a ROS 1 .bag, a ROS 2 bag directory (or a .db3 file).
    pub log: PathBuf,
    /// Output directory (report.json, frames.parquet, report.md, report.html, plots/).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub analysis: AnalysisArgs,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FailOnArg {
    /// An attack window was flagged.
    Attack,
    /// The logged drive left its lane.
    Departure,
    /// Even the mitigated counterfactual leaves the lane.
    MitigatedDeparture,
}

#[derive(Debug, Args)]
pub struct AuditArgs {
    /// Logs: files, directories (searched for .mcap, .bag, .db3 and ROS 2 bag directories), globs.
    #[arg(required = true, value_name = "PATH")]
    pub inputs: Vec<String>,
    /// Output directory: one folder per log, summary.parquet, summary.md, summary.json.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Logs analysed in parallel (default: the number of CPUs).
    #[arg(short, long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Write JUnit XML here (one test case per log).
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Fail a log when this happens (repeatable).
    #[arg(long, value_enum, value_name = "RULE")]
    pub fail_on: Vec<FailOnArg>,
    /// The pipeline `--fail-on mitigated-departure` judges: `mitigated` (the paper's method) or a variant.
    #[arg(long, default_value = "mitigated", value_name = "PIPELINE")]
    pub policy_pipeline: String,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub analysis: AnalysisArgs,
}

#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to generate completions for.
    pub shell: clap_complete::Shell,
}

/// Writes the completion script for `shell` to stdout.
pub fn completions(shell: clap_complete::Shell) -> Result<u8, Failure> {
    let mut cmd = Cli::command();
    let mut out = Vec::new();
    clap_complete::generate(shell, &mut cmd, "alc-forensics", &mut out);
    use std::io::Write;
    std::io::stdout().write_all(&out).context("writing completions")?;
    Ok(crate::exit::OK)
}

/// Which road to drive.
#[derive(Debug, Clone)]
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

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum AttackArg {
    None,
    Drp,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum SideArg {
    Left,
    Right,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum EncodingArg {
    Json,
    Cdr,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PlantArg {
    /// OpenPilot's dynamic single-track model (plant and MPC agree).
    DynamicBicycle,
    /// The DRP evaluation's kinematic bicycle.
    KinematicBicycle,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MpcArg {
    /// One Gauss-Newton iteration per step, as OpenPilot.
    Rti,
    /// Iterate each step to convergence.
    Converge,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Road: straight, curved, or comma2k19:PATH (a comma2k19 segment directory).
    #[arg(long, default_value = "straight", value_name = "ROAD")]
    pub road: RoadArg,
    /// Curvature of the `curved` road, 1/m (+left).
    #[arg(long, default_value_t = 1.0 / 2000.0, allow_negative_numbers = true)]
    pub curvature_per_m: f64,
    /// Speed, m/s. On a recorded trace the recorded CAN speed is followed unless this is given.
    #[arg(long)]
    pub speed_mps: Option<f64>,
    #[arg(long, default_value_t = 20.0)]
    pub duration_s: f64,
    #[arg(long, default_value_t = 3.6)]
    pub lane_width_m: f64,
    /// Initial offset from the lane centre, m (+left).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub start_offset_m: f64,
    #[arg(long, value_enum, default_value = "none")]
    pub attack: AttackArg,
    #[arg(long, value_enum, default_value = "left")]
    pub attack_side: SideArg,
    /// Road distance from the start position to the patch's near edge, m.
    #[arg(long, default_value_t = 40.0)]
    pub patch_start_m: f64,
    #[arg(long, default_value_t = 38.0)]
    pub patch_length_m: f64,
    /// Attack strength 0..1.
    #[arg(long, default_value_t = 1.0)]
    pub attack_strength: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Spacing of the perception grid (0..191 m), m; OpenPilot: 1.
    #[arg(long, default_value_t = 1.0)]
    pub grid_step_m: f32,
    #[arg(long, value_enum, default_value = "dynamic-bicycle")]
    pub plant: PlantArg,
    #[arg(long, value_enum, default_value = "rti")]
    pub mpc: MpcArg,
    /// Message encoding of the log (camera frames are always CDR).
    #[arg(long, value_enum, default_value = "json")]
    pub encoding: EncodingArg,
    /// Render the front camera: JPEG frames on /camera/front/image and /camera/front/info.
    #[arg(long)]
    pub camera: bool,
    /// What drives the car: the synthetic perception (with the DRP effect model), or a lane
    /// network on the rendered frames (`--model`; the attack is then the patch in the scene).
    #[arg(long, value_enum, default_value = "synthetic")]
    pub perception: PerceptionArg,
    #[command(flatten)]
    pub neural: NeuralArgs,
    /// Output log (MCAP).
    #[arg(short = 'o', long = "output", value_name = "LOG.mcap")]
    pub output: PathBuf,
    /// Print the drive's summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}
