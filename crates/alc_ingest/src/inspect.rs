//! `inspect`: what a log contains, read completely.

use crate::IngestError;
use crate::channels::Channels;
use crate::log::Log;
use crate::profile::{MatchedBy, TopicMap};
use crate::source::{Integrity, LogFormat, MetadataRecord, Selection, SourceEvent};
use alc_core::{Diagnostic, Diagnostics, Limits, StreamKind, TimeNs};
use serde::Serialize;
use std::ops::ControlFlow;
use std::path::Path;

/// The `inspect --json` document.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct InspectReport {
    pub format: LogFormat,
    pub path: String,
    /// The path's bytes in base64, present only when the path is not UTF-8 (then `path` shows
    /// each invalid sequence as U+FFFD).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_base64: Option<String>,
    pub size_bytes: u64,
    /// The clock of every time in this report.
    pub clock: &'static str,
    pub start_time_ns: Option<TimeNs>,
    pub end_time_ns: Option<TimeNs>,
    pub message_count: u64,
    pub writer: Option<String>,
    pub topics: Vec<TopicSummary>,
    pub streams: Vec<StreamInfo>,
    pub integrity: Integrity,
    pub metadata: Vec<MetadataRecord>,
    pub diagnostics: Vec<Diagnostic>,
}

#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct TopicSummary {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub message_encoding: String,
    pub schema_encoding: String,
    pub count: u64,
    /// Messages that decoded with the channel's (or the built-in) schema.
    pub decoded: u64,
    pub first_time_ns: Option<TimeNs>,
    pub last_time_ns: Option<TimeNs>,
}

#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct StreamInfo {
    pub stream: StreamKind,
    pub topic: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub matched_by: MatchedBy,
    pub count: u64,
    /// Valid records (decoded, mapped and within sane bounds).
    pub valid: u64,
}

/// Reads every message of a log, decoding all of them, and summarises what it holds.
pub fn inspect(path: &Path, topics: &TopicMap, limits: &Limits) -> Result<InspectReport, IngestError> {
    let mut log = Log::open(path, limits)?;
    let mut diags = Diagnostics::default();
    let mut channels = Channels::new(topics.clone(), TimeNs(TimeNs::NS_PER_S / 2), *limits);
    let known = log.known_channels();
    if !known.is_empty() {
        let (resolved, notes) = topics.resolve(&known);
        for n in notes {
            diags.push(alc_core::DiagnosticKind::Note, None, None, n);
        }
        channels.preassign(&resolved);
        for ch in &known {
            channels.on_channel(ch);
        }
    }
    let mut total = 0u64;
    let mut decode_diags = Diagnostics::default();
    let ctx = log.read_raw(&Selection::All, &mut diags, &mut |ev| {
        match ev {
            SourceEvent::Channel(info) => channels.on_channel(info),
            SourceEvent::Message(msg) => {
                total += 1;
                if channels.observe(&msg, &mut decode_diags)
                    && let Some(value) = channels.decode(&msg, &mut decode_diags)
                    && channels.stream_of(msg.channel_id).is_some()
                {
                    channels.map(msg.channel_id, msg.log_time, &value, &mut decode_diags);
                }
            }
        }
        ControlFlow::Continue(())
    })?;
    diags.extend(decode_diags);
    let mut topics_out: Vec<TopicSummary> = Vec::new();
    let mut streams = Vec::new();
    for ch in channels.channels.values() {
        if let Some(existing) = topics_out.iter_mut().find(|t| t.name == ch.info.topic) {
            // Several connections on one topic (ROS 1): merge.
            existing.count += ch.count;
            existing.decoded += ch.decoded;
            existing.first_time_ns = min_opt(existing.first_time_ns, ch.first_time);
            existing.last_time_ns = existing.last_time_ns.max(ch.last_time);
        } else {
            topics_out.push(TopicSummary {
                name: ch.info.topic.clone(),
                type_name: ch.info.type_name.clone(),
                message_encoding: ch.info.message_encoding.clone(),
                schema_encoding: ch.info.schema_encoding.clone(),
                count: ch.count,
                decoded: ch.decoded,
                first_time_ns: ch.first_time,
                last_time_ns: ch.last_time,
            });
        }
        if let Some((stream, matched_by)) = ch.stream {
            streams.push(StreamInfo {
                stream,
                topic: ch.info.topic.clone(),
                type_name: ch.info.type_name.clone(),
                matched_by,
                count: ch.count,
                valid: ch.records,
            });
        }
    }
    topics_out.sort_by(|a, b| a.name.cmp(&b.name));
    streams.sort_by_key(|s| s.stream);
    let start = topics_out.iter().filter_map(|t| t.first_time_ns).min();
    let end = topics_out.iter().filter_map(|t| t.last_time_ns).max();
    Ok(InspectReport {
        format: log.format(),
        path: alc_core::lossless::display(path),
        path_base64: alc_core::lossless::path_base64(path),
        size_bytes: log.size_bytes(),
        clock: "log_time",
        start_time_ns: start,
        end_time_ns: end,
        message_count: total,
        writer: ctx.writer,
        topics: topics_out,
        streams,
        integrity: ctx.integrity,
        metadata: ctx.metadata,
        diagnostics: diags.entries(),
    })
}

fn min_opt(a: Option<TimeNs>, b: Option<TimeNs>) -> Option<TimeNs> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, None) => a,
        (None, b) => b,
    }
}
