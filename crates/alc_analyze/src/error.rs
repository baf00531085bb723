//! Why an analysis cannot run at all. Damage in a readable log is not an error: it is in the
//! report's diagnostics.

use alc_core::StreamKind;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    #[error(transparent)]
    Input(#[from] alc_ingest::IngestError),
    #[error("invalid analysis setting `{setting}`: {why}")]
    Config { setting: String, why: String },
    #[error("I/O error reading `{}`", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("`{}` has no lane perception stream (alc_msgs/msg/LanePerception): nothing to analyse (streams found: {}); hint: map a topic with --topic perception=TOPIC", path.display(), if found.is_empty() { "none".to_owned() } else { found.iter().map(|k| k.key()).collect::<Vec<_>>().join(", ") })]
    NoPerception { path: PathBuf, found: Vec<StreamKind> },
    #[error("`{}` has no camera frames (sensor_msgs/msg/CompressedImage or foxglove.CompressedImage) for the lane model (streams found: {}); hint: map a topic with --topic image=TOPIC, or analyse without --model", path.display(), if found.is_empty() { "none".to_owned() } else { found.iter().map(|k| k.key()).collect::<Vec<_>>().join(", ") })]
    NoImages { path: PathBuf, found: Vec<StreamKind> },
    #[error(transparent)]
    Neural(#[from] alc_perceive::PerceiveError),
}
