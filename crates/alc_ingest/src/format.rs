//! The registry of log formats: every container the toolkit reads is one [`Format`] in
//! [`FORMATS`], which says how it is recognised (by content, never by extension), opens it with
//! the read's limits, lists the limits its reader enforces and how the fuzz campaign feeds it
//! bytes. [`crate::Log::open`] asks the formats in order.
//!
//! Adding a format: a module with its reader (a [`Source`]) and a `Format`, and one line in
//! [`FORMATS`] (CONTRIBUTING.md has the recipe).

use crate::IngestError;
use crate::source::{LogFormat, Source};
use alc_core::Limits;
use std::path::Path;

/// What a format is asked to recognise.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Input<'a> {
    /// A directory (or the `metadata.yaml` of one: its directory).
    pub dir: bool,
    /// A file's first bytes (up to 16; empty for a directory).
    pub head: &'a [u8],
    /// The file or directory, for formats whose signature is not in the first bytes (an
    /// OpenPilot rlog is recognised by its first event; a route by its segment folders).
    pub path: &'a Path,
}

/// Whether an input is one of a format's logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sniff {
    Yes,
    No,
    /// The bytes there are begin the format's signature, but the file ends too soon.
    Short,
}

/// How the fuzz campaign feeds a format's reader arbitrary bytes (`alc_fuzz` makes one target
/// of each entry).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FuzzEntry {
    /// The target's name: its corpus folder and its cargo-fuzz binary.
    pub target: &'static str,
    pub input: FuzzInput,
    /// The fuzzed read: `inspect` and the typed stream read of every stream (`true`), or
    /// `inspect` alone, for readers whose per-execution cost is opening the container.
    pub full_read: bool,
}

/// Where a fuzz target's bytes go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FuzzInput {
    /// A scratch file of this name, which is then opened as a log.
    File(&'static str),
    /// A bag directory's `metadata.yaml`, beside a small valid storage file.
    BagMetadata,
}

/// One log format.
pub(crate) trait Format: Sync {
    /// The name reports give it.
    fn name(&self) -> &'static str;
    fn sniff(&self, input: &Input<'_>) -> Sniff;
    /// Opens the log (`path` is the file, or the directory for a directory format).
    fn open(&self, path: &Path, limits: &Limits) -> Result<Box<dyn Source>, IngestError>;
    /// The `[limits]` its reader enforces (docs/reliability.md).
    fn limits(&self) -> &'static [&'static str];
    fn fuzz(&self) -> &'static [FuzzEntry];
}

/// Every format, in the order they are asked.
pub(crate) static FORMATS: &[&dyn Format] = &[
    &crate::mcap_source::MCAP,
    &crate::ros1_source::ROS1_BAG,
    &crate::rlog_source::RLOG,
    &crate::ros2_source::ROS2_BAG,
    #[cfg(test)]
    &tests::TEXT_LOG,
];

pub(crate) fn by_name(name: &str) -> Option<&'static dyn Format> {
    FORMATS.iter().copied().find(|f| f.name() == name)
}

/// The names of the formats, in registry order.
pub fn names() -> Vec<&'static str> {
    FORMATS.iter().map(|f| f.name()).collect()
}

/// Every format's fuzz entries: (format, entry).
pub fn fuzz_entries() -> Vec<(&'static str, FuzzEntry)> {
    FORMATS.iter().flat_map(|f| f.fuzz().iter().map(move |e| (f.name(), *e))).collect()
}

