//! MCAP reader: a streaming linear read of the whole file, or an indexed read that uses the
//! summary's chunk indexes to load only the chunks holding the selected channels.
//!
//! Both modes keep memory bounded (one chunk, or the chunks overlapping in time, at once), count
//! chunk CRCs as verified / absent (stored as 0) / mismatched, and turn damage into diagnostics:
//! a damaged chunk costs its own messages (counted from the message index when there is one),
//! never the rest of the file.

use crate::source::{
    ChannelInfo, CrcStatus, MetadataRecord, RawMessage, ReadContext, Refusal, Selection, Sink, Source, SourceEvent,
    read_up_to,
};
use crate::{IngestError, ReadError};
use alc_core::{DiagnosticKind, Diagnostics, Limits, TimeNs};
use mcap::McapError;
use mcap::records::{ChunkHeader, ChunkIndex, Record, Statistics, op};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

/// The MCAP magic bytes.
pub const MAGIC: &[u8] = mcap::MAGIC;

/// MCAP in the format registry: recognised by its magic.
pub(crate) struct Mcap;
pub(crate) static MCAP: Mcap = Mcap;

impl crate::format::Format for Mcap {
    fn name(&self) -> &'static str {
        "mcap"
    }

    fn sniff(&self, input: &crate::format::Input<'_>) -> crate::format::Sniff {
        if input.dir { crate::format::Sniff::No } else { crate::format::magic(input.head, MAGIC) }
    }

    fn open(&self, path: &Path, limits: &Limits) -> Result<Box<dyn crate::source::Source>, IngestError> {
        Ok(Box::new(McapSource::open(path, limits)?))
    }

    fn limits(&self) -> &'static [&'static str] {
        &["max_record_bytes", "max_decompressed_bytes", "max_compression_ratio", "max_summary_bytes", "max_channels"]
    }

    fn fuzz(&self) -> &'static [crate::format::FuzzEntry] {
        &[crate::format::FuzzEntry {
            target: "mcap",
            input: crate::format::FuzzInput::File("in.mcap"),
            full_read: true,
        }]
    }
}
const READ_SIZE: usize = 1 << 20;

#[derive(Debug, Clone)]
struct SchemaInfo {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

/// The parsed summary section.
#[derive(Debug, Clone, Default)]
struct Summary {
    schemas: BTreeMap<u16, SchemaInfo>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    statistics: Option<Statistics>,
    chunk_indexes: Vec<ChunkIndex>,
    metadata_indexes: Vec<mcap::records::MetadataIndex>,
}

/// An opened MCAP file (also used for the `.mcap` files of a ROS 2 bag).
pub(crate) struct McapSource {
    path: PathBuf,
    size: u64,
    summary: Option<Summary>,
    summary_crc: CrcStatus,
    /// Why the summary could not be used, reported at read time.
    summary_problem: Option<(DiagnosticKind, String)>,
    limits: Limits,
}

impl McapSource {
    pub fn open(path: &Path, limits: &Limits) -> Result<McapSource, IngestError> {
        let mut file = File::open(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
        let size = file.metadata().map_err(|e| IngestError::io(path, e))?.len();
        let mut magic = [0u8; 8];
        let n = read_up_to(&mut file, &mut magic).map_err(|e| IngestError::io(path, e))?;
        if n == 0 {
            return Err(IngestError::Empty { path: path.to_owned() });
        }
        if magic[..n] != MAGIC[..n] || n < MAGIC.len() {
            return Err(IngestError::NotALog { path: path.to_owned(), why: "no MCAP magic".into() });
        }
        let mut src = McapSource {
            path: path.to_owned(),
            size,
            summary: None,
            summary_crc: CrcStatus::NotPresent,
            summary_problem: None,
            limits: *limits,
        };
        match read_summary(&mut file, size, limits) {
            Ok(Some((summary, crc))) => {
                src.summary_crc = crc;
                if crc == CrcStatus::Mismatched {
                    src.summary_problem = Some((
                        DiagnosticKind::CrcMismatch,
                        "summary section CRC mismatch; the index is not used".into(),
                    ));
                } else {
                    src.summary = Some(summary);
                }
            }
            Ok(None) => {}
            Err(why) => {
                src.summary_problem = Some((
                    DiagnosticKind::Corrupt,
                    format!("bad summary section ({}); the index is not used", alc_core::error_chain(&why)),
                ));
            }
        }
        Ok(src)
    }

    fn channel_info(summary_schemas: &BTreeMap<u16, SchemaInfo>, ch: &mcap::records::Channel) -> ChannelInfo {
        let schema = summary_schemas.get(&ch.schema_id);
        ChannelInfo {
            id: u32::from(ch.id),
            topic: ch.topic.clone(),
            type_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
            message_encoding: ch.message_encoding.clone(),
            schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
            schema: schema.map(|s| s.data.clone()).unwrap_or_default(),
            metadata: ch.metadata.clone(),
        }
    }

    fn indexed_plan(&self, selection: &Selection) -> Option<&Summary> {
        let Selection::Topics(_) = selection else { return None };
        let summary = self.summary.as_ref()?;
        if summary.chunk_indexes.is_empty() || summary.channels.is_empty() {
            return None; // without channel records in the summary, topics cannot be planned
        }
        let all_known = summary
            .chunk_indexes
            .iter()
            .flat_map(|c| c.message_index_offsets.keys())
            .all(|id| summary.channels.contains_key(id));
        if !all_known {
            return None;
        }
        if let Some(stats) = &summary.statistics
            && stats.chunk_count as usize != summary.chunk_indexes.len()
        {
            return None;
        }
        Some(summary)
    }

    fn read_metadata_from_index(
        &self,
        file: &mut File,
        summary: &Summary,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
    ) {
        for idx in &summary.metadata_indexes {
            match read_record_at(file, self.size, idx.offset, Some(idx.length), &self.limits) {
                Ok((op::METADATA, body)) => match parse_record(op::METADATA, &body) {
                    Ok(Record::Metadata(m)) => ctx.metadata.push(MetadataRecord { name: m.name, entries: m.metadata }),
                    _ => diags.push(
                        DiagnosticKind::Corrupt,
                        None,
                        None,
                        format!("metadata record `{}` at offset {} does not parse", idx.name, idx.offset),
                    ),
                },
                Ok((opcode, _)) => diags.push(
                    DiagnosticKind::Corrupt,
                    None,
                    None,
                    format!("metadata index `{}` points to a record with opcode {opcode:#04x}", idx.name),
                ),
                Err(why) => diags.push(
                    DiagnosticKind::Corrupt,
                    None,
                    None,
                    format!("metadata index `{}`: {}", idx.name, alc_core::error_chain(&why)),
                ),
            }
        }
    }
}

impl Source for McapSource {
    fn known_channels(&self) -> Vec<ChannelInfo> {
        self.summary
            .as_ref()
            .map(|s| s.channels.values().map(|c| Self::channel_info(&s.schemas, c)).collect())
            .unwrap_or_default()
    }

