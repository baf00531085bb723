//! The fuzz entry points: one per decoder of untrusted bytes. Each takes arbitrary bytes, drives
//! the same code a user's log goes through, and must return (whatever the bytes) without
//! panicking, aborting, hanging or exceeding the documented resource limits. The container
//! targets come from the format registry (`alc_ingest::format`: each format's fuzz entries);
//! the decoder targets are listed here.
//!
//! The cargo-fuzz targets in `fuzz/fuzz_targets/` are one-line wrappers of [`run`] (libFuzzer,
//! nightly); `tests/corpus.rs` replays the committed corpora through [`targets`] on stable, so a
//! regression is caught by `cargo test` on any toolchain. docs/reliability.md has the campaign.
//!
//! The container readers take a path (they seek, and the ROS 1 reader maps the file), so the
//! container targets write the input to a scratch file first: under `$TMPDIR` (point it at a
//! tmpfs such as `/dev/shm` for speed), named by process id so parallel fuzzing jobs do not
//! share one.

use alc_core::{Diagnostics, StreamKind};
use alc_ingest::{ChannelDecoder, ChannelInfo, Log, StreamOptions, TopicMap, read_streams};
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A fuzz entry point.
#[derive(Debug, Clone, Copy)]
pub enum Target {
    /// A container format's reader, fed through a scratch file (a format's fuzz entry).
    Container(alc_ingest::format::FuzzEntry),
    /// A decoder of bytes.
    Decoder(Decoder),
}

impl Target {
    /// Drives the target with `data`.
    pub fn run(&self, data: &[u8]) {
        match self {
            Target::Container(entry) => container(entry, data),
            Target::Decoder(f) => f(data),
        }
    }
}

/// A decoder target: arbitrary bytes in.
type Decoder = fn(&[u8]);

/// The decoder targets, by the name their corpus folder and cargo-fuzz binary have.
const DECODERS: [(&str, Decoder); 7] = [
    ("msgdef", msgdef),
    ("cdr", cdr),
    ("ros1_wire", ros1_wire),
    ("json_profile", json_profile),
    ("image", image),
    ("config_toml", config_toml),
    ("escape", escape),
];

/// Every target, by the name its corpus folder and its cargo-fuzz binary have: every format's
/// container targets (in registry order), then the decoders.
pub fn targets() -> Vec<(&'static str, Target)> {
    alc_ingest::format::fuzz_entries()
        .into_iter()
        .map(|(_, e)| (e.target, Target::Container(e)))
        .chain(DECODERS.into_iter().map(|(n, f)| (n, Target::Decoder(f))))
        .collect()
}

/// Runs target `name` on `data` (what each cargo-fuzz binary does); an unknown name does
/// nothing.
pub fn run(name: &str, data: &[u8]) {
    if let Some((_, t)) = targets().into_iter().find(|(n, _)| *n == name) {
        t.run(data);
    }
}

/// A container target: the bytes as the entry's scratch file (or a bag's `metadata.yaml`),
/// read as a user's log is.
fn container(entry: &alc_ingest::format::FuzzEntry, data: &[u8]) {
    let read: fn(&Path) = if entry.full_read { read_log } else { inspect_only };
    match entry.input {
        alc_ingest::format::FuzzInput::File(name) => read_file_as(name, data, read),
        alc_ingest::format::FuzzInput::BagMetadata => {
            let dir = scratch().join("bag2");
            let Some(()) = bag2_storage(&dir) else { return };
            if std::fs::write(dir.join("metadata.yaml"), data).is_ok() {
                read(&dir);
            }
        }
    }
}

/// The limits the targets run under: the defaults' checks with smaller bounds, so that an input
/// cannot spend an execution filling a buffer the defaults legitimately allow (a 256 MiB chunk,
/// an 8192×8192 frame); the code paths are the same.
pub const FUZZ_LIMITS: alc_core::Limits = alc_core::Limits {
    max_record_bytes: 16 << 20,
    max_decompressed_bytes: 16 << 20,
    max_summary_bytes: 16 << 20,
    max_array_len: 1 << 16,
    max_image_side: 4096,
    max_image_pixels: 4 << 20,
    sqlite_heap_bytes: 64 << 20,
    max_capnp_traversal_words: 2 << 20,
    ..alc_core::Limits::DEFAULT
};

