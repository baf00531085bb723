//! The machine contracts: every JSON the tool writes carries its format name and version, its
//! nanosecond times come with seconds since the start beside them, and its floats carry no
//! arithmetic noise; its JSON Schema is closed (`additionalProperties: false`), has an `$id`,
//! and pins the format and version as constants.
//!
//! The rules, applied to a serialised value and to its generated schema alike:
//!
//! - `format_name` and `format_version` lead the top-level object;
//! - every key `<stem>_ns` holding an integer (or null) gets a sibling `<stem>_s`: seconds since
//!   the start of the log (`t0`), so consumers that read numbers as doubles (JavaScript, jq)
//!   lose nothing; arrays of ns pairs (`true_attack_intervals`) get `<key>_s`;
//! - floats are written at 15 significant digits, the shortest form that round-trips
//!   (`6.800000000000001` → `6.8`): the rounding is below 1e-15 relative, arithmetic noise.

use serde_json::{Map, Value};

/// A JSON output's name and version.
#[derive(Debug, Clone, Copy)]
pub struct Format {
    pub name: &'static str,
    pub version: &'static str,
    /// The schema file under `schemas/`.
    pub schema_file: &'static str,
    /// The schema of the value before [`to_contract`], generated from its type.
    pub value_schema: fn() -> schemars::Schema,
}

/// `report.json`.
pub const REPORT: Format = Format {
    name: "alc-forensics.report",
    version: alc_analyze::REPORT_VERSION,
    schema_file: "report.schema.json",
    value_schema: || schemars::schema_for!(alc_analyze::Report),
};
/// `analyze --json`.
pub const ANALYZE_SUMMARY: Format = Format {
    name: "alc-forensics.analyze-summary",
    version: "1.2",
    schema_file: "analyze-summary.schema.json",
    value_schema: || schemars::schema_for!(AnalyzeSummary),
};
/// `inspect --json`.
pub const INSPECT: Format = Format {
    name: "alc-forensics.inspect",
    version: "1.4",
    schema_file: "inspect.schema.json",
    value_schema: || schemars::schema_for!(alc_ingest::InspectReport),
};
/// `simulate --json`.
pub const SIMULATE_SUMMARY: Format = Format {
    name: "alc-forensics.simulate-summary",
    version: "1.0",
    schema_file: "simulate-summary.schema.json",
    value_schema: || schemars::schema_for!(SimulateSummary),
};

/// Every format, for the schema files and their tests.
pub const ALL: [Format; 4] = [REPORT, ANALYZE_SUMMARY, INSPECT, SIMULATE_SUMMARY];

/// Keys of arrays of `[start_ns, end_ns]` pairs.
const NS_PAIR_ARRAYS: [&str; 1] = ["true_attack_intervals"];

impl Format {
    /// The schema's `$id`.
    pub fn id(&self) -> String {
        format!("urn:alc-forensics:schema:{}:{}", self.name.trim_start_matches("alc-forensics."), self.version)
    }
}

/// 15 significant digits, shortest round-trip form.
pub fn clean_float(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{x:.14e}").parse().unwrap_or(x)
}

fn secs(ns: &Value, t0: Option<i64>) -> Value {
    match (ns.as_i64(), t0) {
        (Some(ns), Some(t0)) => {
            serde_json::Number::from_f64(clean_float((ns - t0) as f64 / 1e9)).map_or(Value::Null, Value::Number)
        }
        _ => Value::Null,
    }
}

fn clean(v: &mut Value, t0: Option<i64>) {
    match v {
        Value::Number(n) if n.is_f64() => {
            if let Some(x) = n.as_f64().and_then(|x| serde_json::Number::from_f64(clean_float(x))) {
                *n = x;
            }
        }
        Value::Array(xs) => xs.iter_mut().for_each(|x| clean(x, t0)),
        Value::Object(m) => {
            let mut out = Map::new();
            for (k, mut x) in std::mem::take(m) {
                clean(&mut x, t0);
                let extra =
                    if let Some(stem) = k.strip_suffix("_ns").filter(|_| x.is_i64() || x.is_u64() || x.is_null()) {
                        Some((format!("{stem}_s"), secs(&x, t0)))
                    } else if NS_PAIR_ARRAYS.contains(&k.as_str()) {
                        let pairs = x
                            .as_array()
                            .map(|a| {
                                a.iter()
                                    .map(|p| {
                                        Value::Array(
                                            p.as_array()
                                                .map(|p| p.iter().map(|t| secs(t, t0)).collect())
                                                .unwrap_or_default(),
                                        )
                                    })
                                    .collect()
                            })
                            .unwrap_or_default();
                        Some((format!("{k}_s"), Value::Array(pairs)))
                    } else {
                        None
                    };
                out.insert(k, x);
                if let Some((k, x)) = extra {
                    out.insert(k, x);
                }
            }
            *m = out;
        }
        _ => {}
    }
}

