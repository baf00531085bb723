//! Shared helpers of the end-to-end tests: the binary, the Python interop writers, JSON
//! comparison.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

pub fn repo_root() -> PathBuf {
    // At run time (cargo test sets it): a binary built in another clone sharing the target dir
    // keeps that clone's compile-time path.
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
}

/// `../shared/data` next to the repository.
pub fn shared_data() -> PathBuf {
    repo_root().join("../shared/data")
}

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_alc-forensics"))
}

/// The Python of the project venv (scripts/setup.sh), or `$ALC_PYTHON`.
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("ALC_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = repo_root().join(".venv/bin/python");
    assert!(
        venv.exists(),
        "the interop tests need the Python venv with the pinned writers; run `bash scripts/setup.sh` first (or set ALC_PYTHON)"
    );
    venv
}

/// Runs a Python script of the repository and returns its standard output; panics with its
/// stderr on failure.
pub fn run_python(script: &str, args: &[&Path]) -> Vec<u8> {
    let out = Command::new(python()).arg(repo_root().join(script)).args(args).output().expect("python runs");
    assert!(out.status.success(), "{script} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

/// Every file under `root`, relative to it, sorted.
pub fn files_under(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_owned()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("lists").filter_map(Result::ok) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(root).expect("under root").to_owned());
            }
        }
    }
    out.sort();
    out
}

/// A report file of output directory `dir` as text with `dir` itself replaced by `DIR`: the
/// reports name their own directory in their reproduce command.
pub fn text_without_dir(dir: &Path, file: &str) -> String {
    std::fs::read_to_string(dir.join(file)).expect("reads").replace(&dir.to_string_lossy().into_owned(), "DIR")
}

/// A scratch directory under the target dir, fresh per test binary run.
pub fn scratch(name: &str) -> PathBuf {
    // Outside any checkout (not under the target dir, which may sit inside the clone): what a
    // test finds above its scratch folder must not depend on where the build is.
    let dir = std::env::temp_dir().join("alc-forensics-tests").join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The interop logs, generated once per test binary with the third-party writers.
pub fn interop_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("interop");
        run_python("tests/interop/generate.py", &[&dir]);
        dir
    })
}

/// Compares two JSON trees exactly; numbers compare as f64. The error names the first path
/// that differs.
pub fn json_eq(got: &serde_json::Value, want: &serde_json::Value, path: &str) -> Result<(), String> {
    use serde_json::Value as J;
    match (got, want) {
        (J::Number(a), J::Number(b)) => {
            let int = |n: &serde_json::Number| n.as_i64().map(i128::from).or_else(|| n.as_u64().map(i128::from));
            let same = match (int(a), int(b)) {
                (Some(x), Some(y)) => x == y,
                _ => a.as_f64() == b.as_f64(),
            };
            if same { Ok(()) } else { Err(format!("{path}: {a} != {b}")) }
        }
        (J::Array(a), J::Array(b)) => {
            if a.len() != b.len() {
                return Err(format!("{path}: {} elements, expected {}", a.len(), b.len()));
            }
            a.iter().zip(b).enumerate().try_for_each(|(i, (x, y))| json_eq(x, y, &format!("{path}[{i}]")))
        }
        (J::Object(a), J::Object(b)) => {
            let ka: Vec<_> = a.keys().collect();
            let kb: Vec<_> = b.keys().collect();
            if ka != kb {
                return Err(format!("{path}: fields {ka:?}, expected {kb:?}"));
            }
            a.iter().try_for_each(|(k, v)| json_eq(v, &b[k], &format!("{path}.{k}")))
        }
        (a, b) if a == b => Ok(()),
        (a, b) => Err(format!("{path}: {a} != {b}")),
    }
}

/// Every message of a log decoded with its channel's decoder, as `(log_time, topic, json,
/// publish_time)` sorted by time and topic (stable); messages the built-in definition had to
/// decode are recorded as `schema_mismatch` diagnostics.
/// One decoded message: log time, topic, field tree, header stamp.
pub type Decoded = (i64, String, serde_json::Value, Option<i64>);

pub fn decode_all(path: &Path) -> (Vec<Decoded>, alc_core::Diagnostics) {
    use alc_ingest::{ChannelDecoder, ChannelInfo, Log, Selection, SourceEvent};
    use std::collections::BTreeMap;
    let mut log = Log::open(path, &alc_core::Limits::DEFAULT).expect("opens");
    let mut diags = alc_core::Diagnostics::default();
    let mut notes = alc_core::Diagnostics::default();
    let mut channels: BTreeMap<u32, (ChannelInfo, ChannelDecoder)> = BTreeMap::new();
    let mut out = Vec::new();
    log.read_raw(&Selection::All, &mut diags, &mut |ev| {
        match ev {
            SourceEvent::Channel(c) => {
                channels.insert(c.id, (c.clone(), ChannelDecoder::new(c, &alc_core::Limits::DEFAULT)));
            }
            SourceEvent::Message(m) => {
                let (info, dec) = &channels[&m.channel_id];
                let outcome = dec.decode(m.data).unwrap_or_else(|e| panic!("{} {}: {e}", path.display(), info.topic));
                if let Some(note) = outcome.fallback_note {
                    notes.push(alc_core::DiagnosticKind::SchemaMismatch, Some(&info.topic), Some(m.log_time), note);
                }
                out.push((m.log_time.0, info.topic.clone(), outcome.value.to_json(), m.publish_time.map(|t| t.0)));
            }
        }
        std::ops::ControlFlow::Continue(())
    })
    .expect("reads");
    diags.extend(notes);
    out.sort_by(|a, b| (a.0, &a.1).cmp(&(b.0, &b.1)));
    (out, diags)
}
