//! The registry of message profiles: layouts of other producers' own messages that carry the
//! canonical streams (OpenPilot's cereal events as its converters write them, a stack's own
//! messages declared in a profile file). The canonical `alc_msgs` schema itself is the base
//! every read starts from ([`crate::TopicMap`]: configured topics, default topics, accepted
//! types); a profile adds the channels it recognises and maps their messages onto records.
//!
//! Adding a profile in code: a module with a [`Profile`], and one line in [`BUILTIN`]. Without
//! code: a profile file ([`crate::FileProfile`], docs/profiles.md).

use crate::profile::{MapError, MatchedBy};
use crate::source::ChannelInfo;
use crate::value::Value;
use alc_core::{Diagnostics, StreamKind, StreamRecord};
use std::sync::Arc;

/// What a profile recognised a channel as.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    pub stream: StreamKind,
    /// The profile's name for the layout (an OpenPilot event, a profile file's topic).
    pub key: String,
    /// Among the profile's candidates for one stream, lower is preferred.
    pub rank: usize,
    /// The producer's version where the channel names it (OpenPilot's `initData.version`):
    /// which fields that version logged.
    pub version: Option<String>,
}

/// What the mapping of one message may need from the messages before it.
#[derive(Debug, Clone, Copy, Default)]
pub struct MapContext {
    /// The speed of the last vehicle state a profile mapped, m/s.
    pub v_ego_mps: Option<f64>,
}

/// A message layout.
pub trait Profile: Send + Sync + std::panic::RefUnwindSafe + std::panic::UnwindSafe + std::fmt::Debug {
    /// The name reports and `--profile` use.
    fn name(&self) -> &str;
    /// How a stream it feeds was matched (reported per stream).
    fn matched_by(&self) -> MatchedBy;
    /// The stream `channel` carries in this layout, if any.
    fn recognise(&self, channel: &ChannelInfo) -> Option<Layout>;
    /// A decoded message of a recognised channel as its stream's record.
    fn map(&self, layout: &Layout, value: &Value, ctx: &MapContext) -> Result<StreamRecord, MapError>;
    /// The message definition of a type, where the log carries none (`(schema encoding, text)`).
    fn definition(&self, _type_name: &str) -> Option<(&str, &[u8])> {
        None
    }
    /// Notes on what the read took from the log (the layouts it read) and what it did not (the
    /// channels no stream took).
    fn notes(&self, _read: &[&Layout], _unread: &[&ChannelInfo], _diags: &mut Diagnostics) {}
}

/// The built-in profiles `log_profile = "auto"` reads with (each in its cautious mode: only
/// channels that are recognisably its own).
pub static BUILTIN: &[&dyn Profile] = &[&crate::openpilot::OPENPILOT_AUTO];

/// What `log_profile` names: a built-in choice, or a profile file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ProfileChoice {
    Builtin(crate::LogProfile),
    /// A profile file (TOML, docs/profiles.md): its layouts, with the canonical streams.
    File(String),
}

impl Default for ProfileChoice {
    fn default() -> Self {
        ProfileChoice::Builtin(crate::LogProfile::Auto)
    }
}

impl ProfileChoice {
    /// The topic map's profiles for this choice (a profile file is read here).
    pub fn apply(&self, topics: &mut crate::TopicMap) -> Result<(), crate::IngestError> {
        match self {
            ProfileChoice::Builtin(p) => topics.set_profile(*p),
            ProfileChoice::File(path) => {
                topics.set_profile(crate::LogProfile::Canonical);
                topics.add_profile(Arc::new(crate::FileProfile::load(std::path::Path::new(path))?));
            }
        }
        Ok(())
    }
}

impl serde::Serialize for ProfileChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ProfileChoice::Builtin(p) => p.serialize(s),
            ProfileChoice::File(path) => s.serialize_str(path),
        }
    }
}

impl<'de> serde::Deserialize<'de> for ProfileChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        if let Some(p) = crate::LogProfile::parse(&s) {
            return Ok(ProfileChoice::Builtin(p));
        }
        if s.ends_with(".toml") {
            return Ok(ProfileChoice::File(s));
        }
        Err(serde::de::Error::custom(format!(
            "`{s}` is not a profile: auto, canonical, openpilot, or a profile file (FILE.toml)"
        )))
    }
}

impl schemars::JsonSchema for ProfileChoice {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "ProfileChoice".into()
    }

    fn json_schema(g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let builtin = g.subschema_for::<crate::LogProfile>();
        schemars::json_schema!({
            "description": "Which profiles read a log: a built-in choice, or a profile file.",
            "anyOf": [
                builtin,
                { "description": "A profile file (TOML, docs/profiles.md).", "type": "string", "pattern": "\\.toml$" }
            ]
        })
    }
}

/// The profiles a `log_profile` reads with: `auto` every built-in one, `canonical` none, a
/// built-in one's name that one alone (in its by-topic mode).
pub fn of(profile: crate::LogProfile) -> Vec<Arc<dyn Profile>> {
    match profile {
        crate::LogProfile::Auto => BUILTIN.iter().map(|p| builtin(*p)).collect(),
        crate::LogProfile::Canonical => Vec::new(),
        crate::LogProfile::Openpilot => vec![builtin(&crate::openpilot::OPENPILOT_BY_TOPIC)],
    }
}

fn builtin(p: &'static dyn Profile) -> Arc<dyn Profile> {
    Arc::new(Builtin(p))
}

/// A built-in profile behind an `Arc`.
#[derive(Debug)]
struct Builtin(&'static dyn Profile);

impl Profile for Builtin {
    fn name(&self) -> &str {
        self.0.name()
    }

    fn matched_by(&self) -> MatchedBy {
        self.0.matched_by()
    }

    fn recognise(&self, channel: &ChannelInfo) -> Option<Layout> {
        self.0.recognise(channel)
    }

    fn map(&self, layout: &Layout, value: &Value, ctx: &MapContext) -> Result<StreamRecord, MapError> {
        self.0.map(layout, value, ctx)
    }

    fn definition(&self, type_name: &str) -> Option<(&str, &[u8])> {
        self.0.definition(type_name)
    }

    fn notes(&self, read: &[&Layout], unread: &[&ChannelInfo], diags: &mut Diagnostics) {
        self.0.notes(read, unread, diags);
    }
}
