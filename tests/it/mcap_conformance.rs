//! MCAP conformance: the reader reproduces every record of the conformance suite's expected
//! outputs (`../shared/data/mcap-conformance`) from the suite's own input files
//! (`../shared/data/mcap-conformance-inputs`, byte-identical to upstream). Variants with chunk
//! indexes are also read through the index, in log-time order.

use crate::common::shared_data;
use alc_core::Diagnostics;
use alc_ingest::mcap_records::Record;
use alc_ingest::{Log, Selection, SourceEvent, walk_mcap_records};
use serde_json::{Value as J, json};
use std::collections::{BTreeMap, BTreeSet};
use std::ops::ControlFlow;
use std::path::PathBuf;

fn s(v: impl ToString) -> J {
    J::String(v.to_string())
}

fn bytes(b: &[u8]) -> J {
    J::Array(b.iter().map(s).collect())
}

fn map<K: ToString, V: std::fmt::Display>(m: &BTreeMap<K, V>) -> J {
    J::Object(m.iter().map(|(k, v)| (k.to_string(), s(v))).collect())
}

/// A record as the conformance JSON writes it: fields sorted by name, numbers as strings.
fn record_json(r: &Record<'_>) -> Option<J> {
    let (ty, fields): (&str, Vec<(&str, J)>) = match r {
        Record::Header(h) => ("Header", vec![("library", s(&h.library)), ("profile", s(&h.profile))]),
        Record::Footer(f) => (
            "Footer",
            vec![
                ("summary_crc", s(f.summary_crc)),
                ("summary_offset_start", s(f.summary_offset_start)),
                ("summary_start", s(f.summary_start)),
            ],
        ),
        Record::Schema { header, data } => (
            "Schema",
            vec![
                ("data", bytes(data)),
                ("encoding", s(&header.encoding)),
                ("id", s(header.id)),
                ("name", s(&header.name)),
            ],
        ),
        Record::Channel(c) => (
            "Channel",
            vec![
                ("id", s(c.id)),
                ("message_encoding", s(&c.message_encoding)),
                ("metadata", map(&c.metadata)),
                ("schema_id", s(c.schema_id)),
                ("topic", s(&c.topic)),
            ],
        ),
        Record::Message { header, data } => (
            "Message",
            vec![
                ("channel_id", s(header.channel_id)),
                ("data", bytes(data)),
                ("log_time", s(header.log_time)),
                ("publish_time", s(header.publish_time)),
                ("sequence", s(header.sequence)),
            ],
        ),
        Record::ChunkIndex(c) => (
            "ChunkIndex",
            vec![
                ("chunk_length", s(c.chunk_length)),
                ("chunk_start_offset", s(c.chunk_start_offset)),
                ("compressed_size", s(c.compressed_size)),
                ("compression", s(&c.compression)),
                ("message_end_time", s(c.message_end_time)),
                ("message_index_length", s(c.message_index_length)),
                ("message_index_offsets", map(&c.message_index_offsets)),
                ("message_start_time", s(c.message_start_time)),
                ("uncompressed_size", s(c.uncompressed_size)),
            ],
        ),
        Record::Attachment { header, data, .. } => (
            "Attachment",
            vec![
                ("create_time", s(header.create_time)),
                ("data", bytes(data)),
                ("log_time", s(header.log_time)),
                ("media_type", s(&header.media_type)),
                ("name", s(&header.name)),
            ],
        ),
        Record::AttachmentIndex(a) => (
            "AttachmentIndex",
            vec![
                ("create_time", s(a.create_time)),
                ("data_size", s(a.data_size)),
                ("length", s(a.length)),
                ("log_time", s(a.log_time)),
                ("media_type", s(&a.media_type)),
                ("name", s(&a.name)),
                ("offset", s(a.offset)),
            ],
        ),
        Record::Statistics(st) => (
            "Statistics",
            vec![
                ("attachment_count", s(st.attachment_count)),
                ("channel_count", s(st.channel_count)),
                ("channel_message_counts", map(&st.channel_message_counts)),
                ("chunk_count", s(st.chunk_count)),
                ("message_count", s(st.message_count)),
                ("message_end_time", s(st.message_end_time)),
                ("message_start_time", s(st.message_start_time)),
                ("metadata_count", s(st.metadata_count)),
                ("schema_count", s(st.schema_count)),
            ],
        ),
        Record::Metadata(m) => ("Metadata", vec![("metadata", map(&m.metadata)), ("name", s(&m.name))]),
        Record::MetadataIndex(m) => {
            ("MetadataIndex", vec![("length", s(m.length)), ("name", s(&m.name)), ("offset", s(m.offset))])
        }
        Record::SummaryOffset(o) => (
            "SummaryOffset",
            vec![
                ("group_length", s(o.group_length)),
                ("group_opcode", s(o.group_opcode)),
                ("group_start", s(o.group_start)),
            ],
        ),
        Record::DataEnd(d) => ("DataEnd", vec![("data_section_crc", s(d.data_section_crc))]),
        Record::MessageIndex(_) | Record::Chunk { .. } | Record::Unknown { .. } => return None,
    };
    Some(json!({"type": ty, "fields": fields.into_iter().map(|(k, v)| json!([k, v])).collect::<Vec<_>>()}))
}

