//! ROS message definitions (`.msg` text) for both dialects: `ros2msg` schemas in MCAP and
//! rosbag2, and ROS 1 connection definitions in bags.
//!
//! A definition is the top-level message text followed by its dependencies, each introduced by a
//! line of `=` and a `MSG: pkg/Name` line. A service event topic's definition (as rosbag2 writes
//! it) starts with a separator and an `SRV: pkg/srv/Name` section holding the `.srv` text —
//! request fields, `---`, response fields: it defines `Name_Request`, `Name_Response` and the
//! `Name_Event` on the wire (`service_msgs/ServiceEventInfo info`, at most one request and one
//! response). Constants are parsed and dropped (they are not on the wire); ROS 2 default values
//! are ignored. The result is compiled into a [`Layout`] tree that
//! the CDR and ROS 1 decoders walk.

use crate::value::Name;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Which ROS generation a definition is written for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Ros1,
    Ros2,
}

/// A primitive wire type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primitive {
    Bool,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Float32,
    Float64,
    String,
    WString,
    /// ROS 1 `time`: `uint32 secs, uint32 nsecs`.
    Time,
    /// ROS 1 `duration`: `int32 secs, int32 nsecs`.
    Duration,
}

impl Primitive {
    /// Size on the wire of a fixed-size primitive, and its CDR alignment.
    pub fn size(self) -> Option<usize> {
        Some(match self {
            Primitive::Bool | Primitive::Int8 | Primitive::UInt8 => 1,
            Primitive::Int16 | Primitive::UInt16 => 2,
            Primitive::Int32 | Primitive::UInt32 | Primitive::Float32 => 4,
            Primitive::Int64 | Primitive::UInt64 | Primitive::Float64 => 8,
            Primitive::Time | Primitive::Duration => 8,
            Primitive::String | Primitive::WString => return None,
        })
    }

    fn parse(token: &str, dialect: Dialect) -> Option<Primitive> {
        Some(match token {
            "bool" => Primitive::Bool,
            "int8" => Primitive::Int8,
            "uint8" => Primitive::UInt8,
            "int16" => Primitive::Int16,
            "uint16" => Primitive::UInt16,
            "int32" => Primitive::Int32,
            "uint32" => Primitive::UInt32,
            "int64" => Primitive::Int64,
            "uint64" => Primitive::UInt64,
            "float32" => Primitive::Float32,
            "float64" => Primitive::Float64,
            "string" => Primitive::String,
            "wstring" => Primitive::WString,
            // ROS 1: byte is int8 and char is uint8 (both deprecated aliases);
            // ROS 2: byte is an octet and char an 8-bit character, both unsigned.
            "byte" if dialect == Dialect::Ros1 => Primitive::Int8,
            "byte" | "char" => Primitive::UInt8,
            "time" if dialect == Dialect::Ros1 => Primitive::Time,
            "duration" if dialect == Dialect::Ros1 => Primitive::Duration,
            _ => {
                // Bounded strings: string<=N, wstring<=N.
                if let Some(rest) = token.strip_prefix("string<=") {
                    rest.parse::<usize>().ok()?;
                    return Some(Primitive::String);
                }
                if let Some(rest) = token.strip_prefix("wstring<=") {
                    rest.parse::<usize>().ok()?;
                    return Some(Primitive::WString);
                }
                return None;
            }
        })
    }
}

/// How many elements a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arity {
    Single,
    Fixed(usize),
    /// `T[]` or `T[<=N]` (bounded sequences are length-prefixed like unbounded ones).
    Sequence,
}

/// A field's element type before resolution.
#[derive(Debug, Clone, PartialEq, Eq)]
enum RawType {
    Primitive(Primitive),
    Complex(String),
}

#[derive(Debug, Clone)]
struct RawField {
    name: String,
    ty: RawType,
    arity: Arity,
}

#[derive(Debug, Clone)]
struct RawMsg {
    package: String,
    fields: Vec<RawField>,
}

/// A parse or resolution error, with the line or type concerned.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MsgDefError {
    #[error("line {line} of `{msg}`: {what}")]
    Syntax { msg: String, line: usize, what: String },
    #[error("type `{ty}` used by `{msg}` is not defined")]
    Unresolved { msg: String, ty: String },
    #[error("message definitions nest deeper than {0} levels")]
    TooDeep(usize),
}

