//! The real bags in `../shared/data`: topic lists and message counts as their own metadata says
//! (ROS 2: `metadata.yaml`) or as an independent reader sees them (ROS 1: rosbags), and every
//! message decodes to the same field values as an independent decoder.

use crate::common::{bin, json_eq, run_python, scratch, shared_data};
use alc_core::{DiagnosticKind, Diagnostics};
use serde_json::Value as J;
use std::collections::BTreeMap;
use std::path::Path;

fn decode(path: &Path) -> (Vec<(i64, String, J)>, Diagnostics) {
    let (out, diags) = crate::common::decode_all(path);
    (out.into_iter().map(|(t, topic, v, _)| (t, topic, v)).collect(), diags)
}

fn reference(args: &[&Path], name: &str) -> J {
    let out = scratch(name).join("ref.json");
    let mut all: Vec<&Path> = args.to_vec();
    all.push(&out);
    run_python("tests/interop/dump_reference.py", &all);
    serde_json::from_str(&std::fs::read_to_string(&out).expect("ref")).expect("json")
}

fn compare(ours: &[(i64, String, J)], reference: &J, what: &str) {
    let mut theirs: Vec<&J> = reference["messages"].as_array().expect("messages").iter().collect();
    theirs.sort_by(|a, b| {
        (a["log_time"].as_i64(), a["topic"].as_str()).cmp(&(b["log_time"].as_i64(), b["topic"].as_str()))
    });
    assert_eq!(ours.len(), theirs.len(), "{what}: message count");
    for ((t, topic, v), r) in ours.iter().zip(theirs) {
        assert_eq!((Some(*t), Some(topic.as_str())), (r["log_time"].as_i64(), r["topic"].as_str()), "{what}");
        json_eq(v, &r["value"], &format!("{what} {topic}")).unwrap_or_else(|e| panic!("{e}"));
    }
}

fn inspect_json(path: &Path) -> J {
    let out = bin().args(["inspect", "--json"]).arg(path).output().expect("runs");
    assert_eq!(out.status.code(), Some(0), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("json")
}

fn counts(report: &J) -> BTreeMap<String, u64> {
    report["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .map(|t| (t["name"].as_str().expect("name").to_owned(), t["count"].as_u64().expect("count")))
        .collect()
}

#[test]
fn ros1_bags_match_rosbags() {
    for name in ["example-bz2.bag", "example-lz4.bag"] {
        let path = shared_data().join("ros1").join(name);
        let reference = reference(&[&path], name);
        let (ours, diags) = decode(&path);
        assert!(diags.is_empty(), "{name}: {:?}", diags.entries());
        compare(&ours, &reference, name);
        let report = inspect_json(&path);
        assert_eq!(report["format"], "ros1-bag");
        assert_eq!(report["message_count"].as_u64(), Some(8647), "{name}");
        let want: BTreeMap<String, u64> = reference["topics"]
            .as_object()
            .expect("topics")
            .iter()
            .map(|(k, v)| (k.clone(), v["count"].as_u64().expect("n")))
            .collect();
        assert_eq!(counts(&report), want, "{name}");
        assert!(
            report["topics"].as_array().expect("t").iter().all(|t| t["decoded"] == t["count"]),
            "{name}: every message decodes"
        );
    }
    let empty = inspect_json(&shared_data().join("ros1/no-messages.bag"));
    assert_eq!(empty["message_count"].as_u64(), Some(0));
    assert_eq!(empty["integrity"]["complete"], true);
}

fn metadata_counts(dir: &Path) -> BTreeMap<String, u64> {
    let yaml: serde_norway::Value =
        serde_norway::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).expect("yaml")).expect("parses");
    yaml["rosbag2_bagfile_information"]["topics_with_message_count"]
        .as_sequence()
        .expect("topics")
        .iter()
        .map(|t| {
            (
                t["topic_metadata"]["name"].as_str().expect("name").to_owned(),
                t["message_count"].as_u64().expect("count"),
            )
        })
        .collect()
}

#[test]
fn ros2_bags_match_metadata_and_independent_decoders() {
    for name in ["cdr_test-mcap", "cdr_test-db3", "talker-mcap", "talker-db3"] {
        let dir = shared_data().join("ros2").join(name);
        let report = inspect_json(&dir);
        assert_eq!(report["format"], "ros2-bag", "{name}");
        assert_eq!(counts(&report), metadata_counts(&dir), "{name}: topics and counts as metadata.yaml lists them");
        assert!(
            report["topics"].as_array().expect("t").iter().all(|t| t["decoded"] == t["count"]),
            "{name}: every message decodes"
        );
    }
    // test_msgs BasicTypes and Arrays: every primitive and array type, against rosbags.
    for name in ["cdr_test-mcap", "cdr_test-db3"] {
        let dir = shared_data().join("ros2").join(name);
        let (ours, diags) = decode(&dir);
        assert!(!diags.has_damage(), "{name}: {:?}", diags.entries());
        compare(&ours, &reference(&[&dir], name), name);
    }
    // The talker bags (rosbags reads no messages from them): against mcap-ros2-support.
    let mcap_file = shared_data().join("ros2/talker-mcap/talker.mcap");
    let reference = reference(&[Path::new("--mcap"), &mcap_file], "talker");
    let (ours, _) = decode(&shared_data().join("ros2/talker-mcap"));
    compare(&ours, &reference, "talker-mcap");
    // talker-db3 stores placeholder definitions ("uint8 level" for rcl_interfaces/Log): the
    // mismatch is reported and the built-in definition decodes the same values.
    let (ours_db3, diags) = decode(&shared_data().join("ros2/talker-db3"));
    compare(&ours_db3, &reference, "talker-db3");
    let mismatch =
        diags.entries().into_iter().find(|d| d.kind == DiagnosticKind::SchemaMismatch).expect("mismatch reported");
    assert_eq!(mismatch.topic.as_deref(), Some("/rosout"));
    assert_eq!(mismatch.count, 10);
}
