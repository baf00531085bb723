//! Errors of the simulator: bad configuration or unreadable scenario data.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("invalid simulation setting: {0}")]
    Config(String),
    #[error("scenario data `{}`: {why}", path.display())]
    Data { path: PathBuf, why: String },
    #[error(transparent)]
    Write(#[from] alc_ingest::IngestError),
}
