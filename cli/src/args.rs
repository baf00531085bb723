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
