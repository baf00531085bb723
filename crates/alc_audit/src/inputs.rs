//! The audit's inputs: files, directories and globs expanded into logs, and each log's output
//! folder name.

use crate::error::AuditError;
use crate::plan::{PLAN_FILE, TASK_FAILURES_FILE};
use std::path::{Path, PathBuf};

/// The log-like extensions a directory walk picks up.
const LOG_EXTENSIONS: [&str; 3] = ["mcap", "bag", "db3"];

/// Expands files, directories (recursively; a directory with `metadata.yaml` is one ROS 2 bag,
/// an OpenPilot route or a segment folder — one holding an `rlog`/`qlog` — one drive) and glob
/// patterns into logs, in a stable order. Returns the logs and the skipped entries.
pub fn expand_inputs<S: AsRef<std::ffi::OsStr>>(inputs: &[S]) -> Result<(Vec<PathBuf>, Vec<String>), AuditError> {
    let mut logs = Vec::new();
    let mut skipped = Vec::new();
    let mut walk = Walk::default();
    for input in inputs {
        let path = Path::new(input.as_ref());
        if path.exists() {
            walk.collect(path, true, &mut logs, &mut skipped);
            continue;
        }
        let Some(input) = path.to_str().map(str::to_owned) else {
            return Err(AuditError::NoInput { input: alc_core::lossless::display(path), why: "does not exist" });
        };
        if input.contains(['*', '?', '[']) {
            let paths = glob::glob(&input).map_err(|source| AuditError::Glob { pattern: input.clone(), source })?;
            let mut matched: Vec<PathBuf> = paths.filter_map(Result::ok).collect();
            matched.sort();
            if matched.is_empty() {
                return Err(AuditError::NoInput { input: input.clone(), why: "matches no file" });
            }
            for m in matched {
                walk.collect(&m, true, &mut logs, &mut skipped);
            }
            continue;
        }
        return Err(AuditError::NoInput { input: input.clone(), why: "does not exist" });
    }
    let mut seen = std::collections::BTreeSet::new();
    logs.retain(|p| seen.insert(p.clone()));
    Ok((logs, skipped))
}

/// The directories a walk has entered (by identity), so that a symlink loop or a directory
/// reached twice is searched once.
#[derive(Default)]
struct Walk {
    entered: std::collections::BTreeSet<PathBuf>,
}

impl Walk {
    fn collect(&mut self, path: &Path, explicit: bool, logs: &mut Vec<PathBuf>, skipped: &mut Vec<String>) {
        if path.is_dir() {
            let real = match std::fs::canonicalize(path) {
                Ok(r) => r,
                Err(e) => {
                    skipped.push(format!("{}: cannot resolve ({e})", path.display()));
                    return;
                }
            };
            if !self.entered.insert(real.clone()) {
                skipped.push(format!(
                    "{}: already searched (as {}; a symlink loop or a second link)",
                    path.display(),
                    real.display()
                ));
                return;
            }
            if path.join("metadata.yaml").is_file() || alc_ingest::is_openpilot_route(path) {
                logs.push(path.to_owned());
                return;
            }
            let mut entries: Vec<PathBuf> = match std::fs::read_dir(path) {
                Ok(rd) => rd.filter_map(Result::ok).map(|e| e.path()).collect(),
                Err(e) => {
                    skipped.push(format!("{}: cannot list ({e})", path.display()));
                    return;
                }
            };
            entries.sort();
            for e in entries {
                self.collect(&e, false, logs, skipped);
            }
        } else if !path.exists() {
            skipped.push(format!("{}: a broken link or a vanished file", path.display()));
        } else if explicit || path.extension().and_then(|e| e.to_str()).is_some_and(|e| LOG_EXTENSIONS.contains(&e)) {
            logs.push(path.to_owned());
        } else {
            skipped.push(format!("{}: not a log extension ({})", path.display(), LOG_EXTENSIONS.join(", ")));
        }
    }
}

/// Names the audit itself writes in its output directory, which no log folder may take.
const RESERVED: [&str; 8] =
    ["summary", "summary.json", "summary.md", "summary.parquet", "fleet", "fleet.png", PLAN_FILE, TASK_FAILURES_FILE];

/// The longest folder name stem (file systems allow 255 bytes; the suffix and staging prefix
/// need some).
const MAX_FOLDER_CHARS: usize = 80;