/// The value as written: format and version first, seconds beside nanoseconds (since `t0`),
/// floats without noise.
pub fn to_contract(format: Format, mut v: Value, t0: Option<i64>) -> Value {
    clean(&mut v, t0);
    let mut out = Map::new();
    out.insert("format_name".into(), Value::String(format.name.into()));
    out.insert("format_version".into(), Value::String(format.version.into()));
    if let Value::Object(m) = v {
        for (k, x) in m {
            out.insert(k, x);
        }
    }
    Value::Object(out)
}

/// Pretty JSON with a final newline.
pub fn to_string_pretty(format: Format, v: Value, t0: Option<i64>) -> String {
    serde_json::to_string_pretty(&to_contract(format, v, t0)).unwrap_or_default() + "\n"
}

fn seconds_schema() -> Value {
    serde_json::json!({"type": ["number", "null"], "description": "The `_ns` time beside it in seconds since the start of the log (null when that is null or the log has no start)."})
}

/// Closes every object schema that lists properties, and adds the `_s` siblings.
fn close(v: &mut Value) {
    match v {
        Value::Array(xs) => xs.iter_mut().for_each(close),
        Value::Object(m) => {
            for (_, x) in m.iter_mut() {
                close(x);
            }
            if let Some(Value::Object(props)) = m.get_mut("properties") {
                let extra: Vec<(String, Value)> = props
                    .keys()
                    .filter_map(|k| {
                        if let Some(stem) = k.strip_suffix("_ns") {
                            Some((format!("{stem}_s"), seconds_schema()))
                        } else if NS_PAIR_ARRAYS.contains(&k.as_str()) {
                            Some((format!("{k}_s"), serde_json::json!({"type": "array", "items": {"type": "array", "items": seconds_schema(), "minItems": 2, "maxItems": 2}})))
                        } else {
                            None
                        }
                    })
                    .collect();
                for (k, s) in extra {
                    props.entry(k).or_insert(s);
                }
                if !m.contains_key("additionalProperties") {
                    m.insert("additionalProperties".into(), Value::Bool(false));
                }
            }
        }
        _ => {}
    }
}

/// The closed schema of `format` from the schema of its value: `$id`, closed objects, the
/// `_s` siblings, `format` and `format_version` as required constants.
pub fn schema(format: Format, mut schema: Value) -> Value {
    close(&mut schema);
    if let Value::Object(m) = &mut schema {
        m.insert("$id".into(), Value::String(format.id()));
        if let Some(Value::Object(props)) = m.get_mut("properties") {
            let mut out = Map::new();
            out.insert(
                "format_name".into(),
                serde_json::json!({"const": format.name, "description": "The output format's name."}),
            );
            out.insert(
                "format_version".into(),
                serde_json::json!({"const": format.version, "description": "The format's version."}),
            );
            for (k, x) in std::mem::take(props) {
                out.insert(k, x);
            }
            *props = out;
        }
        if let Some(Value::Object(props)) = m.get_mut("properties")
            && let Some(v) = props.get_mut("report_version")
        {
            *v = serde_json::json!({"const": alc_analyze::REPORT_VERSION, "description": "The report format's version (also `format_version`)."});
        }
        let required = m.entry("required").or_insert_with(|| Value::Array(Vec::new()));
        if let Value::Array(r) = required {
            r.insert(0, Value::String("format_version".into()));
            r.insert(0, Value::String("format_name".into()));
        }
    }
    schema
}

/// The schema as written to `schemas/<file>`.
pub fn schema_text(format: Format, s: Value) -> String {
    serde_json::to_string_pretty(&schema(format, s)).unwrap_or_default() + "\n"
}

