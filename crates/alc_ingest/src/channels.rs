//! Per-channel state shared by `inspect` and the stream reader: decoder, stream assignment,
//! counts, and the time checks (time going backwards, gaps).

use crate::decode::ChannelDecoder;
use crate::profile::{MatchedBy, TopicMap, map_record};
use crate::source::{ChannelInfo, RawMessage};
use crate::value::Value;
use alc_core::{DiagnosticKind, Diagnostics, Limits, StreamKind, StreamRecord, TimeNs};
use std::collections::BTreeMap;

/// Per-channel bookkeeping.
#[derive(Debug)]
pub(crate) struct ChannelState {
    pub info: ChannelInfo,
    pub decoder: ChannelDecoder,
    pub stream: Option<(StreamKind, MatchedBy)>,
    /// The profile (its index in the topic map) and layout the channel feeds its stream as,
    /// when a message profile recognised it.
    pub layout: Option<(usize, crate::profiles::Layout)>,
    pub count: u64,
    pub decoded: u64,
    pub records: u64,
    pub first_time: Option<TimeNs>,
    pub last_time: Option<TimeNs>,
    last_stamp: Option<TimeNs>,
    last_frame_id: Option<u64>,
    reported_schema: bool,
}

/// Decoding and checking, message by message.
#[derive(Debug)]
pub(crate) struct Channels {
    pub channels: BTreeMap<u32, ChannelState>,
    topics: TopicMap,
    preassigned: BTreeMap<String, (StreamKind, MatchedBy)>,
    taken: BTreeMap<StreamKind, String>,
    gap_threshold: TimeNs,
    /// What profile messages mapped so far give the ones after them (OpenPilot's `lateralPlan`
    /// needs vEgo).
    op_context: crate::profiles::MapContext,
    /// What a message may claim (JSON depth, array lengths), for the channel decoders.
    limits: Limits,
}

impl Channels {
    pub fn new(topics: TopicMap, gap_threshold: TimeNs, limits: Limits) -> Channels {
        Channels {
            limits,
            channels: BTreeMap::new(),
            topics,
            preassigned: BTreeMap::new(),
            taken: BTreeMap::new(),
            gap_threshold,
            op_context: Default::default(),
        }
    }

    /// Fixes stream assignments up front, from a complete channel list.
    pub fn preassign(&mut self, assignments: &BTreeMap<StreamKind, (String, MatchedBy)>) {
        for (kind, (topic, by)) in assignments {
            self.taken.insert(*kind, topic.clone());
            self.preassigned.insert(topic.clone(), (*kind, *by));
        }
    }

    pub fn on_channel(&mut self, info: &ChannelInfo) {
        if self.channels.contains_key(&info.id) {
            return;
        }
        let stream = match self.preassigned.get(&info.topic) {
            Some(&assigned) => Some(assigned),
            None => {
                let s = self.topics.classify(info, &self.taken).filter(|(kind, _)| !self.taken.contains_key(kind));
                if let Some((kind, _)) = s {
                    self.taken.insert(kind, info.topic.clone());
                }
                s
            }
        };
        let layout = self.topics.layout(info).filter(|(_, l)| stream.is_some_and(|(k, _)| k == l.stream));
        // A log that carries no definition of a type: a profile's, where it has one.
        let defined = match (info.schema.is_empty(), info.message_encoding.as_str()) {
            (true, "cdr") => self.topics.profiles().iter().find_map(|p| {
                p.definition(&info.type_name).map(|(enc, text)| ChannelInfo {
                    schema_encoding: enc.to_owned(),
                    schema: text.to_vec(),
                    ..info.clone()
                })
            }),
            _ => None,
        };
        let decoder = ChannelDecoder::new(defined.as_ref().unwrap_or(info), &self.limits);
        self.channels.insert(
            info.id,
            ChannelState {
                info: info.clone(),
                decoder,
                stream,
                layout,
                count: 0,
                decoded: 0,
                records: 0,
                first_time: None,
                last_time: None,
                last_stamp: None,
                last_frame_id: None,
                reported_schema: false,
            },
        );
    }

