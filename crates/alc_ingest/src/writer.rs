//! Writing canonical MCAP logs: one channel per topic, `json` (with the generated JSON Schema)
//! or `cdr` (with the concatenated `ros2msg` definition), zstd chunks, metadata records for
//! provenance. Output is deterministic: the same records give the same bytes.

use crate::catalog::{ros2_registry, ros2msg_definition};
use crate::encode::{encode_cdr, encode_json, record_value, type_name};
use crate::jsonschema::json_schema;
use crate::msgdef::StructLayout;
use crate::{IngestError, ReadError};
use alc_core::{StreamRecord, TimeNs};
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The message encoding of a written log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum WireEncoding {
    /// JSON messages with JSON Schemas (what Foxglove reads natively).
    #[default]
    Json,
    /// CDR messages with ROS 2 `.msg` schemas.
    Cdr,
}

impl WireEncoding {
    pub fn name(self) -> &'static str {
        match self {
            WireEncoding::Json => "json",
            WireEncoding::Cdr => "cdr",
        }
    }
}

struct Channel {
    id: u16,
    layout: Arc<StructLayout>,
    sequence: u32,
    wire: WireEncoding,
}

/// An MCAP log being written.
pub struct LogWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    encoding: WireEncoding,
    channels: BTreeMap<String, Channel>,
    schemas: BTreeMap<(&'static str, &'static str), u16>,
}

impl std::fmt::Debug for LogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogWriter").field("path", &self.path).field("encoding", &self.encoding).finish_non_exhaustive()
    }
}

fn write_err(path: &Path, source: impl Into<ReadError>) -> IngestError {
    IngestError::Write { path: path.to_owned(), source: source.into() }
}

fn mcap_err(what: &'static str) -> impl FnOnce(mcap::McapError) -> ReadError {
    ReadError::library(what)
}

impl LogWriter {
    pub fn create(path: &Path, encoding: WireEncoding) -> Result<LogWriter, IngestError> {
        let file = File::create(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
        let profile = if encoding == WireEncoding::Cdr { "ros2" } else { "" };
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile(profile)
            .library(concat!("alc-forensics/", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(1 << 20))
            .create(BufWriter::new(file))
            .map_err(|e| write_err(path, mcap_err("cannot start the MCAP file")(e)))?;
        Ok(LogWriter { path: path.to_owned(), writer, encoding, channels: BTreeMap::new(), schemas: BTreeMap::new() })
    }

    fn channel(&mut self, topic: &str, ty: &'static str, wire: WireEncoding) -> Result<&mut Channel, IngestError> {
        if !self.channels.contains_key(topic) {
            let layout = ros2_registry()
                .compile(ty, None)
                .map_err(|e| write_err(&self.path, ReadError::library(format!("no layout for `{ty}`"))(e)))?;
            let schema_id = match self.schemas.get(&(ty, wire.name())) {
                Some(&id) => id,
                None => {
                    let (encoding, data) = match wire {
                        WireEncoding::Json => (
                            "jsonschema",
                            serde_json::to_vec_pretty(&json_schema(ty).unwrap_or_default()).map_err(|e| {
                                write_err(&self.path, ReadError::library("cannot write the JSON Schema")(e))
                            })?,
                        ),
                        WireEncoding::Cdr => ("ros2msg", ros2msg_definition(ty).unwrap_or_default().into_bytes()),
                    };
                    let id = self
                        .writer
                        .add_schema(ty, encoding, &data)
                        .map_err(|e| write_err(&self.path, mcap_err("cannot add a schema")(e)))?;
                    self.schemas.insert((ty, wire.name()), id);
                    id
                }
            };
            let id = self
                .writer
                .add_channel(schema_id, topic, wire.name(), &BTreeMap::new())
                .map_err(|e| write_err(&self.path, mcap_err("cannot add a channel")(e)))?;
            self.channels.insert(topic.to_owned(), Channel { id, layout, sequence: 0, wire });
        }
        Ok(self.channels.get_mut(topic).expect("inserted above"))
    }

    /// Writes one record on `topic` at `log_time` (publish time = the record's header stamp).
    /// Camera frames and camera info are always CDR-encoded: JSON would write each JPEG byte as
    /// a decimal number, about four times the size.
    pub fn write(&mut self, topic: &str, log_time: TimeNs, record: &StreamRecord) -> Result<(), IngestError> {
        let ty = type_name(record);
        let value =
            record_value(record).ok_or_else(|| write_err(&self.path, format!("{ty} records cannot be written")))?;
        let wire = if matches!(record, StreamRecord::Image(_) | StreamRecord::CameraInfo(_)) {
            WireEncoding::Cdr
        } else {
            self.encoding
        };
        let path = self.path.clone();
        let publish = record.header().stamp;
        let ch = self.channel(topic, ty, wire)?;
        let data = match ch.wire {
            WireEncoding::Json => encode_json(&value),
            WireEncoding::Cdr => encode_cdr(&ch.layout, &value),
        }
        .map_err(|e| write_err(&path, ReadError::library(format!("cannot encode a message on `{topic}`"))(e)))?;
        let header = MessageHeader {
            channel_id: ch.id,
            sequence: ch.sequence,
            log_time: u64::try_from(log_time.0).map_err(|_| write_err(&path, "negative log time"))?,
            publish_time: u64::try_from(publish.0).unwrap_or(0),
        };
        ch.sequence += 1;
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| write_err(&path, mcap_err("cannot write a message")(e)))
    }

    /// Writes a metadata record (e.g. provenance).
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<(), IngestError> {
        self.writer
            .write_metadata(&Metadata { name: name.to_owned(), metadata: entries })
            .map_err(|e| write_err(&self.path, mcap_err("cannot write a metadata record")(e)))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), IngestError> {
        self.writer.finish().map_err(|e| write_err(&self.path, mcap_err("cannot finish the MCAP file")(e)))?;
        Ok(())
    }
}

/// An MCAP writer for copies and annotations: channels copied from another log (same topic,
/// schema, encodings and metadata; messages byte for byte) beside JSON channels of one's own,
/// metadata records and attachments.
pub struct RawWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<(String, String, Vec<u8>), u16>,
    sequences: BTreeMap<u16, u32>,
}