/// A unique, readable output folder name per log: the file stem with anything but ASCII
/// letters, digits, `-`, `_` and inner `.` replaced by `_`, never starting with `.` or `-`
/// (no hidden folder, no `..`, nothing a shell takes for an option), never a name the audit
/// writes itself, and numbered (`-2`, `-3`, …) where two logs would share one. Every name is a
/// single path component inside the output directory.
pub fn folder_names(logs: &[PathBuf]) -> Vec<String> {
    let mut used = std::collections::BTreeSet::<String>::new();
    logs.iter()
        .map(|p| {
            let stem = p.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned());
            let mut clean: String = stem
                .chars()
                .take(MAX_FOLDER_CHARS)
                .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' { c } else { '_' })
                .collect();
            if clean.starts_with(['.', '-']) {
                clean.replace_range(..1, "_");
            }
            if clean.is_empty() {
                clean = "log".into();
            }
            let mut name = clean.clone();
            let mut n = 1;
            while used.contains(&name.to_ascii_lowercase()) || RESERVED.contains(&name.as_str()) {
                n += 1;
                name = format!("{clean}-{n}");
            }
            used.insert(name.to_ascii_lowercase());
            name
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_openpilot_route_or_segment_folder_is_one_log() {
        let dir = tempfile::tempdir().expect("temp dir");
        let route = dir.path().join("2024-05-01--10-00-00");
        for seg in ["2024-05-01--10-00-00--0", "2024-05-01--10-00-00--1"] {
            std::fs::create_dir_all(route.join(seg)).expect("mkdir");
            std::fs::write(route.join(seg).join("rlog.zst"), b"x").expect("writes");
        }
        let loose = dir.path().join("other");
        std::fs::create_dir_all(&loose).expect("mkdir");
        std::fs::write(loose.join("qlog.bz2"), b"x").expect("writes");
        std::fs::write(loose.join("notes.txt"), b"x").expect("writes");
        // A folder holding a qlog is a segment folder: one log.
        let (logs, skipped) = expand_inputs(&[dir.path()]).expect("expands");
        assert_eq!(logs, vec![route.clone(), loose.clone()]);
        assert!(skipped.is_empty(), "{skipped:?}");
        // Elsewhere, logs by extension.
        let mixed = dir.path().join("mixed");
        std::fs::create_dir_all(mixed.join("sub")).expect("mkdir");
        std::fs::write(mixed.join("sub").join("notes.txt"), b"x").expect("writes");
        std::fs::create_dir_all(mixed.join("seg")).expect("mkdir");
        std::fs::write(mixed.join("drive.mcap"), b"x").expect("writes");
        let (logs, skipped) = expand_inputs(&[&mixed]).expect("expands");
        assert_eq!(logs, vec![mixed.join("drive.mcap")]);
        assert_eq!(skipped.len(), 1, "{skipped:?}");
        // A segment folder named explicitly is one log too.
        let (logs, _) = expand_inputs(&[route.join("2024-05-01--10-00-00--1")]).expect("expands");
        assert_eq!(logs, vec![route.join("2024-05-01--10-00-00--1")]);
    }

    #[test]
    fn folder_names_are_unique() {
        let logs = [PathBuf::from("a/x.mcap"), PathBuf::from("b/x.mcap"), PathBuf::from("c/y z.bag")];
        assert_eq!(folder_names(&logs), ["x", "x-2", "y_z"]);
    }

    #[test]
    fn hostile_names_give_distinct_folders_inside_the_output() {
        let logs: Vec<PathBuf> = [
            "a/x.mcap",
            "b/x.mcap",
            "x-2.mcap",
            "X.mcap",
            "...mcap",
            "..mcap",
            "-rf.bag",
            "--help.mcap",
            "ünï cødé.mcap",
            "a b.mcap",
            "a_b.mcap",
            "summary.json.mcap",
            "audit-plan.json.mcap",
            ".hidden.mcap",
            "/",
            "..",
            &"l".repeat(300),
        ]
        .iter()
        .map(PathBuf::from)
        .collect();
        let names = folder_names(&logs);
        let lower: std::collections::BTreeSet<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
        assert_eq!(lower.len(), names.len(), "distinct even on a case-insensitive file system: {names:?}");
        for n in &names {
            assert!(!n.is_empty() && !n.starts_with(['.', '-']) && n.len() <= MAX_FOLDER_CHARS + 4, "{n:?}");
            assert!(n.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)), "{n:?}");
            assert!(!RESERVED.contains(&n.as_str()), "{n:?}");
            assert_eq!(Path::new(n).components().count(), 1, "{n:?}");
            assert!(matches!(Path::new(n).components().next(), Some(std::path::Component::Normal(_))), "{n:?}");
        }
        assert_eq!(&names[..4], ["x", "x-2", "x-2-2", "X-3"]);
    }
}