    fn read(
        &mut self,
        selection: &Selection,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> Result<(), IngestError> {
        ctx.integrity.format_has_checksums = true;
        ctx.integrity.summary_crc = self.summary_crc;
        if let Some((kind, msg)) = &self.summary_problem {
            diags.push(*kind, None, None, msg.clone());
        }
        let mut file =
            File::open(&self.path).map_err(|source| IngestError::Open { path: self.path.clone(), source })?;
        if let Some(summary) = self.indexed_plan(selection) {
            ctx.integrity.index_used = true;
            ctx.integrity.data_section_crc = CrcStatus::NotChecked;
            self.read_metadata_from_index(&mut file, summary, ctx, diags);
            let mut reader = IndexedRead {
                file: &mut file,
                size: self.size,
                summary,
                ctx,
                diags,
                lost: BTreeMap::new(),
                limits: self.limits,
            };
            return reader.run(selection, sink).map_err(|e| IngestError::io(&self.path, e));
        }
        let mut state = LinearState::new(selection, self.size, self.limits);
        state.run(&mut file, ctx, diags, sink).map_err(|e| IngestError::io(&self.path, e))
    }
}

/// Walks every record of an MCAP file in file order with chunks flattened: the records inside a
/// chunk are visited in its place, as the MCAP conformance suite's streamed reader does. This is
/// the same reader `inspect` and the stream reader use. Damage ends the walk with a diagnostic.
pub fn walk_mcap_records(
    path: &Path,
    limits: &Limits,
    diags: &mut Diagnostics,
    visit: &mut dyn FnMut(&Record<'_>),
) -> Result<ReadContext, IngestError> {
    let src = McapSource::open(path, limits)?;
    let mut file = File::open(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
    let selection = Selection::All;
    let mut state = LinearState::new(&selection, src.size, src.limits);
    state.observer = Some(visit);
    let mut ctx = ReadContext::default();
    state.run(&mut file, &mut ctx, diags, &mut |_| ControlFlow::Continue(())).map_err(|e| IngestError::io(path, e))?;
    Ok(ctx)
}

/// `mcap::parse_record`, with the one layout it does not check first: an attachment whose body
/// ends before its CRC (the crate slices `body[header_len..len - 4]` unchecked; found by the
/// fuzz campaign, docs/reliability.md).
fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, McapError> {
    if opcode == op::ATTACHMENT {
        // log_time, create_time, name, media_type, data_len, then the data and a 4-byte CRC.
        let u32_at = |p: usize| body.get(p..p + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize);
        let name_len = u32_at(16).ok_or(McapError::UnexpectedEof)?;
        let media_at = 20usize.checked_add(name_len).ok_or(McapError::UnexpectedEof)?;
        let media_len = u32_at(media_at).ok_or(McapError::UnexpectedEof)?;
        let header_len =
            media_at.checked_add(4 + media_len).and_then(|p| p.checked_add(8)).ok_or(McapError::UnexpectedEof)?;
        if body.len() < header_len.saturating_add(4) {
            return Err(McapError::UnexpectedEof);
        }
    }
    mcap::parse_record(opcode, body)
}

/// Reads one record (opcode, body) at `offset`; `length` is the whole record's length when
/// known (indexes store it).
fn read_record_at(
    file: &mut File,
    size: u64,
    offset: u64,
    length: Option<u64>,
    limits: &Limits,
) -> Result<(u8, Vec<u8>), ReadError> {
    if offset.checked_add(9).is_none_or(|end| end > size) {
        return Err(format!("offset {offset} is past the end of the file ({size} bytes)").into());
    }
    file.seek(SeekFrom::Start(offset)).map_err(ReadError::io("cannot seek to the record"))?;
    let mut head = [0u8; 9];
    file.read_exact(&mut head).map_err(ReadError::io("cannot read the record header"))?;
    let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
    if let Some(total) = length
        && total != len.saturating_add(9)
    {
        return Err(format!("index says {total} bytes, record says {}", len.saturating_add(9)).into());
    }
    if offset.saturating_add(9).saturating_add(len) > size {
        return Err(format!("record at offset {offset} ({len} bytes) runs past the end of the file").into());
    }
    let max = limits.max_record_bytes;
    if len > max {
        return Err(
            format!("record at offset {offset} claims {len} bytes; limits.max_record_bytes allows {max}").into()
        );
    }
    let mut body = vec![0u8; usize::try_from(len).map_err(|_| ReadError::from("record too large"))?];
    file.read_exact(&mut body).map_err(ReadError::io("cannot read the record"))?;
    Ok((head[0], body))
}

/// Locates the footer (allowing padded footer records) and parses the summary section.
fn read_summary(file: &mut File, size: u64, limits: &Limits) -> Result<Option<(Summary, CrcStatus)>, ReadError> {
    const MIN_TAIL: u64 = 9 + 20 + 8;
    if size < 8 + MIN_TAIL {
        return Ok(None);
    }
    let tail_len = size.min(8 + 9 + 64 + 8) - 8;
    let mut tail = vec![0u8; tail_len as usize];
    file.seek(SeekFrom::Start(size - tail_len)).map_err(ReadError::io("cannot seek to the footer"))?;
    file.read_exact(&mut tail).map_err(ReadError::io("cannot read the footer"))?;
    if &tail[tail.len() - 8..] != MAGIC {
        return Ok(None); // truncated or unfinished: no footer to trust
    }
    // The footer record ends right before the end magic; its body is 20 bytes, or more when a
    // writer pads records.
    let body_end = tail.len() - 8;
    let footer_start = (20..=body_end.saturating_sub(9))
        .map(|body_len| body_end - body_len - 9)
        .find(|&start| {
            tail[start] == op::FOOTER
                && u64::from_le_bytes(tail[start + 1..start + 9].try_into().expect("8 bytes"))
                    == (body_end - start - 9) as u64
        })
        .ok_or_else(|| ReadError::from("no footer record before the end magic"))?;
    let f = &tail[footer_start + 9..];
    let summary_start = u64::from_le_bytes(f[0..8].try_into().expect("8"));
    let summary_crc = u32::from_le_bytes(f[16..20].try_into().expect("4"));
    let footer_offset = size - tail_len + footer_start as u64;
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start < 8 || summary_start > footer_offset {
        return Err(format!("summary start {summary_start} is outside the file's summary area").into());
    }
    if footer_offset - summary_start > limits.max_summary_bytes {
        return Err(format!(
            "the summary at offset {summary_start} is {} bytes; limits.max_summary_bytes allows {}",
            footer_offset - summary_start,
            limits.max_summary_bytes
        )
        .into());
    }
    let mut bytes = vec![0u8; (footer_offset - summary_start) as usize];
    file.seek(SeekFrom::Start(summary_start)).map_err(ReadError::io("cannot seek to the summary"))?;
    file.read_exact(&mut bytes).map_err(ReadError::io("cannot read the summary"))?;
    let crc = if summary_crc == 0 {
        CrcStatus::Absent
    } else {
        let mut h = crc32fast::Hasher::new();
        h.update(&bytes);
        h.update(&tail[footer_start..footer_start + 9 + 16]);
        if h.finalize() == summary_crc { CrcStatus::Verified } else { CrcStatus::Mismatched }
    };
    let mut summary = Summary::default();
    let mut pos = 0usize;
    while pos < bytes.len() {
        if bytes.len() - pos < 9 {
            return Err(format!("summary ends inside a record header at offset {}", summary_start + pos as u64).into());
        }
        let opcode = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().expect("8"));
        let end =
            (pos as u64 + 9).checked_add(len).filter(|&e| e <= bytes.len() as u64).ok_or_else(|| {
                format!("summary record at offset {} runs past the footer", summary_start + pos as u64)
            })? as usize;
        let body = &bytes[pos + 9..end];
        match parse_record(opcode, body).map_err(|e| format!("record at offset {}: {e}", summary_start + pos as u64))? {
            Record::Schema { .. } | Record::Channel(_)
                if summary.schemas.len().max(summary.channels.len()) as u64 >= limits.max_channels =>
            {
                return Err(format!(
                    "the summary defines more than limits.max_channels ({}) schemas or channels",
                    limits.max_channels
                )
                .into());
            }
            Record::Schema { header, data } => {
                summary.schemas.insert(
                    header.id,
                    SchemaInfo { name: header.name, encoding: header.encoding, data: data.into_owned() },
                );
            }
            Record::Channel(c) => {
                summary.channels.insert(c.id, c);
            }
            Record::Statistics(s) => summary.statistics = Some(s),
            Record::ChunkIndex(c) => summary.chunk_indexes.push(c),
            Record::MetadataIndex(m) => summary.metadata_indexes.push(m),
            _ => {}
        }
        pos = end;
    }
    Ok(Some((summary, crc)))
}

/// Messages delivered per channel by the last chunk that failed, waiting for the message
/// indexes that follow it to say how many were lost.
struct PendingLoss {
    chunk_offset: u64,
    delivered: BTreeMap<u16, u64>,
    index_seen: bool,
}

/// State of a linear read.
struct LinearState<'s> {
    selection: &'s Selection,
    size: u64,
    schemas: BTreeMap<u16, SchemaInfo>,
    channels: BTreeMap<u16, ChannelInfo>,
    offset: u64,
    crc: crc32fast::Hasher,
    after_data_end: bool,
    pending_loss: Option<PendingLoss>,
    stop: bool,
    limits: Limits,
    /// Sees every record in file order, chunks flattened (the conformance view).
    observer: Option<&'s mut dyn FnMut(&Record<'_>)>,
}

impl<'s> LinearState<'s> {
    fn new(selection: &'s Selection, size: u64, limits: Limits) -> Self {
        LinearState {
            selection,
            size,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            offset: 0,
            crc: crc32fast::Hasher::new(),
            after_data_end: false,
            pending_loss: None,
            stop: false,
            limits,
            observer: None,
        }
    }

