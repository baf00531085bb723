//! ROS 2 bag reader (rosbag2): a directory with `metadata.yaml` and storage files in `sqlite3`
//! (`.db3`, read with `rusqlite`) or `mcap` format, optionally zstd-compressed per file or per
//! message. A lone `.db3` file can be read too: its `topics` table says everything needed.
//!
//! Channel ids are assigned per topic across all storage files. Message counts are checked
//! against `metadata.yaml`; a shortfall is reported as lost messages.

use crate::mcap_source::McapSource;
use crate::source::{ChannelInfo, MetadataRecord, RawMessage, ReadContext, Selection, Sink, Source, SourceEvent};
use crate::{IngestError, ReadError};
use alc_core::{DiagnosticKind, Diagnostics, Limits, TimeNs};
use rusqlite::{Connection, OpenFlags};
use std::collections::BTreeMap;
use std::io::Read;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

/// The SQLite file magic.
pub const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// rosbag2 bags in the format registry: a bag directory (or its `metadata.yaml`), or a lone
/// `.db3` storage file (the SQLite header).
pub(crate) struct Ros2Bag;
pub(crate) static ROS2_BAG: Ros2Bag = Ros2Bag;

impl crate::format::Format for Ros2Bag {
    fn name(&self) -> &'static str {
        "ros2-bag"
    }

    fn sniff(&self, input: &crate::format::Input<'_>) -> crate::format::Sniff {
        // Every directory: a directory that is not a bag is told why by the bag reader.
        if input.dir || input.head == SQLITE_MAGIC { crate::format::Sniff::Yes } else { crate::format::Sniff::No }
    }

    fn open(&self, path: &Path, limits: &Limits) -> Result<Box<dyn crate::source::Source>, IngestError> {
        Ok(Box::new(if path.is_dir() {
            Ros2Source::open_dir(path, limits)?
        } else {
            Ros2Source::open_db3(path, limits)?
        }))
    }

    fn limits(&self) -> &'static [&'static str] {
        &[
            "max_record_bytes",
            "max_decompressed_bytes",
            "max_decompressed_file_bytes",
            "max_compression_ratio",
            "max_summary_bytes",
            "max_channels",
            "max_sqlite_pages",
            "sqlite_heap_bytes",
        ]
    }

    fn fuzz(&self) -> &'static [crate::format::FuzzEntry] {
        use crate::format::{FuzzEntry, FuzzInput};
        // `inspect` alone: opening SQLite is the cost of an execution.
        &[
            FuzzEntry { target: "rosbag2_metadata", input: FuzzInput::BagMetadata, full_read: false },
            FuzzEntry { target: "db3", input: FuzzInput::File("in.db3"), full_read: false },
        ]
    }
}
const PAGE: i64 = 4096;

