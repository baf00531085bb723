//! Bad input: every kind of broken log gets the documented exit code and a clear message,
//! never a panic, and whatever was readable is still reported.
//!
//! Exit codes of `inspect`: 0 the log was read (damage is listed in the diagnostics), 2 the
//! input is not a readable log.

use crate::common::{bin, interop_dir, run_python, scratch};
use serde_json::Value as J;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

fn inspect(path: &Path) -> Output {
    bin().args(["inspect", "--json"]).arg(path).output().expect("runs")
}

/// Runs `inspect --json`, expecting exit 0, and returns the report.
fn readable(path: &Path) -> J {
    let out = inspect(path);
    assert_eq!(out.status.code(), Some(0), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("json")
}

/// Runs `inspect`, expecting exit 2 and one clear line on stderr containing `needle`.
fn unreadable(path: &Path, needle: &str) {
    let out = inspect(path);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}: {err}", path.display());
    assert!(out.stdout.is_empty());
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains(needle), "{err} should mention {needle:?}");
}

fn kinds(report: &J) -> Vec<String> {
    report["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .map(|d| d["kind"].as_str().expect("kind").to_owned())
        .collect()
}

fn diag<'a>(report: &'a J, kind: &str) -> Option<&'a J> {
    report["diagnostics"].as_array().expect("diagnostics").iter().find(|d| d["kind"] == kind)
}

fn count_of(report: &J, kind: &str) -> u64 {
    report["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .filter(|d| d["kind"] == kind)
        .map(|d| d["count"].as_u64().expect("count"))
        .sum()
}

fn decoded_total(report: &J) -> u64 {
    report["topics"].as_array().expect("topics").iter().map(|t| t["decoded"].as_u64().expect("decoded")).sum()
}

fn bad_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("bad-inputs");
        run_python("tests/interop/bad_inputs.py", &[&dir]);
        dir
    })
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write");
    p
}

/// Top-level MCAP records as `(opcode, offset, body_len)`.
fn mcap_records(bytes: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() - 8 {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().expect("8")) as usize;
        out.push((op, pos, len));
        pos += 9 + len;
    }
    out
}

