//! Opening a log: format detection and the reader behind it.

use crate::IngestError;
use crate::format::{Input, recognise};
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
    /// Opens an MCAP file, a ROS 1 bag, a ROS 2 bag directory (or its `metadata.yaml`), a lone
    /// rosbag2 `.db3` file — any format of the registry ([`crate::format`]) — detected by
    /// content, not by extension.
    pub fn open(path: &Path, limits: &Limits) -> Result<Log, IngestError> {
        let (path, dir) = if path.is_dir() {
            (path, true)
        } else if path.file_name().is_some_and(|n| n == "metadata.yaml") {
            (path.parent().unwrap_or(Path::new(".")), true)
        } else {
            (path, false)
        };
        let mut head = [0u8; 16];
        let (n, size_bytes) = if dir {
            (0, dir_size(path))
        } else {
            let mut file =
                std::fs::File::open(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
            let size = file.metadata().map_err(|e| IngestError::io(path, e))?.len();
            let n = crate::source::read_up_to(&mut file, &mut head).map_err(|e| IngestError::io(path, e))?;
            if n == 0 {
                return Err(IngestError::Empty { path: path.to_owned() });
            }
            (n, size)
        };
        let input = Input { dir, head: &head[..n], path };
        let (format, name) = recognise(&input).map_err(|why| IngestError::NotALog { path: path.to_owned(), why })?;
        let source = format.open(path, limits)?;
        Ok(Log { path: path.to_owned(), format: name, size_bytes, limits: *limits, source })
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

/// The total size of a directory's files (a bag directory's storage and metadata).
fn dir_size(dir: &Path) -> u64 {
    input_files(dir).map(|files| files.iter().filter_map(|f| f.metadata().ok()).map(|m| m.len()).sum()).unwrap_or(0)
}

/// The files of an input: the file itself, or every file under a directory (a bag directory,
/// a route's segment folders), sorted by path. Links are not followed.
pub fn input_files(path: &Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    if !path.is_dir() {
        return Ok(vec![path.to_owned()]);
    }
    let mut out = Vec::new();
    let mut stack = vec![path.to_owned()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir)?.filter_map(Result::ok) {
            let Ok(ty) = e.file_type() else { continue };
            if ty.is_dir() {
                stack.push(e.path());
            } else if ty.is_file() {
                out.push(e.path());
            }
        }
    }
    out.sort();
    Ok(out)
}
