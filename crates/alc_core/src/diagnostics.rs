//! The diagnostics collector: everything that went wrong or was unusual while reading a log.
//!
//! Losing data is an error, never a silent skip: every reader and decoder reports here, and the
//! collector aggregates by `(kind, topic)` so a log with a million bad messages stays small in
//! memory while every occurrence is still counted.

use crate::TimeNs;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// What kind of problem a diagnostic reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DiagnosticKind {
    /// The container is damaged (bad record, bad chunk, failed decompression, bad summary).
    Corrupt,
    /// The file ends before its structure does.
    Truncated,
    /// A stored checksum does not match the data.
    CrcMismatch,
    /// A chunk or section carries no checksum (CRC field 0), so it cannot be verified.
    CrcAbsent,
    /// A message could not be decoded with its schema.
    Undecodable,
    /// A message encoding the toolkit does not know.
    UnknownEncoding,
    /// A schema that is missing or cannot be parsed or resolved.
    UnknownSchema,
    /// The schema carried in the file does not match the message bytes.
    SchemaMismatch,
    /// Log time went backwards on a topic (in file order).
    TimeBackwards,
    /// A gap in a stream longer than the configured threshold.
    Gap,
    /// A decoded record holds NaN, absurd or inconsistent values.
    InvalidValue,
    /// A stream the analysis needs is not in the log.
    MissingStream,
    /// Messages known (from an index) to exist but not readable.
    Lost,
    /// A message delivered out of time order because it arrived later than the reorder window.
    OutOfOrder,
    /// A declared length, count, size or ratio over a configured resource limit: that part of
    /// the log was not read (`[limits]` in the configuration raises the bound).
    LimitExceeded,
    /// A fact about how the log was read (e.g. channels skipped through the index).
    Note,
}

impl DiagnosticKind {
    /// The snake_case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            DiagnosticKind::Corrupt => "corrupt",
            DiagnosticKind::Truncated => "truncated",
            DiagnosticKind::CrcMismatch => "crc_mismatch",
            DiagnosticKind::CrcAbsent => "crc_absent",
            DiagnosticKind::Undecodable => "undecodable",
            DiagnosticKind::UnknownEncoding => "unknown_encoding",
            DiagnosticKind::UnknownSchema => "unknown_schema",
            DiagnosticKind::SchemaMismatch => "schema_mismatch",
            DiagnosticKind::TimeBackwards => "time_backwards",
            DiagnosticKind::Gap => "gap",
            DiagnosticKind::InvalidValue => "invalid_value",
            DiagnosticKind::MissingStream => "missing_stream",
            DiagnosticKind::Lost => "lost",
            DiagnosticKind::OutOfOrder => "out_of_order",
            DiagnosticKind::LimitExceeded => "limit_exceeded",
            DiagnosticKind::Note => "note",
        }
    }

    /// Whether this kind means data was damaged or could not be used.
    pub fn is_damage(self) -> bool {
        matches!(
            self,
            DiagnosticKind::Corrupt
                | DiagnosticKind::Truncated
                | DiagnosticKind::CrcMismatch
                | DiagnosticKind::Undecodable
                | DiagnosticKind::Lost
                | DiagnosticKind::LimitExceeded
        )
    }
}

impl fmt::Display for DiagnosticKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One aggregated diagnostic: the first occurrence of a `(kind, topic)` pair and how often it
/// happened.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Diagnostic {
    pub kind: DiagnosticKind,
    /// The topic concerned, if any.
    pub topic: Option<String>,
    /// Log time of the first occurrence, if known.
    pub time_ns: Option<TimeNs>,
    /// What happened, for the first occurrence.
    pub message: String,
    /// How many times it happened.
    pub count: u64,
    /// Log time of the last occurrence, if known.
    pub last_time_ns: Option<TimeNs>,
    /// Other distinct messages of later occurrences (a few, for the record).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub examples: Vec<String>,
}

/// How many distinct later messages a diagnostic keeps besides the first.
const MAX_EXAMPLES: usize = 4;

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.kind)?;
        if let Some(topic) = &self.topic {
            write!(f, " [{topic}]")?;
        }
        if let Some(t) = self.time_ns {
            write!(f, " at {t} s")?;
        }
        write!(f, ": {}", self.message)?;
        if self.count > 1 {
            write!(f, " (x{})", self.count)?;
        }
        for example in &self.examples {
            write!(f, "; also: {example}")?;
        }
        Ok(())
    }
}