/// `analyze --json`: the analysis in one object, for scripts.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct AnalyzeSummary {
    pub log: String,
    /// The path's bytes in base64, present only when the path is not UTF-8 (then `log` shows
    /// each invalid sequence as U+FFFD).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_base64: Option<String>,
    pub output_dir: String,
    pub files: Vec<String>,
    pub frames: u64,
    pub attack_windows: Vec<alc_detect::AttackWindow>,
    pub detection: Option<alc_detect::DetectionMetrics>,
    pub pipelines: alc_analyze::Pipelines,
    pub deviation_reduction_pct: Option<f64>,
    pub best_mitigation: Option<alc_analyze::BestPipeline>,
    pub missing_streams: Vec<alc_analyze::MissingStream>,
    /// Diagnostics, counted.
    pub diagnostics: u64,
    pub notes: Vec<String>,
    /// Wall time of the analysis and its outputs, s (the one figure that varies between runs).
    pub wall_s: f64,
}

/// `simulate --json`.
#[derive(Debug, Clone, serde::Serialize, schemars::JsonSchema)]
pub struct SimulateSummary {
    pub output: String,
    /// The pipeline whose stack drove.
    pub stack: String,
    pub frames: u64,
    /// Largest |offset from the lane centre|, m, and its signed value.
    pub max_abs_offset_m: f64,
    pub offset_at_max_m: f64,
    /// Seconds from the drive's start.
    pub time_of_max_s: f64,
    pub attack_onset_s: Option<f64>,
    pub first_departure_s: Option<f64>,
    pub mpc_failures: u64,
}

/// A format's schema file, generated from its type and closed.
pub fn schema_of(format: Format) -> String {
    schema_text(format, serde_json::to_value((format.value_schema)()).unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_lose_their_noise_and_nothing_else() {
        assert_eq!(clean_float(6.800000000000001), 6.8);
        assert_eq!(clean_float(1.4500000000000002), 1.45);
        assert_eq!(clean_float(0.1 + 0.2), 0.3);
        assert_eq!(clean_float(0.017387355710492294), 0.0173873557104923);
        assert_eq!(clean_float(-2.5e-300), -2.5e-300);
        for x in [std::f64::consts::PI, 1.0 / 3.0, 1e-9, 123_456.789] {
            assert!(((clean_float(x) - x) / x).abs() < 1e-14, "{x}");
        }
    }

    #[test]
    fn nanoseconds_get_seconds_beside_them_and_the_format_leads() {
        let v = serde_json::json!({"start_time_ns": 1_000_000_000_i64, "w": [{"end_time_ns": 3_500_000_000_i64, "x": 0.30000000000000004}], "none_ns": null, "true_attack_intervals": [[2_000_000_000_i64, 2_250_000_000_i64]]});
        let out = to_contract(INSPECT, v, Some(1_000_000_000));
        let keys: Vec<&String> = out.as_object().expect("object").keys().collect();
        assert_eq!(keys[..2], [&"format_name".to_owned(), &"format_version".to_owned()]);
        assert_eq!(out["start_time_s"], 0.0);
        assert_eq!(out["w"][0]["end_time_s"], 2.5);
        assert_eq!(out["w"][0]["x"], 0.3);
        assert_eq!(out["none_s"], Value::Null);
        assert_eq!(out["true_attack_intervals_s"], serde_json::json!([[1.0, 1.25]]));
    }

    #[test]
    fn schemas_are_closed_and_pin_the_format() {
        let s = schema(
            REPORT,
            serde_json::json!({"type": "object", "properties": {"a_ns": {"type": "integer"}, "m": {"type": "object", "additionalProperties": {"type": "number"}}, "o": {"type": "object", "properties": {"b": {}}}}, "required": ["a_ns"]}),
        );
        assert_eq!(s["additionalProperties"], false);
        assert_eq!(s["properties"]["o"]["additionalProperties"], false);
        assert_eq!(s["properties"]["m"]["additionalProperties"]["type"], "number", "maps stay open");
        assert!(s["properties"]["a_s"].is_object());
        assert_eq!(s["properties"]["format_version"]["const"], alc_analyze::REPORT_VERSION);
        assert_eq!(s["required"][0], "format_name");
        assert!(s["$id"].as_str().is_some_and(|id| id.starts_with("urn:alc-forensics:schema:report:")));
    }
}