#[derive(Debug, Clone, Default)]
struct TopicMeta {
    name: String,
    type_name: String,
    serialization_format: String,
    message_count: Option<u64>,
    qos: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Compression {
    None,
    ZstdMessage,
    ZstdFile,
}

pub(crate) struct Ros2Source {
    files: Vec<PathBuf>,
    topics: BTreeMap<String, TopicMeta>,
    compression: Compression,
    metadata: Vec<MetadataRecord>,
    /// Channel per topic, with the best schema found at open.
    channels: BTreeMap<String, ChannelInfo>,
    problems: Vec<String>,
    /// Notes on how the bag was read (e.g. reindexed without metadata.yaml).
    notes: Vec<String>,
    limits: Limits,
}

impl Ros2Source {
    /// Opens a bag directory (or its `metadata.yaml`).
    pub fn open_dir(dir: &Path, limits: &Limits) -> Result<Ros2Source, IngestError> {
        let meta_path = dir.join("metadata.yaml");
        if !meta_path.is_file() {
            return Self::open_reindexed(dir, limits);
        }
        let meta_len = std::fs::metadata(&meta_path).map_err(|e| IngestError::io(&meta_path, e))?.len();
        if meta_len > limits.max_record_bytes {
            return Err(IngestError::unreadable(
                &meta_path,
                format!(
                    "limit exceeded: metadata.yaml is {meta_len} bytes; limits.max_record_bytes allows {}",
                    limits.max_record_bytes
                ),
            ));
        }
        let text = std::fs::read_to_string(&meta_path).map_err(|e| IngestError::io(&meta_path, e))?;
        let yaml: serde_norway::Value = serde_norway::from_str(&text).map_err(|e| {
            IngestError::unreadable(&meta_path, ReadError::library("metadata.yaml is not valid YAML")(e))
        })?;
        let info = yaml
            .get("rosbag2_bagfile_information")
            .ok_or_else(|| IngestError::unreadable(&meta_path, "metadata.yaml has no `rosbag2_bagfile_information`"))?;
        let str_of = |v: Option<&serde_norway::Value>| v.and_then(|v| v.as_str()).unwrap_or_default().to_owned();
        let compression = match (
            str_of(info.get("compression_format")).as_str(),
            str_of(info.get("compression_mode")).to_ascii_uppercase().as_str(),
        ) {
            ("", _) => Compression::None,
            ("zstd", "MESSAGE") => Compression::ZstdMessage,
            ("zstd", _) => Compression::ZstdFile,
            (other, _) => {
                return Err(IngestError::unreadable(&meta_path, format!("unsupported bag compression `{other}`")));
            }
        };
        let mut topics = BTreeMap::new();
        for t in info.get("topics_with_message_count").and_then(|v| v.as_sequence()).into_iter().flatten() {
            let Some(tm) = t.get("topic_metadata") else { continue };
            let meta = TopicMeta {
                name: str_of(tm.get("name")),
                type_name: str_of(tm.get("type")),
                serialization_format: str_of(tm.get("serialization_format")),
                message_count: t.get("message_count").and_then(serde_norway::Value::as_u64),
                qos: str_of(tm.get("offered_qos_profiles")),
            };
            topics.insert(meta.name.clone(), meta);
            if topics.len() as u64 > limits.max_channels {
                return Err(IngestError::unreadable(
                    &meta_path,
                    format!(
                        "limit exceeded: metadata.yaml lists more than limits.max_channels ({}) topics",
                        limits.max_channels
                    ),
                ));
            }
        }
        let files: Vec<PathBuf> = info
            .get("relative_file_paths")
            .and_then(|v| v.as_sequence())
            .into_iter()
            .flatten()
            .filter_map(|v| v.as_str())
            .map(|f| dir.join(f))
            .collect();
        if files.is_empty() {
            return Err(IngestError::unreadable(&meta_path, "metadata.yaml lists no storage files"));
        }
        let mut entries = BTreeMap::new();
        for key in ["version", "storage_identifier", "message_count", "compression_format", "compression_mode"] {
            if let Some(v) = info.get(key) {
                let s = match v {
                    serde_norway::Value::String(s) => s.clone(),
                    other => serde_norway::to_string(other).unwrap_or_default().trim().to_owned(),
                };
                entries.insert(key.to_owned(), s);
            }
        }
        let mut src = Ros2Source {
            files,
            topics,
            compression,
            metadata: vec![MetadataRecord { name: "rosbag2_bagfile_information".into(), entries }],
            channels: BTreeMap::new(),
            problems: Vec::new(),
            notes: Vec::new(),
            limits: *limits,
        };
        src.build_channels();
        Ok(src)
    }

