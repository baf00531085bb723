//! ROS 1 bag reader (format 2.0) on the `rosbag` crate: uncompressed, bz2 and lz4 chunks.
//!
//! With an intact index the chunks are visited through their chunk-info records, so a damaged
//! chunk costs only its own messages (counted from the index) and chunks without a selected
//! connection are skipped undecompressed. A bag whose index is missing or cut off (recording
//! interrupted, file truncated) is read sequentially from a repaired temporary copy until the
//! damage. The bag format has no checksums.

use crate::source::{ChannelInfo, RawMessage, ReadContext, Refusal, Selection, Sink, Source, SourceEvent};
use crate::{IngestError, ReadError};
use alc_core::{DiagnosticKind, Diagnostics, Limits, TimeNs};
use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The bag format 2.0 magic line.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// ROS 1 bags in the format registry: recognised by the `#ROSBAG` line.
pub(crate) struct Ros1Bag;
pub(crate) static ROS1_BAG: Ros1Bag = Ros1Bag;

impl crate::format::Format for Ros1Bag {
    fn name(&self) -> &'static str {
        "ros1-bag"
    }

    fn sniff(&self, input: &crate::format::Input<'_>) -> crate::format::Sniff {
        if input.dir { crate::format::Sniff::No } else { crate::format::magic(input.head, b"#ROSBAG") }
    }

    fn open(&self, path: &Path, limits: &Limits) -> Result<Box<dyn crate::source::Source>, IngestError> {
        Ok(Box::new(Ros1Source::open(path, limits)?))
    }

    fn limits(&self) -> &'static [&'static str] {
        &["max_record_bytes", "max_decompressed_bytes", "max_compression_ratio", "max_channels", "max_array_len"]
    }

    fn fuzz(&self) -> &'static [crate::format::FuzzEntry] {
        // `inspect` alone: the bag reader maps the file (and repairs a copy), which is the cost.
        &[crate::format::FuzzEntry {
            target: "ros1_bag",
            input: crate::format::FuzzInput::File("in.bag"),
            full_read: false,
        }]
    }
}

#[derive(Debug, Clone)]
struct ChunkInfo {
    pos: u64,
    counts: BTreeMap<u32, u32>,
}

pub(crate) struct Ros1Source {
    path: PathBuf,
    /// Keeps a repaired copy alive while it is mapped.
    repaired: Option<tempfile::NamedTempFile>,
    repair_note: Option<String>,
    connections: BTreeMap<u32, ChannelInfo>,
    chunk_infos: Vec<ChunkInfo>,
    chunk_count: u32,
    index_problem: Option<(DiagnosticKind, String)>,
    /// The file ends inside the 4 KiB bag header area: nothing after the header exists.
    /// (file size, where the chunk section would start).
    cut_in_header: Option<(u64, u64)>,
    limits: Limits,
}

/// The bag header record and its padding fill this many bytes after the magic line.
const HEADER_AREA: u64 = 4096;

/// The fields of the bag header record that locate the index.
struct BagHeader {
    index_pos: u64,
    chunk_count: u32,
    /// Byte offset of the `index_pos` value inside the file.
    index_pos_at: u64,
    /// Where the chunk section starts: after the bag header record and its padding (4 KiB in
    /// bags that follow the format, but the padding length is the file's to say).
    records_start: u64,
}