#[test]
fn not_a_log() {
    let dir = scratch("not-a-log");
    unreadable(&write(&dir, "empty.mcap", b""), "is empty");
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let noise: Vec<u8> = (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    unreadable(&write(&dir, "random.bin", &noise), "not a log file");
    unreadable(&write(&dir, "short.mcap", b"\x89MCA"), "too short");
    unreadable(&dir.join("does-not-exist.mcap"), "cannot open");
    let bagdir = dir.join("bag-without-metadata");
    std::fs::create_dir_all(&bagdir).expect("mkdir");
    std::fs::copy(interop_dir().join("ros2-db3").join("ros2-db3.db3"), bagdir.join("ros2-db3.db3")).expect("copy");
    // A bag folder without metadata.yaml is read as one recording (reindexed in memory, with a
    // note); one with no storage file, or with both kinds, is refused with a reason.
    let lone = readable(&bagdir.join("ros2-db3.db3"));
    let reindexed = readable(&bagdir);
    assert_eq!(reindexed["topics"], lone["topics"], "the folder reads as its storage file");
    assert!(diag(&reindexed, "note").is_some_and(|d| d["message"].as_str().unwrap_or("").contains("ros2 bag reindex")));
    let empty = dir.join("empty-bag-folder");
    std::fs::create_dir_all(&empty).expect("mkdir");
    unreadable(&empty, "no .db3 or .mcap storage file");
    let mixed = dir.join("mixed-bag-folder");
    std::fs::create_dir_all(&mixed).expect("mkdir");
    std::fs::copy(interop_dir().join("ros2-db3").join("ros2-db3.db3"), mixed.join("a_0.db3")).expect("copy");
    std::fs::copy(interop_dir().join("cdr.mcap"), mixed.join("a_1.mcap")).expect("copy");
    unreadable(&mixed, "mixes .db3 and .mcap");
    unreadable(&write(&dir, "old.bag", b"#ROSBAG V1.2\nxxxxxxxx"), "unsupported bag format");
}

#[test]
fn truncated_logs_keep_everything_before_the_damage() {
    let dir = scratch("truncated");
    for name in ["json.mcap", "cdr.mcap", "ros1-lz4.bag", "ros1-none.bag"] {
        let full = std::fs::read(interop_dir().join(name)).expect("read");
        let total = decoded_total(&readable(&interop_dir().join(name)));
        let mut last = 0;
        for frac in [0.05, 0.3, 0.55, 0.8, 0.97] {
            let cut = (full.len() as f64 * frac) as usize;
            let report = readable(&write(&dir, &format!("cut-{frac}-{name}"), &full[..cut]));
            assert_eq!(report["integrity"]["complete"], false, "{name} cut at {cut}");
            assert!(kinds(&report).iter().any(|k| k == "truncated"), "{name} cut at {cut}: {:?}", kinds(&report));
            let got = decoded_total(&report);
            // A cut in the summary section loses no message; a cut in the data loses some.
            assert!(
                got >= last && got <= total,
                "{name} cut at {cut}: {got} messages (previous cut {last}, full {total})"
            );
            if frac < 0.5 {
                assert!(got < total, "{name} cut at {cut}: {got} of {total}");
            }
            last = got;
        }
        assert!(last > total / 2, "{name}: a cut at 97 % keeps most messages ({last} of {total})");
    }
    // A ROS 2 bag whose sqlite storage is cut short.
    let src = interop_dir().join("ros2-db3");
    let bag = dir.join("ros2-db3-cut");
    std::fs::create_dir_all(&bag).expect("mkdir");
    std::fs::copy(src.join("metadata.yaml"), bag.join("metadata.yaml")).expect("copy");
    let db = std::fs::read(src.join("ros2-db3.db3")).expect("db3");
    std::fs::write(bag.join("ros2-db3.db3"), &db[..db.len() / 2]).expect("write");
    let report = readable(&bag);
    assert!(kinds(&report).iter().any(|k| k == "corrupt" || k == "lost"), "{:?}", report["diagnostics"]);
}

#[test]
fn a_chunk_cut_by_the_end_of_the_file_yields_its_readable_part() {
    // The simulated fixtures hold one zstd chunk: cutting the file inside it must still give
    // the messages of its first part, growing with the cut, and say what was lost.
    let dir = scratch("cut-chunk");
    for name in ["curved-drp-right.mcap", "straight-benign.mcap"] {
        let path = crate::common::repo_root().join("fixtures/sim").join(name);
        let full = std::fs::read(&path).expect("read");
        let total = decoded_total(&readable(&path));
        let mut last = 0;
        for frac in [0.2, 0.5, 0.8] {
            let report =
                readable(&write(&dir, &format!("{frac}-{name}"), &full[..(full.len() as f64 * frac) as usize]));
            let got = decoded_total(&report);
            assert!(got > last && got < total, "{name} cut at {frac}: {got} of {total} (previous {last})");
            let lost = diag(&report, "lost").expect("a lost diagnostic");
            let msg = lost["message"].as_str().expect("message");
            assert!(msg.contains("messages recovered from its first"), "{lost}");
            if name.starts_with("curved") {
                // One chunk: everything delivered came from its readable part.
                assert!(msg.contains(&format!(": {got} messages recovered")), "{lost}");
            }
            assert!(kinds(&report).iter().any(|k| k == "truncated"));
            last = got;
        }
    }
}

#[test]
fn flipped_byte_in_a_zstd_chunk_costs_only_that_chunk() {
    let dir = scratch("flip-zstd");
    let path = interop_dir().join("json.mcap");
    let mut bytes = std::fs::read(&path).expect("read");
    let total = decoded_total(&readable(&path));
    let chunks: Vec<_> = mcap_records(&bytes).into_iter().filter(|r| r.0 == 0x06).collect();
    assert!(chunks.len() > 4, "several zstd chunks");
    let (_, off, len) = chunks[2];
    bytes[off + 9 + len / 2] ^= 0x5a;
    let report = readable(&write(&dir, "flipped.mcap", &bytes));
    let ks = kinds(&report);
    assert!(ks.iter().any(|k| k == "corrupt" || k == "crc_mismatch"), "{ks:?}");
    let lost = count_of(&report, "lost");
    let got = decoded_total(&report);
    if diag(&report, "corrupt").is_some() {
        assert!(lost > 0, "the damaged chunk's messages are counted from the message index");
        assert_eq!(got + lost, total, "every message is either read or counted as lost");
    } else {
        assert_eq!(report["integrity"]["chunk_crc_mismatched"], 1);
    }
    assert_eq!(
        report["integrity"]["chunks_unreadable"].as_u64().unwrap_or(0)
            + report["integrity"]["chunk_crc_verified"].as_u64().expect("n")
            + report["integrity"]["chunk_crc_mismatched"].as_u64().expect("n"),
        chunks.len() as u64
    );
}

#[test]
fn flipped_byte_in_a_crc_less_chunk_is_reported() {
    let dir = scratch("flip-nocrc");
    let src = interop_dir().join("ros2-mcap");
    let bag = dir.join("ros2-mcap");
    std::fs::create_dir_all(&bag).expect("mkdir");
    std::fs::copy(src.join("metadata.yaml"), bag.join("metadata.yaml")).expect("copy");
    let mut bytes = std::fs::read(src.join("ros2-mcap.mcap")).expect("mcap");
    let chunk = mcap_records(&bytes).into_iter().find(|r| r.0 == 0x06).expect("chunk");
    // The first record inside the uncompressed chunk starts after the chunk header: corrupt its
    // length so the chunk's record structure breaks.
    let header = 8 + 8 + 8 + 4 + 4 + 8;
    let inner = chunk.1 + 9 + header;
    bytes[inner + 8] ^= 0x7f;
    std::fs::write(bag.join("ros2-mcap.mcap"), &bytes).expect("write");
    let report = readable(&bag);
    assert_eq!(report["integrity"]["chunk_crc_absent"], 1, "rosbags writes CRC 0: reported absent, not verified");
    assert_eq!(report["integrity"]["chunk_crc_verified"], 0);
    let ks = kinds(&report);
    assert!(ks.iter().any(|k| k == "crc_absent"), "{ks:?}");
    assert!(ks.iter().any(|k| k == "corrupt"), "{ks:?}");
    assert!(ks.iter().any(|k| k == "lost"), "lost messages are counted: {ks:?}");
}

#[test]
fn bad_summary_falls_back_to_a_full_read() {
    let dir = scratch("bad-summary");
    let path = interop_dir().join("cdr.mcap");
    let total = decoded_total(&readable(&path));
    let bytes = std::fs::read(&path).expect("read");
    let recs = mcap_records(&bytes);
    let stats = recs.iter().find(|r| r.0 == 0x0b).expect("statistics in the summary");
    let mut flipped = bytes.clone();
    flipped[stats.1 + 9] ^= 0xff;
    let report = readable(&write(&dir, "summary-crc.mcap", &flipped));
    let d = diag(&report, "crc_mismatch").expect("summary CRC mismatch reported");
    assert!(d["message"].as_str().expect("m").contains("summary"), "{d}");
    assert_eq!(decoded_total(&report), total, "every message is still read linearly");
    // A footer whose summary start points past the footer.
    let mut bad_start = bytes.clone();
    let footer = bytes.len() - 8 - 20;
    bad_start[footer..footer + 8].copy_from_slice(&(bytes.len() as u64 * 2).to_le_bytes());
    let report = readable(&write(&dir, "summary-start.mcap", &bad_start));
    let d = diag(&report, "corrupt").expect("bad summary reported");
    assert!(d["message"].as_str().expect("m").contains("summary"), "{d}");
    assert_eq!(decoded_total(&report), total);
}

#[test]
fn unknown_encoding_and_mismatched_schemas_are_named() {
    let report = readable(&bad_dir().join("unknown-encoding.mcap"));
    let d = diag(&report, "unknown_encoding").expect("unknown encoding");
    assert_eq!(d["topic"], "/acme/lanes");
    assert!(d["message"].as_str().expect("m").contains("protobuf"));
    let perception =
        report["topics"].as_array().expect("t").iter().find(|t| t["name"] == "/alc/perception").expect("perception");
    assert_eq!(perception["decoded"], 5, "the other channel is unaffected");

    let report = readable(&bad_dir().join("schema-mismatch.mcap"));
    let mismatches: Vec<&J> =
        report["diagnostics"].as_array().expect("d").iter().filter(|d| d["kind"] == "schema_mismatch").collect();
    assert_eq!(mismatches.len(), 2, "{mismatches:?}");
    let thing = mismatches.iter().find(|d| d["topic"] == "/acme/thing").expect("thing");
    assert!(thing["message"].as_str().expect("m").contains("bytes left"), "{thing}");
    let vs = mismatches.iter().find(|d| d["topic"] == "/alc/vehicle_state").expect("vs");
    assert!(vs["message"].as_str().expect("m").contains("built-in definition"), "{vs}");
    let stream =
        report["streams"].as_array().expect("s").iter().find(|s| s["stream"] == "vehicle_state").expect("stream");
    assert_eq!(stream["valid"], 3, "the built-in definition recovers the catalogue type");
}

#[test]
fn nan_and_absurd_values_are_rejected_with_a_reason() {
    let report = readable(&bad_dir().join("bad-values.mcap"));
    let undecodable = diag(&report, "undecodable").expect("NaN is not JSON");
    assert!(undecodable["message"].as_str().expect("m").contains("invalid JSON"));
    let invalid: Vec<&J> =
        report["diagnostics"].as_array().expect("d").iter().filter(|d| d["kind"] == "invalid_value").collect();
    let perception = invalid.iter().find(|d| d["topic"] == "/alc/perception").expect("perception");
    assert_eq!(perception["count"], 2);
    let all = format!("{} {}", perception["message"], perception["examples"]);
    assert!(all.contains("absurd lateral offset") && all.contains("probability 3"), "{all}");
    let speed = invalid.iter().find(|d| d["topic"] == "/alc/vehicle_state").expect("speed");
    assert!(speed["message"].as_str().expect("m").contains("speed_mps"));
    let stream = report["streams"].as_array().expect("s").iter().find(|s| s["stream"] == "perception").expect("stream");
    assert_eq!((stream["count"].as_u64(), stream["valid"].as_u64()), (Some(4), Some(1)));
}

/// Many cuts and flips through the library: no input makes the reader panic.
#[test]
fn no_cut_or_flip_panics() {
    let dir = scratch("sweep");
    let topics = alc_ingest::TopicMap::default();
    for name in ["json.mcap", "cdr.mcap", "ros1-bz2.bag", "ros1-lz4.bag", "ros1-none.bag"] {
        let full = std::fs::read(interop_dir().join(name)).expect("read");
        let mut x: u64 = 0x2545_F491_4F6C_DD1D ^ full.len() as u64;
        for i in 0..40 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let pos = (x as usize) % full.len();
            let mut bytes = full.clone();
            if i % 2 == 0 {
                bytes.truncate(pos);
            } else {
                bytes[pos] ^= 1 << (x % 8);
            }
            let path = write(&dir, &format!("{i}-{name}"), &bytes);
            let result = std::panic::catch_unwind(|| {
                alc_ingest::inspect(&path, &topics, &alc_core::Limits::DEFAULT).map(|r| r.message_count)
            });
            assert!(result.is_ok(), "{name}: inspect panicked on variant {i} (pos {pos})");
        }
    }
}