    /// Opens a bag directory that has no `metadata.yaml` (a recording that did not close, or
    /// one whose metadata was lost) as one recording of its storage files, as `ros2 bag
    /// reindex` would rebuild it: the `.db3` or `.mcap` files in split order (the `_N` before
    /// the extension), topics and types from the storages themselves. Nothing is written: the
    /// index is rebuilt in memory and a note says so.
    fn open_reindexed(dir: &Path, limits: &Limits) -> Result<Ros2Source, IngestError> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map_err(|e| IngestError::io(dir, e))?
            .filter_map(Result::ok)
            .filter(|e| e.path().is_file())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let db3: Vec<&String> = names.iter().filter(|n| n.ends_with(".db3")).collect();
        let mcap: Vec<&String> = names.iter().filter(|n| n.ends_with(".mcap")).collect();
        let compressed: Vec<&String> =
            names.iter().filter(|n| n.ends_with(".db3.zstd") || n.ends_with(".mcap.zstd")).collect();
        let missing = "a ROS 2 bag directory needs metadata.yaml, which is missing";
        let mut storage = match (db3.is_empty(), mcap.is_empty()) {
            (true, true) if compressed.is_empty() => {
                return Err(IngestError::unreadable(
                    dir,
                    format!("{missing}; it holds no .db3 or .mcap storage file either"),
                ));
            }
            (true, true) => {
                let list = compressed.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", ");
                return Err(IngestError::unreadable(
                    dir,
                    format!(
                        "{missing}, and its storage files are zstd-compressed ({list}): decompress them and pass the folder again"
                    ),
                ));
            }
            (false, false) => {
                let list = db3.iter().chain(&mcap).map(|n| n.as_str()).collect::<Vec<_>>().join(", ");
                return Err(IngestError::unreadable(
                    dir,
                    format!(
                        "{missing}, and it mixes .db3 and .mcap storage files ({list}): pass one storage file directly"
                    ),
                ));
            }
            (false, true) => db3,
            (true, false) => mcap,
        };
        storage.sort_by_key(|n| (split_index(n).unwrap_or(u64::MAX), (*n).clone()));
        let files: Vec<PathBuf> = storage.iter().map(|n| dir.join(n)).collect();
        let mut topics: BTreeMap<String, TopicMeta> = BTreeMap::new();
        let mut problems = Vec::new();
        let mut scans = Vec::new();
        for file in &files {
            match storage_topics(file, limits) {
                Ok(rows) => {
                    for (meta, _) in &rows {
                        topics.entry(meta.name.clone()).or_insert_with(|| meta.clone());
                    }
                    scans.push(rows);
                }
                Err(why) => problems.push(why),
            }
            if topics.len() as u64 > limits.max_channels {
                return Err(IngestError::unreadable(
                    dir,
                    format!(
                        "limit exceeded: the storage files hold more than limits.max_channels ({}) topics",
                        limits.max_channels
                    ),
                ));
            }
        }
        let note = format!(
            "`{}` has no metadata.yaml: read as one recording of its {} storage files in split order ({}), \
             its index rebuilt in memory as `ros2 bag reindex` would (nothing written); per-topic counts are \
             what the storage holds, with no metadata to check them against",
            dir.display(),
            storage.len(),
            storage.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", ")
        );
        let mut src = Ros2Source {
            files,
            topics,
            compression: Compression::None,
            metadata: Vec::new(),
            channels: BTreeMap::new(),
            problems,
            notes: vec![note],
            limits: *limits,
        };
        src.assign_channels(&scans);
        Ok(src)
    }

    /// Opens one `.db3` file without a `metadata.yaml`.
    pub fn open_db3(path: &Path, limits: &Limits) -> Result<Ros2Source, IngestError> {
        let conn = open_sqlite(path, limits).map_err(|why| IngestError::unreadable(path, why))?;
        let rows: Vec<TopicRow> =
            db3_topics(&conn, limits).map_err(|why| IngestError::unreadable(path, why))?.into_values().collect();
        let mut src = Ros2Source {
            files: vec![path.to_owned()],
            topics: rows.iter().map(|(meta, _)| (meta.name.clone(), meta.clone())).collect(),
            compression: Compression::None,
            metadata: Vec::new(),
            channels: BTreeMap::new(),
            problems: Vec::new(),
            notes: Vec::new(),
            limits: *limits,
        };
        src.assign_channels(&[rows]);
        Ok(src)
    }

    /// Assigns channel ids by topic and picks up schemas from the storage files (a db3 that
    /// does not open is reported by the read).
    fn build_channels(&mut self) {
        let mut scans = Vec::new();
        // A zstd-compressed storage's schemas come with the decompressed file at read time.
        if self.compression != Compression::ZstdFile {
            for file in &self.files {
                match storage_topics(file, &self.limits) {
                    Ok(rows) => scans.push(rows),
                    Err(why) if is_mcap(file) => self.problems.push(why),
                    Err(_) => {}
                }
            }
        }
        self.assign_channels(&scans);
    }

    /// Assigns channel ids by topic, each with the first schema a storage file has for it.
    fn assign_channels(&mut self, scans: &[Vec<TopicRow>]) {
        let mut schemas: BTreeMap<String, (String, Vec<u8>)> = BTreeMap::new();
        for (meta, def) in scans.iter().flatten() {
            if let Some(def) = def {
                schemas.entry(meta.name.clone()).or_insert_with(|| def.clone());
            }
        }
        for (i, (name, meta)) in self.topics.iter().enumerate() {
            let (schema_encoding, schema) = schemas.remove(name).unwrap_or_default();
            let mut metadata = BTreeMap::new();
            if !meta.qos.is_empty() {
                metadata.insert("offered_qos_profiles".into(), meta.qos.clone());
            }
            self.channels.insert(
                name.clone(),
                ChannelInfo {
                    id: i as u32 + 1,
                    topic: name.clone(),
                    type_name: meta.type_name.clone(),
                    message_encoding: meta.serialization_format.clone(),
                    schema_encoding,
                    schema,
                    metadata,
                },
            );
        }
    }
}