impl Ros1Source {
    pub fn open(path: &Path, limits: &Limits) -> Result<Ros1Source, IngestError> {
        let mut file = File::open(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
        let size = file.metadata().map_err(|e| IngestError::io(path, e))?.len();
        let header = read_bag_header(&mut file).map_err(|why| IngestError::unreadable(path, why))?;
        let mut src = Ros1Source {
            path: path.to_owned(),
            repaired: None,
            repair_note: None,
            connections: BTreeMap::new(),
            chunk_infos: Vec::new(),
            chunk_count: header.chunk_count,
            index_problem: None,
            cut_in_header: None,
            limits: *limits,
        };
        let start = header.records_start;
        if size < start {
            src.cut_in_header = Some((size, start));
            return Ok(src);
        }
        if header.index_pos == 0 || header.index_pos > size || header.index_pos < start.min(size) {
            let why = if header.index_pos == 0 {
                "the bag has no index (recording was not closed)".to_owned()
            } else {
                format!(
                    "the index position {} is beyond the end of the file ({size} bytes): the bag is truncated",
                    header.index_pos
                )
            };
            src.repaired = Some(repaired_copy(&mut file, size, &header).map_err(|e| IngestError::io(path, e))?);
            src.repair_note = Some(why);
        }
        src.load_index()?;
        Ok(src)
    }

    fn bag_path(&self) -> &Path {
        self.repaired.as_ref().map_or(self.path.as_path(), |t| t.path())
    }

    fn open_bag(&self) -> Result<RosBag, IngestError> {
        RosBag::new(self.bag_path())
            .map_err(|e| IngestError::unreadable(&self.path, ReadError::library("the rosbag reader cannot open it")(e)))
    }

    fn load_index(&mut self) -> Result<(), IngestError> {
        if self.repaired.is_some() {
            return Ok(());
        }
        let bag = self.open_bag()?;
        let mut problem = None;
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut conns = BTreeMap::new();
            let mut infos = Vec::new();
            for rec in bag.index_records() {
                match rec {
                    Ok(IndexRecord::Connection(c)) => {
                        let max = self.limits.max_channels;
                        if conns.len() as u64 >= max && !conns.contains_key(&c.id) {
                            problem = Some((
                                DiagnosticKind::LimitExceeded,
                                format!(
                                    "the bag index defines more than limits.max_channels ({max}) connections; chunks are read in sequence"
                                ),
                            ));
                            break;
                        }
                        conns.insert(c.id, connection_info(&c));
                    }
                    Ok(IndexRecord::ChunkInfo(ci)) => {
                        let counts = ci.entries().map(|e| (e.conn_id, e.count)).collect();
                        infos.push(ChunkInfo { pos: ci.chunk_pos, counts });
                    }
                    Ok(IndexRecord::IndexData(_)) => {}
                    Err(rosbag::Error::OutOfBounds) => {
                        problem = Some((
                            DiagnosticKind::Truncated,
                            "the bag index is cut off (the file ends inside it); chunks are read in sequence"
                                .to_owned(),
                        ));
                        break;
                    }
                    Err(e) => {
                        problem = Some((
                            DiagnosticKind::Corrupt,
                            format!("bag index is damaged ({e}); chunks are read in sequence"),
                        ));
                        break;
                    }
                }
            }
            (conns, infos)
        }));
        match result {
            Ok((conns, infos)) => {
                self.connections = conns;
                self.chunk_infos = infos;
                self.chunk_infos.sort_by_key(|c| c.pos);
                if problem.is_none() && self.chunk_infos.len() != self.chunk_count as usize {
                    problem = Some((
                        DiagnosticKind::Corrupt,
                        format!(
                            "bag header announces {} chunks, the index lists {}; chunks are read in sequence",
                            self.chunk_count,
                            self.chunk_infos.len()
                        ),
                    ));
                }
            }
            Err(_) => {
                problem =
                    Some((DiagnosticKind::Corrupt, "bag index could not be parsed; chunks are read in sequence".into()))
            }
        }
        self.index_problem = problem;
        Ok(())
    }
}

fn connection_info(c: &rosbag::record_types::Connection<'_>) -> ChannelInfo {
    let mut metadata = BTreeMap::new();
    metadata.insert("md5sum".into(), c.md5sum.iter().map(|b| format!("{b:02x}")).collect());
    metadata.insert("callerid".into(), c.caller_id.to_owned());
    metadata.insert("latching".into(), if c.latching { "1" } else { "0" }.into());
    ChannelInfo {
        id: c.id,
        topic: c.topic.to_owned(),
        type_name: c.tp.to_owned(),
        message_encoding: "ros1".into(),
        schema_encoding: "ros1msg".into(),
        schema: c.message_definition.as_bytes().to_vec(),
        metadata,
    }
}

