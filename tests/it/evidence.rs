//! A log is evidence: reading it writes nothing in or beside it, a read-only mount of it reads
//! as a writable copy does, and a recording that did not close (rows only in SQLite's
//! write-ahead log) is read whole and said to be so.

use crate::common::{bin, repo_root, scratch, shared_data};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file under `dir` with its SHA-256.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, String> {
    use sha2::Digest;
    crate::common::files_under(dir)
        .into_iter()
        .map(|rel| {
            let bytes = std::fs::read(dir.join(&rel)).expect("reads");
            (rel, sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect())
        })
        .collect()
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).expect("mkdir");
    for e in std::fs::read_dir(src).expect("lists").flatten() {
        std::fs::copy(e.path(), dst.join(e.file_name())).expect("copies");
    }
}

/// The inputs, each in a folder of its own: MCAP, ROS 1, ROS 2 with sqlite3 and mcap storage.
fn inputs(dir: &Path) -> Vec<PathBuf> {
    let mcap = dir.join("mcap");
    std::fs::create_dir_all(&mcap).expect("mkdir");
    std::fs::copy(repo_root().join("fixtures/sim/straight-drp-left.mcap"), mcap.join("drive.mcap")).expect("copies");
    let ros1 = dir.join("ros1");
    std::fs::create_dir_all(&ros1).expect("mkdir");
    std::fs::copy(shared_data().join("ros1/example-lz4.bag"), ros1.join("example-lz4.bag")).expect("copies");
    copy_dir(&shared_data().join("ros2/talker-db3"), &dir.join("talker-db3"));
    copy_dir(&shared_data().join("ros2/talker-mcap"), &dir.join("talker-mcap"));
    vec![mcap.join("drive.mcap"), ros1.join("example-lz4.bag"), dir.join("talker-db3"), dir.join("talker-mcap")]
}

#[test]
fn reading_a_log_writes_nothing_in_or_beside_it() {
    let dir = scratch("evidence-untouched");
    let logs = dir.join("logs");
    let inputs = inputs(&logs);
    let before = snapshot(&logs);
    let out = dir.join("out");
    for (i, log) in inputs.iter().enumerate() {
        let o = bin().arg("inspect").arg(log).output().expect("runs");
        assert!(o.status.success(), "{}: {}", log.display(), String::from_utf8_lossy(&o.stderr));
        // The ROS bags hold no lane perception: `analyze` refuses them (exit 2), after reading.
        let o =
            bin().arg("analyze").arg(log).arg("-o").arg(out.join(i.to_string())).arg("--quiet").output().expect("runs");
        assert!(matches!(o.status.code(), Some(0 | 2)), "{}: {}", log.display(), String::from_utf8_lossy(&o.stderr));
    }
    let o = bin().arg("audit").arg(&logs).arg("-o").arg(out.join("audit")).arg("--quiet").output().expect("runs");
    assert!(o.status.code().is_some(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(snapshot(&logs), before, "files appeared, vanished or changed in the input folders");
}

#[test]
fn a_read_only_mount_reads_as_a_writable_copy() {
    let dir = scratch("evidence-read-only");
    let bag = dir.join("bag");
    copy_dir(&shared_data().join("ros2/talker-db3"), &bag);
    let mount = dir.join("mount");
    std::fs::create_dir_all(&mount).expect("mkdir");
    let writable = bin().arg("inspect").arg(&bag).arg("--json").output().expect("runs");
    assert!(writable.status.success(), "{}", String::from_utf8_lossy(&writable.stderr));
    // A private mount namespace: the bag bound read-only (as behind a write blocker).
    let script = format!(
        "mount --bind '{bag}' '{mnt}' && mount -o remount,bind,ro '{mnt}' && ! touch '{mnt}/probe' 2>/dev/null && exec '{bin}' inspect '{mnt}' --json",
        bag = bag.display(),
        mnt = mount.display(),
        bin = env!("CARGO_BIN_EXE_alc-forensics")
    );
    let ro = std::process::Command::new("unshare").args(["-m", "sh", "-c", &script]).output().expect("unshare runs");
    assert!(ro.status.success(), "read-only mount: {}", String::from_utf8_lossy(&ro.stderr));
    let json = |o: &std::process::Output| -> serde_json::Value {
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        v.as_object_mut().expect("object").remove("path");
        v
    };
    assert_eq!(json(&ro), json(&writable), "the same report, provenance path aside");
    assert_eq!(json(&ro)["message_count"].as_u64(), Some(20));
}

#[test]
fn a_recording_that_did_not_close_is_read_whole_and_said_so() {
    // rosbag2's SQLite storage in WAL mode, the recorder killed before it checkpointed: the last
    // rows are only in `-wal` (an immutable read alone would not see them).
    let dir = scratch("evidence-wal");
    let bag = dir.join("bag");
    copy_dir(&shared_data().join("ros2/talker-db3"), &bag);
    let db = bag.join("talker.db3");
    let script = r#"
import os, sqlite3, sys
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute("PRAGMA journal_mode=WAL")
conn.execute("PRAGMA wal_autocheckpoint=0")
rows = conn.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id").fetchall()
conn.execute("BEGIN")
for t, ts, d in rows[:5]:
    conn.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES(?, ?, ?)", (t, ts + 10_000_000_000, d))
conn.execute("COMMIT")
os._exit(0)
"#;
    let o = std::process::Command::new(crate::common::python()).args(["-c", script]).arg(&db).output().expect("python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::metadata(bag.join("talker.db3-wal")).is_ok_and(|m| m.len() > 0), "the log is left");
    let before = snapshot(&bag);
    let o = bin().arg("inspect").arg(&bag).arg("--json").output().expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(r["message_count"].as_u64(), Some(25), "the 5 rows only in the write-ahead log count");
    let notes: Vec<&str> =
        r["diagnostics"].as_array().expect("diagnostics").iter().filter_map(|d| d["message"].as_str()).collect();
    assert!(
        notes
            .iter()
            .any(|n| n.contains("uncheckpointed write-ahead log") && n.contains("holds 5 of its 25 message rows")),
        "{notes:?}"
    );
    assert_eq!(snapshot(&bag), before, "the bag and its log are read from a copy, untouched");
}

#[test]
fn a_storage_in_a_folder_named_like_a_uri_query_opens_that_file() {
    // SQLite is opened through a URI: a `?`, `#` or `%` in the path is percent-encoded, so it
    // cannot cut the path short or add parameters (`?mode=rw`).
    let dir = scratch("evidence-uri").join("bag?mode=rw#x%41");
    copy_dir(&shared_data().join("ros2/talker-db3"), &dir);
    let before = snapshot(&dir);
    for target in [dir.clone(), dir.join("talker.db3")] {
        let o = bin().arg("inspect").arg(&target).arg("--json").output().expect("runs");
        assert!(o.status.success(), "{}: {}", target.display(), String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        assert_eq!(r["message_count"].as_u64(), Some(20), "{}", target.display());
    }
    assert_eq!(snapshot(&dir), before);
}