/// The topics a storage file declares, each with the schema it stores for it (an MCAP
/// storage's channels from its summary; a db3's `topics` and `message_definitions`).
fn storage_topics(file: &Path, limits: &Limits) -> Result<Vec<TopicRow>, String> {
    if is_mcap(file) {
        let m = McapSource::open(file, limits).map_err(|e| format!("{e:#}"))?;
        Ok(m.known_channels()
            .into_iter()
            .map(|c| {
                let schema = (!c.schema.is_empty()).then(|| (c.schema_encoding.clone(), c.schema.clone()));
                let meta = TopicMeta {
                    qos: c.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
                    name: c.topic,
                    type_name: c.type_name,
                    serialization_format: c.message_encoding,
                    message_count: None,
                };
                (meta, schema)
            })
            .collect())
    } else {
        let storage = |why| format!("storage `{}`: {why}", file.display());
        let conn = open_sqlite(file, limits).map_err(storage)?;
        Ok(db3_topics(&conn, limits).map_err(storage)?.into_values().collect())
    }
}

/// The split index of a rosbag2 storage file name (`NAME_N.ext` → N).
fn split_index(name: &str) -> Option<u64> {
    let stem = name.rsplit_once('.')?.0;
    stem.rsplit_once('_')?.1.parse().ok()
}

fn is_mcap(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "mcap")
}

/// Checks the page count the SQLite header declares against `limits.max_sqlite_pages`, and
/// bounds SQLite's memory (`limits.sqlite_heap_bytes`), before SQLite reads the file.
fn check_sqlite_header(path: &Path, limits: &Limits) -> Result<(), ReadError> {
    let mut head = [0u8; 100];
    let mut file = std::fs::File::open(path).map_err(ReadError::io("cannot open the SQLite storage"))?;
    let n = crate::source::read_up_to(&mut file, &mut head).map_err(ReadError::io("cannot read the SQLite header"))?;
    if n == head.len() {
        let pages = u64::from(u32::from_be_bytes(head[28..32].try_into().expect("4 bytes")));
        if pages > limits.max_sqlite_pages {
            return Err(format!(
                "limit exceeded: the SQLite header declares {pages} pages; limits.max_sqlite_pages allows {}",
                limits.max_sqlite_pages
            )
            .into());
        }
    }
    Ok(())
}

/// An open rosbag2 SQLite storage file, read without writing anything beside it.
struct Storage {
    conn: Connection,
    /// The copy a storage with a write-ahead log is read from (removed with it).
    _copy: Option<tempfile::TempDir>,
    /// The write-ahead log beside the storage (a recording that did not close): its size, and
    /// the message rows the storage file alone holds.
    wal: Option<(u64, i64)>,
}

impl std::ops::Deref for Storage {
    type Target = Connection;

    fn deref(&self) -> &Connection {
        &self.conn
    }
}

/// `path` as an SQLite URI: every byte but the unreserved ones and `/` percent-encoded, so that
/// a `?`, `#` or `%` in a folder name cannot open another file.
fn sqlite_uri(path: &Path, query: &str) -> String {
    use std::os::unix::ffi::OsStrExt;
    let mut uri = String::from("file:");
    for &b in path.as_os_str().as_bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            uri.push(char::from(b));
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri.push('?');
    uri.push_str(query);
    uri
}

