//! A dynamic message value: what every decoder (json, cdr, ros1) produces.
//!
//! Primitive arrays keep a typed representation (`F32s`, `F64s`, `Bytes`) so that the 192-point
//! lane arrays decode without one allocation per element.

use std::sync::Arc;

/// A field name, shared between the compiled schema and every decoded message.
pub type Name = Arc<str>;

/// A decoded message or part of one.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Null,
    Bool(bool),
    I64(i64),
    U64(u64),
    F64(f64),
    String(String),
    /// `uint8[]`, `byte[]`, `char[]` (ROS 1) arrays and binary blobs.
    Bytes(Vec<u8>),
    /// `float32[]` arrays.
    F32s(Vec<f32>),
    /// `float64[]` arrays.
    F64s(Vec<f64>),
    Array(Vec<Value>),
    /// Fields in schema (or JSON document) order.
    Struct(Vec<(Name, Value)>),
}

impl Value {
    /// The field `name` of a struct.
    pub fn get(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fields) => fields.iter().find(|(n, _)| &**n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The value at a dotted path (`header.stamp.sec`).
    pub fn path(&self, path: &str) -> Option<&Value> {
        path.split('.').try_fold(self, |v, name| v.get(name))
    }

    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::F64(v) => Some(v),
            Value::I64(v) => Some(v as f64),
            Value::U64(v) => Some(v as f64),
            _ => None,
        }
    }

    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::I64(v) => Some(v),
            Value::U64(v) => i64::try_from(v).ok(),
            Value::F64(v) if v.fract() == 0.0 && v.abs() < 9.0e15 => Some(v as i64),
            _ => None,
        }
    }

    pub fn as_u64(&self) -> Option<u64> {
        match *self {
            Value::U64(v) => Some(v),
            Value::I64(v) => u64::try_from(v).ok(),
            Value::F64(v) if v.fract() == 0.0 && (0.0..9.0e15).contains(&v) => Some(v as u64),
            _ => None,
        }
    }

    pub fn as_bool(&self) -> Option<bool> {
        match *self {
            Value::Bool(b) => Some(b),
            Value::I64(v) if v == 0 || v == 1 => Some(v == 1),
            Value::U64(v) if v <= 1 => Some(v == 1),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    /// A numeric array as `f32`s, whatever its representation. `None` if any element is not a
    /// number.
    pub fn to_f32_vec(&self) -> Option<Vec<f32>> {
        match self {
            Value::F32s(v) => Some(v.clone()),
            Value::F64s(v) => Some(v.iter().map(|&x| x as f32).collect()),
            Value::Bytes(v) => Some(v.iter().map(|&x| f32::from(x)).collect()),
            Value::Array(items) => items.iter().map(|x| x.as_f64().map(|f| f as f32)).collect(),
            _ => None,
        }
    }

    /// A numeric array as `f64`s.
    pub fn to_f64_vec(&self) -> Option<Vec<f64>> {
        match self {
            Value::F32s(v) => Some(v.iter().map(|&x| f64::from(x)).collect()),
            Value::F64s(v) => Some(v.clone()),
            Value::Bytes(v) => Some(v.iter().map(|&x| f64::from(x)).collect()),
            Value::Array(items) => items.iter().map(Value::as_f64).collect(),
            _ => None,
        }
    }

    /// Number of elements of an array value (any representation).
    pub fn array_len(&self) -> Option<usize> {
        match self {
            Value::Bytes(v) => Some(v.len()),
            Value::F32s(v) => Some(v.len()),
            Value::F64s(v) => Some(v.len()),
            Value::Array(v) => Some(v.len()),
            _ => None,
        }
    }

    /// A JSON rendering, used by tests and by `--json` dumps. Non-finite floats become strings
    /// (`"NaN"`, `"inf"`), since JSON has no such numbers.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::Value as J;
        fn num(f: f64) -> J {
            serde_json::Number::from_f64(f).map_or_else(|| J::String(f.to_string()), J::Number)
        }
        match self {
            Value::Null => J::Null,
            Value::Bool(b) => J::Bool(*b),
            Value::I64(v) => J::from(*v),
            Value::U64(v) => J::from(*v),
            Value::F64(v) => num(*v),
            Value::String(s) => J::String(s.clone()),
            Value::Bytes(b) => J::Array(b.iter().map(|&x| J::from(x)).collect()),
            Value::F32s(v) => J::Array(v.iter().map(|&x| num(f64::from(x))).collect()),
            Value::F64s(v) => J::Array(v.iter().map(|&x| num(x)).collect()),
            Value::Array(v) => J::Array(v.iter().map(Value::to_json).collect()),
            Value::Struct(fields) => J::Object(fields.iter().map(|(n, v)| (n.to_string(), v.to_json())).collect()),
        }
    }

    /// From a parsed JSON document. Numbers become `I64`/`U64` when integral, else `F64`.
    pub fn from_json(json: serde_json::Value) -> Value {
        use serde_json::Value as J;
        match json {
            J::Null => Value::Null,
            J::Bool(b) => Value::Bool(b),
            J::Number(n) => {
                if let Some(i) = n.as_i64() {
                    Value::I64(i)
                } else if let Some(u) = n.as_u64() {
                    Value::U64(u)
                } else {
                    Value::F64(n.as_f64().unwrap_or(f64::NAN))
                }
            }
            J::String(s) => Value::String(s),
            J::Array(items) => Value::Array(items.into_iter().map(Value::from_json).collect()),
            J::Object(map) => {
                Value::Struct(map.into_iter().map(|(k, v)| (Name::from(k), Value::from_json(v))).collect())
            }
        }
    }
}

/// Deserialises any self-describing document (JSON) straight into a [`Value`], without an
/// intermediate tree. Arrays of numbers with at least one non-integer become `F64s`.
impl<'de> serde::Deserialize<'de> for Value {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Value, D::Error> {
        d.deserialize_any(ValueVisitor)
    }
}

struct ValueVisitor;

impl<'de> serde::de::Visitor<'de> for ValueVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::I64(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(i64::try_from(v).map_or(Value::U64(v), Value::I64))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Value::F64(v))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items: Vec<Value> = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        while let Some(v) = seq.next_element()? {
            items.push(v);
        }
        let numeric = items.iter().all(|v| matches!(v, Value::F64(_) | Value::I64(_) | Value::U64(_)));
        if numeric && items.iter().any(|v| matches!(v, Value::F64(_))) {
            return Ok(Value::F64s(items.iter().filter_map(Value::as_f64).collect()));
        }
        Ok(Value::Array(items))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut fields = Vec::new();
        while let Some((k, v)) = map.next_entry::<String, Value>()? {
            fields.push((Name::from(k), v));
        }
        Ok(Value::Struct(fields))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_and_conversions() {
        let v = Value::from_json(serde_json::json!({
            "header": {"stamp": {"sec": 3, "nanosec": 5}},
            "x": [0, 1.5, 2],
            "flag": true
        }));
        assert_eq!(v.path("header.stamp.sec").and_then(Value::as_i64), Some(3));
        assert_eq!(v.get("x").and_then(Value::to_f32_vec), Some(vec![0.0, 1.5, 2.0]));
        assert_eq!(v.get("flag").and_then(Value::as_bool), Some(true));
        assert!(v.path("header.nope").is_none());
        assert_eq!(Value::F64(f64::NAN).to_json(), serde_json::json!("NaN"));
    }
}
