//! OpenPilot's cereal events (Cap'n Proto, `alc_cereal`) as dynamic values.
//!
//! One rlog/qlog message is one `Event`: a few common fields (`logMonoTime`, `valid`) and a
//! union naming the event (`carState`, `modelV2`, …). [`peek`] reads the event's name and time
//! without touching its body (what the reader needs to route and skip events);
//! [`decode_event`] turns the whole event into a [`Value`] laid out as pycapnp's `to_dict()`,
//! which is what OpenPilot's `tools/foxglove/cereal_to_mcap.py` writes as JSON: every
//! non-pointer field (a field a version did not log reads as its default: Cap'n Proto has no
//! "absent"), pointer fields (structs, lists, text, data) only when set, the active union member
//! only, enums by enumerant name. Lists of floats stay typed ([`Value::F32s`], [`Value::F64s`]),
//! `Data` is [`Value::Bytes`].

use crate::value::{Name, Value};
use alc_cereal::log_capnp::event;
use alc_core::Limits;
use capnp::dynamic_value::Reader as Dyn;
use capnp::introspect::TypeVariant;
use capnp::message::ReaderOptions;

/// The message encoding of a channel whose messages are cereal `Event`s.
pub const ENCODING: &str = "cereal";
/// The schema encoding written for such channels.
pub const SCHEMA_ENCODING: &str = "capnp";
/// Nesting limit for reading one event (Cap'n Proto's own default).
const NESTING_LIMIT: i32 = 64;

fn options(limits: &Limits) -> ReaderOptions {
    let words = usize::try_from(limits.max_capnp_traversal_words).unwrap_or(usize::MAX);
    *ReaderOptions::new().traversal_limit_in_words(Some(words)).nesting_limit(NESTING_LIMIT)
}

/// What [`peek`] learns of one event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventHead {
    /// The union member's name, `None` for a member this schema does not know (a newer log).
    pub name: Option<&'static str>,
    pub log_mono_time: u64,
    pub valid: bool,
}

/// Runs `f` on the `Event` one framed message holds (nothing may follow the message).
fn with_event<T>(
    message: &[u8],
    limits: &Limits,
    f: impl FnOnce(event::Reader<'_>) -> Result<T, String>,
) -> Result<T, String> {
    let mut slice = message;
    let reader = capnp::serialize::read_message_from_flat_slice(&mut slice, options(limits))
        .map_err(|e| format!("not a Cap'n Proto message: {e}"))?;
    if !slice.is_empty() {
        return Err(format!("{} bytes after the message", slice.len()));
    }
    f(reader.get_root().map_err(|e| format!("no Event at the root: {e}"))?)
}

/// A struct field's name (the schema's names are static).
fn field_name(f: capnp::schema::Field) -> capnp::Result<&'static str> {
    f.get_proto().get_name()?.to_str().map_err(|e| capnp::Error::failed(e.to_string()))
}

/// An event's name and time.
pub fn peek(message: &[u8], limits: &Limits) -> Result<EventHead, String> {
    with_event(message, limits, |ev| {
        let Dyn::Struct(dynamic) = Dyn::from(ev) else { return Err("the Event is not a struct".into()) };
        let member = dynamic.which().map_err(|e| format!("the Event union does not read: {e}"))?;
        let name = member.and_then(|f| field_name(f).ok());
        Ok(EventHead { name, log_mono_time: ev.get_log_mono_time(), valid: ev.get_valid() })
    })
}

/// The whole event as a value: `{"logMonoTime": …, "valid": …, "<event>": {…}, …}`.
pub fn decode_event(message: &[u8], limits: &Limits) -> Result<Value, String> {
    with_event(message, limits, |ev| {
        to_value(Dyn::from(ev), limits.max_array_len).map_err(|e| format!("the event does not read: {e}"))
    })
}

fn is_pointer(ty: &capnp::introspect::Type) -> bool {
    matches!(
        ty.which(),
        TypeVariant::Text
            | TypeVariant::Data
            | TypeVariant::Struct(_)
            | TypeVariant::List(_)
            | TypeVariant::AnyPointer
            | TypeVariant::Capability
    )
}

fn to_value(v: Dyn<'_>, max_list: u64) -> capnp::Result<Value> {
    Ok(match v {
        Dyn::Void => Value::Null,
        Dyn::Bool(b) => Value::Bool(b),
        Dyn::Int8(x) => Value::I64(x.into()),
        Dyn::Int16(x) => Value::I64(x.into()),
        Dyn::Int32(x) => Value::I64(x.into()),
        Dyn::Int64(x) => Value::I64(x),
        Dyn::UInt8(x) => Value::U64(x.into()),
        Dyn::UInt16(x) => Value::U64(x.into()),
        Dyn::UInt32(x) => Value::U64(x.into()),
        Dyn::UInt64(x) => Value::U64(x),
        Dyn::Float32(x) => Value::F64(x.into()),
        Dyn::Float64(x) => Value::F64(x),
        Dyn::Enum(e) => match e.get_enumerant()? {
            Some(en) => Value::String(en.get_proto().get_name()?.to_str().unwrap_or("?").to_owned()),
            // An enumerant newer than the schema: its number.
            None => Value::U64(e.get_value().into()),
        },
        Dyn::Text(t) => Value::String(String::from_utf8_lossy(t.as_bytes()).into_owned()),
        Dyn::Data(d) => Value::Bytes(d.to_vec()),
        Dyn::List(list) => {
            if u64::from(list.len()) > max_list {
                return Err(capnp::Error::failed(format!(
                    "a list of {} elements is over limits.max_array_len ({max_list})",
                    list.len()
                )));
            }
            match list.element_type().which() {
                TypeVariant::Float32 => {
                    let mut out = Vec::with_capacity(list.len() as usize);
                    for x in list.iter() {
                        if let Dyn::Float32(f) = x? {
                            out.push(f);
                        }
                    }
                    Value::F32s(out)
                }
                TypeVariant::Float64 => {
                    let mut out = Vec::with_capacity(list.len() as usize);
                    for x in list.iter() {
                        if let Dyn::Float64(f) = x? {
                            out.push(f);
                        }
                    }
                    Value::F64s(out)
                }
                _ => Value::Array(list.iter().map(|x| to_value(x?, max_list)).collect::<capnp::Result<_>>()?),
            }
        }
        Dyn::Struct(s) => {
            let schema = s.get_schema();
            let mut fields = Vec::new();
            for f in schema.get_non_union_fields()? {
                if is_pointer(&f.get_type()) && !s.has(f)? {
                    continue;
                }
                fields.push((Name::from(field_name(f)?), to_value(s.get(f)?, max_list)?));
            }
            if let Some(f) = s.which()? {
                fields.push((Name::from(field_name(f)?), to_value(s.get(f)?, max_list)?));
            }
            Value::Struct(fields)
        }
        // Untyped pointers and interfaces carry nothing a log analysis reads.
        Dyn::AnyPointer(_) | Dyn::Capability(_) => Value::Null,
    })
}