/// Parses the bag header record (after the magic line).
fn read_bag_header(file: &mut File) -> Result<BagHeader, ReadError> {
    let mut magic = [0u8; 13];
    let n = file.read(&mut magic).map_err(ReadError::io("cannot read the bag's magic"))?;
    if &magic[..n] != MAGIC {
        if magic[..n].starts_with(b"#ROSBAG V") {
            return Err(
                format!("unsupported bag format `{}` (only 2.0)", String::from_utf8_lossy(&magic[..n]).trim()).into()
            );
        }
        return Err("no ROS bag magic".into());
    }
    let mut len = [0u8; 4];
    file.read_exact(&mut len).map_err(|_| ReadError::from("file ends inside the bag header"))?;
    let len = u32::from_le_bytes(len) as usize;
    if len > 4096 {
        return Err(format!("bag header record is {len} bytes, more than the format allows").into());
    }
    let mut buf = vec![0u8; len];
    file.read_exact(&mut buf).map_err(|_| ReadError::from("file ends inside the bag header"))?;
    // The padding after the header fields: where the chunk section starts.
    let mut pad = [0u8; 4];
    let padding = match file.read_exact(&mut pad) {
        Ok(()) => u64::from(u32::from_le_bytes(pad)),
        Err(_) => HEADER_AREA,
    };
    let records_start = (MAGIC.len() + 4 + len + 4) as u64 + padding;
    let (fields, whole) = header_fields(&buf);
    if !whole {
        return Err("bag header field runs past the record".into());
    }
    // The last field of a name counts.
    let field = |name: &[u8]| fields.iter().rev().find(|f| f.name == name);
    if field(b"op").map(|f| f.value) != Some(&[0x03]) {
        return Err("first record is not a bag header".into());
    }
    let index_pos =
        field(b"index_pos").filter(|f| f.value.len() == 8).ok_or(ReadError::from("bag header has no index_pos"))?;
    let chunk_count = field(b"chunk_count")
        .filter(|f| f.value.len() == 4)
        .map(|f| u32::from_le_bytes(f.value.try_into().expect("4 bytes")))
        .ok_or(ReadError::from("bag header has no chunk_count"))?;
    Ok(BagHeader {
        index_pos: u64::from_le_bytes(index_pos.value.try_into().expect("8 bytes")),
        chunk_count,
        index_pos_at: (MAGIC.len() + 4 + index_pos.at) as u64,
        records_start,
    })
}

/// One `name=value` field of a ROS 1 record header, with the offset of its value in the header.
struct Field<'h> {
    name: &'h [u8],
    at: usize,
    value: &'h [u8],
}

