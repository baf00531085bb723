//! The `analyze` pipeline: read a drive log, analyse every perception frame (confidence,
//! data/model/total uncertainty), flag attack windows, replay the drive counterfactually with
//! the original OpenPilot stack, the paper's mitigated stack and its variants on the vehicle
//! model, and measure every pipeline's deviation from the lane centre.
//!
//! ```no_run
//! use alc_analyze::{analyze, AnalyzeConfig, RunOptions};
//!
//! let analysis = analyze("drive.mcap".as_ref(), &AnalyzeConfig::default(), &RunOptions::default(), &mut |_| {})?;
//! let r = &analysis.report;
//! println!("{} windows, reduction {:?} %", r.attack_windows.len(), r.deviation_reduction_pct);
//! # Ok::<(), alc_analyze::AnalyzeError>(())
//! ```

mod config;
mod criticality;
mod error;
mod neural;
mod report;
mod run;

pub use alc_detect::DetectorConfig;
pub use alc_engine::{Pipeline, Role, StackKind};
pub use config::AnalyzeConfig;
pub use criticality::{Criticality, FrameCriticality, Sample, criticality};
pub use error::AnalyzeError;
pub use neural::{NeuralConfig, NeuralReport, PerceptionComparison, Reperception};
pub use report::*;
pub use run::{Progress, RunOptions, analyze, input_sha256};
