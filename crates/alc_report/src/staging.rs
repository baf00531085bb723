//! Atomic output folders: everything is written into a hidden staging folder beside the
//! destination (`.NAME.partial-PID-N`), synced, and renamed into place at the end. A process
//! killed at any point leaves either the previous complete folder or the new complete one at
//! the destination, never a half-written folder under its name; leftovers of killed runs (hidden,
//! named `.partial`/`.old`) are removed by the next write to the same destination. A
//! destination is replaced only when it holds nothing but alc-forensics outputs.

use crate::error::ReportError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The file an audit keeps one log's judged case in, inside that log's output folder
/// (`alc_audit` writes it; an output folder may hold it).
pub const CASE_FILE: &str = "audit-case.json";

/// The names an output folder holds: a folder with nothing else (any subset: a reproduce
/// command keeps only `config.toml`) may be replaced by a new write; any other file in it means
/// it is not ours to replace.
const OUTPUT_NAMES: [&str; 9] = [
    "report.json",
    "report.md",
    "report.html",
    "frames.parquet",
    "config.toml",
    "annotated.mcap",
    "foxglove-layout.json",
    "plots",
    CASE_FILE,
];

/// Whether `dir` holds nothing but alc-forensics outputs (`plots/` nothing but plots).
fn only_outputs(dir: &Path) -> std::io::Result<bool> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let name = e.file_name().to_string_lossy().into_owned();
        if !OUTPUT_NAMES.contains(&name.as_str()) {
            return Ok(false);
        }
        if name == "plots" {
            if !e.file_type()?.is_dir() {
                return Ok(false);
            }
            for p in std::fs::read_dir(e.path())? {
                let n = p?.file_name().to_string_lossy().into_owned();
                if !(n.ends_with(".png") || n.ends_with(".svg")) {
                    return Ok(false);
                }
            }
        }
    }
    Ok(true)
}

/// An output folder being written.
#[derive(Debug)]
pub struct Staged {
    stage: PathBuf,
    dir: PathBuf,
    files: Vec<PathBuf>,
    committed: bool,
}

fn names(dir: &Path) -> Result<(PathBuf, String), ReportError> {
    let bad = |why: &str| ReportError::BadFile { path: dir.to_owned(), why: why.to_owned() };
    let absolute = if dir.is_absolute() {
        dir.to_owned()
    } else {
        std::env::current_dir().map_err(|e| ReportError::io(dir, e))?.join(dir)
    };
    let mut clean = PathBuf::new();
    for c in absolute.components() {
        match c {
            std::path::Component::ParentDir => {
                clean.pop();
            }
            std::path::Component::CurDir => {}
            other => clean.push(other),
        }
    }
    let name = clean
        .file_name()
        .ok_or_else(|| bad("is not a folder an output can be written to"))?
        .to_string_lossy()
        .into_owned();
    let parent = clean.parent().ok_or_else(|| bad("has no parent folder"))?.to_owned();
    Ok((parent.join(&name), name))
}

impl Staged {
    /// Starts writing the folder `dir`: creates its parent and a fresh staging folder beside it,
    /// after removing what killed writes to `dir` left behind.
    pub fn begin(dir: &Path) -> Result<Staged, ReportError> {
        static SERIAL: AtomicU64 = AtomicU64::new(0);
        let (dir, name) = names(dir)?;
        let parent = dir.parent().map(Path::to_owned).unwrap_or_default();
        std::fs::create_dir_all(&parent).map_err(|e| ReportError::io(&parent, e))?;
        let partial = format!(".{name}.partial-");
        let old = format!(".{name}.old-");
        if let Ok(rd) = std::fs::read_dir(&parent) {
            for e in rd.filter_map(Result::ok) {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with(&partial) || n.starts_with(&old) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let stage = parent.join(format!("{partial}{}-{}", std::process::id(), SERIAL.fetch_add(1, Ordering::Relaxed)));
        std::fs::create_dir(&stage).map_err(|e| ReportError::io(&stage, e))?;
        Ok(Staged { stage, dir, files: Vec::new(), committed: false })
    }

    /// Where the files are being written.
    pub fn path(&self) -> &Path {
        &self.stage
    }

    /// The destination.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records a file written under [`Staged::path`].
    pub fn record(&mut self, path: PathBuf) {
        self.files.push(path);
    }

    /// Writes one more file into the folder.
    pub fn add(&mut self, name: &str, bytes: &[u8]) -> Result<PathBuf, ReportError> {
        let path = self.stage.join(name);
        std::fs::write(&path, bytes).map_err(|e| ReportError::io(&path, e))?;
        self.files.push(path.clone());
        Ok(path)
    }

    /// Syncs every file and renames the folder into place, replacing a previous output folder
    /// (never a folder that is not one). Returns the files at their final paths, in writing order.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, ReportError> {
        sync_tree(&self.stage)?;
        match std::fs::symlink_metadata(&self.dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                std::fs::rename(&self.stage, &self.dir).map_err(|e| ReportError::io(&self.dir, e))?;
            }
            Err(e) => return Err(ReportError::io(&self.dir, e)),
            Ok(m) if !m.is_dir() => {
                return Err(ReportError::BadFile {
                    path: self.dir.clone(),
                    why: "exists and is not a folder; the outputs were not written".into(),
                });
            }
            Ok(_) => {
                if !only_outputs(&self.dir).map_err(|e| ReportError::io(&self.dir, e))? {
                    return Err(ReportError::BadFile {
                        path: self.dir.clone(),
                        why: "exists and holds files that are not alc-forensics outputs; refusing to replace it (choose a new folder, or empty this one)".into(),
                    });
                }
                let name = self.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                let old = self.dir.with_file_name(format!(".{name}.old-{}", std::process::id()));
                std::fs::rename(&self.dir, &old).map_err(|e| ReportError::io(&self.dir, e))?;
                std::fs::rename(&self.stage, &self.dir).map_err(|e| ReportError::io(&self.dir, e))?;
                let _ = std::fs::remove_dir_all(&old);
            }
        }
        if let Some(parent) = self.dir.parent() {
            sync_dir(parent);
        }
        self.committed = true;
        let files = std::mem::take(&mut self.files);
        Ok(files.into_iter().map(|f| f.strip_prefix(&self.stage).map_or(f.clone(), |rel| self.dir.join(rel))).collect())
    }
}