    fn run(
        &mut self,
        file: &mut File,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> std::io::Result<()> {
        file.seek(SeekFrom::Start(0))?;
        // A record may not claim more than the file holds, nor more than the limit allows.
        let limit = usize::try_from(self.size.min(self.limits.max_record_bytes)).unwrap_or(usize::MAX);
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default().with_emit_chunks(true).with_record_length_limit(limit),
        );
        let mut started = false;
        while let Some(event) = reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    // Reads of up to READ_SIZE, but no bigger than what is left of the file
                    // (the buffer is zeroed first: a small log must not pay for 1 MiB each time).
                    let left = usize::try_from(self.size.saturating_sub(file.stream_position()?)).unwrap_or(usize::MAX);
                    let buf = reader.insert(need.max(READ_SIZE.min(left)));
                    let n = read_up_to(file, buf)?;
                    reader.notify_read(n);
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    if !started {
                        started = true;
                        self.crc.update(MAGIC);
                        self.offset = MAGIC.len() as u64;
                    }
                    let rec_offset = self.offset;
                    self.offset += 9 + data.len() as u64;
                    if opcode == op::DATA_END {
                        self.data_end(data, ctx, diags);
                    }
                    if !self.after_data_end {
                        self.crc.update(&[opcode]);
                        self.crc.update(&(data.len() as u64).to_le_bytes());
                        self.crc.update(data);
                    }
                    if opcode != op::MESSAGE_INDEX {
                        self.flush_loss(diags);
                    }
                    self.record(opcode, data, rec_offset, ctx, diags, sink);
                    if self.stop {
                        return Ok(());
                    }
                }
                Err(err) => {
                    self.flush_loss(diags);
                    self.damage(err, diags);
                    if started {
                        self.salvage_cut_chunk(file, ctx, diags, sink)?;
                    }
                    return Ok(());
                }
            }
        }
        self.flush_loss(diags);
        ctx.integrity.complete = true;
        Ok(())
    }

    fn damage(&self, err: McapError, diags: &mut Diagnostics) {
        let at = self.offset;
        match err {
            McapError::UnexpectedEof => diags.push(
                DiagnosticKind::Truncated,
                None,
                None,
                format!("file ends inside a record after byte {at} (file size {}); everything before was read", self.size),
            ),
            McapError::RecordTooLarge { opcode, len } if len <= self.size.saturating_sub(at + 9) => diags.push(
                DiagnosticKind::LimitExceeded,
                None,
                None,
                format!("record with opcode {opcode:#04x} at byte {at} claims {len} bytes; limits.max_record_bytes allows {}; reading stopped there", self.limits.max_record_bytes),
            ),
            McapError::RecordTooLarge { opcode, len } => diags.push(
                DiagnosticKind::Truncated,
                None,
                None,
                format!("record with opcode {opcode:#04x} at byte {at} claims {len} bytes but the file ends first ({} bytes): truncated, or the length is corrupt; everything before was read", self.size),
            ),
            McapError::BadMagic if at == 0 => diags.push(DiagnosticKind::Corrupt, None, None, "bad start magic"),
            McapError::BadMagic => diags.push(DiagnosticKind::Corrupt, None, None, format!("bad end magic after byte {at}")),
            other => diags.push(DiagnosticKind::Corrupt, None, None, format!("unreadable record at byte {at}: {other}; reading stopped there")),
        }
    }

    fn data_end(&mut self, body: &[u8], ctx: &mut ReadContext, diags: &mut Diagnostics) {
        let stored = body.get(..4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
        let computed = self.crc.clone().finalize();
        ctx.integrity.data_section_crc = match stored {
            None => {
                diags.push(DiagnosticKind::Corrupt, None, None, "DataEnd record too short");
                CrcStatus::NotChecked
            }
            Some(0) => CrcStatus::Absent,
            Some(s) if s == computed => CrcStatus::Verified,
            Some(s) => {
                diags.push(
                    DiagnosticKind::CrcMismatch,
                    None,
                    None,
                    format!("data section CRC mismatch (stored {s:08x}, computed {computed:08x})"),
                );
                CrcStatus::Mismatched
            }
        };
        self.after_data_end = true;
    }

    fn flush_loss(&mut self, diags: &mut Diagnostics) {
        if let Some(loss) = self.pending_loss.take()
            && !loss.index_seen
        {
            diags.push(
                    DiagnosticKind::Lost,
                    None,
                    None,
                    format!("messages of the damaged chunk at offset {} after the first {} were lost (no message index to count them)", loss.chunk_offset, loss.delivered.values().sum::<u64>()),
                );
        }
    }

    fn record(
        &mut self,
        opcode: u8,
        body: &[u8],
        offset: u64,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) {
        if self.after_data_end && self.observer.is_none() {
            return; // the summary repeats what the data section held
        }
        let record = match parse_record(opcode, body) {
            Ok(r) => r,
            Err(e) => {
                if opcode == op::CHUNK {
                    ctx.integrity.chunks += 1;
                    ctx.integrity.chunks_unreadable += 1;
                    self.pending_loss =
                        Some(PendingLoss { chunk_offset: offset, delivered: BTreeMap::new(), index_seen: false });
                }
                diags.push(
                    DiagnosticKind::Corrupt,
                    None,
                    None,
                    format!("record with opcode {opcode:#04x} at offset {offset} does not parse: {e}"),
                );
                return;
            }
        };
        if let Some(observe) = self.observer.as_mut() {
            if !matches!(record, Record::Chunk { .. }) {
                observe(&record);
            }
            if self.after_data_end {
                return;
            }
        }
        match record {
            Record::Chunk { header, data } => self.chunk(&header, &data, offset, ctx, diags, sink),
            Record::MessageIndex(idx) => self.message_index(&idx, diags),
            Record::Header(h) => ctx.writer = Some(format!("{} (profile `{}`)", h.library, h.profile)),
            Record::Metadata(m) => ctx.metadata.push(MetadataRecord { name: m.name, entries: m.metadata }),
            other => self.inner_record(other, offset, diags, sink, None),
        }
    }

    /// Schema, channel and message records, at top level or inside a chunk.
    fn inner_record(
        &mut self,
        record: Record<'_>,
        offset: u64,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
        delivered: Option<&mut BTreeMap<u16, u64>>,
    ) {
        match record {
            Record::Schema { header, data } => {
                let max = self.limits.max_channels;
                if self.schemas.len() as u64 >= max && !self.schemas.contains_key(&header.id) {
                    diags.push(DiagnosticKind::LimitExceeded, None, None, format!("schema {} (`{}`) at offset {offset} is one more than limits.max_channels allows ({max}); channels using it have no schema", header.id, header.name));
                    return;
                }
                self.schemas.entry(header.id).or_insert(SchemaInfo {
                    name: header.name,
                    encoding: header.encoding,
                    data: data.into_owned(),
                });
            }
            Record::Channel(c) => self.channel(c, diags, sink),
            Record::Message { header, data } => {
                let Some(info) = self.channels.get(&header.channel_id) else {
                    diags.push(
                        DiagnosticKind::Corrupt,
                        None,
                        TimeNs::from_u64(header.log_time),
                        format!("message at offset {offset} on undefined channel {}", header.channel_id),
                    );
                    return;
                };
                if let Some(d) = delivered {
                    *d.entry(header.channel_id).or_default() += 1;
                }
                if !self.selection.wants(&info.topic) {
                    return;
                }
                let Some(log_time) = TimeNs::from_u64(header.log_time) else {
                    diags.push(
                        DiagnosticKind::InvalidValue,
                        Some(&info.topic),
                        None,
                        format!("log time {} is beyond year 2262", header.log_time),
                    );
                    return;
                };
                let msg = RawMessage {
                    channel_id: info.id,
                    log_time,
                    publish_time: TimeNs::from_u64(header.publish_time),
                    data: &data,
                };
                if sink(SourceEvent::Message(msg)).is_break() {
                    self.stop = true;
                }
            }
            Record::Chunk { .. } | Record::MessageIndex(_) => {
                diags.push(
                    DiagnosticKind::Corrupt,
                    None,
                    None,
                    format!("chunk or message index nested inside the chunk at offset {offset}"),
                );
            }
            // Attachments, indexes, statistics, private records: nothing to deliver.
            _ => {}
        }
    }

    fn channel(&mut self, c: mcap::records::Channel, diags: &mut Diagnostics, sink: &mut Sink<'_>) {
        if let Some(existing) = self.channels.get(&c.id) {
            if existing.topic != c.topic || existing.message_encoding != c.message_encoding {
                diags.push(
                    DiagnosticKind::Corrupt,
                    Some(&c.topic),
                    None,
                    format!("channel {} redefined with different content", c.id),
                );
            }
            return;
        }
        let max = self.limits.max_channels;
        if self.channels.len() as u64 >= max {
            diags.push(
                DiagnosticKind::LimitExceeded,
                Some(&c.topic),
                None,
                format!(
                    "channel {} is one more than limits.max_channels allows ({max}); its messages are not read",
                    c.id
                ),
            );
            return;
        }
        if c.schema_id != 0 && !self.schemas.contains_key(&c.schema_id) {
            diags.push(
                DiagnosticKind::UnknownSchema,
                Some(&c.topic),
                None,
                format!("channel {} references schema {} which is not defined before it", c.id, c.schema_id),
            );
        }
        let info = McapSource::channel_info(&self.schemas, &c);
        let announce = self.selection.wants(&info.topic);
        let id = c.id;
        self.channels.insert(id, info);
        if announce
            && let Some(info) = self.channels.get(&id)
            && sink(SourceEvent::Channel(info)).is_break()
        {
            self.stop = true;
        }
    }

    fn chunk(
        &mut self,
        header: &ChunkHeader,
        compressed: &[u8],
        offset: u64,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) {
        ctx.integrity.chunks += 1;
        let mut delivered = BTreeMap::new();
        let limits = self.limits;
        let outcome = for_each_chunk_record(header, compressed, &limits, |rec| {
            if let Some(observe) = self.observer.as_mut() {
                observe(&rec);
            }
            self.inner_record(rec, offset, diags, sink, Some(&mut delivered));
            if self.stop { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
        });
        let start_time = TimeNs::from_u64(header.message_start_time);
        if let ChunkFate::Damaged = account_chunk(header, outcome, offset, start_time, ctx, diags) {
            self.pending_loss = Some(PendingLoss { chunk_offset: offset, delivered, index_seen: false });
        }
    }

    /// The file ends inside the record at `self.offset`. When that record is a chunk, the
    /// records of its readable part are recovered: the compressed stream is decoded as far as
    /// it goes and every complete record in it is delivered.
    fn salvage_cut_chunk(
        &mut self,
        file: &mut File,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> std::io::Result<()> {
        let at = self.offset;
        file.seek(SeekFrom::Start(at))?;
        let mut rest = Vec::new();
        file.take(self.size.saturating_sub(at).min(self.limits.max_record_bytes)).read_to_end(&mut rest)?;
        if rest.first() != Some(&op::CHUNK) {
            return Ok(());
        }
        let Some((header, data)) = parse_cut_chunk(&rest[9.min(rest.len())..]) else {
            return Ok(());
        };
        ctx.integrity.chunks += 1;
        ctx.integrity.chunks_unreadable += 1;
        let records = decompress_prefix(&header, data, &self.limits);
        let mut delivered = BTreeMap::new();
        let mut pos = 0usize;
        while let Some(head) = records.get(pos..pos + 9) {
            let opcode = head[0];
            let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
            let Some(end) = (pos as u64 + 9).checked_add(len).filter(|&e| e <= records.len() as u64) else { break };
            let Ok(record) = parse_record(opcode, &records[pos + 9..end as usize]) else { break };
            if let Some(observe) = self.observer.as_mut() {
                observe(&record);
            }
            self.inner_record(record, at, diags, sink, Some(&mut delivered));
            pos = end as usize;
            if self.stop {
                break;
            }
        }
        let n: u64 = delivered.values().sum();
        let t = TimeNs::from_u64(header.message_start_time);
        diags.push(
            DiagnosticKind::Lost,
            None,
            t,
            format!(
                "the file ends inside the chunk at offset {at}: {n} messages recovered from its first {} of {} uncompressed bytes; the messages after the cut are lost (no message index to count them)",
                pos, header.uncompressed_size
            ),
        );
        Ok(())
    }

    fn message_index(&mut self, idx: &mcap::records::MessageIndex, diags: &mut Diagnostics) {
        let Some(loss) = self.pending_loss.as_mut() else { return };
        loss.index_seen = true;
        let got = loss.delivered.get(&idx.channel_id).copied().unwrap_or(0);
        let lost = (idx.records.len() as u64).saturating_sub(got);
        if lost > 0 {
            let topic = self.channels.get(&idx.channel_id).map(|c| c.topic.clone());
            let t = idx.records.first().and_then(|e| TimeNs::from_u64(e.log_time));
            diags.push_n(
                DiagnosticKind::Lost,
                topic.as_deref(),
                t,
                format!("messages lost with the damaged chunk at offset {}", loss.chunk_offset),
                lost,
            );
        }
    }
}

/// The result of iterating a chunk's records.
enum ChunkOutcome {
    Ok,
    Stopped,
    CrcMismatch {
        saved: u32,
        calculated: u32,
    },
    Failed(String),
    /// The chunk's claims exceed a resource limit; it was not decompressed.
    OverLimit(String),
}

enum ChunkFate {
    Intact,
    Damaged,
}

/// The header of a chunk record cut short by the end of the file, and the part of its
/// compressed records that is there.
fn parse_cut_chunk(body: &[u8]) -> Option<(ChunkHeader, &[u8])> {
    let u64_at = |p: usize| body.get(p..p + 8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    let message_start_time = u64_at(0)?;
    let message_end_time = u64_at(8)?;
    let uncompressed_size = u64_at(16)?;
    let uncompressed_crc = u32::from_le_bytes(body.get(24..28)?.try_into().ok()?);
    let clen = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?) as usize;
    let compression = std::str::from_utf8(body.get(32..32 + clen)?).ok()?.to_owned();
    let compressed_size = u64_at(32 + clen)?;
    let data = body.get(40 + clen..)?;
    let data = &data[..data.len().min(usize::try_from(compressed_size).unwrap_or(usize::MAX))];
    Some((
        ChunkHeader {
            message_start_time,
            message_end_time,
            uncompressed_size,
            uncompressed_crc,
            compression,
            compressed_size,
        },
        data,
    ))
}

/// As much of a cut chunk's records as its compressed prefix yields (bounded by the claimed
/// size and `limits.max_decompressed_bytes`).
fn decompress_prefix(header: &ChunkHeader, data: &[u8], limits: &Limits) -> Vec<u8> {
    let cap = header.uncompressed_size.min(limits.max_decompressed_bytes);
    let mut out = Vec::new();
    let drain = |r: &mut dyn Read, out: &mut Vec<u8>| {
        let mut buf = [0u8; 16 * 1024];
        while (out.len() as u64) < cap {
            match r.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => out.extend_from_slice(&buf[..n]),
            }
        }
    };
    match header.compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            if let Ok(mut d) = zstd::stream::read::Decoder::new(data) {
                drain(&mut d, &mut out);
            }
        }
        "lz4" => {
            if let Ok(mut d) = lz4::Decoder::new(data) {
                drain(&mut d, &mut out);
            }
        }
        _ => {}
    }
    out.truncate(usize::try_from(cap).unwrap_or(usize::MAX));
    out
}