/// Every case: the official input `<Case>/<name>.mcap` and its expected output
/// `<Case>/<name>.json`.
fn cases() -> Vec<(PathBuf, J)> {
    let expected_dir = shared_data().join("mcap-conformance");
    let inputs = shared_data().join("mcap-conformance-inputs");
    let mut out = Vec::new();
    for case in std::fs::read_dir(&expected_dir).expect("conformance dir") {
        let case = case.expect("entry").path();
        if !case.is_dir() {
            continue;
        }
        let name = case.file_name().expect("name").to_owned();
        for f in std::fs::read_dir(&case).expect("case dir") {
            let f = f.expect("entry").path();
            let expected: J = serde_json::from_str(&std::fs::read_to_string(&f).expect("read")).expect("json");
            let input = inputs.join(&name).join(f.with_extension("mcap").file_name().expect("name"));
            assert!(input.is_file(), "{} has no input {}", f.display(), input.display());
            out.push((input, expected));
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn streamed_reader_reproduces_every_record() {
    let cases = cases();
    assert_eq!(cases.len(), 416, "every conformance variant");
    for (mcap, expected) in &cases {
        let mut diags = Diagnostics::default();
        let mut got = Vec::new();
        let ctx = walk_mcap_records(mcap, &alc_core::Limits::DEFAULT, &mut diags, &mut |r| got.extend(record_json(r)))
            .unwrap_or_else(|e| panic!("{}: {e}", mcap.display()));
        assert!(!diags.has_damage(), "{}: {:?}", mcap.display(), diags.entries());
        assert!(ctx.integrity.complete, "{}", mcap.display());
        let want = expected["records"].as_array().expect("records");
        assert_eq!(got.len(), want.len(), "{}: record count", mcap.display());
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert_eq!(g, w, "{} record {i}", mcap.display());
        }
    }
}

#[test]
fn indexed_reader_yields_the_messages_in_log_time_order() {
    let cases = cases();
    let mut indexed = 0;
    for (mcap, expected) in &cases {
        let features: BTreeSet<&str> = expected["meta"]["variant"]["features"]
            .as_array()
            .expect("features")
            .iter()
            .filter_map(J::as_str)
            .collect();
        if !features.contains("chx") {
            continue;
        }
        let records = expected["records"].as_array().expect("records");
        let field = |r: &J, name: &str| {
            r["fields"].as_array().expect("fields").iter().find(|f| f[0] == name).map(|f| f[1].clone()).expect("field")
        };
        let mut want: Vec<(u64, u64)> = records
            .iter()
            .filter(|r| r["type"] == "Message")
            .map(|r| {
                (
                    field(r, "log_time").as_str().expect("s").parse().expect("n"),
                    field(r, "sequence").as_str().expect("s").parse().expect("n"),
                )
            })
            .collect();
        // Through the index (summary with channel records: `rch`) messages come in log-time
        // order; without channels in the summary the reader falls back to file order.
        let through_index = features.contains("rch");
        if through_index {
            want.sort_by_key(|(t, _)| *t);
        }
        let topics: BTreeSet<String> = records
            .iter()
            .filter(|r| r["type"] == "Channel")
            .map(|r| field(r, "topic").as_str().expect("topic").to_owned())
            .collect();
        let mut log = Log::open(mcap, &alc_core::Limits::DEFAULT).expect("opens");
        let mut diags = Diagnostics::default();
        let mut got = Vec::new();
        let ctx = log
            .read_raw(&Selection::Topics(topics), &mut diags, &mut |ev| {
                if let SourceEvent::Message(m) = ev {
                    got.push(m.log_time.0 as u64);
                }
                ControlFlow::Continue(())
            })
            .expect("reads");
        assert_eq!(ctx.integrity.index_used, through_index, "{}", mcap.display());
        assert!(!diags.has_damage(), "{}: {:?}", mcap.display(), diags.entries());
        assert_eq!(got, want.iter().map(|(t, _)| *t).collect::<Vec<_>>(), "{}", mcap.display());
        indexed += usize::from(through_index);
    }
    assert!(indexed > 50, "{indexed} indexed variants");
}