/// The limits each format's reader enforces: (format, limit names).
pub fn format_limits() -> Vec<(&'static str, &'static [&'static str])> {
    FORMATS.iter().map(|f| (f.name(), f.limits())).collect()
}

/// The format that recognises `input`, or why none does.
pub(crate) fn recognise(input: &Input<'_>) -> Result<(&'static dyn Format, LogFormat), String> {
    let mut short = false;
    for f in FORMATS {
        match f.sniff(input) {
            Sniff::Yes => return Ok((*f, LogFormat::of(f.name()))),
            Sniff::Short => short = true,
            Sniff::No => {}
        }
    }
    Err(if short {
        format!("only {} bytes, too short for any log format", input.head.len())
    } else {
        format!("unrecognised content (first bytes {})", hex(input.head))
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().take(8).map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ")
}

/// A signature check: `Yes` when `head` starts with `magic`, `Short` when `head` is a proper
/// prefix of it.
pub(crate) fn magic(head: &[u8], magic: &[u8]) -> Sniff {
    if head.starts_with(magic) {
        Sniff::Yes
    } else if !head.is_empty() && magic.starts_with(head) {
        Sniff::Short
    } else {
        Sniff::No
    }
}

/// A test-only format registered exactly as CONTRIBUTING.md's recipe says (this module and one
/// line in [`FORMATS`]): a text log, one message per line (`topic<TAB>type<TAB>log time
/// ns<TAB>JSON`), after the signature line.
#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::source::{ChannelInfo, RawMessage, ReadContext, Selection, Sink, SourceEvent};
    use alc_core::{DiagnosticKind, Diagnostics, TimeNs};
    use std::collections::BTreeMap;

    const SIGNATURE: &[u8] = b"#ALC-TEXT-LOG\n";

    pub(crate) struct TextLog;
    pub(crate) static TEXT_LOG: TextLog = TextLog;

    struct TextSource {
        lines: Vec<String>,
    }

    impl Format for TextLog {
        fn name(&self) -> &'static str {
            "text-log"
        }

        fn sniff(&self, input: &Input<'_>) -> Sniff {
            if input.dir { Sniff::No } else { magic(input.head, &SIGNATURE[..SIGNATURE.len().min(16)]) }
        }

        fn open(&self, path: &Path, limits: &Limits) -> Result<Box<dyn Source>, IngestError> {
            let text = std::fs::read_to_string(path).map_err(|e| IngestError::io(path, e))?;
            if text.len() as u64 > limits.max_record_bytes {
                return Err(IngestError::unreadable(path, "limit exceeded: the text log is too long"));
            }
            Ok(Box::new(TextSource { lines: text.lines().skip(1).map(str::to_owned).collect() }))
        }

        fn limits(&self) -> &'static [&'static str] {
            &["max_record_bytes"]
        }

        fn fuzz(&self) -> &'static [FuzzEntry] {
            &[]
        }
    }

    impl Source for TextSource {
        fn known_channels(&self) -> Vec<ChannelInfo> {
            Vec::new()
        }

        fn read(
            &mut self,
            selection: &Selection,
            ctx: &mut ReadContext,
            diags: &mut Diagnostics,
            sink: &mut Sink<'_>,
        ) -> Result<(), IngestError> {
            let mut channels: BTreeMap<String, ChannelInfo> = BTreeMap::new();
            for (n, line) in self.lines.iter().enumerate() {
                let parts: Vec<&str> = line.splitn(4, '\t').collect();
                let [topic, ty, time, json] = parts[..] else {
                    diags.push(DiagnosticKind::Corrupt, None, None, format!("line {} is not 4 fields", n + 2));
                    continue;
                };
                let Ok(t) = time.parse::<i64>() else { continue };
                let next = channels.len() as u32 + 1;
                let fresh = !channels.contains_key(topic);
                let ch = channels.entry(topic.to_owned()).or_insert_with(|| ChannelInfo {
                    id: next,
                    topic: topic.to_owned(),
                    type_name: ty.to_owned(),
                    message_encoding: "json".into(),
                    schema_encoding: String::new(),
                    schema: Vec::new(),
                    metadata: BTreeMap::new(),
                });
                if !selection.wants(topic) {
                    continue;
                }
                if fresh && sink(SourceEvent::Channel(ch)).is_break() {
                    return Ok(());
                }
                let msg =
                    RawMessage { channel_id: ch.id, log_time: TimeNs(t), publish_time: None, data: json.as_bytes() };
                if sink(SourceEvent::Message(msg)).is_break() {
                    return Ok(());
                }
            }
            ctx.integrity.complete = true;
            Ok(())
        }
    }

    #[test]
    fn a_format_registered_by_the_recipe_is_recognised_inspected_and_streamed() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("drive.txt");
        let mut text = String::from_utf8(SIGNATURE.to_vec()).expect("utf8");
        for i in 0..3i64 {
            let stamp = 1_000_000_000 + i * 50_000_000;
            let json = format!(
                r#"{{"header":{{"stamp":{{"sec":{},"nanosec":{}}},"frame_id":"ego"}},"speed_mps":29.0,"accel_mps2":0.0,"yaw_rate_rps":0.0,"steering_wheel_angle_rad":0.0,"alc_engaged":true}}"#,
                stamp / 1_000_000_000,
                stamp % 1_000_000_000
            );
            text.push_str(&format!("/alc/vehicle_state\talc_msgs/msg/VehicleState\t{stamp}\t{json}\n"));
        }
        std::fs::write(&path, text).expect("writes");
        assert!(names().contains(&"text-log"));
        let report = crate::inspect(&path, &crate::TopicMap::default(), &Limits::DEFAULT).expect("inspects");
        assert_eq!(report.format.name(), "text-log");
        assert_eq!(report.message_count, 3);
        let mut log = crate::Log::open(&path, &Limits::DEFAULT).expect("opens");
        let mut states = 0;
        let mut diags = Diagnostics::default();
        crate::read_streams(&mut log, &crate::StreamOptions::default(), &mut diags, |ev| {
            if let alc_core::StreamRecord::VehicleState(v) = &ev.record {
                assert_eq!(v.speed_mps, 29.0);
                states += 1;
            }
            std::ops::ControlFlow::Continue(())
        })
        .expect("reads");
        assert_eq!(states, 3);
        // The registry's name reads back; an unknown one is refused by name.
        let f: LogFormat = serde_json::from_str("\"text-log\"").expect("a registered name");
        assert_eq!(f.name(), "text-log");
        assert!(serde_json::from_str::<LogFormat>("\"csv\"").is_err());
    }

    #[test]
    fn content_not_the_extension_decides() {
        let dir = tempfile::tempdir().expect("tempdir");
        for (name, bytes, why) in [
            ("a.mcap", &b"\x89MC"[..], "too short"),
            ("b.bag", b"PK\x03\x04zipped", "unrecognised content (first bytes 50 4b 03 04"),
        ] {
            let path = dir.path().join(name);
            std::fs::write(&path, bytes).expect("writes");
            let err = crate::Log::open(&path, &Limits::DEFAULT).expect_err("not a log").to_string();
            assert!(err.contains(why), "{name}: {err}");
        }
    }
}