/// A compiled, resolved layout: what a decoder walks.
#[derive(Debug, Clone)]
pub enum Layout {
    Primitive(Primitive),
    Struct(Arc<StructLayout>),
}

/// The fields of a message type, in wire order.
#[derive(Debug)]
pub struct StructLayout {
    pub type_name: String,
    pub fields: Vec<FieldLayout>,
}

#[derive(Debug)]
pub struct FieldLayout {
    pub name: Name,
    pub element: Layout,
    pub arity: Arity,
}

/// Normalises `pkg/msg/Name` to `pkg/Name`.
pub fn normalize_type_name(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", n] => format!("{pkg}/{n}"),
        _ => name.to_owned(),
    }
}

/// A set of parsed message types that can be compiled into layouts.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    msgs: BTreeMap<String, RawMsg>,
}

const MAX_DEPTH: usize = 32;

/// The header of every service event (package `service_msgs`; its definition is not in the
/// bag: the built-in fallback has it).
const SERVICE_EVENT_INFO: &str = "service_msgs/ServiceEventInfo";

/// What a section of a concatenated definition holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum SectionKind {
    /// A message (`MSG:`, or the top-level text).
    #[default]
    Msg,
    /// A service (`SRV:`): request fields, `---`, response fields.
    Srv,
}

/// One section of a concatenated definition: its type and kind, and its numbered lines.
type Section<'a> = ((String, SectionKind), Vec<(usize, &'a str)>);

impl Registry {
    /// Parses a concatenated definition whose first section is `top_type`.
    pub fn parse(top_type: &str, text: &str, dialect: Dialect) -> Result<Registry, MsgDefError> {
        let mut reg = Registry { msgs: BTreeMap::new() };
        reg.add(top_type, text, dialect)?;
        Ok(reg)
    }

