//! Opening a log: format detection and the reader behind it.

use crate::IngestError;
use crate::mcap_source::{self, McapSource};
use crate::ros1_source::{self, Ros1Source};
use crate::ros2_source::{Ros2Source, SQLITE_MAGIC};
use crate::source::{ChannelInfo, LogFormat, ReadContext, Selection, Sink, Source};
use alc_core::{Diagnostics, Limits};
use std::path::{Path, PathBuf};

/// An opened log of any supported format.
pub struct Log {
    path: PathBuf,
    format: LogFormat,
    size_bytes: u64,
    limits: Limits,
    source: Box<dyn Source>,
}

impl std::fmt::Debug for Log {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Log")
            .field("path", &self.path)
            .field("format", &self.format)
            .field("size_bytes", &self.size_bytes)
            .finish()
    }
}

impl Log {
    /// Opens an MCAP file, a ROS 1 bag, a ROS 2 bag directory (or its `metadata.yaml`), or a
    /// lone rosbag2 `.db3` file, detected by content, not by extension.
    pub fn open(path: &Path, limits: &Limits) -> Result<Log, IngestError> {
        if path.is_dir() {
            return Self::ros2_dir(path, limits);
        }
        if path.file_name().is_some_and(|n| n == "metadata.yaml") {
            return Self::ros2_dir(path.parent().unwrap_or(Path::new(".")), limits);
        }
        let mut file =
            std::fs::File::open(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
        let size_bytes = file.metadata().map_err(|e| IngestError::io(path, e))?.len();
        let mut head = [0u8; 16];
        let n = crate::source::read_up_to(&mut file, &mut head).map_err(|e| IngestError::io(path, e))?;
        let head = &head[..n];
        if head.is_empty() {
            return Err(IngestError::Empty { path: path.to_owned() });
        }
        let (format, source): (LogFormat, Box<dyn Source>) =
            if head.starts_with(&mcap_source::MAGIC[..head.len().min(8)]) && n >= 8 {
                (LogFormat::Mcap, Box::new(McapSource::open(path, limits)?))
            } else if head.starts_with(b"#ROSBAG") {
                (LogFormat::Ros1Bag, Box::new(Ros1Source::open(path, limits)?))
            } else if head == SQLITE_MAGIC {
                (LogFormat::Ros2Bag, Box::new(Ros2Source::open_db3(path, limits)?))
            } else {
                let why = if head.starts_with(&mcap_source::MAGIC[..head.len().min(8)])
                    || ros1_source::MAGIC.starts_with(head)
                {
                    format!("only {n} bytes, too short for any log format")
                } else {
                    format!("unrecognised content (first bytes {})", hex(head))
                };
                return Err(IngestError::NotALog { path: path.to_owned(), why });
            };
        Ok(Log { path: path.to_owned(), format, size_bytes, limits: *limits, source })
    }

    fn ros2_dir(dir: &Path, limits: &Limits) -> Result<Log, IngestError> {
        let source = Ros2Source::open_dir(dir, limits)?;
        let size_bytes = std::fs::read_dir(dir)
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .filter_map(|e| e.metadata().ok())
                    .filter(|m| m.is_file())
                    .map(|m| m.len())
                    .sum()
            })
            .unwrap_or(0);
        Ok(Log {
            path: dir.to_owned(),
            format: LogFormat::Ros2Bag,
            size_bytes,
            limits: *limits,
            source: Box::new(source),
        })
    }

    /// The limits this log is read under.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn format(&self) -> LogFormat {
        self.format
    }

    /// File size, or the total size of a bag directory's files.
    pub fn size_bytes(&self) -> u64 {
        self.size_bytes
    }

    /// Channels known before reading (summary, index, metadata.yaml); may be empty for logs
    /// without an index, whose channels appear during the read.
    pub fn known_channels(&self) -> Vec<ChannelInfo> {
        self.source.known_channels()
    }

    /// Reads raw messages of the selected channels in file (or index) order.
    pub fn read_raw(
        &mut self,
        selection: &Selection,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> Result<ReadContext, IngestError> {
        let mut ctx = ReadContext::default();
        self.source.read(selection, &mut ctx, diags, sink)?;
        Ok(ctx)
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().take(8).map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ")
}
