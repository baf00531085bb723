//! Serde for an optional setting that is on by default (`Option<T>` with `Some` as the
//! default): `None` is written `"off"`, `Some(value)` as the value itself, so a configuration
//! file can switch a component off (TOML has no null) and a written configuration reads back
//! as it was.
//!
//! ```
//! #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
//! struct Cfg {
//!     #[serde(with = "alc_core::off_or")]
//!     speed: Option<u32>,
//! }
//! let off: Cfg = serde_json::from_str(r#"{"speed": "off"}"#).unwrap();
//! assert_eq!(off, Cfg { speed: None });
//! assert_eq!(serde_json::to_string(&Cfg { speed: Some(3) }).unwrap(), r#"{"speed":3}"#);
//! ```

use schemars::JsonSchema;
use serde::de::{self, Deserializer, IntoDeserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::fmt;
use std::marker::PhantomData;

/// The word that switches a setting off.
pub const OFF: &str = "off";

pub fn serialize<T: Serialize, S: Serializer>(value: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
    match value {
        Some(v) => v.serialize(s),
        None => s.serialize_str(OFF),
    }
}

pub fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(d: D) -> Result<Option<T>, D::Error> {
    d.deserialize_any(OffOrVisitor(PhantomData))
}

struct OffOrVisitor<T>(PhantomData<T>);

impl<'de, T: Deserialize<'de>> Visitor<'de> for OffOrVisitor<T> {
    type Value = Option<T>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{OFF}` or a setting")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
        if v == OFF {
            return Ok(None);
        }
        T::deserialize(v.into_deserializer()).map(Some)
    }

    fn visit_string<E: de::Error>(self, v: String) -> Result<Self::Value, E> {
        self.visit_str(&v)
    }

    fn visit_map<A: de::MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
        T::deserialize(de::value::MapAccessDeserializer::new(map)).map(Some)
    }

    fn visit_bool<E: de::Error>(self, v: bool) -> Result<Self::Value, E> {
        T::deserialize(v.into_deserializer()).map(Some)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
        T::deserialize(v.into_deserializer()).map(Some)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
        T::deserialize(v.into_deserializer()).map(Some)
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
        T::deserialize(v.into_deserializer()).map(Some)
    }
}

/// The JSON Schema of such a setting: `"off"` or the setting (`#[schemars(with = "OffOr<T>")]`).
#[derive(Debug, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum OffOr<T> {
    Off(Off),
    On(T),
}

/// The word `off`.
#[derive(Debug, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Off {
    Off,
}

#[cfg(test)]
mod tests {
    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        a: f64,
    }

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Kind {
        L1,
        Wls,
    }

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Cfg {
        #[serde(with = "super")]
        inner: Option<Inner>,
        #[serde(with = "super")]
        kind: Option<Kind>,
    }

    #[test]
    fn off_and_values_round_trip_and_errors_name_the_field() {
        for cfg in [
            Cfg { inner: Some(Inner { a: 2.5 }), kind: Some(Kind::Wls) },
            Cfg { inner: None, kind: None },
            Cfg { inner: None, kind: Some(Kind::L1) },
        ] {
            let json = serde_json::to_string(&cfg).expect("json");
            assert_eq!(serde_json::from_str::<Cfg>(&json).expect("parses"), cfg, "{json}");
        }
        assert_eq!(
            serde_json::to_string(&Cfg { inner: None, kind: Some(Kind::L1) }).expect("json"),
            r#"{"inner":"off","kind":"l1"}"#
        );
        let err =
            serde_json::from_str::<Cfg>(r#"{"inner": {"a": 1, "b": 2}, "kind": "l1"}"#).expect_err("unknown field");
        assert!(err.to_string().contains("unknown field `b`"), "{err}");
        let err = serde_json::from_str::<Cfg>(r#"{"inner": "off", "kind": "l2"}"#).expect_err("unknown variant");
        assert!(err.to_string().contains("l2"), "{err}");
    }
}