    /// Adds the types of a concatenated definition. Types already present are kept.
    pub fn add(&mut self, top_type: &str, text: &str, dialect: Dialect) -> Result<(), MsgDefError> {
        let mut current = (normalize_type_name(top_type), SectionKind::Msg);
        let mut body: Vec<(usize, &str)> = Vec::new();
        let mut sections: Vec<Section<'_>> = Vec::new();
        let mut expect_msg_line = false;
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.len() >= 3 && t.chars().all(|c| c == '=') {
                sections.push((std::mem::take(&mut current), std::mem::take(&mut body)));
                expect_msg_line = true;
                continue;
            }
            if expect_msg_line {
                if t.is_empty() {
                    continue;
                }
                let header = [("MSG:", SectionKind::Msg), ("SRV:", SectionKind::Srv)]
                    .into_iter()
                    .find_map(|(p, kind)| t.strip_prefix(p).map(|name| (name, kind)));
                let Some((name, kind)) = header else {
                    return Err(MsgDefError::Syntax {
                        msg: top_type.to_owned(),
                        line: i + 1,
                        what: format!("expected `MSG: pkg/Name` or `SRV: pkg/srv/Name` after a separator, found `{t}`"),
                    });
                };
                current = (normalize_type_name(name.trim()), kind);
                expect_msg_line = false;
                continue;
            }
            body.push((i + 1, line));
        }
        sections.push((current, body));
        // A definition that opens with a separator (a service's) has no top-level text.
        let blank =
            |lines: &[(usize, &str)]| lines.iter().all(|(_, l)| l.trim().is_empty() || l.trim().starts_with('#'));
        if sections.len() > 1 && blank(&sections[0].1) {
            sections.remove(0);
        }
        for ((name, kind), lines) in sections {
            if name.is_empty() {
                continue;
            }
            // A `.srv` text given as a message section of a service type is a service too.
            let split = lines.iter().position(|(_, l)| l.trim() == "---");
            if kind == SectionKind::Srv || (split.is_some() && name.contains("/srv/")) {
                self.add_service(&name, &lines, split, dialect)?;
            } else {
                let msg = parse_msg(&name, &lines, dialect)?;
                self.msgs.entry(name).or_insert(msg);
            }
        }
        Ok(())
    }

    /// Registers a service's request, response and event types from its `.srv` text (split at
    /// line `split`, the `---`).
    fn add_service(
        &mut self,
        name: &str,
        lines: &[(usize, &str)],
        split: Option<usize>,
        dialect: Dialect,
    ) -> Result<(), MsgDefError> {
        let service = name.strip_suffix("_Event").unwrap_or(name);
        let (request, response) = match split {
            Some(k) => (&lines[..k], &lines[k + 1..]),
            None => (lines, &[][..]),
        };
        let request_type = format!("{service}_Request");
        let response_type = format!("{service}_Response");
        let req = parse_msg(&request_type, request, dialect)?;
        let resp = parse_msg(&response_type, response, dialect)?;
        let package = req.package.clone();
        self.msgs.entry(request_type.clone()).or_insert(req);
        self.msgs.entry(response_type.clone()).or_insert(resp);
        let field = |name: &str, ty: String, arity| RawField { name: name.to_owned(), ty: RawType::Complex(ty), arity };
        let event = RawMsg {
            package,
            fields: vec![
                field("info", SERVICE_EVENT_INFO.to_owned(), Arity::Single),
                field("request", request_type, Arity::Sequence),
                field("response", response_type, Arity::Sequence),
            ],
        };
        self.msgs.entry(format!("{service}_Event")).or_insert(event);
        Ok(())
    }

    /// Whether the registry defines `type_name` (any spelling).
    pub fn contains(&self, type_name: &str) -> bool {
        self.msgs.contains_key(&normalize_type_name(type_name))
    }

    /// Compiles `type_name` into a layout, resolving nested types here first, then in
    /// `fallback` (the built-in standard types).
    /// A service type (`pkg/srv/Name`, as rosbag2 names a service event topic's definition)
    /// compiles to its event, which is what its topic carries.
    pub fn compile(&self, type_name: &str, fallback: Option<&Registry>) -> Result<Arc<StructLayout>, MsgDefError> {
        let mut cache = BTreeMap::new();
        let mut name = normalize_type_name(type_name);
        let event = format!("{name}_Event");
        if !self.msgs.contains_key(&name) && self.msgs.contains_key(&event) {
            name = event;
        }
        self.compile_inner(&name, fallback, &mut cache, 0)
    }

    fn lookup<'a>(&'a self, name: &str, fallback: Option<&'a Registry>) -> Option<(&'a RawMsg, &'a Registry)> {
        self.msgs.get(name).map(|m| (m, self)).or_else(|| fallback.and_then(|f| f.msgs.get(name).map(|m| (m, f))))
    }

    fn compile_inner(
        &self,
        name: &str,
        fallback: Option<&Registry>,
        cache: &mut BTreeMap<String, Arc<StructLayout>>,
        depth: usize,
    ) -> Result<Arc<StructLayout>, MsgDefError> {
        if depth > MAX_DEPTH {
            return Err(MsgDefError::TooDeep(MAX_DEPTH));
        }
        if let Some(l) = cache.get(name) {
            return Ok(Arc::clone(l));
        }
        let (msg, owner) = self
            .lookup(name, fallback)
            .ok_or_else(|| MsgDefError::Unresolved { msg: name.to_owned(), ty: name.to_owned() })?;
        let mut fields = Vec::with_capacity(msg.fields.len());
        for f in &msg.fields {
            let element = match &f.ty {
                RawType::Primitive(p) => Layout::Primitive(*p),
                RawType::Complex(ty) => {
                    let resolved = owner
                        .resolve(ty, &msg.package)
                        .or_else(|| fallback.and_then(|fb| fb.resolve(ty, &msg.package)))
                        .or_else(|| self.resolve(ty, &msg.package))
                        .ok_or_else(|| MsgDefError::Unresolved { msg: name.to_owned(), ty: ty.clone() })?;
                    Layout::Struct(self.compile_inner(&resolved, fallback, cache, depth + 1)?)
                }
            };
            fields.push(FieldLayout { name: Name::from(f.name.as_str()), element, arity: f.arity });
        }
        let layout = Arc::new(StructLayout { type_name: name.to_owned(), fields });
        cache.insert(name.to_owned(), Arc::clone(&layout));
        Ok(layout)
    }

    /// Resolves a type reference written inside package `package` to a defined full name.
    fn resolve(&self, ty: &str, package: &str) -> Option<String> {
        let norm = normalize_type_name(ty);
        if self.msgs.contains_key(&norm) {
            return Some(norm);
        }
        if !norm.contains('/') {
            if norm == "Header" {
                let h = "std_msgs/Header".to_owned();
                if self.msgs.contains_key(&h) {
                    return Some(h);
                }
            }
            let local = format!("{package}/{norm}");
            if self.msgs.contains_key(&local) {
                return Some(local);
            }
            let mut matches = self.msgs.keys().filter(|k| k.rsplit('/').next() == Some(&norm));
            if let (Some(only), None) = (matches.next(), matches.next()) {
                return Some(only.clone());
            }
        }
        None
    }
}