fn connect(uri: &str, limits: &Limits) -> Result<Connection, ReadError> {
    let conn = Connection::open_with_flags(
        uri,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_URI | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(ReadError::sqlite("cannot open the SQLite storage"))?;
    let heap = i64::try_from(limits.sqlite_heap_bytes).unwrap_or(i64::MAX);
    conn.pragma_update_and_check(None, "hard_heap_limit", heap, |r| r.get::<_, i64>(0))
        .map_err(ReadError::sqlite("cannot bound SQLite's memory"))?;
    conn.query_row("SELECT count(*) FROM sqlite_master", [], |r| r.get::<_, i64>(0))
        .map_err(ReadError::sqlite("not a valid SQLite database"))?;
    Ok(conn)
}

/// Opens a storage file read-only and immutable: SQLite creates no `-wal`, `-shm` or journal
/// beside it, and a read-only mount reads as a writable one. When a write-ahead log lies beside
/// it (a recording that did not close, whose last rows are only in the log), the storage and its
/// log are copied to a temporary folder and the copy is read, so those rows count too.
fn open_sqlite(path: &Path, limits: &Limits) -> Result<Storage, ReadError> {
    check_sqlite_header(path, limits)?;
    let mut wal_path = path.as_os_str().to_owned();
    wal_path.push("-wal");
    let wal_path = PathBuf::from(wal_path);
    let immutable = connect(&sqlite_uri(path, "immutable=1"), limits)?;
    let wal_bytes = std::fs::metadata(&wal_path).map(|m| m.len()).unwrap_or(0);
    if wal_bytes == 0 {
        return Ok(Storage { conn: immutable, _copy: None, wal: None });
    }
    // The rows the storage file holds on its own, for the note.
    let own_rows = immutable.query_row("SELECT count(*) FROM messages", [], |r| r.get::<_, i64>(0)).unwrap_or(0);
    drop(immutable);
    let dir = tempfile::Builder::new()
        .prefix("alc-forensics-wal-")
        .tempdir()
        .map_err(ReadError::io("cannot make a folder for the copy of a storage with a write-ahead log"))?;
    let copy = dir.path().join("storage.db3");
    let mut copy_wal = copy.as_os_str().to_owned();
    copy_wal.push("-wal");
    std::fs::copy(path, &copy).map_err(ReadError::io("cannot copy the storage"))?;
    std::fs::copy(&wal_path, PathBuf::from(copy_wal)).map_err(ReadError::io("cannot copy its write-ahead log"))?;
    // Read-write on the copy: SQLite replays the log into it (the evidence is not touched).
    let conn = Connection::open_with_flags(&copy, OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX)
        .map_err(ReadError::sqlite("cannot open the copy of the storage"))?;
    let heap = i64::try_from(limits.sqlite_heap_bytes).unwrap_or(i64::MAX);
    conn.pragma_update_and_check(None, "hard_heap_limit", heap, |r| r.get::<_, i64>(0))
        .map_err(ReadError::sqlite("cannot bound SQLite's memory"))?;
    conn.query_row("SELECT count(*) FROM sqlite_master", [], |r| r.get::<_, i64>(0))
        .map_err(ReadError::sqlite("not a valid SQLite database"))?;
    Ok(Storage { conn, _copy: Some(dir), wal: Some((wal_bytes, own_rows)) })
}

type TopicRow = (TopicMeta, Option<(String, Vec<u8>)>);

/// The `topics` table (and `message_definitions` when present), keyed by db3 topic id.
fn db3_topics(conn: &Connection, limits: &Limits) -> Result<BTreeMap<i64, TopicRow>, ReadError> {
    let mut defs: BTreeMap<String, (String, Vec<u8>)> = BTreeMap::new();
    if let Ok(mut stmt) =
        conn.prepare("SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")
    {
        let rows = stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?)))
            .map_err(ReadError::sqlite("cannot read `message_definitions`"))?;
        for (ty, enc, text) in rows.flatten() {
            if !text.is_empty() {
                defs.insert(ty, (enc, text.into_bytes()));
            }
        }
    }
    let mut stmt = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics")
        .map_err(ReadError::sqlite("the storage has no usable `topics` table"))?;
    let rows = stmt
        .query_map([], |r| {
            Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?, r.get::<_, String>(3)?))
        })
        .map_err(ReadError::sqlite("cannot read `topics`"))?;
    let mut out = BTreeMap::new();
    for row in rows {
        let (id, name, ty, fmt) = row.map_err(ReadError::sqlite("a `topics` row does not read"))?;
        let max = limits.max_channels;
        if out.len() as u64 >= max {
            return Err(
                format!("limit exceeded: the `topics` table has more than limits.max_channels ({max}) rows").into()
            );
        }
        // rosbag2 files a service event topic's definition under the service's type
        // (`pkg/srv/Name` for a `pkg/srv/Name_Event` topic).
        let def = defs.get(&ty).or_else(|| ty.strip_suffix("_Event").and_then(|service| defs.get(service))).cloned();
        out.insert(
            id,
            (
                TopicMeta { name, type_name: ty, serialization_format: fmt, message_count: None, qos: String::new() },
                def,
            ),
        );
    }
    Ok(out)
}

impl Source for Ros2Source {
    fn known_channels(&self) -> Vec<ChannelInfo> {
        self.channels.values().cloned().collect()
    }

