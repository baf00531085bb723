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
const DECODERS: [(&str, Decoder); 6] = [
    ("msgdef", msgdef),
    ("cdr", cdr),
    ("ros1_wire", ros1_wire),
    ("json_profile", json_profile),
    ("image", image),
    ("config_toml", config_toml),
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
            let _ = alc_ingest::openpilot::map_event(
                kind,
                event,
                v,
                &alc_ingest::openpilot::MapContext { v_ego_mps: v_ego },
            );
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