/// The fields of a record header in order (each a 4-byte length, then `name=value`; a field
/// without `=` is skipped), and whether the whole header parsed (`false`: a field runs past it,
/// the fields before it are returned).
fn header_fields(header: &[u8]) -> (Vec<Field<'_>>, bool) {
    let mut fields = Vec::new();
    let mut pos = 0usize;
    while let Some(len) = header.get(pos..pos + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
    {
        let start = pos + 4;
        let Some(field) = header.get(start..start.saturating_add(len)) else { return (fields, false) };
        if let Some(eq) = field.iter().position(|&b| b == b'=') {
            fields.push(Field { name: &field[..eq], at: start + eq + 1, value: &field[eq + 1..] });
        }
        pos = start + len;
    }
    (fields, true)
}

/// Copies the bag with `index_pos` pointing at its end, so the chunk section can be scanned.
fn repaired_copy(file: &mut File, size: u64, header: &BagHeader) -> std::io::Result<tempfile::NamedTempFile> {
    let mut tmp = tempfile::Builder::new().prefix("alc-forensics-bag-").suffix(".bag").tempfile()?;
    file.seek(SeekFrom::Start(0))?;
    std::io::copy(file, tmp.as_file_mut())?;
    let f = tmp.as_file_mut();
    f.seek(SeekFrom::Start(header.index_pos_at))?;
    f.write_all(&size.to_le_bytes())?;
    f.flush()?;
    Ok(tmp)
}

impl Source for Ros1Source {
    fn known_channels(&self) -> Vec<ChannelInfo> {
        self.connections.values().cloned().collect()
    }

    fn read(
        &mut self,
        selection: &Selection,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> Result<(), IngestError> {
        ctx.integrity.format_has_checksums = false;
        ctx.writer = Some("ROS 1 bag 2.0".into());
        if let Some(note) = &self.repair_note {
            diags.push(
                DiagnosticKind::Truncated,
                None,
                None,
                format!("{note}; chunks are read in sequence up to the damage"),
            );
        }
        if let Some((kind, p)) = &self.index_problem {
            diags.push(*kind, None, None, p.clone());
        }
        if let Some((size, area)) = self.cut_in_header {
            diags.push(
                DiagnosticKind::Truncated,
                None,
                None,
                format!("the file ends inside the bag header area ({size} of {area} bytes): it holds no chunk"),
            );
            return Ok(());
        }
        let bag = self.open_bag()?;
        let mut file =
            File::open(self.bag_path()).map_err(|source| IngestError::Open { path: self.path.clone(), source })?;
        let file_size = file.metadata().map_err(|e| IngestError::io(&self.path, e))?.len();
        let use_index = self.repaired.is_none() && self.index_problem.is_none();
        let mut reader = BagRead {
            selection,
            announced: BTreeMap::new(),
            known: &self.connections,
            ctx,
            diags,
            stop: false,
            file: &mut file,
            file_size,
            limits: self.limits,
        };
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            if use_index {
                reader.ctx.integrity.index_used = true;
                reader.by_index(&bag, &self.chunk_infos, sink);
            } else {
                reader.sequential(&bag, sink);
            }
        }));
        if outcome.is_err() {
            diags.push(
                DiagnosticKind::Corrupt,
                None,
                None,
                "the bag reader failed on damaged data; messages after the damage are not read",
            );
        }
        if self.repaired.is_some() || self.index_problem.is_some() {
            ctx.integrity.complete = false;
        }
        Ok(())
    }
}

struct BagRead<'a> {
    selection: &'a Selection,
    announced: BTreeMap<u32, ChannelInfo>,
    known: &'a BTreeMap<u32, ChannelInfo>,
    ctx: &'a mut ReadContext,
    diags: &'a mut Diagnostics,
    stop: bool,
    /// The file the bag reader maps, for checking what each record claims before the bag
    /// reader decompresses it.
    file: &'a mut File,
    file_size: u64,
    limits: Limits,
}

/// The op codes of the records in a bag's chunk section and index.
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;

/// What the record at a position is, read from its header only.
struct RecordHead {
    op: u8,
    /// A chunk's `compression` and `size` fields.
    compression: Vec<u8>,
    size: Option<u32>,
    data_len: u64,
    data_at: u64,
    next: u64,
}