    fn read(
        &mut self,
        selection: &Selection,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> Result<(), IngestError> {
        ctx.writer = Some("rosbag2".into());
        ctx.metadata.extend(self.metadata.iter().cloned());
        for p in &self.problems {
            diags.push(DiagnosticKind::Corrupt, None, None, p.clone());
        }
        for n in &self.notes {
            diags.push(DiagnosticKind::Note, None, None, n.clone());
        }
        let mut counts: BTreeMap<String, u64> = BTreeMap::new();
        let mut announced: BTreeMap<String, bool> = BTreeMap::new();
        let mut all_complete = true;
        let mut stop = false;
        let files = self.files.clone();
        for file in &files {
            if stop {
                break;
            }
            if !file.is_file() {
                diags.push(
                    DiagnosticKind::Lost,
                    None,
                    None,
                    format!("storage file `{}` listed in metadata.yaml is missing", file.display()),
                );
                all_complete = false;
                continue;
            }
            let decompressed;
            let path: &Path = if self.compression == Compression::ZstdFile {
                match decompress_file(file, &self.limits) {
                    Ok(t) => {
                        decompressed = t;
                        decompressed.path()
                    }
                    Err(e) => {
                        diags.push(
                            DiagnosticKind::Corrupt,
                            None,
                            None,
                            format!("storage file `{}` does not decompress: {e}", file.display()),
                        );
                        all_complete = false;
                        continue;
                    }
                }
            } else {
                file
            };
            let storage_is_mcap = is_mcap(file) || file.to_string_lossy().ends_with(".mcap.zstd");
            let mut forward = ForwardSink {
                channels: &mut self.channels,
                announced: &mut announced,
                counts: &mut counts,
                message_zstd: self.compression == Compression::ZstdMessage,
                diags_buf: Vec::new(),
                stop: &mut stop,
                scratch: Vec::new(),
                limits: self.limits,
            };
            let complete = if storage_is_mcap {
                read_mcap_storage(path, selection, ctx, diags, &mut forward, sink)?
            } else {
                read_db3(path, selection, diags, &mut forward, sink)
            };
            for (kind, topic, msg) in std::mem::take(&mut forward.diags_buf) {
                diags.push(kind, topic.as_deref(), None, msg);
            }
            all_complete &= complete;
        }
        for (name, meta) in &self.topics {
            let Some(expected) = meta.message_count else { continue };
            if !selection.wants(name) {
                ctx.skipped.insert(name.clone(), Some(expected));
                continue;
            }
            let got = counts.get(name).copied().unwrap_or(0);
            if got < expected && !stop {
                diags.push_n(
                    DiagnosticKind::Lost,
                    Some(name),
                    None,
                    format!("metadata.yaml lists {expected} messages, the storage holds {got}"),
                    expected - got,
                );
            } else if got > expected {
                diags.push(
                    DiagnosticKind::Note,
                    Some(name),
                    None,
                    format!("storage holds {got} messages, metadata.yaml lists only {expected}"),
                );
            }
        }
        ctx.integrity.complete = all_complete;
        Ok(())
    }
}

/// Maps storage-file channels onto the bag's per-topic channels and counts messages.
struct ForwardSink<'a> {
    channels: &'a mut BTreeMap<String, ChannelInfo>,
    announced: &'a mut BTreeMap<String, bool>,
    counts: &'a mut BTreeMap<String, u64>,
    message_zstd: bool,
    diags_buf: Vec<(DiagnosticKind, Option<String>, String)>,
    stop: &'a mut bool,
    scratch: Vec<u8>,
    limits: Limits,
}

impl ForwardSink<'_> {
    /// Announces the topic's channel (once), filling in a schema the storage carries.
    fn channel(
        &mut self,
        topic: &str,
        type_name: &str,
        encoding: &str,
        schema: Option<(&str, &[u8])>,
        sink: &mut Sink<'_>,
    ) -> Option<u32> {
        let next_id = self.channels.len() as u32 + 1;
        let ch = self.channels.entry(topic.to_owned()).or_insert_with(|| ChannelInfo {
            id: next_id,
            topic: topic.to_owned(),
            type_name: type_name.to_owned(),
            message_encoding: encoding.to_owned(),
            schema_encoding: String::new(),
            schema: Vec::new(),
            metadata: BTreeMap::new(),
        });
        if ch.schema.is_empty()
            && let Some((enc, data)) = schema
        {
            ch.schema_encoding = enc.to_owned();
            ch.schema = data.to_vec();
        }
        let id = ch.id;
        if !self.announced.get(topic).copied().unwrap_or(false) {
            self.announced.insert(topic.to_owned(), true);
            if sink(SourceEvent::Channel(ch)).is_break() {
                *self.stop = true;
                return None;
            }
        }
        Some(id)
    }

    fn message(
        &mut self,
        topic: &str,
        id: u32,
        log_time: TimeNs,
        publish_time: Option<TimeNs>,
        data: &[u8],
        sink: &mut Sink<'_>,
    ) -> ControlFlow<()> {
        *self.counts.entry(topic.to_owned()).or_default() += 1;
        let data = if self.message_zstd {
            match bounded_zstd(data, &self.limits) {
                Ok(d) => {
                    self.scratch = d;
                    self.scratch.as_slice()
                }
                Err(e) => {
                    self.diags_buf.push((
                        DiagnosticKind::Undecodable,
                        Some(topic.to_owned()),
                        format!("message does not zstd-decompress: {e}"),
                    ));
                    return ControlFlow::Continue(());
                }
            }
        } else {
            data
        };
        let flow = sink(SourceEvent::Message(RawMessage { channel_id: id, log_time, publish_time, data }));
        if flow.is_break() {
            *self.stop = true;
        }
        flow
    }
}

