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

/// rosbag2's own test bags (`rosbag2_tests/resources`, both storages): every folder's per-topic
/// counts as its `metadata.yaml` lists them and as independent readers (PyYAML, Python's sqlite3,
/// the `mcap` package) count its storage files, split recordings included; the split folder
/// without metadata.yaml is read as one recording, its index rebuilt in memory as
/// `ros2 bag reindex` would, and a note says so.
#[test]
fn rosbag2_test_bags_match_their_metadata() {
    let root = shared_data().join("ros2/rosbag2-tests");
    let mut folders = Vec::new();
    for storage in ["mcap", "sqlite3"] {
        let mut stack = vec![root.join(storage)];
        while let Some(dir) = stack.pop() {
            let mut subdirs: Vec<_> = std::fs::read_dir(&dir)
                .expect("lists")
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            let has_storage = std::fs::read_dir(&dir)
                .expect("lists")
                .filter_map(Result::ok)
                .any(|e| e.path().extension().is_some_and(|x| x == "db3" || x == "mcap"));
            if dir.join("metadata.yaml").is_file() || has_storage {
                folders.push(dir);
            } else {
                subdirs.sort();
                stack.extend(subdirs);
            }
        }
    }
    folders.sort();
    let args: Vec<&Path> = folders.iter().map(|p| p.as_path()).collect();
    let reference: J = serde_json::from_slice(&run_python("tests/interop/rosbag2_counts.py", &args)).expect("json");
    let as_counts = |v: &J| -> BTreeMap<String, u64> {
        v.as_object().expect("object").iter().map(|(k, n)| (k.clone(), n.as_u64().expect("count"))).collect()
    };
    let (mut with_metadata, mut reindexed, mut split) = (0, 0, 0);
    for dir in &folders {
        let name = dir.strip_prefix(&root).expect("under root").display().to_string();
        let r = &reference[dir.to_str().expect("utf-8 path")];
        let storage = as_counts(&r["storage"]);
        assert!(!storage.is_empty(), "{name}: the reference counts messages");
        if r["files"].as_array().expect("files").len() > 1 {
            split += 1;
        }
        let report = inspect_json(dir);
        assert_eq!(report["format"], "ros2-bag", "{name}");
        let ours = counts(&report);
        let diags = report["diagnostics"].as_array().expect("diagnostics");
        assert!(
            diags.iter().all(|d| d["kind"] != "lost" && d["kind"] != "corrupt"),
            "{name}: no integrity finding on an intact bag: {diags:?}"
        );
        assert_eq!(report["integrity"]["complete"], true, "{name}");
        if r["metadata"].is_null() {
            reindexed += 1;
            assert_eq!(ours, storage, "{name}: a reindexed folder holds what its storage files hold");
            let note = diags
                .iter()
                .find(|d| d["kind"] == "note" && d["message"].as_str().is_some_and(|m| m.contains("no metadata.yaml")))
                .unwrap_or_else(|| panic!("{name}: the reindexing is said: {diags:?}"));
            let text = note["message"].as_str().expect("message");
            assert!(text.contains("ros2 bag reindex") && text.contains("split order"), "{name}: {text}");
            let files: Vec<&str> = r["files"].as_array().expect("files").iter().filter_map(J::as_str).collect();
            assert!(text.contains(&files.join(", ")), "{name}: every storage file named in split order: {text}");
        } else {
            with_metadata += 1;
            let metadata = as_counts(&r["metadata"]);
            assert_eq!(storage, metadata, "{name}: the independent readers agree with metadata.yaml");
            assert_eq!(ours, metadata, "{name}: topics and counts as metadata.yaml lists them");
        }
    }
    assert_eq!((with_metadata, reindexed), (12, 2), "every rosbag2 test bag was checked: {folders:?}");
    assert!(split >= 4, "split recordings across both storages were checked ({split})");
}

/// A ROS 2 service's event topic (`ros2 bag record --services`), written by the third-party
/// `rosbags` writer with the `.srv` definition rosbag2 stores (`SRV:` section, `---`): both
/// storages decode every event to the values written, with no unparseable-schema finding.
#[test]
fn ros2_service_events_decode_from_their_srv_definition() {
    let dir = scratch("service-events");
    let written: J = serde_json::from_slice(&run_python("tests/interop/service_events.py", &[&dir])).expect("json");
    let want = written["messages"].as_array().expect("messages");
    assert_eq!(want.len(), 8);
    for storage in ["services-db3", "services-mcap"] {
        let bag = dir.join(storage);
        let (ours, diags) = decode(&bag);
        // (the mcap writer stores no chunk CRC: a crc_absent finding is expected there)
        let schema_kinds = [DiagnosticKind::UnknownSchema, DiagnosticKind::SchemaMismatch, DiagnosticKind::Undecodable];
        assert!(
            !diags.entries().iter().any(|d| schema_kinds.contains(&d.kind)),
            "{storage}: the .srv definition parses: {:?}",
            diags.entries()
        );
        assert_eq!(ours.len(), want.len(), "{storage}");
        for ((_, topic, v), w) in ours.iter().zip(want) {
            assert_eq!(topic, "/add_two_ints/_service_event", "{storage}");
            let info = &v["info"];
            let flat = serde_json::json!({
                "event_type": info["event_type"],
                "sequence_number": info["sequence_number"],
                "client_gid": info["client_gid"],
                "stamp": info["stamp"],
                "request": v["request"],
                "response": v["response"],
            });
            json_eq(&flat, w, storage).unwrap_or_else(|e| panic!("{e}"));
        }
        let report = inspect_json(&bag);
        let topic = &report["topics"][0];
        assert_eq!(topic["type"], "example_interfaces/srv/AddTwoInts_Event", "{storage}");
        assert_eq!(topic["decoded"], topic["count"], "{storage}");
    }
}