/// Decompresses a chunk's records, checking the claimed size against the limits before
/// allocating.
fn decompress_chunk<'a>(
    header: &ChunkHeader,
    compressed: &'a [u8],
    limits: &Limits,
) -> Result<std::borrow::Cow<'a, [u8]>, Refusal> {
    let size = header.uncompressed_size;
    if !header.compression.is_empty() {
        limits
            .check_decompression(compressed.len() as u64, size, limits.max_decompressed_bytes, "max_decompressed_bytes")
            .map_err(Refusal::Limit)?;
    }
    let size = usize::try_from(size).map_err(|_| Refusal::Damage(format!("claims {size} uncompressed bytes")))?;
    let out = decompress_checked(header, compressed, size).map_err(Refusal::Damage)?;
    Ok(out)
}

fn decompress_checked<'a>(
    header: &ChunkHeader,
    compressed: &'a [u8],
    size: usize,
) -> Result<std::borrow::Cow<'a, [u8]>, String> {
    let out = match header.compression.as_str() {
        "" => {
            if compressed.len() != size {
                return Err(format!("uncompressed chunk holds {} bytes but claims {size}", compressed.len()));
            }
            return Ok(std::borrow::Cow::Borrowed(compressed));
        }
        "zstd" => zstd::bulk::decompress(compressed, size).map_err(|e| format!("zstd: {e}"))?,
        "lz4" => {
            let mut out = Vec::with_capacity(size);
            let decoder = lz4::Decoder::new(compressed).map_err(|e| format!("lz4: {e}"))?;
            decoder.take(size as u64 + 1).read_to_end(&mut out).map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("unsupported chunk compression `{other}`")),
    };
    if out.len() != size {
        return Err(format!("decompresses to {} bytes but claims {size}", out.len()));
    }
    Ok(std::borrow::Cow::Owned(out))
}

