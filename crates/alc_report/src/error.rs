//! Why an output could not be written.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("cannot write `{}`: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("table: {0}")]
    Table(#[from] polars::error::PolarsError),
    #[error("plot `{name}`: {message}")]
    Plot { name: String, message: String },
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

impl ReportError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        ReportError::Io { path: path.to_owned(), source }
    }
}