fn parse_msg(name: &str, lines: &[(usize, &str)], dialect: Dialect) -> Result<RawMsg, MsgDefError> {
    let package = name.split('/').next().unwrap_or_default().to_owned();
    let mut fields = Vec::new();
    for &(line_no, raw) in lines {
        let syntax = |what: String| MsgDefError::Syntax { msg: name.to_owned(), line: line_no, what };
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.splitn(2, char::is_whitespace);
        let type_token = parts.next().unwrap_or_default();
        let rest = parts.next().unwrap_or_default().trim_start();
        // A constant is `TYPE NAME=VALUE` (its value may hold `#`); a default is `TYPE NAME VALUE`.
        let name_len = rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(rest.len());
        let (field_name, after) = rest.split_at(name_len);
        if after.trim_start().starts_with('=') {
            continue;
        }
        if field_name.is_empty() {
            return Err(syntax(format!("field of type `{type_token}` has no valid name")));
        }
        if !(after.is_empty() || after.starts_with(char::is_whitespace) || after.starts_with('#')) {
            return Err(syntax(format!("invalid field name `{}`", rest.split_whitespace().next().unwrap_or_default())));
        }
        let (base, arity) = split_array(type_token).ok_or_else(|| syntax(format!("bad array type `{type_token}`")))?;
        let ty = match Primitive::parse(base, dialect) {
            Some(p) => RawType::Primitive(p),
            None => {
                if base.is_empty() || !base.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/') {
                    return Err(syntax(format!("invalid type `{base}`")));
                }
                if dialect == Dialect::Ros1 && base == "Header" {
                    RawType::Complex("std_msgs/Header".into())
                } else {
                    RawType::Complex(base.to_owned())
                }
            }
        };
        fields.push(RawField { name: field_name.to_owned(), ty, arity });
    }
    if fields.is_empty() && dialect == Dialect::Ros2 {
        // ROS 2 serialises a message without fields (e.g. only constants) as one dummy byte.
        fields.push(RawField {
            name: "structure_needs_at_least_one_member".into(),
            ty: RawType::Primitive(Primitive::UInt8),
            arity: Arity::Single,
        });
    }
    Ok(RawMsg { package, fields })
}