/// The per-process scratch directory of the container targets.
fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("alc-fuzz-{}", std::process::id()));
        // A failure here shows as an open error of every input, not as a crash.
        let _ = std::fs::create_dir_all(&dir);
        dir
    })
}

/// Everything a user's `inspect` and `analyze` do with a log's bytes: open (format detection),
/// the inspect read (every channel decoded and mapped) and the typed stream read of every
/// stream, camera frames included.
fn read_log(path: &Path) {
    let _ = alc_ingest::inspect(path, &TopicMap::default(), &FUZZ_LIMITS);
    let Ok(mut log) = Log::open(path, &FUZZ_LIMITS) else { return };
    let opts = StreamOptions { streams: StreamKind::ALL.into_iter().collect(), ..StreamOptions::default() };
    let mut diags = Diagnostics::default();
    let _ = read_streams(&mut log, &opts, &mut diags, |ev| {
        if let alc_core::StreamRecord::Image(img) = &ev.record {
            let _ = alc_perceive::decode(&img.format, &img.data, &FUZZ_LIMITS);
        }
        ControlFlow::Continue(())
    });
}

/// Writes the input to the scratch file `name` and reads it with `read`.
fn read_file_as(name: &str, data: &[u8], read: fn(&Path)) {
    let path = scratch().join(name);
    if std::fs::write(&path, data).is_ok() {
        read(&path);
    }
}

/// `inspect` alone (every channel decoded and mapped), for the targets whose per-execution cost
/// is opening the container (SQLite; the ROS 1 bag's map and repaired copy): a second read
/// would halve the campaign.
fn inspect_only(path: &Path) {
    let _ = alc_ingest::inspect(path, &TopicMap::default(), &FUZZ_LIMITS);
}

/// Writes the fixed storage file beside a fuzzed bag `metadata.yaml`, once per process.
fn bag2_storage(dir: &Path) -> Option<()> {
    static MADE: OnceLock<bool> = OnceLock::new();
    let ok = *MADE.get_or_init(|| {
        let make = || -> Result<(), Box<dyn std::error::Error>> {
            std::fs::create_dir_all(dir)?;
            let path = dir.join("bag_0.db3");
            let _ = std::fs::remove_file(&path);
            let conn = rusqlite::Connection::open(&path)?;
            conn.execute_batch(
                "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
                 CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
                 INSERT INTO topics VALUES(1, '/chatter', 'std_msgs/msg/String', 'cdr', '');",
            )?;
            let mut msg = vec![0, 1, 0, 0];
            msg.extend(6u32.to_le_bytes());
            msg.extend(b"hello\0");
            for i in 0..3i64 {
                conn.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES(1, ?1, ?2)", rusqlite::params![1_000_000_000 + i * 100_000_000, msg])?;
            }
            Ok(())
        };
        make().is_ok()
    });
    ok.then_some(())
}

/// Splits `type name \n definition \0 message bytes`.
fn split_schema(data: &[u8]) -> (String, String, &[u8]) {
    let (schema, message) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let text = String::from_utf8_lossy(schema);
    let (type_name, definition) = text.split_once('\n').unwrap_or((&text, ""));
    (type_name.trim().to_owned(), definition.to_owned(), message)
}

/// The `.msg` parser and compiler, both dialects: `type name \n definition`.
pub fn msgdef(data: &[u8]) {
    let (type_name, definition, _) = split_schema(data);
    for dialect in [alc_ingest::msgdef::Dialect::Ros2, alc_ingest::msgdef::Dialect::Ros1] {
        if let Ok(reg) = alc_ingest::msgdef::Registry::parse(&type_name, &definition, dialect) {
            let _ = reg.compile(&type_name, None);
        }
    }
}

fn channel(encoding: &str, schema_encoding: &str, type_name: &str, schema: &str) -> ChannelInfo {
    ChannelInfo {
        id: 1,
        topic: "/fuzz".into(),
        type_name: type_name.into(),
        message_encoding: encoding.into(),
        schema_encoding: schema_encoding.into(),
        schema: schema.as_bytes().to_vec(),
        metadata: BTreeMap::new(),
    }
}