/// Decompresses one zstd-compressed message, at most `limits.max_decompressed_bytes` (and
/// the compression ratio limit).
fn bounded_zstd(data: &[u8], limits: &Limits) -> std::io::Result<Vec<u8>> {
    let cap = limits.max_decompressed_bytes;
    let mut out = Vec::new();
    zstd::stream::read::Decoder::new(data)?.take(cap + 1).read_to_end(&mut out)?;
    limits
        .check_decompression(data.len() as u64, out.len() as u64, cap, "max_decompressed_bytes")
        .map_err(std::io::Error::other)?;
    Ok(out)
}

/// Decompresses a zstd-compressed storage file to a temporary file, at most
/// `limits.max_decompressed_file_bytes` and within the compression ratio limit.
fn decompress_file(file: &Path, limits: &Limits) -> std::io::Result<tempfile::NamedTempFile> {
    let ext = if file.to_string_lossy().contains(".mcap") { ".mcap" } else { ".db3" };
    let mut tmp = tempfile::Builder::new().prefix("alc-forensics-").suffix(ext).tempfile()?;
    let input = std::fs::File::open(file)?;
    let compressed = input.metadata()?.len();
    let ratio_cap = compressed.saturating_mul(limits.max_compression_ratio).max(alc_core::Limits::RATIO_FLOOR_BYTES);
    let cap = limits.max_decompressed_file_bytes.min(ratio_cap);
    let written = std::io::copy(&mut zstd::stream::read::Decoder::new(input)?.take(cap + 1), tmp.as_file_mut())?;
    if written > cap {
        let why = limits
            .check_decompression(compressed, written, limits.max_decompressed_file_bytes, "max_decompressed_file_bytes")
            .err()
            .unwrap_or_else(|| format!("decompresses to more than {cap} bytes"));
        return Err(std::io::Error::other(format!("limit exceeded: {why}")));
    }
    Ok(tmp)
}

fn read_mcap_storage(
    path: &Path,
    selection: &Selection,
    ctx: &mut ReadContext,
    diags: &mut Diagnostics,
    fwd: &mut ForwardSink<'_>,
    sink: &mut Sink<'_>,
) -> Result<bool, IngestError> {
    let mut inner = match McapSource::open(path, &fwd.limits) {
        Ok(m) => m,
        Err(e) => {
            diags.push(DiagnosticKind::Corrupt, None, None, format!("{e:#}"));
            return Ok(false);
        }
    };
    let mut remap: BTreeMap<u32, (String, u32)> = BTreeMap::new();
    let mut inner_ctx = ReadContext::default();
    let mut inner_sink = |ev: SourceEvent<'_>| -> ControlFlow<()> {
        match ev {
            SourceEvent::Channel(c) => {
                let schema = (!c.schema.is_empty()).then_some((c.schema_encoding.as_str(), c.schema.as_slice()));
                match fwd.channel(&c.topic, &c.type_name, &c.message_encoding, schema, sink) {
                    Some(id) => {
                        remap.insert(c.id, (c.topic.clone(), id));
                        ControlFlow::Continue(())
                    }
                    None => ControlFlow::Break(()),
                }
            }
            SourceEvent::Message(m) => match remap.get(&m.channel_id) {
                Some((topic, id)) => {
                    let (topic, id) = (topic.clone(), *id);
                    fwd.message(&topic, id, m.log_time, m.publish_time, m.data, sink)
                }
                None => ControlFlow::Continue(()),
            },
        }
    };
    inner.read(selection, &mut inner_ctx, diags, &mut inner_sink)?;
    let i = &inner_ctx.integrity;
    let o = &mut ctx.integrity;
    o.format_has_checksums = true;
    o.chunks += i.chunks;
    o.chunk_crc_verified += i.chunk_crc_verified;
    o.chunk_crc_absent += i.chunk_crc_absent;
    o.chunk_crc_mismatched += i.chunk_crc_mismatched;
    o.chunks_unreadable += i.chunks_unreadable;
    o.chunks_skipped_by_index += i.chunks_skipped_by_index;
    o.chunks_read_via_message_index += i.chunks_read_via_message_index;
    o.chunk_crc_not_checked += i.chunk_crc_not_checked;
    o.bytes_skipped_by_index += i.bytes_skipped_by_index;
    o.data_section_crc = i.data_section_crc;
    o.summary_crc = i.summary_crc;
    o.index_used |= i.index_used;
    ctx.metadata.extend(inner_ctx.metadata);
    Ok(i.complete)
}