/// Decompresses a chunk, verifies its CRC and hands every record inside to `f`.
fn for_each_chunk_record(
    header: &ChunkHeader,
    compressed: &[u8],
    limits: &Limits,
    mut f: impl FnMut(Record<'_>) -> ControlFlow<()>,
) -> ChunkOutcome {
    let records = match decompress_chunk(header, compressed, limits) {
        Ok(r) => r,
        Err(Refusal::Limit(why)) => return ChunkOutcome::OverLimit(why),
        Err(Refusal::Damage(why)) => return ChunkOutcome::Failed(why),
    };
    let crc = match header.uncompressed_crc {
        0 => None,
        saved => Some((saved, crc32fast::hash(&records))),
    };
    let mut pos = 0usize;
    while pos < records.len() {
        let Some(head) = records.get(pos..pos + 9) else {
            return ChunkOutcome::Failed(format!("record header cut off at byte {pos} of the chunk"));
        };
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        let end = (pos as u64 + 9).checked_add(len).filter(|&e| e <= records.len() as u64);
        let Some(end) = end else {
            return ChunkOutcome::Failed(format!("record at byte {pos} claims {len} bytes, past the end of the chunk"));
        };
        let record = match parse_record(opcode, &records[pos + 9..end as usize]) {
            Ok(r) => r,
            Err(e) => {
                return ChunkOutcome::Failed(format!(
                    "record at byte {pos} (opcode {opcode:#04x}) does not parse: {e}"
                ));
            }
        };
        if f(record).is_break() {
            return ChunkOutcome::Stopped;
        }
        pos = end as usize;
    }
    match crc {
        Some((saved, calculated)) if saved != calculated => ChunkOutcome::CrcMismatch { saved, calculated },
        _ => ChunkOutcome::Ok,
    }
}

fn account_chunk(
    header: &ChunkHeader,
    outcome: ChunkOutcome,
    offset: u64,
    t: Option<TimeNs>,
    ctx: &mut ReadContext,
    diags: &mut Diagnostics,
) -> ChunkFate {
    let compression = if header.compression.is_empty() { "uncompressed" } else { header.compression.as_str() };
    if header.uncompressed_crc == 0 {
        ctx.integrity.chunk_crc_absent += 1;
        diags.push(
            DiagnosticKind::CrcAbsent,
            None,
            t,
            format!("chunk at offset {offset} ({compression}) stores CRC 0: its content cannot be verified"),
        );
    }
    match outcome {
        ChunkOutcome::Ok | ChunkOutcome::Stopped => {
            if header.uncompressed_crc != 0 {
                ctx.integrity.chunk_crc_verified += 1;
            }
            ChunkFate::Intact
        }
        ChunkOutcome::CrcMismatch { saved, calculated } => {
            ctx.integrity.chunk_crc_mismatched += 1;
            diags.push(DiagnosticKind::CrcMismatch, None, t, format!("chunk at offset {offset} ({compression}): CRC mismatch (stored {saved:08x}, computed {calculated:08x}); its messages were read but may be corrupt"));
            ChunkFate::Intact
        }
        ChunkOutcome::OverLimit(why) => {
            ctx.integrity.chunks_unreadable += 1;
            diags.push(
                DiagnosticKind::LimitExceeded,
                None,
                t,
                format!("chunk at offset {offset} ({compression}) not read: it {why}"),
            );
            ChunkFate::Damaged
        }
        ChunkOutcome::Failed(e) => {
            ctx.integrity.chunks_unreadable += 1;
            diags.push(
                DiagnosticKind::Corrupt,
                None,
                t,
                format!("chunk at offset {offset} ({compression}) is damaged: {e}"),
            );
            ChunkFate::Damaged
        }
    }
}

/// An indexed read: chunks holding selected channels, merged in log-time order.
struct IndexedRead<'a> {
    file: &'a mut File,
    size: u64,
    summary: &'a Summary,
    ctx: &'a mut ReadContext,
    diags: &'a mut Diagnostics,
    /// Messages per channel already reported lost with damaged chunks.
    lost: BTreeMap<u16, u64>,
    limits: Limits,
}

