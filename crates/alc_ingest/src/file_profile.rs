//! A message profile declared in a TOML file (`--profile FILE.toml`, docs/profiles.md): which
//! topics (or message types) of a log carry which canonical stream, where each field of the
//! canonical message is in those messages (a dotted path, with a scale and offset for units and
//! sign conventions, or a constant), and the `.msg` definitions of types a bag carries none of.
//! A user whose own stack logs lane perception in its own messages maps it without code.
//!
//! A mapped message becomes the canonical message's field tree, which the canonical mapping
//! ([`crate::map_record`]) then reads and checks as it does any canonical log.

use crate::error::IngestError;
use crate::msgdef::{Arity, Dialect, Layout as MsgLayout, Registry, normalize_type_name};
use crate::profile::{MapError, MatchedBy, map_record};
use crate::profiles::{Layout, MapContext, Profile};
use crate::source::ChannelInfo;
use crate::value::{Name, Value};
use alc_core::{StreamKind, StreamRecord};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    /// A name for reports; the file's stem when absent.
    #[serde(default)]
    name: Option<String>,
    /// `pkg/msg/Type` → a `.msg` file, relative to the profile file.
    #[serde(default)]
    definitions: BTreeMap<String, String>,
    streams: Vec<StreamRule>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StreamRule {
    stream: String,
    #[serde(default)]
    topic: Option<String>,
    #[serde(default, rename = "type")]
    type_name: Option<String>,
    fields: BTreeMap<String, FieldSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum FieldSpec {
    Path(String),
    Table(FieldTable),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FieldTable {
    #[serde(default)]
    path: Option<String>,
    /// Multiplies a number or every element of a numeric array (units, sign conventions).
    #[serde(default)]
    scale: Option<f64>,
    /// Added after the scale.
    #[serde(default)]
    offset: Option<f64>,
    /// A constant instead of a path.
    #[serde(default)]
    value: Option<toml::Value>,
    /// For a stamp: the source holds seconds (`s`) or nanoseconds (`ns`) as one number.
    #[serde(default)]
    unit: Option<String>,
}

/// Where one canonical field comes from.
#[derive(Debug, Clone, PartialEq)]
enum Source {
    Path { path: String, scale: f64, offset: f64 },
    Stamp { path: String, ns_per_unit: f64 },
    Value(Value),
}

#[derive(Debug, Clone)]
struct Rule {
    stream: StreamKind,
    topic: Option<String>,
    type_name: Option<String>,
    /// Canonical dotted field → where it comes from, in file order.
    fields: Vec<(String, Source)>,
}

/// A profile read from a file.
#[derive(Debug)]
pub struct FileProfile {
    name: String,
    path: PathBuf,
    sha256: String,
    rules: Vec<Rule>,
    /// Normalised type name → the concatenated `ros2msg` text of it and every other definition.
    definitions: BTreeMap<String, Vec<u8>>,
}

fn bad(path: &Path, why: impl Into<String>) -> IngestError {
    IngestError::unreadable(path, format!("profile: {}", why.into()))
}

/// The canonical message type of a stream (what the profile's fields name).
fn canonical_type(kind: StreamKind) -> &'static str {
    kind.accepted_types()[0]
}

/// Every field path of a canonical message (`left.y`, `header.stamp`, `header.stamp.sec`).
fn canonical_fields(kind: StreamKind) -> Vec<String> {
    fn walk(layout: &crate::msgdef::StructLayout, prefix: &str, out: &mut Vec<String>) {
        for f in &layout.fields {
            let path = if prefix.is_empty() { f.name.to_string() } else { format!("{prefix}.{}", f.name) };
            out.push(path.clone());
            if let (MsgLayout::Struct(inner), Arity::Single) = (&f.element, &f.arity) {
                walk(inner, &path, out);
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(layout) = crate::catalog::ros2_registry().compile(canonical_type(kind), None) {
        walk(&layout, "", &mut out);
    }
    out
}

impl FileProfile {
    /// Reads and checks a profile file: every stream a canonical one, every field a field of
    /// its canonical message, every definition a `.msg` file that parses.
    pub fn load(path: &Path) -> Result<FileProfile, IngestError> {
        let bytes = std::fs::read(path).map_err(|e| IngestError::io(path, e))?;
        let text = std::str::from_utf8(&bytes).map_err(|_| bad(path, "not UTF-8"))?;
        let file: ProfileFile = toml::from_str(text).map_err(|e| bad(path, e.message().trim().to_owned()))?;
        let sha256 = {
            use sha2::Digest;
            sha2::Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect::<String>()
        };
        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem().map_or_else(|| "profile".to_owned(), |s| s.to_string_lossy().into_owned())
        });
        let mut rules = Vec::new();
        for (i, r) in file.streams.iter().enumerate() {
            let at = format!("streams[{i}]");
            let stream = StreamKind::from_key(&r.stream).ok_or_else(|| {
                bad(
                    path,
                    format!(
                        "{at}: `{}` is not a stream (streams: {})",
                        r.stream,
                        StreamKind::ALL.map(|k| k.key()).join(", ")
                    ),
                )
            })?;
            if r.topic.is_none() && r.type_name.is_none() {
                return Err(bad(path, format!("{at}: names neither a topic nor a type")));
            }
            let known = canonical_fields(stream);
            let mut fields = Vec::new();
            for (field, spec) in &r.fields {
                if !known.contains(field) {
                    return Err(bad(
                        path,
                        format!("{at}: `{field}` is not a field of {} ({})", canonical_type(stream), known.join(", ")),
                    ));
                }
                fields.push((field.clone(), source(spec).map_err(|why| bad(path, format!("{at}.{field}: {why}")))?));
            }
            rules.push(Rule { stream, topic: r.topic.clone(), type_name: r.type_name.clone(), fields });
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let mut texts = Vec::new();
        for (ty, file) in &file.definitions {
            let p = base.join(file);
            let text = std::fs::read_to_string(&p)
                .map_err(|e| bad(path, format!("definition of `{ty}`: {}: {e}", p.display())))?;
            texts.push((ty.clone(), text));
        }
        let mut definitions = BTreeMap::new();
        for (ty, text) in &texts {
            // The type's own text, then every other definition: the decoder resolves what it uses.
            let mut all = text.clone();
            for (other, t) in texts.iter().filter(|(o, _)| o != ty) {
                all.push_str(&format!("\n{}\nMSG: {other}\n{t}", "=".repeat(80)));
            }
            Registry::parse(ty, &all, Dialect::Ros2)
                .and_then(|reg| reg.compile(ty, Some(crate::catalog::ros2_registry())).map(|_| ()))
                .map_err(|e| bad(path, format!("definition of `{ty}`: {e}")))?;
            definitions.insert(normalize_type_name(ty), all.into_bytes());
        }
        Ok(FileProfile { name, path: path.to_owned(), sha256, rules, definitions })
    }

    /// The file it was read from, and its SHA-256 (for the report).
    pub fn provenance(&self) -> (&Path, &str) {
        (&self.path, &self.sha256)
    }
}

fn source(spec: &FieldSpec) -> Result<Source, String> {
    match spec {
        FieldSpec::Path(p) => Ok(Source::Path { path: p.clone(), scale: 1.0, offset: 0.0 }),
        FieldSpec::Table(t) => match (&t.path, &t.value, t.unit.as_deref()) {
            (Some(_), Some(_), _) => Err("gives both a path and a value".into()),
            (None, Some(v), _) => Ok(Source::Value(value_of(v)?)),
            (Some(p), None, Some(unit)) => {
                let ns_per_unit = match unit {
                    "s" => 1e9,
                    "ms" => 1e6,
                    "us" => 1e3,
                    "ns" => 1.0,
                    other => return Err(format!("unit `{other}` is not s, ms, us or ns")),
                };
                Ok(Source::Stamp { path: p.clone(), ns_per_unit })
            }
            (Some(p), None, None) => {
                let (scale, offset) = (t.scale.unwrap_or(1.0), t.offset.unwrap_or(0.0));
                if !(scale.is_finite() && offset.is_finite()) {
                    return Err("scale and offset must be finite".into());
                }
                Ok(Source::Path { path: p.clone(), scale, offset })
            }
            (None, None, _) => Err("gives neither a path nor a value".into()),
        },
    }
}

fn value_of(v: &toml::Value) -> Result<Value, String> {
    Ok(match v {
        toml::Value::Boolean(b) => Value::Bool(*b),
        toml::Value::Integer(i) => Value::I64(*i),
        toml::Value::Float(f) => Value::F64(*f),
        toml::Value::String(s) => Value::String(s.clone()),
        toml::Value::Array(a) => Value::Array(a.iter().map(value_of).collect::<Result<_, _>>()?),
        other => return Err(format!("`{other}` is not a number, boolean, string or array")),
    })
}

/// `v` scaled and offset: numbers and numeric arrays; anything else as it is.
fn transformed(v: &Value, scale: f64, offset: f64) -> Value {
    if scale == 1.0 && offset == 0.0 {
        return v.clone();
    }
    match v {
        Value::F64(x) => Value::F64(x * scale + offset),
        Value::I64(_) | Value::U64(_) => Value::F64(v.as_f64().unwrap_or(f64::NAN) * scale + offset),
        Value::F32s(xs) => Value::F32s(xs.iter().map(|x| (f64::from(*x) * scale + offset) as f32).collect()),
        Value::F64s(xs) => Value::F64s(xs.iter().map(|x| x * scale + offset).collect()),
        Value::Array(xs) => Value::Array(xs.iter().map(|x| transformed(x, scale, offset)).collect()),
        other => other.clone(),
    }
}

/// Puts `value` at the dotted `path` of a struct tree.
fn insert(tree: &mut Vec<(Name, Value)>, path: &str, value: Value) {
    let (head, rest) = path.split_once('.').map_or((path, None), |(h, r)| (h, Some(r)));
    match rest {
        None => match tree.iter_mut().find(|(n, _)| &**n == head) {
            Some((_, v)) => *v = value,
            None => tree.push((Name::from(head), value)),
        },
        Some(rest) => {
            if !tree.iter().any(|(n, v)| &**n == head && matches!(v, Value::Struct(_))) {
                tree.retain(|(n, _)| &**n != head);
                tree.push((Name::from(head), Value::Struct(Vec::new())));
            }
            if let Some((_, Value::Struct(inner))) = tree.iter_mut().find(|(n, _)| &**n == head) {
                insert(inner, rest, value);
            }
        }
    }
}

impl Profile for FileProfile {
    fn name(&self) -> &str {
        &self.name
    }

    fn matched_by(&self) -> MatchedBy {
        MatchedBy::Profile
    }

    fn recognise(&self, channel: &ChannelInfo) -> Option<Layout> {
        let norm = normalize_type_name(&channel.type_name);
        self.rules.iter().enumerate().find_map(|(i, r)| {
            let topic = r.topic.as_ref().is_none_or(|t| *t == channel.topic);
            let ty = r.type_name.as_ref().is_none_or(|t| normalize_type_name(t) == norm);
            (topic && ty).then(|| Layout { stream: r.stream, key: i.to_string(), rank: i, version: None })
        })
    }

    fn map(&self, layout: &Layout, value: &Value, _ctx: &MapContext) -> Result<StreamRecord, MapError> {
        let rule = layout
            .key
            .parse::<usize>()
            .ok()
            .and_then(|i| self.rules.get(i))
            .ok_or_else(|| MapError("no such rule".into()))?;
        let mut tree = Vec::new();
        for (field, src) in &rule.fields {
            let v = match src {
                Source::Value(v) => v.clone(),
                Source::Path { path, scale, offset } => transformed(
                    value
                        .path(path)
                        .ok_or_else(|| MapError(format!("profile field `{field}`: `{path}` is missing")))?,
                    *scale,
                    *offset,
                ),
                Source::Stamp { path, ns_per_unit } => {
                    let t = value
                        .path(path)
                        .and_then(Value::as_f64)
                        .ok_or_else(|| MapError(format!("profile field `{field}`: `{path}` is not a number")))?;
                    let ns = (t * ns_per_unit).round();
                    if !(0.0..9.2e18).contains(&ns) {
                        return Err(MapError(format!("profile field `{field}`: {t} is not a time")));
                    }
                    let ns = ns as i64;
                    Value::Struct(vec![
                        (Name::from("sec"), Value::I64(ns.div_euclid(1_000_000_000))),
                        (Name::from("nanosec"), Value::I64(ns.rem_euclid(1_000_000_000))),
                    ])
                }
            };
            insert(&mut tree, field, v);
        }
        map_record(layout.stream, canonical_type(layout.stream), &Value::Struct(tree))
    }

    fn definition(&self, type_name: &str) -> Option<(&str, &[u8])> {
        self.definitions.get(&normalize_type_name(type_name)).map(|d| ("ros2msg", d.as_slice()))
    }

    fn notes(&self, read: &[&Layout], _unread: &[&ChannelInfo], diags: &mut alc_core::Diagnostics) {
        let streams: Vec<&str> = read.iter().map(|l| l.stream.key()).collect();
        diags.push(
            alc_core::DiagnosticKind::Note,
            None,
            None,
            format!(
                "profile `{}` ({}, sha256 {}) mapped the {} stream(s) from the log's own messages",
                self.name,
                self.path.display(),
                self.sha256,
                streams.join(", ")
            ),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("writes");
        p
    }

    #[test]
    fn a_profile_maps_its_fields_with_their_conventions() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = write(
            dir.path(),
            "stack.toml",
            r#"
[[streams]]
stream = "vehicle_state"
topic = "/car/state"
[streams.fields]
"header.stamp" = { path = "t", unit = "s" }
speed_mps = { path = "speed_kph", scale = 0.2777777777777778 }
accel_mps2 = "accel"
yaw_rate_rps = { path = "yaw_rate_deg", scale = 0.017453292519943295 }
steering_wheel_angle_rad = { path = "steer_right", scale = -1.0 }
alc_engaged = { value = true }
"#,
        );
        let prof = FileProfile::load(&p).expect("loads");
        let ch = ChannelInfo {
            id: 1,
            topic: "/car/state".into(),
            type_name: "car/msg/State".into(),
            message_encoding: "json".into(),
            schema_encoding: String::new(),
            schema: Vec::new(),
            metadata: BTreeMap::new(),
        };
        let layout = prof.recognise(&ch).expect("its topic");
        assert_eq!(layout.stream, StreamKind::VehicleState);
        let msg = Value::Struct(vec![
            (Name::from("t"), Value::F64(12.25)),
            (Name::from("speed_kph"), Value::F64(90.0)),
            (Name::from("accel"), Value::F64(0.5)),
            (Name::from("yaw_rate_deg"), Value::F64(10.0)),
            (Name::from("steer_right"), Value::F64(0.1)),
        ]);
        let StreamRecord::VehicleState(v) = prof.map(&layout, &msg, &MapContext::default()).expect("maps") else {
            panic!("a vehicle state")
        };
        assert_eq!(v.header.stamp.0, 12_250_000_000);
        assert!((v.speed_mps - 25.0).abs() < 1e-12 && (v.yaw_rate_rps - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!((v.steering_wheel_angle_rad, v.alc_engaged), (-0.1, true));
    }

    #[test]
    fn mistakes_in_a_profile_are_refused_by_name() {
        let dir = tempfile::tempdir().expect("tempdir");
        for (text, says) in [
            ("[[streams]]\nstream = \"lanes\"\ntopic = \"/x\"\n[streams.fields]\n", "`lanes` is not a stream"),
            ("[[streams]]\nstream = \"perception\"\n[streams.fields]\n", "neither a topic nor a type"),
            (
                "[[streams]]\nstream = \"perception\"\ntopic = \"/x\"\n[streams.fields]\n\"left.yy\" = \"a\"\n",
                "`left.yy` is not a field of alc_msgs/msg/LanePerception",
            ),
            ("[[streams]]\nstream = \"perception\"\ntopic = \"/x\"\nfield = 1\n", "unknown field"),
            (
                "[definitions]\n\"a/msg/B\" = \"missing.msg\"\n[[streams]]\nstream = \"pose\"\ntopic = \"/x\"\n[streams.fields]\n",
                "missing.msg",
            ),
        ] {
            let p = write(dir.path(), "bad.toml", text);
            let e = alc_core::error_chain(&FileProfile::load(&p).expect_err(text));
            assert!(e.contains(says) && e.contains("bad.toml"), "{text}: {e}");
        }
    }
}