/// Collects diagnostics, aggregated by `(kind, topic)`, in a deterministic order.
#[derive(Debug, Clone, Default)]
pub struct Diagnostics {
    entries: BTreeMap<(DiagnosticKind, Option<String>), Diagnostic>,
}

impl Diagnostics {
    /// Records one occurrence.
    pub fn push(
        &mut self,
        kind: DiagnosticKind,
        topic: Option<&str>,
        time: Option<TimeNs>,
        message: impl Into<String>,
    ) {
        self.push_n(kind, topic, time, message, 1);
    }

    /// Records `count` occurrences at once (e.g. messages lost with a chunk).
    pub fn push_n(
        &mut self,
        kind: DiagnosticKind,
        topic: Option<&str>,
        time: Option<TimeNs>,
        message: impl Into<String>,
        count: u64,
    ) {
        let key = (kind, topic.map(str::to_owned));
        if let Some(entry) = self.entries.get_mut(&key) {
            entry.count += count;
            if time.is_some() {
                entry.last_time_ns = time;
            }
            if entry.examples.len() < MAX_EXAMPLES {
                let message = message.into();
                if message != entry.message && !entry.examples.contains(&message) {
                    entry.examples.push(message);
                }
            }
            return;
        }
        self.entries.insert(
            key,
            Diagnostic {
                kind,
                topic: topic.map(str::to_owned),
                time_ns: time,
                message: message.into(),
                count,
                last_time_ns: time,
                examples: Vec::new(),
            },
        );
    }

    /// Merges another collector into this one.
    pub fn extend(&mut self, other: Diagnostics) {
        for (key, d) in other.entries {
            self.push_n(d.kind, d.topic.as_deref(), d.time_ns, d.message, d.count);
            for example in d.examples {
                self.push_n(d.kind, d.topic.as_deref(), None, example, 0);
            }
            if let (Some(entry), Some(last)) = (self.entries.get_mut(&key), d.last_time_ns) {
                entry.last_time_ns = Some(last);
            }
        }
    }

    /// All entries sorted by kind, then topic.
    pub fn entries(&self) -> Vec<Diagnostic> {
        self.entries.values().cloned().collect()
    }

    /// Total occurrences of one kind.
    pub fn count(&self, kind: DiagnosticKind) -> u64 {
        self.entries.values().filter(|d| d.kind == kind).map(|d| d.count).sum()
    }

    /// Whether any damage was recorded.
    pub fn has_damage(&self) -> bool {
        self.entries.values().any(|d| d.kind.is_damage())
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregates_by_kind_and_topic() {
        let mut d = Diagnostics::default();
        d.push(DiagnosticKind::Undecodable, Some("/b"), Some(TimeNs(5)), "first b");
        d.push(DiagnosticKind::Undecodable, Some("/a"), Some(TimeNs(1)), "first a");
        d.push(DiagnosticKind::Undecodable, Some("/b"), Some(TimeNs(9)), "second b");
        d.push_n(DiagnosticKind::Lost, None, None, "chunk lost", 12);
        let e = d.entries();
        assert_eq!(e.len(), 3);
        assert_eq!(e[0].topic.as_deref(), Some("/a"));
        assert_eq!(e[1].message, "first b");
        assert_eq!(e[1].count, 2);
        assert_eq!(e[1].examples, ["second b"]);
        assert_eq!(e[1].last_time_ns, Some(TimeNs(9)));
        assert_eq!(d.count(DiagnosticKind::Lost), 12);
        assert!(d.has_damage());
    }

    #[test]
    fn extend_keeps_counts() {
        let mut a = Diagnostics::default();
        a.push(DiagnosticKind::Gap, Some("/x"), Some(TimeNs(1)), "gap");
        let mut b = Diagnostics::default();
        b.push_n(DiagnosticKind::Gap, Some("/x"), Some(TimeNs(7)), "gap", 3);
        a.extend(b);
        assert_eq!(a.entries()[0].count, 4);
        assert_eq!(a.entries()[0].last_time_ns, Some(TimeNs(7)));
        assert!(!a.has_damage());
    }
}
