//! The ingest error type: why a log cannot be opened or read at all. Damage found while reading
//! is not an error but a diagnostic (see [`alc_core::Diagnostics`]).

use std::path::PathBuf;

/// A fatal ingest error.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("cannot open `{}`", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("I/O error reading `{}`", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("`{}` is empty", path.display())]
    Empty { path: PathBuf },
    #[error("`{}` is not a log file: {why}", path.display())]
    NotALog { path: PathBuf, why: String },
    #[error("`{}` cannot be read: {why}", path.display())]
    Unreadable { path: PathBuf, why: String },
    #[error("topic configuration `{}`: {why}", path.display())]
    Config { path: PathBuf, why: String },
    #[error("invalid topic mapping `{spec}`: {why}")]
    TopicSpec { spec: String, why: String },
}

impl IngestError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        IngestError::Io { path: path.to_owned(), source }
    }
}