/// Splits `T[]`, `T[N]`, `T[<=N]` into the element type and its arity.
fn split_array(token: &str) -> Option<(&str, Arity)> {
    let Some(open) = token.find('[') else {
        return Some((token, Arity::Single));
    };
    let base = &token[..open];
    let inner = token[open + 1..].strip_suffix(']')?;
    let arity = if inner.is_empty() || inner.starts_with("<=") {
        if let Some(bound) = inner.strip_prefix("<=") {
            bound.parse::<usize>().ok()?;
        }
        Arity::Sequence
    } else {
        Arity::Fixed(inner.parse().ok()?)
    };
    Some((base, arity))
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARRAYS: &str = "# comment\nbool[3] bool_values\nstring<=5[<=3] names\nfloat32[] xs\nint32 C=5\nstring S=\"a # b\"\nint8 x 7 # default\nBasic[2] b\n================\nMSG: test_msgs/Basic\nbyte a\nchar c\n";

    #[test]
    fn parses_arrays_constants_defaults() {
        let reg = Registry::parse("test_msgs/msg/Arrays", ARRAYS, Dialect::Ros2).expect("parses");
        let l = reg.compile("test_msgs/Arrays", None).expect("compiles");
        let names: Vec<&str> = l.fields.iter().map(|f| &*f.name).collect();
        assert_eq!(names, ["bool_values", "names", "xs", "x", "b"]);
        assert_eq!(l.fields[0].arity, Arity::Fixed(3));
        assert_eq!(l.fields[1].arity, Arity::Sequence);
        assert!(matches!(l.fields[1].element, Layout::Primitive(Primitive::String)));
        let Layout::Struct(basic) = &l.fields[4].element else { panic!("nested") };
        assert_eq!(basic.type_name, "test_msgs/Basic");
        assert!(matches!(basic.fields[0].element, Layout::Primitive(Primitive::UInt8)));
    }

    #[test]
    fn ros1_dialect_aliases_and_header() {
        let text =
            "Header header\nbyte b\ntime t\n===\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";
        let reg = Registry::parse("pkg/Thing", text, Dialect::Ros1).expect("parses");
        let l = reg.compile("pkg/Thing", None).expect("compiles");
        assert!(matches!(l.fields[1].element, Layout::Primitive(Primitive::Int8)));
        assert!(matches!(l.fields[2].element, Layout::Primitive(Primitive::Time)));
        let Layout::Struct(h) = &l.fields[0].element else { panic!("header") };
        assert_eq!(h.fields.len(), 3);
    }

    #[test]
    fn unresolved_and_syntax_errors() {
        let reg = Registry::parse("a/B", "Missing m\n", Dialect::Ros2).expect("parses");
        assert!(matches!(reg.compile("a/B", None), Err(MsgDefError::Unresolved { .. })));
        assert!(matches!(
            Registry::parse("a/B", "int32[x] v\n", Dialect::Ros2),
            Err(MsgDefError::Syntax { line: 1, .. })
        ));
        assert!(Registry::parse("a/B", "===\nnot a msg line\n", Dialect::Ros2).is_err());
    }

    #[test]
    fn fallback_registry_resolves() {
        let std =
            Registry::parse("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n", Dialect::Ros2).expect("std");
        let reg = Registry::parse("a/B", "builtin_interfaces/Time t\n", Dialect::Ros2).expect("parses");
        let l = reg.compile("a/B", Some(&std)).expect("compiles with fallback");
        assert_eq!(l.fields.len(), 1);
    }

    /// rosbag2's own expected text for a service event topic (rosbag2_cpp's
    /// `test_local_message_definition_source`, `can_find_srv_deps_in_msg`).
    const SRV_EVENT: &str = "================================================================================\nSRV: rosbag2_test_msgdefs/srv/ComplexSrvMsg\nrosbag2_test_msgdefs/BasicMsg req\n---\nrosbag2_test_msgdefs/BasicMsg resp\n\n================================================================================\nMSG: rosbag2_test_msgdefs/BasicMsg\nfloat32 c\n";

    #[test]
    fn service_event_definitions_compile_to_the_event_on_the_wire() {
        for top in ["rosbag2_test_msgdefs/srv/ComplexSrvMsg_Event", "rosbag2_test_msgdefs/srv/ComplexSrvMsg"] {
            let reg = Registry::parse(top, SRV_EVENT, Dialect::Ros2).expect("parses");
            let l = reg.compile(top, Some(crate::catalog::ros2_registry())).expect("compiles");
            assert_eq!(l.type_name, "rosbag2_test_msgdefs/srv/ComplexSrvMsg_Event");
            let names: Vec<&str> = l.fields.iter().map(|f| &*f.name).collect();
            assert_eq!(names, ["info", "request", "response"]);
            assert_eq!([l.fields[1].arity, l.fields[2].arity], [Arity::Sequence, Arity::Sequence]);
            let Layout::Struct(info) = &l.fields[0].element else { panic!("info") };
            let info: Vec<&str> = info.fields.iter().map(|f| &*f.name).collect();
            assert_eq!(info, ["event_type", "stamp", "client_gid", "sequence_number"]);
            let Layout::Struct(req) = &l.fields[1].element else { panic!("request") };
            assert_eq!(req.type_name, "rosbag2_test_msgdefs/srv/ComplexSrvMsg_Request");
            let Layout::Struct(basic) = &req.fields[0].element else { panic!("req") };
            assert_eq!(basic.fields.len(), 1);
            assert!(matches!(basic.fields[0].element, Layout::Primitive(Primitive::Float32)));
        }
        // A service without request or response fields: each side is ROS 2's one dummy byte.
        let reg = Registry::parse("std_srvs/srv/Empty_Event", "===\nSRV: std_srvs/srv/Empty\n---\n", Dialect::Ros2)
            .expect("parses");
        let l = reg.compile("std_srvs/srv/Empty_Event", Some(crate::catalog::ros2_registry())).expect("compiles");
        let Layout::Struct(req) = &l.fields[1].element else { panic!("request") };
        assert_eq!(&*req.fields[0].name, "structure_needs_at_least_one_member");
        // `---` in a message that is not a service is still an error.
        assert!(Registry::parse("a/msg/B", "int32 a\n---\nint32 b\n", Dialect::Ros2).is_err());
    }
}
