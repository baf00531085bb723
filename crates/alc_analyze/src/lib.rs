//! The `analyze` pipeline: read a drive log, analyse every perception frame (confidence,
//! data/model/total uncertainty), flag attack windows, replay the drive counterfactually with
//! the original OpenPilot stack, the paper's mitigated stack and its variants on the vehicle
//! model, and measure every pipeline's deviation from the lane centre.
//!
//! ```no_run
//! use alc_analyze::{analyze, AnalyzeConfig};
//!
//! let analysis = analyze("drive.mcap".as_ref(), &AnalyzeConfig::default(), &mut |_| {})?;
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
pub use run::{Progress, analyze, input_sha256};

static THREADS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Threads one analysis steps its replays on (`--threads`); 0 (the default): every CPU. The
/// outputs are the same for any count.
pub fn set_threads(n: usize) {
    THREADS.store(n, std::sync::atomic::Ordering::Relaxed);
}

/// The thread count [`set_threads`] chose, or the CPUs.
pub fn threads() -> usize {
    match THREADS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => std::thread::available_parallelism().map_or(1, usize::from),
        n => n,
    }
}