struct Pending {
    channel_id: u16,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

impl IndexedRead<'_> {
    fn run(&mut self, selection: &Selection, sink: &mut Sink<'_>) -> std::io::Result<()> {
        let wanted: BTreeMap<u16, ChannelInfo> = self
            .summary
            .channels
            .values()
            .filter(|c| selection.wants(&c.topic))
            .map(|c| (c.id, McapSource::channel_info(&self.summary.schemas, c)))
            .collect();
        for c in self.summary.channels.values().filter(|c| !wanted.contains_key(&c.id)) {
            let count = self.summary.statistics.as_ref().and_then(|s| s.channel_message_counts.get(&c.id).copied());
            self.ctx.skipped.insert(c.topic.clone(), count);
        }
        for info in wanted.values() {
            if sink(SourceEvent::Channel(info)).is_break() {
                return Ok(());
            }
        }
        let mut chunks: Vec<&ChunkIndex> = Vec::new();
        for idx in &self.summary.chunk_indexes {
            let needed = idx.message_index_offsets.is_empty()
                || idx.message_index_offsets.keys().any(|k| wanted.contains_key(k));
            if needed {
                chunks.push(idx);
            } else {
                self.ctx.integrity.chunks_skipped_by_index += 1;
                self.ctx.integrity.bytes_skipped_by_index += idx.chunk_length;
            }
        }
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        self.ctx.integrity.chunks = self.summary.chunk_indexes.len() as u64;

        let mut slab: Vec<Option<Pending>> = Vec::new();
        let mut heap: BinaryHeap<Reverse<(u64, usize)>> = BinaryHeap::new();
        let mut delivered: BTreeMap<u16, u64> = BTreeMap::new();
        let mut next = 0;
        loop {
            while next < chunks.len() && heap.peek().is_none_or(|Reverse((t, _))| chunks[next].message_start_time <= *t)
            {
                self.load_chunk(chunks[next], &wanted, &mut slab, &mut heap);
                next += 1;
            }
            let Some(Reverse((_, slot))) = heap.pop() else { break };
            let Some(p) = slab[slot].take() else { continue };
            let Some(info) = wanted.get(&p.channel_id) else { continue };
            *delivered.entry(p.channel_id).or_default() += 1;
            let Some(log_time) = TimeNs::from_u64(p.log_time) else {
                self.diags.push(
                    DiagnosticKind::InvalidValue,
                    Some(&info.topic),
                    None,
                    format!("log time {} is beyond year 2262", p.log_time),
                );
                continue;
            };
            let msg = RawMessage {
                channel_id: info.id,
                log_time,
                publish_time: TimeNs::from_u64(p.publish_time),
                data: &p.data,
            };
            if sink(SourceEvent::Message(msg)).is_break() {
                return Ok(());
            }
            if heap.is_empty() {
                slab.clear();
            }
        }
        self.check_counts(&wanted, &delivered);
        self.ctx.integrity.complete = true;
        Ok(())
    }