impl RawWriter {
    /// A writer whose zstd compression runs on `compression_threads` helper threads (0: in the
    /// writing thread). The messages are the same for any count, the compressed bytes are not
    /// (zstd's multi-threaded frames differ from its single-threaded ones): a caller that needs
    /// the same bytes everywhere uses one fixed count.
    pub fn create(path: &Path, compression_threads: u32) -> Result<RawWriter, IngestError> {
        let file = File::create(path).map_err(|source| IngestError::Open { path: path.to_owned(), source })?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(compression_threads)
            .library(concat!("alc-forensics/", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(1 << 20))
            .create(BufWriter::new(file))
            .map_err(|e| write_err(path, mcap_err("cannot start the MCAP file")(e)))?;
        Ok(RawWriter { path: path.to_owned(), writer, schemas: BTreeMap::new(), sequences: BTreeMap::new() })
    }

    fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16, IngestError> {
        if encoding.is_empty() && data.is_empty() {
            return Ok(0);
        }
        let key = (name.to_owned(), encoding.to_owned(), data.to_vec());
        if let Some(&id) = self.schemas.get(&key) {
            return Ok(id);
        }
        let id = self
            .writer
            .add_schema(name, encoding, data)
            .map_err(|e| write_err(&self.path, mcap_err("cannot add a schema")(e)))?;
        self.schemas.insert(key, id);
        Ok(id)
    }

    /// A channel like `info` (a channel of the log being copied); returns its id here.
    pub fn copy_channel(&mut self, info: &crate::ChannelInfo) -> Result<u16, IngestError> {
        let schema = self.schema(&info.type_name, &info.schema_encoding, &info.schema)?;
        self.writer
            .add_channel(schema, &info.topic, &info.message_encoding, &info.metadata)
            .map_err(|e| write_err(&self.path, mcap_err("cannot add a channel")(e)))
    }

    /// A JSON channel with a JSON Schema.
    pub fn json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &serde_json::Value,
    ) -> Result<u16, IngestError> {
        let data = serde_json::to_vec(schema)
            .map_err(|e| write_err(&self.path, ReadError::library("cannot write the JSON Schema")(e)))?;
        let id = self.schema(schema_name, "jsonschema", &data)?;
        self.writer
            .add_channel(id, topic, "json", &BTreeMap::new())
            .map_err(|e| write_err(&self.path, mcap_err("cannot add a channel")(e)))
    }

