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
    #[error("`{}` cannot be read", path.display())]
    Unreadable {
        path: PathBuf,
        #[source]
        source: ReadError,
    },
    #[error("cannot write `{}`", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: ReadError,
    },
    #[error("topic configuration `{}`", path.display())]
    Config {
        path: PathBuf,
        #[source]
        source: ConfigError,
    },
    #[error("invalid topic mapping `{spec}`: {why}")]
    TopicSpec { spec: String, why: String },
}

/// What is wrong with a part of a log (or of one being written): a description of the
/// damage, or the error of the layer below (the file system, SQLite, a reader library).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}")]
    Invalid(String),
    #[error("{what}")]
    Io {
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{what}")]
    Sqlite {
        what: &'static str,
        #[source]
        source: rusqlite::Error,
    },
    #[error("{what}")]
    Library {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl From<String> for ReadError {
    fn from(why: String) -> Self {
        ReadError::Invalid(why)
    }
}

impl From<&str> for ReadError {
    fn from(why: &str) -> Self {
        ReadError::Invalid(why.to_owned())
    }
}

impl ReadError {
    pub(crate) fn io(what: &'static str) -> impl FnOnce(std::io::Error) -> ReadError {
        move |source| ReadError::Io { what, source }
    }

    pub(crate) fn sqlite(what: &'static str) -> impl FnOnce(rusqlite::Error) -> ReadError {
        move |source| ReadError::Sqlite { what, source }
    }

    pub(crate) fn library<E: std::error::Error + Send + Sync + 'static>(
        what: impl Into<String>,
    ) -> impl FnOnce(E) -> ReadError {
        move |source| ReadError::Library { what: what.into(), source: Box::new(source) }
    }
}

/// Why a topic configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read it")]
    Read(#[source] std::io::Error),
    #[error("not valid TOML")]
    Parse(#[source] toml::de::Error),
    #[error("`topics` must be a table")]
    NotATable,
    #[error("[topics] {key} must be a string")]
    NotAString { key: String },
    #[error("unknown stream `{key}` in [topics] (known: {known})")]
    UnknownStream { key: String, known: String },
}

impl IngestError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        IngestError::Io { path: path.to_owned(), source }
    }

    pub(crate) fn unreadable(path: &std::path::Path, source: impl Into<ReadError>) -> Self {
        IngestError::Unreadable { path: path.to_owned(), source: source.into() }
    }
}
