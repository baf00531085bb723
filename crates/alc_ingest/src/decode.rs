//! Per-channel decoding: picks the decoder from the channel's message encoding and schema, and
//! falls back to the built-in catalogue when the file's schema is missing, unparsable or does
//! not match the bytes.

use crate::catalog;
use crate::msgdef::{Dialect, Registry, StructLayout};
use crate::source::ChannelInfo;
use crate::value::Value;
use crate::wire::{Decoded, WireError, decode_cdr, decode_ros1};
use alc_core::{DiagnosticKind, Limits};
use std::sync::Arc;

/// CDR serializers pad a message to a multiple of 4 bytes.
const CDR_MAX_PADDING: usize = 3;

#[derive(Debug, Clone)]
enum Codec {
    Json,
    /// A cereal `Event` (OpenPilot rlog/qlog).
    Cereal,
    Cdr(Arc<StructLayout>),
    Ros1(Arc<StructLayout>),
}

/// A decoded message, and a note when the file's own schema had to be replaced.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeOutcome {
    pub value: Value,
    /// Set when the built-in definition decoded a message the file's schema could not.
    pub fallback_note: Option<String>,
}

/// Why a message could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}")]
pub struct DecodeError {
    pub kind: DiagnosticKind,
    pub what: String,
}

/// The decoder of one channel, built once and used for each of its messages.
#[derive(Debug, Clone)]
pub struct ChannelDecoder {
    primary: Result<Codec, DecodeError>,
    fallback: Option<Codec>,
    limits: Limits,
}

impl ChannelDecoder {
    /// The decoder of `channel`, enforcing `limits` (JSON depth, array lengths).
    pub fn new(channel: &ChannelInfo, limits: &Limits) -> ChannelDecoder {
        let fallback = builtin_codec(channel);
        let primary = primary_codec(channel);
        ChannelDecoder { primary, fallback, limits: *limits }
    }

    /// Why the channel's own schema is unusable, if it is (reported once per channel).
    pub fn schema_problem(&self) -> Option<&DecodeError> {
        self.primary.as_ref().err()
    }

    /// Whether any decoder is available.
    pub fn usable(&self) -> bool {
        self.primary.is_ok() || self.fallback.is_some()
    }

    pub fn decode(&self, data: &[u8]) -> Result<DecodeOutcome, DecodeError> {
        let first = match &self.primary {
            Ok(codec) => run(codec, data, &self.limits),
            Err(e) => Err(e.clone()),
        };
        match (first, &self.fallback) {
            (Ok(value), _) => Ok(DecodeOutcome { value, fallback_note: None }),
            (Err(e), Some(fb)) => match run(fb, data, &self.limits) {
                Ok(value) => Ok(DecodeOutcome {
                    value,
                    fallback_note: Some(format!("{}; decoded with the built-in definition instead", e.what)),
                }),
                Err(_) => Err(e),
            },
            (Err(e), None) => Err(e),
        }
    }
}

fn run(codec: &Codec, data: &[u8], limits: &Limits) -> Result<Value, DecodeError> {
    let undecodable = |e: WireError| DecodeError { kind: DiagnosticKind::Undecodable, what: e.to_string() };
    let (decoded, max_trailing): (Decoded, usize) = match codec {
        Codec::Json => {
            check_json_shape(data, limits).map_err(|what| DecodeError { kind: DiagnosticKind::LimitExceeded, what })?;
            return serde_json::from_slice::<Value>(data)
                .map_err(|e| DecodeError { kind: DiagnosticKind::Undecodable, what: format!("invalid JSON: {e}") });
        }
        Codec::Cereal => {
            return crate::cereal::decode_event(data, limits)
                .map_err(|what| DecodeError { kind: DiagnosticKind::Undecodable, what });
        }
        Codec::Cdr(layout) => (decode_cdr(layout, data, limits).map_err(undecodable)?, CDR_MAX_PADDING),
        Codec::Ros1(layout) => (decode_ros1(layout, data, limits).map_err(undecodable)?, 0),
    };
    if decoded.trailing > max_trailing {
        return Err(DecodeError {
            kind: DiagnosticKind::SchemaMismatch,
            what: format!(
                "schema does not match the data: {} of {} bytes left after the last field",
                decoded.trailing,
                data.len()
            ),
        });
    }
    Ok(decoded.value)
}