/// The CDR decoder (XCDR1 and XCDR2, both byte orders) driven by a fuzzed layout: `type name
/// \n ros2msg definition \0 message bytes`; the built-in catalogue is the fallback, as in a
/// read.
pub fn cdr(data: &[u8]) {
    let (type_name, definition, message) = split_schema(data);
    let _ = ChannelDecoder::new(&channel("cdr", "ros2msg", &type_name, &definition), &FUZZ_LIMITS).decode(message);
}

/// The ROS 1 wire decoder driven by a fuzzed layout: `type name \n ros1msg definition \0
/// message bytes`.
pub fn ros1_wire(data: &[u8]) {
    let (type_name, definition, message) = split_schema(data);
    let _ = ChannelDecoder::new(&channel("ros1", "ros1msg", &type_name, &definition), &FUZZ_LIMITS).decode(message);
}

/// JSON decoding and the mapping of the decoded value onto every stream's record, under every
/// profile: each canonical type of each stream, and each OpenPilot event.
pub fn json_profile(data: &[u8]) {
    let Ok(out) = ChannelDecoder::new(&channel("json", "jsonschema", "fuzz", ""), &FUZZ_LIMITS).decode(data) else {
        return;
    };
    let v = &out.value;
    for kind in StreamKind::ALL {
        for ty in kind.accepted_types() {
            let _ = alc_ingest::map_record(kind, ty, v);
        }
    }
    for (event, kind) in alc_ingest::openpilot::EVENTS {
        for v_ego in [None, Some(20.0)] {
            // Without a version (a converter's MCAP) and with one that predates laneless mode.
            for version in [None, Some("0.8.3")] {
                let _ = alc_ingest::openpilot::map_event(
                    kind,
                    event,
                    v,
                    &alc_ingest::openpilot::MapContext { v_ego_mps: v_ego },
                    version,
                );
            }
        }
    }
}

/// Camera frame decoding (JPEG, PNG): the first byte picks the `format` string a log gives.
pub fn image(data: &[u8]) {
    let Some((&hint, bytes)) = data.split_first() else { return };
    let format = ["jpeg", "png", "", "rgb8; jpeg compressed bgr8"][usize::from(hint) % 4];
    let _ = alc_perceive::decode(format, bytes, &FUZZ_LIMITS);
}

/// The TOML configuration: the analysis configuration (parse and validate) and the topic map.
pub fn config_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(cfg) = alc_analyze::AnalyzeConfig::from_toml(text) {
        let _ = cfg.validate();
        let _ = cfg.to_toml();
    }
    let _ = TopicMap::from_toml_str(text);
}

