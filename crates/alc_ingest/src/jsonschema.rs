//! JSON Schemas for `json` channels, generated from the catalogue's `.msg` files so the two
//! cannot drift apart. A JSON message has exactly the ROS 2 field tree
//! (`header.stamp.sec` / `header.stamp.nanosec`).

use crate::catalog::{ROS2_MESSAGES, ros2_registry};
use crate::msgdef::{Arity, Layout, Primitive, StructLayout};
use serde_json::{Value as J, json};

/// The JSON Schema of one catalogue type (`alc_msgs/msg/LanePerception`).
pub fn json_schema(type_name: &str) -> Option<J> {
    let layout = ros2_registry().compile(type_name, None).ok()?;
    let mut schema = struct_schema(&layout);
    let obj = schema.as_object_mut()?;
    obj.insert("$schema".into(), json!("https://json-schema.org/draft/2020-12/schema"));
    obj.insert("$id".into(), json!(format!("alc-forensics/{type_name}")));
    obj.insert("title".into(), json!(type_name));
    obj.insert(
        "description".into(),
        json!(format!(
            "{type_name} as a JSON message: the ROS 2 field tree, SI units, generated from schemas/ros2/{type_name}.msg"
        )),
    );
    Some(schema)
}

/// Every generated schema as `(relative path under schemas/jsonschema, pretty JSON text)`.
pub fn all_json_schemas() -> Vec<(String, String)> {
    ROS2_MESSAGES
        .iter()
        .filter_map(|(name, _)| {
            let schema = json_schema(name)?;
            let text = serde_json::to_string_pretty(&schema).ok()? + "\n";
            Some((format!("{name}.json"), text))
        })
        .collect()
}

fn struct_schema(s: &StructLayout) -> J {
    let mut props = serde_json::Map::new();
    let mut required = Vec::new();
    for f in &s.fields {
        let element = match &f.element {
            Layout::Primitive(p) => primitive_schema(*p),
            Layout::Struct(inner) => struct_schema(inner),
        };
        let schema = match (f.arity, &f.element) {
            (Arity::Single, _) => element,
            // Bytes: an array of integers, or base64 text as foxglove writes them.
            (Arity::Sequence, Layout::Primitive(Primitive::UInt8)) => json!({
                "oneOf": [
                    {"type": "array", "items": element},
                    {"type": "string", "contentEncoding": "base64"}
                ]
            }),
            (Arity::Sequence, _) => json!({"type": "array", "items": element}),
            (Arity::Fixed(n), _) => json!({"type": "array", "items": element, "minItems": n, "maxItems": n}),
        };
        required.push(J::String(f.name.to_string()));
        props.insert(f.name.to_string(), schema);
    }
    json!({"type": "object", "properties": props, "required": required})
}

fn primitive_schema(p: Primitive) -> J {
    let int = |min: i128, max: i128| json!({"type": "integer", "minimum": min, "maximum": max});
    match p {
        Primitive::Bool => json!({"type": "boolean"}),
        Primitive::Int8 => int(i8::MIN.into(), i8::MAX.into()),
        Primitive::UInt8 => int(0, u8::MAX.into()),
        Primitive::Int16 => int(i16::MIN.into(), i16::MAX.into()),
        Primitive::UInt16 => int(0, u16::MAX.into()),
        Primitive::Int32 => int(i32::MIN.into(), i32::MAX.into()),
        Primitive::UInt32 => int(0, u32::MAX.into()),
        Primitive::Int64 => int(i64::MIN.into(), i64::MAX.into()),
        Primitive::UInt64 => int(0, u64::MAX.into()),
        Primitive::Float32 | Primitive::Float64 => json!({"type": "number"}),
        Primitive::String | Primitive::WString => json!({"type": "string"}),
        Primitive::Time | Primitive::Duration => json!({
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}},
            "required": ["sec", "nanosec"]
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_perception_schema_has_the_ros2_tree() {
        let s = json_schema("alc_msgs/msg/LanePerception").expect("schema");
        assert_eq!(
            s["properties"]["header"]["properties"]["stamp"]["properties"]["nanosec"]["maximum"],
            json!(u32::MAX)
        );
        assert_eq!(s["properties"]["left"]["properties"]["model_std"]["type"], json!("array"));
        let plan = json_schema("alc_msgs/msg/LanePlan").expect("schema");
        assert_eq!(plan["properties"]["d_poly"]["minItems"], json!(4));
    }

    /// The committed files under `schemas/jsonschema` are what the generator writes.
    /// `ALC_UPDATE_SCHEMAS=1 cargo test -p alc_ingest` rewrites them.
    #[test]
    fn committed_json_schemas_are_current() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../schemas/jsonschema");
        let update = std::env::var_os("ALC_UPDATE_SCHEMAS").is_some();
        for (rel, text) in all_json_schemas() {
            let path = root.join(&rel);
            if update {
                std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
                std::fs::write(&path, &text).expect("write");
                continue;
            }
            let committed = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                committed == text,
                "{} is out of date; regenerate with ALC_UPDATE_SCHEMAS=1 cargo test -p alc_ingest",
                path.display()
            );
        }
    }
}