/// Reads the header of the record at `pos` (no data), checking its lengths against the file
/// and `limits.max_record_bytes`.
fn record_head(file: &mut File, file_size: u64, pos: u64, limits: &Limits) -> Result<RecordHead, Refusal> {
    let max = limits.max_record_bytes;
    let u32_at = |file: &mut File, at: u64| -> Result<u32, Refusal> {
        let mut b = [0u8; 4];
        file.seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut b))
            .map_err(|_| Refusal::Damage(format!("the file ends inside the record at offset {pos}")))?;
        Ok(u32::from_le_bytes(b))
    };
    let header_len = u64::from(u32_at(file, pos)?);
    if header_len > max {
        return Err(Refusal::Limit(format!(
            "the record at offset {pos} claims a {header_len}-byte header; limits.max_record_bytes allows {max}"
        )));
    }
    if pos + 4 + header_len > file_size {
        return Err(Refusal::Damage(format!(
            "the record header at offset {pos} ({header_len} bytes) runs past the end of the file"
        )));
    }
    let mut header = vec![0u8; header_len as usize];
    file.read_exact(&mut header)
        .map_err(|_| Refusal::Damage(format!("the file ends inside the record at offset {pos}")))?;
    let data_len = u64::from(u32_at(file, pos + 4 + header_len)?);
    if data_len > max {
        return Err(Refusal::Limit(format!(
            "the record at offset {pos} claims {data_len} data bytes; limits.max_record_bytes allows {max}"
        )));
    }
    let data_at = pos + 8 + header_len;
    if data_at + data_len > file_size {
        return Err(Refusal::Damage(format!(
            "the record at offset {pos} ({data_len} data bytes) runs past the end of the file"
        )));
    }
    let (mut op, mut compression, mut size) = (None, Vec::new(), None);
    for f in header_fields(&header).0 {
        match f.name {
            b"op" => op = f.value.first().copied(),
            b"compression" => compression = f.value.to_vec(),
            b"size" if f.value.len() == 4 => size = Some(u32::from_le_bytes(f.value.try_into().expect("4 bytes"))),
            _ => {}
        }
    }
    let op = op.ok_or_else(|| Refusal::Damage(format!("the record at offset {pos} has no op field")))?;
    Ok(RecordHead { op, compression, size, data_len, data_at, next: data_at + data_len })
}

/// Checks a chunk's claimed decompressed size against the limits before the bag reader
/// decompresses it (the bag reader allocates the claimed size up front, and an lz4 chunk may
/// decompress to more than it claims).
fn check_chunk(file: &mut File, head: &RecordHead, pos: u64, limits: &Limits) -> Result<(), String> {
    let size = u64::from(head.size.unwrap_or(0));
    let compression = String::from_utf8_lossy(&head.compression).into_owned();
    if compression == "none" {
        return Ok(());
    }
    limits
        .check_decompression(head.data_len, size, limits.max_decompressed_bytes, "max_decompressed_bytes")
        .map_err(|why| format!("the {compression} chunk at offset {pos} {why}"))?;
    // LZ4 expands at most ~255:1; beyond what that bound allows, count what the data really
    // decompresses to (without keeping it) before the bag reader keeps all of it.
    if compression == "lz4" && head.data_len.saturating_mul(255) > limits.max_decompressed_bytes {
        let mut data = Vec::new();
        file.seek(SeekFrom::Start(head.data_at))
            .and_then(|_| file.take(head.data_len).read_to_end(&mut data))
            .map_err(|e| format!("the chunk at offset {pos}: {e}"))?;
        let mut out = 0u64;
        if let Ok(mut d) = lz4::Decoder::new(data.as_slice()) {
            let mut buf = vec![0u8; 64 * 1024];
            while out <= size {
                match d.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => out += n as u64,
                }
            }
        }
        if out > size {
            return Err(format!(
                "the lz4 chunk at offset {pos} decompresses to more than the {size} bytes it claims; not read"
            ));
        }
    }
    Ok(())
}