    /// Counts a message and runs the time checks. Returns whether the channel is known.
    pub fn observe(&mut self, msg: &RawMessage<'_>, diags: &mut Diagnostics) -> bool {
        let gap_threshold = self.gap_threshold;
        let Some(ch) = self.channels.get_mut(&msg.channel_id) else {
            diags.push(
                DiagnosticKind::Corrupt,
                None,
                Some(msg.log_time),
                format!("message on unannounced channel {}", msg.channel_id),
            );
            return false;
        };
        ch.count += 1;
        let t = msg.log_time;
        if let Some(last) = ch.last_time {
            if t < last {
                diags.push(
                    DiagnosticKind::TimeBackwards,
                    Some(&ch.info.topic),
                    Some(t),
                    format!("log time went back by {:.6} s", last.saturating_sub(t).as_secs_f64()),
                );
            } else if ch.stream.is_some() && t.saturating_sub(last) > gap_threshold {
                diags.push(
                    DiagnosticKind::Gap,
                    Some(&ch.info.topic),
                    Some(last),
                    format!(
                        "no message for {:.3} s (threshold {:.3} s)",
                        t.saturating_sub(last).as_secs_f64(),
                        gap_threshold.as_secs_f64()
                    ),
                );
            }
        }
        ch.first_time = Some(ch.first_time.map_or(t, |f| f.min(t)));
        ch.last_time = Some(ch.last_time.map_or(t, |l| l.max(t)));
        true
    }

    /// Decodes a message of a known channel; reports failures.
    pub fn decode(&mut self, msg: &RawMessage<'_>, diags: &mut Diagnostics) -> Option<Value> {
        let ch = self.channels.get_mut(&msg.channel_id)?;
        if !ch.reported_schema {
            ch.reported_schema = true;
            if let Some(problem) = ch.decoder.schema_problem() {
                let suffix = if ch.decoder.usable() { "; the built-in definition is used" } else { "" };
                diags.push(problem.kind, Some(&ch.info.topic), Some(msg.log_time), format!("{}{suffix}", problem.what));
            }
        }
        if !ch.decoder.usable() {
            diags.push(
                DiagnosticKind::Undecodable,
                Some(&ch.info.topic),
                Some(msg.log_time),
                "no decoder for this channel",
            );
            return None;
        }
        match ch.decoder.decode(msg.data) {
            Ok(out) => {
                ch.decoded += 1;
                if let Some(note) = out.fallback_note {
                    diags.push(DiagnosticKind::SchemaMismatch, Some(&ch.info.topic), Some(msg.log_time), note);
                }
                Some(out.value)
            }
            Err(e) => {
                diags.push(e.kind, Some(&ch.info.topic), Some(msg.log_time), e.what);
                None
            }
        }
    }

    /// Maps a decoded stream message onto its record and validates it.
    pub fn map(
        &mut self,
        channel_id: u32,
        log_time: TimeNs,
        value: &Value,
        diags: &mut Diagnostics,
    ) -> Option<StreamRecord> {
        let ch = self.channels.get_mut(&channel_id)?;
        let (kind, _) = ch.stream?;
        let mapped = match &ch.layout {
            Some((i, layout)) => self.topics.profiles()[*i].map(layout, value, &self.op_context),
            None => map_record(kind, &ch.info.type_name, value),
        };
        let record = match mapped {
            Ok(r) => r,
            Err(e) => {
                diags.push(
                    DiagnosticKind::Undecodable,
                    Some(&ch.info.topic),
                    Some(log_time),
                    format!("not a valid {kind} message: {e}"),
                );
                return None;
            }
        };
        if let Err(why) = record.validate() {
            diags.push(
                DiagnosticKind::InvalidValue,
                Some(&ch.info.topic),
                Some(log_time),
                format!("{kind} record rejected: {why}"),
            );
            return None;
        }
        if let (Some(_), StreamRecord::VehicleState(v)) = (&ch.layout, &record) {
            self.op_context.v_ego_mps = Some(v.speed_mps);
        }
        let stamp = record.header().stamp;
        if ch.last_stamp.is_some_and(|s| stamp < s) {
            diags.push(
                DiagnosticKind::TimeBackwards,
                Some(&ch.info.topic),
                Some(log_time),
                "header stamp went backwards",
            );
        }
        ch.last_stamp = Some(stamp);
        // Frame counters only go up; in log-time order one that goes back means the log's
        // clock did (OpenPilot's logMonoTime restarts with each boot).
        if let StreamRecord::Perception(p) = &record {
            if ch.last_frame_id.is_some_and(|f| p.frame_id < f) {
                diags.push(
                    DiagnosticKind::TimeBackwards,
                    Some(&ch.info.topic),
                    Some(log_time),
                    format!(
                        "frame {} follows frame {} in log-time order: the log's clock went back",
                        p.frame_id,
                        ch.last_frame_id.unwrap_or_default()
                    ),
                );
            }
            ch.last_frame_id = Some(p.frame_id);
        }
        ch.records += 1;
        Some(record)
    }

    pub fn stream_of(&self, channel_id: u32) -> Option<StreamKind> {
        self.channels.get(&channel_id).and_then(|c| c.stream.map(|(k, _)| k))
    }
}
