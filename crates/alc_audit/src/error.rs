//! Why an audit could not run or write its summary (a log that cannot be analysed is not an
//! error of the audit: it is an `error` case).

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum AuditError {
    /// An output could not be written.
    #[error(transparent)]
    Report(#[from] alc_report::ReportError),
    #[error("cannot write `{}`", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot build the summary table")]
    Table(#[from] polars::error::PolarsError),
    #[error("cannot write JSON")]
    Json(#[from] serde_json::Error),
    #[error("bad glob `{pattern}`")]
    Glob {
        pattern: String,
        #[source]
        source: glob::PatternError,
    },
    #[error("`{input}` {why}")]
    NoInput { input: String, why: &'static str },
    #[error("`{}` {why}", path.display())]
    BadFile { path: PathBuf, why: String },
    #[error("`--policy-pipeline {pipeline}` is not replayed (replayed: {replayed})")]
    Policy { pipeline: alc_analyze::Pipeline, replayed: String },
}

impl AuditError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        AuditError::Io { path: path.to_owned(), source }
    }
}