/// Checks a JSON document's nesting depth and array lengths against the limits in one pass
/// over its bytes, before it is parsed (the parser would build every element first).
fn check_json_shape(data: &[u8], limits: &Limits) -> Result<(), String> {
    let max_depth = limits.max_json_depth as usize;
    // Per open bracket: whether it is an array, and its elements so far.
    let mut open: Vec<(bool, u64)> = Vec::new();
    let (mut in_string, mut escaped) = (false, false);
    for (i, &b) in data.iter().enumerate() {
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
            continue;
        }
        match b {
            b'"' => in_string = true,
            b'[' | b'{' => {
                open.push((b == b'[', 1));
                if open.len() > max_depth {
                    return Err(format!("JSON nested deeper than limits.max_json_depth ({max_depth}) at byte {i}"));
                }
            }
            b']' | b'}' => {
                open.pop();
            }
            b',' => {
                if let Some((true, n)) = open.last_mut() {
                    *n += 1;
                    if *n > limits.max_array_len {
                        return Err(format!(
                            "a JSON array has more than limits.max_array_len ({}) elements (at byte {i})",
                            limits.max_array_len
                        ));
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

fn primary_codec(channel: &ChannelInfo) -> Result<Codec, DecodeError> {
    let schema_err = |what: String| DecodeError { kind: DiagnosticKind::UnknownSchema, what };
    match channel.message_encoding.as_str() {
        "json" => Ok(Codec::Json),
        crate::cereal::ENCODING => Ok(Codec::Cereal),
        enc @ ("cdr" | "ros1") => {
            let dialect = if enc == "cdr" { Dialect::Ros2 } else { Dialect::Ros1 };
            let expected = if enc == "cdr" { "ros2msg" } else { "ros1msg" };
            if channel.schema.is_empty() {
                return Err(schema_err(format!("`{enc}` channel has no schema")));
            }
            if channel.schema_encoding != expected {
                return Err(schema_err(format!(
                    "schema encoding `{}` is not supported for `{enc}` (expected `{expected}`)",
                    channel.schema_encoding
                )));
            }
            let text =
                std::str::from_utf8(&channel.schema).map_err(|_| schema_err("schema text is not UTF-8".into()))?;
            let reg = Registry::parse(&channel.type_name, text, dialect)
                .map_err(|e| schema_err(format!("schema does not parse: {e}")))?;
            let std = match dialect {
                Dialect::Ros2 => catalog::ros2_registry(),
                Dialect::Ros1 => catalog::ros1_registry(),
            };
            let layout = reg
                .compile(&channel.type_name, Some(std))
                .map_err(|e| schema_err(format!("schema does not resolve: {e}")))?;
            Ok(match dialect {
                Dialect::Ros2 => Codec::Cdr(layout),
                Dialect::Ros1 => Codec::Ros1(layout),
            })
        }
        other => Err(DecodeError {
            kind: DiagnosticKind::UnknownEncoding,
            what: format!("message encoding `{other}` is not supported (json, cdr, ros1, cereal)"),
        }),
    }
}

/// The built-in definition of a well-known type, for CDR channels.
fn builtin_codec(channel: &ChannelInfo) -> Option<Codec> {
    if channel.message_encoding != "cdr" {
        return None;
    }
    let reg = catalog::ros2_registry();
    if !reg.contains(&channel.type_name) {
        return None;
    }
    reg.compile(&channel.type_name, None).ok().map(Codec::Cdr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn channel(encoding: &str, schema_encoding: &str, type_name: &str, schema: &str) -> ChannelInfo {
        ChannelInfo {
            id: 1,
            topic: "/t".into(),
            type_name: type_name.into(),
            message_encoding: encoding.into(),
            schema_encoding: schema_encoding.into(),
            schema: schema.as_bytes().to_vec(),
            metadata: BTreeMap::new(),
        }
    }

    #[test]
    fn wrong_schema_falls_back_to_catalogue() {
        // The talker bag's db3 stores "uint8 level" as the definition of rcl_interfaces/Log.
        let ch = channel("cdr", "ros2msg", "std_msgs/msg/String", "uint8 level");
        let d = ChannelDecoder::new(&ch, &Limits::DEFAULT);
        let mut data = vec![0, 1, 0, 0];
        data.extend(6u32.to_le_bytes());
        data.extend(b"hello\0");
        let out = d.decode(&data).expect("fallback decodes");
        assert_eq!(out.value.get("data"), Some(&Value::String("hello".into())));
        assert!(out.fallback_note.as_deref().is_some_and(|n| n.contains("schema does not match")));
    }

    #[test]
    fn mismatch_without_fallback_is_an_error() {
        let ch = channel("cdr", "ros2msg", "x/msg/Y", "uint8 a");
        let err =
            ChannelDecoder::new(&ch, &Limits::DEFAULT).decode(&[0, 1, 0, 0, 1, 2, 3, 4, 5, 6]).expect_err("mismatch");
        assert_eq!(err.kind, DiagnosticKind::SchemaMismatch);
    }

    #[test]
    fn json_depth_and_array_length_are_bounded_before_parsing() {
        let json = ChannelDecoder::new(&channel("json", "jsonschema", "x", "{}"), &Limits::DEFAULT);
        let deep = format!("{}{}", "[".repeat(65), "]".repeat(65));
        let e = json.decode(deep.as_bytes()).expect_err("too deep");
        assert_eq!(e.kind, DiagnosticKind::LimitExceeded);
        assert!(e.what.contains("limits.max_json_depth (64)"), "{}", e.what);
        let ok = format!("{}{}", "[".repeat(64), "]".repeat(64));
        assert!(json.decode(ok.as_bytes()).is_ok());
        // Brackets and commas inside strings do not count.
        assert!(json.decode(format!("{{\"a\": \"{}\\\" ,,,\"}}", "[".repeat(100)).as_bytes()).is_ok());
        let long = format!("[{}0]", "0,".repeat(1 << 20));
        let e = json.decode(long.as_bytes()).expect_err("too long");
        assert!(e.what.contains("limits.max_array_len (1048576)"), "{}", e.what);
        let fits = format!("[{}0]", "0,".repeat((1 << 20) - 1));
        assert!(json.decode(fits.as_bytes()).is_ok());
    }

    #[test]
    fn unknown_encoding_and_missing_schema() {
        let d = ChannelDecoder::new(&channel("protobuf", "protobuf", "a.B", ""), &Limits::DEFAULT);
        assert_eq!(d.schema_problem().map(|e| e.kind), Some(DiagnosticKind::UnknownEncoding));
        assert!(!d.usable());
        let d = ChannelDecoder::new(&channel("cdr", "", "x/msg/Y", ""), &Limits::DEFAULT);
        assert_eq!(d.schema_problem().map(|e| e.kind), Some(DiagnosticKind::UnknownSchema));
        let json = ChannelDecoder::new(&channel("json", "jsonschema", "x", "{}"), &Limits::DEFAULT);
        assert!(json.decode(b"{\"a\": 1}").is_ok());
        assert!(json.decode(b"{\"a\": ").is_err());
    }
}