impl BagRead<'_> {
    /// Whether the chunk at `pos` may be handed to the bag reader: `Err` with the diagnostic
    /// when its header claims more than the limits allow, or is damaged.
    fn admit_chunk(&mut self, pos: u64) -> Result<(), (DiagnosticKind, String)> {
        let head = record_head(self.file, self.file_size, pos, &self.limits).map_err(Refusal::diagnostic)?;
        if head.op != OP_CHUNK {
            return Ok(()); // the bag reader reports what it is
        }
        check_chunk(self.file, &head, pos, &self.limits).map_err(|why| (DiagnosticKind::LimitExceeded, why))
    }

    fn by_index(&mut self, bag: &RosBag, infos: &[ChunkInfo], sink: &mut Sink<'_>) {
        for info in infos {
            self.ctx.integrity.chunks += 1;
            let wanted = info.counts.keys().any(|c| self.known.get(c).is_none_or(|ch| self.selection.wants(&ch.topic)));
            if !wanted {
                self.ctx.integrity.chunks_skipped_by_index += 1;
                for (conn, n) in &info.counts {
                    if let Some(ch) = self.known.get(conn)
                        && let Some(count) = self.ctx.skipped.entry(ch.topic.clone()).or_insert(Some(0))
                    {
                        *count += u64::from(*n);
                    }
                }
                continue;
            }
            if let Err((kind, why)) = self.admit_chunk(info.pos) {
                self.ctx.integrity.chunks_unreadable += 1;
                self.diags.push(kind, None, None, why.clone());
                for (conn, n) in &info.counts {
                    let topic = self.known.get(conn).map(|c| c.topic.clone());
                    self.diags.push_n(
                        DiagnosticKind::Lost,
                        topic.as_deref(),
                        None,
                        format!("messages not read: {why}"),
                        u64::from(*n),
                    );
                }
                continue;
            }
            let mut it = bag.chunk_records();
            let delivered = match it.seek(info.pos) {
                Err(e) => Err((format!("chunk at offset {}: {e}", info.pos), BTreeMap::new())),
                Ok(()) => match it.next() {
                    Some(Ok(ChunkRecord::Chunk(chunk))) => self.chunk(&chunk, info.pos, sink),
                    Some(Ok(ChunkRecord::IndexData(_))) => Err((
                        format!("index points to index data, not a chunk, at offset {}", info.pos),
                        BTreeMap::new(),
                    )),
                    Some(Err(e)) => Err((format!("chunk at offset {} is damaged: {e}", info.pos), BTreeMap::new())),
                    None => Err((format!("chunk at offset {} is missing", info.pos), BTreeMap::new())),
                },
            };
            if let Err((why, got)) = delivered {
                self.ctx.integrity.chunks_unreadable += 1;
                self.diags.push(DiagnosticKind::Corrupt, None, None, why.clone());
                for (conn, n) in &info.counts {
                    let lost = u64::from(*n).saturating_sub(got.get(conn).copied().unwrap_or(0));
                    if lost > 0 {
                        let topic = self.known.get(conn).map(|c| c.topic.clone());
                        self.diags.push_n(
                            DiagnosticKind::Lost,
                            topic.as_deref(),
                            None,
                            format!("messages lost: {why}"),
                            lost,
                        );
                    }
                }
            }
            if self.stop {
                return;
            }
        }
        self.ctx.integrity.complete = true;
    }

    fn sequential(&mut self, bag: &RosBag, sink: &mut Sink<'_>) {
        // Record by record from the start of the chunk section, each record's claims checked
        // before the bag reader parses it.
        let mut pos = record_head(self.file, self.file_size, MAGIC.len() as u64, &self.limits)
            .map_or(MAGIC.len() as u64 + HEADER_AREA, |h| h.next);
        let mut it = bag.chunk_records();
        while pos < self.file_size {
            let head = match record_head(self.file, self.file_size, pos, &self.limits) {
                Ok(h) => h,
                Err(Refusal::Limit(limit)) => {
                    self.diags.push(
                        DiagnosticKind::LimitExceeded,
                        None,
                        None,
                        format!("{limit}; the records after it are not read"),
                    );
                    return;
                }
                Err(Refusal::Damage(damage)) => {
                    self.diags.push(
                        DiagnosticKind::Truncated,
                        None,
                        None,
                        format!("chunk section ends in a damaged record ({damage}); everything before was read"),
                    );
                    return;
                }
            };
            if head.op != OP_CHUNK && head.op != OP_INDEX_DATA {
                break; // the index section
            }
            let at = pos;
            pos = head.next;
            if head.op == OP_CHUNK
                && let Err(why) = check_chunk(self.file, &head, at, &self.limits)
            {
                self.ctx.integrity.chunks += 1;
                self.ctx.integrity.chunks_unreadable += 1;
                self.diags.push(DiagnosticKind::LimitExceeded, None, None, why);
                self.diags.push(
                    DiagnosticKind::Lost,
                    None,
                    None,
                    format!("the messages of the chunk at offset {at} were not read (no index to count them)"),
                );
                continue;
            }
            if it.seek(at).is_err() {
                self.diags.push(
                    DiagnosticKind::Corrupt,
                    None,
                    None,
                    format!("the bag reader cannot reach the record at offset {at}"),
                );
                return;
            }
            let Some(rec) = it.next() else { break };
            match rec {
                Ok(ChunkRecord::Chunk(chunk)) => {
                    self.ctx.integrity.chunks += 1;
                    if let Err((why, _)) = self.chunk(&chunk, 0, sink) {
                        self.ctx.integrity.chunks_unreadable += 1;
                        self.diags.push(DiagnosticKind::Corrupt, None, None, why);
                    }
                }
                Ok(ChunkRecord::IndexData(_)) => {}
                Err(e) => {
                    self.diags.push(
                        DiagnosticKind::Truncated,
                        None,
                        None,
                        format!("chunk section ends in a damaged record ({e}); everything before was read"),
                    );
                    return;
                }
            }
            if self.stop {
                return;
            }
        }
        self.ctx.integrity.complete = true;
    }

    /// Delivers one chunk's messages; on damage returns why and what was delivered per connection.
    fn chunk(
        &mut self,
        chunk: &rosbag::record_types::Chunk<'_>,
        pos: u64,
        sink: &mut Sink<'_>,
    ) -> Result<(), (String, BTreeMap<u32, u64>)> {
        let mut got: BTreeMap<u32, u64> = BTreeMap::new();
        for rec in chunk.messages() {
            match rec {
                Ok(MessageRecord::Connection(c)) => {
                    let max = self.limits.max_channels;
                    if !self.announced.contains_key(&c.id) && self.announced.len() as u64 >= max {
                        self.diags.push(DiagnosticKind::LimitExceeded, Some(c.topic), None, format!("connection {} is one more than limits.max_channels allows ({max}); its messages are not read", c.id));
                        continue;
                    }
                    if !self.announced.contains_key(&c.id) {
                        let info = self.known.get(&c.id).cloned().unwrap_or_else(|| connection_info(&c));
                        let wanted = self.selection.wants(&info.topic);
                        self.announced.insert(c.id, info);
                        if wanted
                            && let Some(info) = self.announced.get(&c.id)
                            && sink(SourceEvent::Channel(info)).is_break()
                        {
                            self.stop = true;
                            return Ok(());
                        }
                    }
                }
                Ok(MessageRecord::MessageData(m)) => {
                    *got.entry(m.conn_id).or_default() += 1;
                    if !self.announced.contains_key(&m.conn_id)
                        && let Some(info) = self.known.get(&m.conn_id)
                    {
                        self.announced.insert(m.conn_id, info.clone());
                        if self.selection.wants(&info.topic) && sink(SourceEvent::Channel(info)).is_break() {
                            self.stop = true;
                            return Ok(());
                        }
                    }
                    let Some(info) = self.announced.get(&m.conn_id) else {
                        self.diags.push(
                            DiagnosticKind::Corrupt,
                            None,
                            TimeNs::from_u64(m.time),
                            format!("message on undefined connection {}", m.conn_id),
                        );
                        continue;
                    };
                    if !self.selection.wants(&info.topic) {
                        continue;
                    }
                    let Some(log_time) = TimeNs::from_u64(m.time) else { continue };
                    let msg = RawMessage { channel_id: m.conn_id, log_time, publish_time: None, data: m.data };
                    if sink(SourceEvent::Message(msg)).is_break() {
                        self.stop = true;
                        return Ok(());
                    }
                }
                Err(e) => return Err((format!("chunk at offset {pos}: damaged record inside ({e})"), got)),
            }
        }
        Ok(())
    }
}