/// The output escapes (`alc_core::escape`) on any string, each checked against what its context
/// needs, read back by a parser written here from the context's rules rather than from the
/// escape: nothing in the terminal's output acts or hides; Markdown text holds no character
/// that opens markup unless backslash-escaped; a code span is one span holding the text; HTML
/// and XML hold no markup character and only characters XML 1.0 allows; a shell word reads
/// back as the input's bytes. A violation panics, which is what the fuzzer reports.
pub fn escape(data: &[u8]) {
    use alc_core::escape as e;
    let s = String::from_utf8_lossy(data);
    let acts = |c: char| {
        c.is_control()
            || matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2064}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
    };
    let t = e::terminal(&s);
    assert!(!t.chars().any(acts), "terminal: {t:?}");
    let md = e::md_text(&s);
    let mut chars = md.chars().peekable();
    let mut prev = None;
    while let Some(c) = chars.next() {
        // CommonMark opens no emphasis with an `_` inside a word.
        let intraword = c == '_'
            && prev.is_some_and(char::is_alphanumeric)
            && chars.peek().is_some_and(|n: &char| n.is_alphanumeric());
        prev = Some(c);
        assert!(!acts(c) && !"<>\n".contains(c), "md_text: {md:?}");
        if c == '\\' {
            // An escaped punctuation character, or a visible escape (`\x1b`, `\u{202e}`: a
            // backslash before a letter is a backslash).
            let next = chars.next();
            assert!(next.is_some_and(|n| n.is_ascii_punctuation() || n == 'x' || n == 'u'), "md_text: {md:?}");
        } else {
            assert!(intraword || !"`*_[]|~".contains(c), "md_text: an unescaped {c:?} in {md:?}");
        }
    }
    for (cell, span) in [(false, e::md_code(&s)), (true, e::md_cell_code(&s))] {
        let fence = span.chars().take_while(|&c| c == '`').count();
        let body = &span[fence..span.len() - fence];
        assert!(fence > 0 && span.ends_with(&"`".repeat(fence)) && span.len() >= 2 * fence, "code span: {span:?}");
        assert!(!span[fence..].trim_end_matches('`').starts_with('`') || body.starts_with(' '), "code span: {span:?}");
        let runs = body.split(|c| c != '`').filter(|r| !r.is_empty());
        assert!(runs.into_iter().all(|r| r.len() != fence), "code span closes early: {span:?}");
        assert!(!body.chars().any(|c| acts(c) || c == '\n'), "code span: {span:?}");
        if cell {
            // No cell boundary by either table parser: markdown-it's (a `|` right after a
            // backslash is escaped) and GitHub's (a backslash takes the character after it).
            let b = body.as_bytes();
            assert!((0..b.len()).all(|i| b[i] != b'|' || (i > 0 && b[i - 1] == b'\\')), "cell: {span:?}");
            let mut i = 0;
            while i < b.len() {
                assert!(b[i] != b'|', "cell: a boundary in {span:?}");
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
        }
    }
    for (xml, out) in [(false, e::html(&s)), (true, e::xml(&s))] {
        assert!(!out.contains(['<', '>', '"', '\'']), "markup: {out:?}");
        for (i, _) in out.match_indices('&') {
            let entity = out[i..].split_once(';').map(|(a, _)| a).unwrap_or_default();
            assert!(["&amp", "&lt", "&gt", "&quot", "&#39", "&apos"].contains(&entity), "entity: {out:?}");
        }
        let allowed =
            |c: char| matches!(c, '\t' | '\n' | '\r' | '\u{20}'..='\u{D7FF}' | '\u{E000}'..='\u{FFFD}' | '\u{10000}'..);
        assert!(!xml || out.chars().all(|c| allowed(c) && !acts(c) || matches!(c, '\t' | '\n' | '\r')), "xml: {out:?}");
    }
    if !data.contains(&0) {
        let word = e::shell(os_str(data));
        assert!(!word.chars().any(acts), "shell: {word:?}");
        assert_eq!(shell_word(&word).as_deref(), Some(data), "shell: {word:?}");
    }
}

#[cfg(unix)]
fn os_str(b: &[u8]) -> &std::ffi::OsStr {
    std::os::unix::ffi::OsStrExt::from_bytes(b)
}

#[cfg(not(unix))]
fn os_str(b: &[u8]) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(std::str::from_utf8(b).unwrap_or_default())
}

/// The bytes one shell word stands for, in the three forms a shell reads (bare, `'…'` with
/// `'\''` joins, `$'…'` with `\\`, `\'` and `\xHH`); `None` for anything else.
fn shell_word(w: &str) -> Option<Vec<u8>> {
    let b = w.as_bytes();
    let mut out = Vec::new();
    if let Some(rest) = w.strip_prefix("$'") {
        let body = rest.strip_suffix('\'')?.as_bytes();
        let mut i = 0;
        while i < body.len() {
            match body[i] {
                b'\\' => match *body.get(i + 1)? {
                    b'x' => {
                        out.push(u8::from_str_radix(std::str::from_utf8(body.get(i + 2..i + 4)?).ok()?, 16).ok()?);
                        i += 4;
                    }
                    c @ (b'\\' | b'\'') => {
                        out.push(c);
                        i += 2;
                    }
                    _ => return None,
                },
                b'\'' => return None,
                c => {
                    out.push(c);
                    i += 1;
                }
            }
        }
        return Some(out);
    }
    if b.first() == Some(&b'\'') {
        // Quoted pieces joined by escaped quotes: 'a'\''b'.
        for (k, piece) in w.split("'\\''").enumerate() {
            let p = if k == 0 { piece.strip_prefix('\'')? } else { piece };
            if k > 0 {
                out.push(b'\'');
            }
            out.extend_from_slice(p.as_bytes());
        }
        out.truncate(out.len().checked_sub(1)?);
        return (w.ends_with('\'')).then_some(out);
    }
    let bare = !w.is_empty() && w.bytes().all(|c| c.is_ascii_alphanumeric() || b"/._-+=:,@%".contains(&c));
    bare.then(|| b.to_vec())
}
