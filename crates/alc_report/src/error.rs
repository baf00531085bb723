//! Why an output could not be written.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("cannot write `{}`", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot build the table")]
    Table(#[from] polars::error::PolarsError),
    #[error("cannot draw plot `{name}`")]
    Plot {
        name: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("cannot write JSON")]
    Json(#[from] serde_json::Error),
    #[error("cannot write the annotated MCAP `{}`", path.display())]
    Annotated {
        path: PathBuf,
        #[source]
        source: Box<alc_ingest::IngestError>,
    },
    #[error("`{}` {why}", path.display())]
    BadFile { path: PathBuf, why: String },
}

impl ReportError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        ReportError::Io { path: path.to_owned(), source }
    }
}
