//! What every container reader produces: channels, raw messages, integrity facts.

use crate::IngestError;
use alc_core::{DiagnosticKind, Diagnostics, TimeNs};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::ops::ControlFlow;

/// The container format of a log: the name of its entry in the format registry
/// ([`crate::format`]), as reports write it (`mcap`, `ros1-bag`, `ros2-bag`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct LogFormat(&'static str);

impl LogFormat {
    pub(crate) const fn of(name: &'static str) -> LogFormat {
        LogFormat(name)
    }

    pub fn name(self) -> &'static str {
        self.0
    }
}

impl Serialize for LogFormat {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0)
    }
}

impl<'de> Deserialize<'de> for LogFormat {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        crate::format::by_name(&name).map(|f| LogFormat(f.name())).ok_or_else(|| {
            serde::de::Error::custom(format!("`{name}` is not a log format ({})", crate::format::names().join(", ")))
        })
    }
}

impl JsonSchema for LogFormat {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "LogFormat".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": "The container format of a log.",
            "type": "string",
            "enum": crate::format::names(),
        })
    }
}

/// A channel (MCAP channel, ROS 1 connection, rosbag2 topic) with its schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Unique within one log.
    pub id: u32,
    pub topic: String,
    /// Schema or message type name as the file spells it.
    pub type_name: String,
    /// `json`, `cdr`, `ros1`, ...
    pub message_encoding: String,
    /// `jsonschema`, `ros2msg`, `ros1msg`, or empty when there is no schema.
    pub schema_encoding: String,
    pub schema: Vec<u8>,
    pub metadata: BTreeMap<String, String>,
}

/// One message as stored, not yet decoded.
#[derive(Debug, Clone, Copy)]
pub struct RawMessage<'a> {
    pub channel_id: u32,
    /// Container receive time (MCAP `log_time`, bag record time).
    pub log_time: TimeNs,
    /// MCAP `publish_time`, when the format has one.
    pub publish_time: Option<TimeNs>,
    pub data: &'a [u8],
}

/// What a reader hands to its sink, in file (or index) order. A channel is always announced
/// before its first message.
#[derive(Debug)]
pub enum SourceEvent<'a> {
    Channel(&'a ChannelInfo),
    Message(RawMessage<'a>),
}

/// Which channels a read needs. Readers with an index skip the rest without reading them.
#[derive(Debug, Clone, Default)]
pub enum Selection {
    #[default]
    All,
    Topics(BTreeSet<String>),
}

impl Selection {
    pub fn wants(&self, topic: &str) -> bool {
        match self {
            Selection::All => true,
            Selection::Topics(t) => t.contains(topic),
        }
    }
}

/// The state of one checksum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CrcStatus {
    Verified,
    /// The format allows a CRC here but the file stores 0 (none computed).
    Absent,
    Mismatched,
    /// The file has no such section (no summary, truncated before it, or the format has none).
    #[default]
    NotPresent,
    /// Present but not checked in this read (e.g. an indexed read skips the data section).
    NotChecked,
}

/// Integrity facts gathered while reading.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Integrity {
    /// Whether the format carries checksums at all (MCAP does; ROS bags do not).
    pub format_has_checksums: bool,
    pub chunks: u64,
    pub chunk_crc_verified: u64,
    pub chunk_crc_absent: u64,
    pub chunk_crc_mismatched: u64,
    /// Chunks that could not be decompressed or parsed.
    pub chunks_unreadable: u64,
    /// Chunks not read because the index showed they hold no selected channel.
    pub chunks_skipped_by_index: u64,
    /// Uncompressed chunks of which only the selected channels' messages were read, at the
    /// offsets of their message index (their CRC cannot be checked that way).
    pub chunks_read_via_message_index: u64,
    /// CRCs present but not checked because the chunk was read through its message index.
    pub chunk_crc_not_checked: u64,
    /// Bytes of chunks not read thanks to the index.
    pub bytes_skipped_by_index: u64,
    pub data_section_crc: CrcStatus,
    pub summary_crc: CrcStatus,
    /// Whether the summary/index was used to plan the read.
    pub index_used: bool,
    /// Whether the reader reached the end of the log without structural damage.
    pub complete: bool,
}

/// A name/value metadata record (MCAP Metadata; bag metadata).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct MetadataRecord {
    pub name: String,
    pub entries: BTreeMap<String, String>,
}

/// Everything a read learned besides the messages.
#[derive(Debug, Clone, Default)]
pub struct ReadContext {
    pub integrity: Integrity,
    pub metadata: Vec<MetadataRecord>,
    /// Channels not read (not selected and skipped through the index), with their message
    /// count from the index when it has one.
    pub skipped: BTreeMap<String, Option<u64>>,
    /// The container library/profile that wrote the file, when known.
    pub writer: Option<String>,
}

/// The sink every reader pushes into.
pub type Sink<'s> = dyn FnMut(SourceEvent<'_>) -> ControlFlow<()> + 's;

/// A container reader.
pub(crate) trait Source: Send {
    /// Channels known before reading (from a summary, index or metadata file).
    fn known_channels(&self) -> Vec<ChannelInfo>;
    /// Reads the selected channels, pushing events into `sink` until the end or until the sink
    /// breaks. Damage goes into `diags`; an `Err` only when nothing can be read.
    fn read(
        &mut self,
        selection: &Selection,
        ctx: &mut ReadContext,
        diags: &mut Diagnostics,
        sink: &mut Sink<'_>,
    ) -> Result<(), IngestError>;
}

/// Reads until `buf` is full or the input ends; the bytes read.
pub(crate) fn read_up_to<R: std::io::Read + ?Sized>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Why part of a log is not read: a claim over a resource limit, or damage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Refusal {
    Limit(String),
    Damage(String),
}

impl Refusal {
    /// The diagnostic kind it is reported as, and its text.
    pub(crate) fn diagnostic(self) -> (DiagnosticKind, String) {
        match self {
            Refusal::Limit(why) => (DiagnosticKind::LimitExceeded, why),
            Refusal::Damage(why) => (DiagnosticKind::Corrupt, why),
        }
    }
}