    /// Statistics say how many messages each channel has: any shortfall is reported.
    fn check_counts(&mut self, wanted: &BTreeMap<u16, ChannelInfo>, delivered: &BTreeMap<u16, u64>) {
        let Some(stats) = &self.summary.statistics else { return };
        for (id, info) in wanted {
            let expected = stats.channel_message_counts.get(id).copied().unwrap_or(0);
            let accounted = delivered.get(id).copied().unwrap_or(0) + self.lost.get(id).copied().unwrap_or(0);
            if expected > accounted {
                self.diags.push_n(
                    DiagnosticKind::Lost,
                    Some(&info.topic),
                    None,
                    "messages counted in the statistics were not found in the indexed chunks",
                    expected - accounted,
                );
            }
        }
    }

    fn load_chunk(
        &mut self,
        idx: &ChunkIndex,
        wanted: &BTreeMap<u16, ChannelInfo>,
        slab: &mut Vec<Option<Pending>>,
        heap: &mut BinaryHeap<Reverse<(u64, usize)>>,
    ) {
        let mixed = idx.message_index_offsets.keys().any(|k| !wanted.contains_key(k));
        if idx.compression.is_empty()
            && mixed
            && let Some(found) = self.read_through_message_index(idx, wanted)
        {
            for p in found {
                heap.push(Reverse((p.log_time, slab.len())));
                slab.push(Some(p));
            }
            return;
        }
        let offset = idx.chunk_start_offset;
        let t = TimeNs::from_u64(idx.message_start_time);
        let body = match read_record_at(self.file, self.size, offset, Some(idx.chunk_length), &self.limits) {
            Ok((op::CHUNK, body)) => body,
            Ok((other, _)) => {
                self.chunk_lost(
                    idx,
                    &BTreeMap::new(),
                    format!("chunk index points to a record with opcode {other:#04x} at offset {offset}"),
                );
                return;
            }
            Err(why) => {
                self.chunk_lost(
                    idx,
                    &BTreeMap::new(),
                    format!("chunk at offset {offset}: {}", alc_core::error_chain(&why)),
                );
                return;
            }
        };
        let (header, compressed) = match parse_record(op::CHUNK, &body) {
            Ok(Record::Chunk { header, data }) => (header, data),
            _ => {
                self.chunk_lost(idx, &BTreeMap::new(), format!("chunk at offset {offset}: header does not parse"));
                return;
            }
        };
        let mut delivered: BTreeMap<u16, u64> = BTreeMap::new();
        let limits = self.limits;
        let outcome = for_each_chunk_record(&header, &compressed, &limits, |rec| {
            if let Record::Message { header: mh, data } = rec {
                *delivered.entry(mh.channel_id).or_default() += 1;
                if wanted.contains_key(&mh.channel_id) {
                    heap.push(Reverse((mh.log_time, slab.len())));
                    slab.push(Some(Pending {
                        channel_id: mh.channel_id,
                        log_time: mh.log_time,
                        publish_time: mh.publish_time,
                        data: data.into_owned(),
                    }));
                }
            }
            ControlFlow::Continue(())
        });
        if let ChunkFate::Damaged = account_chunk(&header, outcome, offset, t, self.ctx, self.diags) {
            self.count_lost(idx, &delivered);
        }
    }