/// Reads a `.db3` storage file in (timestamp, id) order, a page at a time.
fn read_db3(
    path: &Path,
    selection: &Selection,
    diags: &mut Diagnostics,
    fwd: &mut ForwardSink<'_>,
    sink: &mut Sink<'_>,
) -> bool {
    let conn = match open_sqlite(path, &fwd.limits) {
        Ok(c) => c,
        Err(why) => {
            diags.push(
                DiagnosticKind::Corrupt,
                None,
                None,
                format!("storage `{}`: {}", path.display(), alc_core::error_chain(&why)),
            );
            return false;
        }
    };
    if let Some((wal_bytes, own_rows)) = conn.wal {
        let all = conn.query_row("SELECT count(*) FROM messages", [], |r| r.get::<_, i64>(0)).unwrap_or(own_rows);
        diags.push(
            DiagnosticKind::Note,
            None,
            None,
            format!(
                "storage `{}` has an uncheckpointed write-ahead log (`{}-wal`, {wal_bytes} bytes: a recording that did not close); read from a copy with its log, which holds {} of its {all} message rows (the storage file alone {own_rows})",
                path.display(),
                path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
                all - own_rows
            ),
        );
    }
    let topics = match db3_topics(&conn, &fwd.limits) {
        Ok(t) => t,
        Err(why) => {
            diags.push(
                DiagnosticKind::Corrupt,
                None,
                None,
                format!("storage `{}`: {}", path.display(), alc_core::error_chain(&why)),
            );
            return false;
        }
    };
    let mut ids: BTreeMap<i64, (String, u32)> = BTreeMap::new();
    for (tid, (meta, def)) in &topics {
        if !selection.wants(&meta.name) {
            continue;
        }
        let schema = def.as_ref().map(|(e, d)| (e.as_str(), d.as_slice()));
        match fwd.channel(&meta.name, &meta.type_name, &meta.serialization_format, schema, sink) {
            Some(id) => {
                ids.insert(*tid, (meta.name.clone(), id));
            }
            None => return true,
        }
    }
    let mut stmt = match conn.prepare(
        "SELECT id, topic_id, timestamp, data FROM messages WHERE timestamp > ?1 OR (timestamp = ?1 AND id > ?2) ORDER BY timestamp, id LIMIT ?3",
    ) {
        Ok(s) => s,
        Err(e) => {
            diags.push(DiagnosticKind::Corrupt, None, None, format!("storage `{}` has no usable `messages` table: {e}", path.display()));
            return false;
        }
    };
    let (mut last_ts, mut last_id) = (i64::MIN, i64::MIN);
    loop {
        let mut rows = match stmt.query(rusqlite::params![last_ts, last_id, PAGE]) {
            Ok(r) => r,
            Err(e) => {
                diags.push(
                    DiagnosticKind::Corrupt,
                    None,
                    None,
                    format!("storage `{}`: query failed: {e}", path.display()),
                );
                return false;
            }
        };
        let mut n = 0;
        loop {
            let row = match rows.next() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) => {
                    diags.push(
                        DiagnosticKind::Corrupt,
                        None,
                        TimeNs::from_u64(last_ts.max(0) as u64),
                        format!("storage `{}`: damaged after this time: {e}", path.display()),
                    );
                    return false;
                }
            };
            n += 1;
            let (id, tid, ts): (i64, i64, i64) = match (row.get(0), row.get(1), row.get(2)) {
                (Ok(a), Ok(b), Ok(c)) => (a, b, c),
                _ => {
                    diags.push(
                        DiagnosticKind::Corrupt,
                        None,
                        None,
                        format!("storage `{}`: row with bad types", path.display()),
                    );
                    continue;
                }
            };
            last_ts = ts;
            last_id = id;
            let Some((topic, cid)) = ids.get(&tid) else {
                if !topics.contains_key(&tid) {
                    diags.push(
                        DiagnosticKind::Corrupt,
                        None,
                        Some(TimeNs(ts)),
                        format!("message {id} references unknown topic id {tid}"),
                    );
                }
                continue;
            };
            let data: &[u8] = match row.get_ref(3).map(|v| v.as_bytes_or_null()) {
                Ok(Ok(Some(d))) => d,
                _ => {
                    diags.push(
                        DiagnosticKind::Undecodable,
                        Some(topic),
                        Some(TimeNs(ts)),
                        "message data is not a blob",
                    );
                    continue;
                }
            };
            let (topic, cid) = (topic.clone(), *cid);
            if fwd.message(&topic, cid, TimeNs(ts), None, data, sink).is_break() {
                return true;
            }
        }
        if n < PAGE {
            return true;
        }
    }
}