    /// Writes one message's bytes as they are.
    pub fn write_raw(
        &mut self,
        channel: u16,
        log_time: TimeNs,
        publish_time: TimeNs,
        data: &[u8],
    ) -> Result<(), IngestError> {
        let seq = self.sequences.entry(channel).or_default();
        let header = MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: u64::try_from(log_time.0).map_err(|_| write_err(&self.path, "negative log time"))?,
            publish_time: u64::try_from(publish_time.0).map_err(|_| write_err(&self.path, "negative publish time"))?,
        };
        *seq += 1;
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| write_err(&self.path, mcap_err("cannot write a message")(e)))
    }

    /// Writes a JSON message.
    pub fn write_json(
        &mut self,
        channel: u16,
        log_time: TimeNs,
        value: &impl serde::Serialize,
    ) -> Result<(), IngestError> {
        let data = serde_json::to_vec(value)
            .map_err(|e| write_err(&self.path, ReadError::library("cannot encode a JSON message")(e)))?;
        self.write_raw(channel, log_time, log_time, &data)
    }

    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<(), IngestError> {
        self.writer
            .write_metadata(&Metadata { name: name.to_owned(), metadata: entries })
            .map_err(|e| write_err(&self.path, mcap_err("cannot write a metadata record")(e)))
    }

    /// Attaches a file's bytes (`log_time` and create time both `at`).
    pub fn attach(&mut self, name: &str, media_type: &str, at: TimeNs, data: &[u8]) -> Result<(), IngestError> {
        let t = u64::try_from(at.0).unwrap_or(0);
        let a = mcap::Attachment {
            log_time: t,
            create_time: t,
            name: name.to_owned(),
            media_type: media_type.to_owned(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.writer.attach(&a).map_err(|e| write_err(&self.path, mcap_err("cannot write an attachment")(e)))
    }

    pub fn finish(mut self) -> Result<(), IngestError> {
        self.writer.finish().map_err(|e| write_err(&self.path, mcap_err("cannot finish the MCAP file")(e)))?;
        Ok(())
    }
}

impl std::fmt::Debug for RawWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawWriter").field("path", &self.path).finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_messages_do_not_depend_on_the_compression_threads() {
        let dir = tempfile::tempdir().expect("tempdir");
        let write = |threads: u32, name: &str| {
            let path = dir.path().join(format!("{name}.mcap"));
            let mut w = RawWriter::create(&path, threads).expect("creates");
            let schema = serde_json::json!({"type": "object"});
            let ch = w.json_channel("/t", "T", &schema).expect("channel");
            // ~6 MB over several 1 MB chunks, compressible but not trivially.
            for i in 0..6000u32 {
                let v: Vec<u32> =
                    (0..250u32).map(|k| (i.wrapping_mul(2_654_435_761) ^ k.wrapping_mul(40_503)) % 1000).collect();
                w.write_json(ch, TimeNs(i64::from(i) * 50_000_000), &v).expect("writes");
            }
            w.finish().expect("finishes");
            std::fs::read(&path).expect("reads")
        };
        let messages = |bytes: &[u8]| -> Vec<(u64, Vec<u8>)> {
            mcap::MessageStream::new(bytes)
                .expect("an MCAP")
                .map(|m| m.map(|m| (m.log_time, m.data.into_owned())).expect("decodes"))
                .collect()
        };
        let inline = write(0, "inline");
        assert!(inline.len() > 1 << 20);
        let one = write(1, "one");
        assert_eq!(messages(&inline).len(), 6000);
        assert!(messages(&inline) == messages(&one) && messages(&one) == messages(&write(2, "two")));
        // A fixed count writes the same bytes every time.
        assert!(one == write(1, "again"));
    }
}