    /// Reads only the selected channels' messages of an uncompressed chunk, at the offsets its
    /// message index gives, skipping the other channels' bytes (e.g. camera frames) on disk.
    /// `None` when the index does not lead to valid messages; the caller then reads the whole
    /// chunk. The chunk's CRC cannot be checked this way.
    fn read_through_message_index(
        &mut self,
        idx: &ChunkIndex,
        wanted: &BTreeMap<u16, ChannelInfo>,
    ) -> Option<Vec<Pending>> {
        let data_start = idx.compressed_data_offset().ok()?;
        let data_len = idx.compressed_size;
        let mut head = [0u8; 9 + 8 + 8 + 8 + 4];
        self.file.seek(SeekFrom::Start(idx.chunk_start_offset)).ok()?;
        self.file.read_exact(&mut head).ok()?;
        if head[0] != op::CHUNK {
            return None;
        }
        let crc = u32::from_le_bytes(head[33..37].try_into().ok()?);
        let mut found = Vec::new();
        let mut bytes_read = 0u64;
        for (&channel, &mi_offset) in idx.message_index_offsets.iter().filter(|(c, _)| wanted.contains_key(c)) {
            let (opcode, body) = read_record_at(self.file, self.size, mi_offset, None, &self.limits).ok()?;
            let Ok(Record::MessageIndex(mi)) = parse_record(opcode, &body) else { return None };
            if mi.channel_id != channel {
                return None;
            }
            for entry in &mi.records {
                let at = data_start.checked_add(entry.offset)?;
                let (opcode, body) = read_record_at(self.file, self.size, at, None, &self.limits).ok()?;
                if entry.offset.saturating_add(9 + body.len() as u64) > data_len {
                    return None;
                }
                let Ok(Record::Message { header, data }) = parse_record(opcode, &body) else { return None };
                if header.channel_id != channel || header.log_time != entry.log_time {
                    return None;
                }
                bytes_read += 9 + body.len() as u64;
                found.push(Pending {
                    channel_id: channel,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                });
            }
        }
        let integrity = &mut self.ctx.integrity;
        integrity.chunks_read_via_message_index += 1;
        integrity.bytes_skipped_by_index += idx.chunk_length.saturating_sub(bytes_read);
        if crc == 0 {
            integrity.chunk_crc_absent += 1;
            self.diags.push(
                DiagnosticKind::CrcAbsent,
                None,
                TimeNs::from_u64(idx.message_start_time),
                format!(
                    "chunk at offset {} (uncompressed) stores CRC 0: its content cannot be verified",
                    idx.chunk_start_offset
                ),
            );
        } else {
            integrity.chunk_crc_not_checked += 1;
        }
        Some(found)
    }

    fn chunk_lost(&mut self, idx: &ChunkIndex, delivered: &BTreeMap<u16, u64>, why: String) {
        self.ctx.integrity.chunks_unreadable += 1;
        self.diags.push(DiagnosticKind::Corrupt, None, TimeNs::from_u64(idx.message_start_time), why);
        self.count_lost(idx, delivered);
    }

    /// Counts the messages of a damaged chunk from its message index records.
    fn count_lost(&mut self, idx: &ChunkIndex, delivered: &BTreeMap<u16, u64>) {
        for (&channel, &mi_offset) in &idx.message_index_offsets {
            let topic = self.summary.channels.get(&channel).map(|c| c.topic.clone());
            let total = match read_record_at(self.file, self.size, mi_offset, None, &self.limits) {
                Ok((op::MESSAGE_INDEX, body)) => match parse_record(op::MESSAGE_INDEX, &body) {
                    Ok(Record::MessageIndex(mi)) => mi.records.len() as u64,
                    _ => continue,
                },
                _ => continue,
            };
            let lost = total.saturating_sub(delivered.get(&channel).copied().unwrap_or(0));
            *self.lost.entry(channel).or_default() += lost;
            if lost > 0 {
                self.diags.push_n(
                    DiagnosticKind::Lost,
                    topic.as_deref(),
                    TimeNs::from_u64(idx.message_start_time),
                    format!("messages lost with the damaged chunk at offset {}", idx.chunk_start_offset),
                    lost,
                );
            }
        }
    }
}