impl Drop for Staged {
    /// An abandoned write (an error before the commit) leaves nothing behind.
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.stage);
        }
    }
}

fn sync_tree(dir: &Path) -> Result<(), ReportError> {
    for e in std::fs::read_dir(dir).map_err(|e| ReportError::io(dir, e))?.filter_map(Result::ok) {
        let path = e.path();
        if path.is_dir() {
            sync_tree(&path)?;
        } else {
            std::fs::File::open(&path).and_then(|f| f.sync_all()).map_err(|e| ReportError::io(&path, e))?;
        }
    }
    sync_dir(dir);
    Ok(())
}

/// Syncs a folder's entries (best effort: not every file system allows it).
fn sync_dir(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

/// Writes `bytes` to `path` atomically (a temporary file beside it, synced, then renamed).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    write_atomic_with(path, |tmp| std::fs::write(tmp, bytes).map_err(|e| ReportError::io(path, e)))
}

/// Writes `path` atomically through `write`, which writes the temporary file beside it; the
/// file is synced and renamed into place, or removed when anything fails.
pub fn write_atomic_with(path: &Path, write: impl FnOnce(&Path) -> Result<(), ReportError>) -> Result<(), ReportError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    let result = write(&tmp).and_then(|()| {
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|e| ReportError::io(path, e))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_commit_replaces_an_output_folder_and_nothing_else() {
        let root = tempfile::tempdir().expect("tempdir");
        let dir = root.path().join("out");
        let mut s = Staged::begin(&dir).expect("begins");
        s.add("report.json", b"1").expect("writes");
        assert!(!dir.exists(), "nothing at the destination before the commit");
        let files = s.commit().expect("commits");
        assert_eq!(files, vec![dir.join("report.json")]);
        let mut s = Staged::begin(&dir).expect("begins");
        s.add("report.json", b"2").expect("writes");
        s.commit().expect("replaces an output folder");
        assert_eq!(std::fs::read(dir.join("report.json")).expect("reads"), b"2");
        let other = root.path().join("mine");
        std::fs::create_dir(&other).expect("mkdir");
        std::fs::write(other.join("notes.txt"), b"keep").expect("writes");
        let mut s = Staged::begin(&other).expect("begins");
        s.add("report.json", b"3").expect("writes");
        let e = s.commit().expect_err("refuses");
        assert!(e.to_string().contains("mine"), "{e}");
        // A folder with only a configuration (what a reproduce command leaves) is replaced.
        let repro = root.path().join("repro");
        std::fs::create_dir(&repro).expect("mkdir");
        std::fs::write(repro.join("config.toml"), b"").expect("writes");
        let mut s = Staged::begin(&repro).expect("begins");
        s.add("report.json", b"4").expect("writes");
        s.commit().expect("replaces");
        assert_eq!(std::fs::read(other.join("notes.txt")).expect("kept"), b"keep");
        let left: Vec<_> = std::fs::read_dir(root.path())
            .expect("lists")
            .filter_map(Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(left.iter().all(|n| !n.contains(".partial-")), "an abandoned stage is removed: {left:?}");
    }

    #[test]
    fn leftovers_of_a_killed_write_are_removed_by_the_next() {
        let root = tempfile::tempdir().expect("tempdir");
        let stale = root.path().join(".out.partial-99999-0");
        std::fs::create_dir(&stale).expect("mkdir");
        std::fs::write(stale.join("report.json"), b"half").expect("writes");
        let mut s = Staged::begin(&root.path().join("out")).expect("begins");
        assert!(!stale.exists());
        s.add("report.json", b"x").expect("writes");
        s.commit().expect("commits");
    }
}
