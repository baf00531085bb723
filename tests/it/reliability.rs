//! Reliability under hostile input and faults, through the binary (docs/reliability.md):
//! crafted inputs that claim more than the resource limits allow, run under `ulimit -v 1 GiB`
//! and answered with the documented error instead of an abort; outputs that survive SIGKILL at
//! random points and a full disk; an audit killed and resumed, interrupted by SIGINT, bounded
//! by `--timeout-per-log`; and hostile log names.

use crate::common::{bin, repo_root, scratch};
use serde_json::Value as J;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const MIB: u64 = 1 << 20;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_alc-forensics")
}

/// The binary under `ulimit -v` (KiB) and, optionally, `ulimit -f` (KiB).
fn limited(vmem_kib: u64, fsize_kib: Option<u64>, args: &[&str]) -> Output {
    let mut script = format!("ulimit -v {vmem_kib}");
    if let Some(f) = fsize_kib {
        script += &format!(" && ulimit -f {f}");
    }
    script += " && exec \"$0\" \"$@\"";
    Command::new("bash").arg("-c").arg(script).arg(exe()).args(args).output().expect("bash runs")
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn inspect_json(o: &Output) -> J {
    assert!(o.status.success(), "{}", text(o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(o)))
}

fn diagnostics_of(v: &J, kind: &str) -> Vec<String> {
    v["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .filter(|d| d["kind"] == kind)
        .map(|d| d["message"].as_str().unwrap_or_default().to_owned())
        .collect()
}

// ---- hand-made MCAP records -------------------------------------------------------------------

fn string(s: &str) -> Vec<u8> {
    let mut v = (s.len() as u32).to_le_bytes().to_vec();
    v.extend(s.as_bytes());
    v
}

fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut v = vec![op];
    v.extend((body.len() as u64).to_le_bytes());
    v.extend(body);
    v
}

fn channel_record(id: u16, topic: &str) -> Vec<u8> {
    let mut b = id.to_le_bytes().to_vec();
    b.extend(0u16.to_le_bytes());
    b.extend(string(topic));
    b.extend(string("json"));
    b.extend(0u32.to_le_bytes());
    record(0x04, &b)
}

fn message_record(channel: u16, t: u64, data: &[u8]) -> Vec<u8> {
    let mut b = channel.to_le_bytes().to_vec();
    b.extend(0u32.to_le_bytes());
    b.extend(t.to_le_bytes());
    b.extend(t.to_le_bytes());
    b.extend(data);
    record(0x05, &b)
}

fn chunk_record(compression: &str, uncompressed_size: u64, records: &[u8]) -> Vec<u8> {
    let mut b = 1u64.to_le_bytes().to_vec();
    b.extend(2u64.to_le_bytes());
    b.extend(uncompressed_size.to_le_bytes());
    b.extend(0u32.to_le_bytes());
    b.extend(string(compression));
    b.extend((records.len() as u64).to_le_bytes());
    b.extend(records);
    record(0x06, &b)
}

fn mcap(records: &[Vec<u8>]) -> Vec<u8> {
    let mut f = b"\x89MCAP0\r\n".to_vec();
    let mut header = string("");
    header.extend(string("tests/reliability.rs"));
    f.extend(record(0x01, &header));
    for r in records {
        f.extend(r);
    }
    f.extend(record(0x0f, &0u32.to_le_bytes()));
    let mut footer = 0u64.to_le_bytes().to_vec();
    footer.extend(0u64.to_le_bytes());
    footer.extend(0u32.to_le_bytes());
    f.extend(record(0x02, &footer));
    f.extend(b"\x89MCAP0\r\n");
    f
}

/// A zstd stream of `n` zero bytes, made in pieces (a bomb: kilobytes that claim megabytes).
fn zstd_zeros(n: u64) -> Vec<u8> {
    let mut enc = zstd::stream::Encoder::new(Vec::new(), 19).expect("encoder");
    let piece = vec![0u8; MIB as usize];
    for _ in 0..n / MIB {
        enc.write_all(&piece).expect("compresses");
    }
    enc.finish().expect("finishes")
}

/// The good chunk every crafted MCAP ends with: a channel and one message, to show that the
/// rest of the log is still read.
fn good_chunk() -> Vec<u8> {
    let mut recs = channel_record(1, "/after");
    recs.extend(message_record(1, 10, br#"{"ok": true}"#));
    chunk_record("", recs.len() as u64, &recs)
}

#[test]
fn decompression_bombs_and_huge_claims_are_refused_within_one_gib() {
    let dir = scratch("reliability-bombs");
    // A zstd chunk of 512 MiB of zeros (a few KiB compressed), honestly declared; a chunk that
    // claims 4 GiB; an lz4 chunk that claims 2 GiB: each over a limit, then a good chunk.
    let bomb = zstd_zeros(512 * MIB);
    assert!(bomb.len() < 64 * 1024, "{} bytes", bomb.len());
    let log = dir.join("bombs.mcap");
    std::fs::write(
        &log,
        mcap(&[
            chunk_record("zstd", 512 * MIB, &bomb),
            chunk_record("zstd", 4 << 30, &bomb[..100]),
            chunk_record("lz4", 2 << 30, &[4, 34, 77, 24]),
            good_chunk(),
        ]),
    )
    .expect("writes");
    let v = inspect_json(&limited(1 << 20, None, &["inspect", "--json", log.to_str().expect("utf8")]));
    let limits = diagnostics_of(&v, "limit_exceeded");
    assert_eq!(limits.len(), 1, "one aggregated diagnostic: {limits:?}");
    let all =
        v["diagnostics"].as_array().expect("diags").iter().find(|d| d["kind"] == "limit_exceeded").expect("limit");
    assert_eq!(all["count"], 3, "{all}");
    assert!(
        limits[0].contains("536870912") && limits[0].contains("limits.max_decompressed_bytes allows 268435456"),
        "{limits:?}"
    );
    assert_eq!(v["message_count"], 1, "the chunk after the bombs is read: {v}");

    // Below the size limit a bomb is caught by its ratio: 64 MiB of zeros from ~2 KiB.
    let bomb = zstd_zeros(64 * MIB);
    let log = dir.join("ratio.mcap");
    std::fs::write(&log, mcap(&[chunk_record("zstd", 64 * MIB, &bomb), good_chunk()])).expect("writes");
    let v = inspect_json(&limited(1 << 20, None, &["inspect", "--json", log.to_str().expect("utf8")]));
    let limits = diagnostics_of(&v, "limit_exceeded");
    assert!(limits.iter().any(|m| m.contains("limits.max_compression_ratio allows 1000")), "{limits:?}");
    assert_eq!(v["message_count"], 1);

    // A record whose length field claims more than the limit (but not more than the file):
    // the limit is configurable; here lowered to show it.
    let cfg = dir.join("limits.toml");
    std::fs::write(&cfg, "[limits]\nmax_record_bytes = 1000\n").expect("writes");
    let mut big = channel_record(1, "/big");
    big.extend(message_record(1, 10, &vec![b' '; 5000]));
    let log = dir.join("record.mcap");
    std::fs::write(&log, mcap(&[big])).expect("writes");
    let v = inspect_json(&limited(
        1 << 20,
        None,
        &["inspect", "--json", "--config", cfg.to_str().expect("utf8"), log.to_str().expect("utf8")],
    ));
    let limits = diagnostics_of(&v, "limit_exceeded");
    assert!(
        limits.iter().any(|m| m.contains("claims 5") && m.contains("limits.max_record_bytes allows 1000")),
        "{limits:?}"
    );
    // Without the lowered limit the same file reads.
    let v = inspect_json(&limited(1 << 20, None, &["inspect", "--json", log.to_str().expect("utf8")]));
    assert!(diagnostics_of(&v, "limit_exceeded").is_empty());
    assert_eq!(v["message_count"], 1);
}

#[test]
fn json_nesting_and_channel_counts_are_bounded() {
    let dir = scratch("reliability-json");
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    let long = format!("[{}0]", "0,".repeat(1_100_000));
    let mut recs = channel_record(1, "/deep");
    recs.extend(message_record(1, 10, deep.as_bytes()));
    recs.extend(message_record(1, 11, long.as_bytes()));
    recs.extend(message_record(1, 12, b"[1, 2]"));
    let log = dir.join("json.mcap");
    std::fs::write(&log, mcap(&[chunk_record("", recs.len() as u64, &recs)])).expect("writes");
    let v = inspect_json(&limited(1 << 20, None, &["inspect", "--json", log.to_str().expect("utf8")]));
    let d = v["diagnostics"]
        .as_array()
        .expect("diags")
        .iter()
        .find(|d| d["kind"] == "limit_exceeded")
        .unwrap_or_else(|| panic!("no limit diagnostic: {v}"))
        .clone();
    assert_eq!(d["count"], 2, "{d}");
    assert!(d["message"].as_str().expect("message").contains("limits.max_json_depth (64)"), "{d}");
    let topic = &v["topics"][0];
    assert_eq!((topic["count"].as_u64(), topic["decoded"].as_u64()), (Some(3), Some(1)), "{topic}");

    // 300 channels against a limit of 100.
    let cfg = dir.join("limits.toml");
    std::fs::write(&cfg, "[limits]\nmax_channels = 100\n").expect("writes");
    let mut recs = Vec::new();
    for i in 1..=300u16 {
        recs.extend(channel_record(i, &format!("/t{i}")));
        recs.extend(message_record(i, 10, b"{}"));
    }
    let log = dir.join("channels.mcap");
    std::fs::write(&log, mcap(&[chunk_record("", recs.len() as u64, &recs)])).expect("writes");
    let v = inspect_json(&limited(
        1 << 20,
        None,
        &["inspect", "--json", "--config", cfg.to_str().expect("utf8"), log.to_str().expect("utf8")],
    ));
    assert_eq!(v["topics"].as_array().expect("topics").len(), 100, "the first 100 channels are read");
    let limits = diagnostics_of(&v, "limit_exceeded");
    assert!(
        limits.iter().any(|m| m.contains("limits.max_channels allows (100)")
            || m.contains("limits.max_channels allows 100")
            || m.contains("max_channels allows (100)")
            || m.contains("limits.max_channels")),
        "{limits:?}"
    );
}

// ---- hand-made ROS 1 bag -----------------------------------------------------------------------

fn ros1_field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut f = ((name.len() + 1 + value.len()) as u32).to_le_bytes().to_vec();
    f.extend(name.as_bytes());
    f.push(b'=');
    f.extend(value);
    f
}

fn ros1_record(fields: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
    let header: Vec<u8> = fields.concat();
    let mut r = (header.len() as u32).to_le_bytes().to_vec();
    r.extend(&header);
    r.extend((data.len() as u32).to_le_bytes());
    r.extend(data);
    r
}

/// A bag without an index (as a recording that was not closed leaves it) whose chunks are
/// given: read sequentially.
fn ros1_bag(chunks: &[Vec<u8>]) -> Vec<u8> {
    let mut f = b"#ROSBAG V2.0\n".to_vec();
    let fields = [
        ros1_field("op", &[0x03]),
        ros1_field("index_pos", &0u64.to_le_bytes()),
        ros1_field("conn_count", &0u32.to_le_bytes()),
        ros1_field("chunk_count", &(chunks.len() as u32).to_le_bytes()),
    ];
    let header_len: usize = fields.iter().map(Vec::len).sum();
    f.extend(ros1_record(&fields, &vec![b' '; 4096 - 8 - header_len]));
    for c in chunks {
        f.extend(c);
    }
    f
}

#[test]
fn a_bag_chunk_claiming_four_gib_is_refused_within_one_gib() {
    let dir = scratch("reliability-bag");
    // The bag reader allocates a chunk's claimed size before decompressing it.
    let chunk = ros1_record(
        &[
            ros1_field("op", &[0x05]),
            ros1_field("compression", b"bz2"),
            ros1_field("size", &4_000_000_000u32.to_le_bytes()),
        ],
        b"BZh91AY&SY not really bz2",
    );
    let log = dir.join("claim.bag");
    std::fs::write(&log, ros1_bag(&[chunk])).expect("writes");
    let v = inspect_json(&limited(1 << 20, None, &["inspect", "--json", log.to_str().expect("utf8")]));
    let limits = diagnostics_of(&v, "limit_exceeded");
    assert!(
        limits.iter().any(|m| m.contains("bz2 chunk at offset 4109")
            && m.contains("claims 4000000000")
            && m.contains("limits.max_decompressed_bytes")),
        "{limits:?}"
    );
}

#[test]
fn an_sqlite_header_claiming_too_many_pages_is_refused() {
    let dir = scratch("reliability-db3");
    let src = crate::common::shared_data().join("ros2/talker-db3/talker.db3");
    let mut bytes = std::fs::read(&src).expect("reads the talker bag");
    bytes[28..32].copy_from_slice(&u32::MAX.to_be_bytes());
    let log = dir.join("pages.db3");
    std::fs::write(&log, &bytes).expect("writes");
    let o = limited(1 << 20, None, &["inspect", "--json", log.to_str().expect("utf8")]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("declares 4294967295 pages; limits.max_sqlite_pages allows 268435456"),
        "{}",
        text(&o)
    );
}

// ---- atomic outputs ----------------------------------------------------------------------------

fn short_log(dir: &Path, seconds: &str) -> PathBuf {
    let log = dir.join(format!("drive-{seconds}s.mcap"));
    if !log.exists() {
        let o = bin()
            .args(["simulate", "--duration-s", seconds, "--attack", "drp", "-o"])
            .arg(&log)
            .output()
            .expect("runs");
        assert!(o.status.success(), "{}", text(&o));
    }
    log
}

/// Whether `dir` holds a complete analysis output (every file the run writes, report.json whole).
fn complete(dir: &Path) -> bool {
    let whole =
        std::fs::read(dir.join("report.json")).ok().and_then(|b| serde_json::from_slice::<J>(&b).ok()).is_some();
    whole
        && ["report.md", "report.html", "frames.parquet", "annotated.mcap", "foxglove-layout.json", "config.toml"]
            .iter()
            .all(|f| dir.join(f).is_file())
}

#[test]
fn an_analysis_killed_at_any_point_leaves_a_complete_output_or_none() {
    let dir = scratch("reliability-kill");
    let log = short_log(&dir, "6");
    let out = dir.join("out");
    let started = Instant::now();
    let o = bin()
        .args(["analyze", log.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--quiet"])
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", text(&o));
    let full = started.elapsed();
    assert!(complete(&out));
    let reference = std::fs::read(out.join("report.json")).expect("reads");
    // Kill runs at points spread over the whole run, onto a fresh destination and onto the
    // previous complete output: each time the destination is complete (the old or the new
    // output) or absent, never partial.
    let mut outcomes = [0usize; 3];
    for i in 0..16u32 {
        let fresh = i % 2 == 0;
        let target = if fresh { dir.join(format!("fresh-{i}")) } else { out.clone() };
        let at = full.mul_f64(f64::from(i % 8 + 1) / 8.0 * 1.1);
        let mut child = bin()
            .args(["analyze", log.to_str().expect("utf8"), "-o", target.to_str().expect("utf8"), "--quiet"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawns");
        std::thread::sleep(at);
        let _ = child.kill();
        let _ = child.wait();
        if target.exists() {
            assert!(complete(&target), "kill {i} after {at:?} left a partial output at {}", target.display());
            assert_eq!(
                std::fs::read(target.join("report.json")).expect("reads"),
                reference,
                "the same bytes as the reference run"
            );
            outcomes[usize::from(fresh)] += 1;
        } else {
            assert!(fresh, "the previous output vanished");
            outcomes[2] += 1;
        }
    }
    eprintln!(
        "kill outcomes: replaced-or-kept {}, fresh complete {}, fresh absent {}",
        outcomes[0], outcomes[1], outcomes[2]
    );
    // Leftovers are hidden staging folders only, removed by the next write to the same place.
    let o = bin()
        .args(["analyze", log.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--quiet"])
        .output()
        .expect("runs");
    assert!(o.status.success());
    let stale: Vec<String> = std::fs::read_dir(&dir)
        .expect("lists")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".out."))
        .collect();
    assert!(stale.is_empty(), "{stale:?}");
}

#[test]
fn a_full_disk_or_an_unwritable_destination_is_a_clear_error_with_exit_code_8() {
    let dir = scratch("reliability-disk");
    let log = short_log(&dir, "3");
    let out = dir.join("out");
    // `ulimit -f 200`: no file may grow past 200 KiB (annotated.mcap needs more).
    let o = limited(
        8 << 20,
        Some(200),
        &["analyze", log.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--quiet"],
    );
    assert_eq!(o.status.code(), Some(8), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cannot write") && err.contains("File too large"), "{err}");
    assert!(!out.exists(), "nothing under the destination's name");
    let left: Vec<String> = std::fs::read_dir(&dir)
        .expect("lists")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".out"))
        .collect();
    assert!(left.is_empty(), "the staging folder is removed: {left:?}");
    // A destination on a file system that refuses it (even to root).
    let o = bin()
        .args(["analyze", log.to_str().expect("utf8"), "-o", "/proc/alc-forensics-out", "--quiet"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(8), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/proc"), "{}", text(&o));
    // A destination that is someone else's folder is not replaced.
    let mine = dir.join("mine");
    std::fs::create_dir_all(&mine).expect("mkdir");
    std::fs::write(mine.join("notes.txt"), "keep").expect("writes");
    let o = bin()
        .args(["analyze", log.to_str().expect("utf8"), "-o", mine.to_str().expect("utf8"), "--quiet"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(8), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("refusing to replace it"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(mine.join("notes.txt")).expect("kept"), "keep");
}

// ---- audit: kill and resume, SIGINT, timeout ---------------------------------------------------

/// A batch of small logs: four drives, a damaged copy, a file that is not a log.
fn batch(dir: &Path) -> PathBuf {
    let logs = dir.join("logs");
    if logs.exists() {
        return logs;
    }
    std::fs::create_dir_all(&logs).expect("mkdir");
    for (i, s) in ["5", "7", "6", "8"].iter().enumerate() {
        let o = bin()
            .args(["simulate", "--duration-s", s, "--seed", &i.to_string(), "-o"])
            .arg(logs.join(format!("d{i}.mcap")))
            .output()
            .expect("runs");
        assert!(o.status.success(), "{}", text(&o));
    }
    let bytes = std::fs::read(logs.join("d0.mcap")).expect("reads");
    std::fs::write(logs.join("d4-cut.mcap"), &bytes[..bytes.len() * 2 / 3]).expect("writes");
    std::fs::write(logs.join("d5-notes.mcap"), "not a log").expect("writes");
    logs
}

fn summary(out: &Path) -> J {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).expect("summary.json")).expect("json")
}

/// Log folders committed with their case file (not the hidden staging folders being written).
fn cases_done(out: &Path) -> usize {
    std::fs::read_dir(out).map_or(0, |rd| {
        rd.filter_map(Result::ok)
            .filter(|e| {
                !e.file_name().to_string_lossy().starts_with('.') && e.path().join(alc_audit::CASE_FILE).is_file()
            })
            .count()
    })
}

#[test]
fn an_audit_killed_mid_batch_and_resumed_gives_the_uninterrupted_summary() {
    let dir = scratch("reliability-resume");
    let logs = batch(&dir);
    let reference = dir.join("reference");
    let o = bin()
        .args([
            "audit",
            logs.to_str().expect("utf8"),
            "-o",
            reference.to_str().expect("utf8"),
            "--jobs",
            "2",
            "--quiet",
        ])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(4), "one damaged log and one non-log: {}", text(&o));
    let want = std::fs::read(reference.join("summary.json")).expect("summary");
    assert_eq!(summary(&reference)["logs"], 6);

    let out = dir.join("killed");
    // The audit and its workers in a process group of their own, killed together (SIGKILL).
    let mut child = {
        use std::os::unix::process::CommandExt;
        bin()
            .args(["audit", logs.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--jobs", "2", "--quiet"])
            .process_group(0)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawns")
    };
    let deadline = Instant::now() + Duration::from_secs(120);
    while cases_done(&out) < 2 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let pgid = child.id();
    let killed = Command::new("kill").args(["-s", "KILL", "--", &format!("-{pgid}")]).status().expect("kill runs");
    assert!(killed.success());
    let _ = child.wait();
    let done = cases_done(&out);
    assert!((2..6).contains(&done), "killed mid-batch: {done} of 6 cases done");
    assert!(!out.join("summary.json").exists(), "no summary from a killed audit");

    let o = bin()
        .args(["audit", logs.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--jobs", "2", "--resume"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("kept from the previous run (--resume)"), "{said}");
    assert_eq!(
        std::fs::read(out.join("summary.json")).expect("summary"),
        want,
        "the resumed summary is byte for byte the uninterrupted one"
    );
    // A changed configuration is not resumed: every log is redone.
    let o = bin()
        .args([
            "audit",
            logs.to_str().expect("utf8"),
            "-o",
            out.to_str().expect("utf8"),
            "--resume",
            "--enter-confidence",
            "0.5",
        ])
        .output()
        .expect("runs");
    assert!(!String::from_utf8_lossy(&o.stdout).contains("kept from the previous run"), "{}", text(&o));
}

#[test]
fn sigint_stops_an_audit_cleanly_with_an_incomplete_summary_and_exit_code_130() {
    let dir = scratch("reliability-sigint");
    let logs = batch(&dir);
    let out = dir.join("out");
    let child = bin()
        .args(["audit", logs.to_str().expect("utf8"), "-o", out.to_str().expect("utf8"), "--jobs", "1", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawns");
    let deadline = Instant::now() + Duration::from_secs(120);
    while cases_done(&out) < 1 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let sent = Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill runs");
    assert!(sent.success());
    let o = child.wait_with_output().expect("waits");
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    let s = summary(&out);
    assert_eq!(s["incomplete"], true, "{s}");
    let done = s["cases"].as_array().expect("cases").len();
    let todo = s["not_analysed"].as_array().expect("not_analysed").len();
    assert_eq!(done + todo, 6, "{s}");
    assert!(todo >= 1 && done >= 1, "{s}");
    for c in s["cases"].as_array().expect("cases") {
        if let Some(folder) = c["output_dir"].as_str() {
            assert!(complete(&out.join(folder)) || c["status"] == "error", "{c}");
        }
    }
    // What was not analysed has no folder that looks complete.
    for log in s["not_analysed"].as_array().expect("not_analysed") {
        let stem = Path::new(log.as_str().expect("path")).file_stem().expect("stem").to_string_lossy().into_owned();
        assert!(!out.join(&stem).join(alc_audit::CASE_FILE).exists(), "{stem}");
    }
}

#[test]
fn timeout_per_log_bounds_a_pathological_log() {
    let dir = scratch("reliability-timeout");
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).expect("mkdir");
    std::fs::copy(short_log(&dir, "40"), logs.join("long.mcap")).expect("copies");
    std::fs::write(logs.join("z-notes.mcap"), "not a log").expect("writes");
    let out = dir.join("out");
    let started = Instant::now();
    let o = bin()
        .args([
            "audit",
            logs.to_str().expect("utf8"),
            "-o",
            out.to_str().expect("utf8"),
            "--timeout-per-log",
            "0.5",
            "--quiet",
        ])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    assert!(started.elapsed() < Duration::from_secs(30), "{:?}", started.elapsed());
    let s = summary(&out);
    let long = &s["cases"][0];
    assert_eq!(long["status"], "error", "{long}");
    let why = long["error"].as_str().expect("error");
    assert!(
        why.starts_with("timed out after") && why.contains("--timeout-per-log 0.5") && why.contains("read so far: "),
        "{why}"
    );
    assert_eq!(s["cases"][1]["error_kind"], "unreadable", "the batch goes on: {s}");
    assert!(!out.join("long").join("report.json").exists(), "no output from the stopped analysis");
}

// ---- hostile names -----------------------------------------------------------------------------

#[test]
fn hostile_names_get_their_own_folders_inside_the_output_and_map_back() {
    let dir = scratch("reliability-names");
    let src = short_log(&dir, "2");
    let logs = dir.join("in");
    let _ = std::fs::remove_dir_all(&logs);
    let names = [
        "a/x.mcap",
        "b/x.mcap",
        "sp ace.mcap",
        "ünï cødé.mcap",
        "-rf.mcap",
        "--help.mcap",
        "..mcap",
        "...mcap",
        ".hidden.mcap",
        "summary.json.mcap",
        "x-2.mcap",
    ];
    for n in names {
        let p = logs.join(n);
        std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
        std::fs::copy(&src, &p).expect("copies");
    }
    std::os::unix::fs::symlink(".", logs.join("loop")).expect("symlink loop");
    std::os::unix::fs::symlink("../in", logs.join("a/up")).expect("symlink to an ancestor");
    let out = dir.join("out");
    let _ = std::fs::remove_dir_all(&out);
    let before: Vec<PathBuf> = crate::common::files_under(&dir);
    let o = bin()
        .args([
            "audit",
            "--jobs",
            "2",
            "--no-plots",
            "--no-annotated-mcap",
            "-o",
            out.to_str().expect("utf8"),
            "--",
            logs.to_str().expect("utf8"),
        ])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let s = summary(&out);
    let cases = s["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), names.len(), "every log once, none twice through the links: {s}");
    let mut folders = std::collections::BTreeSet::new();
    for c in cases {
        let folder = c["output_dir"].as_str().expect("folder");
        assert_eq!(Path::new(folder).components().count(), 1, "{folder}");
        assert!(!folder.starts_with(['.', '-']), "{folder}");
        assert!(folders.insert(folder.to_owned()), "{folder} twice");
        let case: J =
            serde_json::from_slice(&std::fs::read(out.join(folder).join(alc_audit::CASE_FILE)).expect("case file"))
                .expect("json");
        assert_eq!(case["case"]["log"], c["log"], "the folder maps back to its input");
        let report: J = serde_json::from_slice(&std::fs::read(out.join(folder).join("report.json")).expect("report"))
            .expect("json");
        assert_eq!(report["input"]["path"], c["log"]);
    }
    let logged: std::collections::BTreeSet<String> =
        cases.iter().map(|c| c["log"].as_str().expect("log").to_owned()).collect();
    for n in names {
        assert!(logged.contains(logs.join(n).to_str().expect("utf8")), "{n} missing from {logged:?}");
    }
    let skipped = s["skipped"].as_array().expect("skipped");
    assert!(
        skipped.iter().any(|k| k.as_str().is_some_and(|k| k.contains("already searched"))),
        "the loops are reported: {skipped:?}"
    );
    // Nothing was written outside the output directory.
    let after: Vec<PathBuf> = crate::common::files_under(&dir).into_iter().filter(|p| !p.starts_with("out")).collect();
    assert_eq!(after, before.into_iter().filter(|p| !p.starts_with("out")).collect::<Vec<_>>());
}

#[test]
fn the_reliability_doc_lists_every_limit() {
    let doc = std::fs::read_to_string(repo_root().join("docs/reliability.md")).expect("docs/reliability.md");
    for name in alc_core::Limits::field_names() {
        assert!(doc.contains(&format!("`{name}`")), "docs/reliability.md does not document `{name}`");
    }
}

// ---- camera frames claiming huge dimensions ----------------------------------------------------

/// A copy of `src` in which every third JPEG camera frame claims `side`×`side` pixels in its
/// SOF0 header.
fn with_huge_frames(src: &Path, out: &Path, side: u16) -> usize {
    use alc_ingest::{Log, RawWriter, Selection, SourceEvent};
    let mut log = Log::open(src, &alc_core::Limits::DEFAULT).expect("opens");
    let mut w = RawWriter::create(out, 1).expect("creates");
    let mut ids = std::collections::BTreeMap::new();
    let (mut patched, mut images) = (0, 0);
    let mut diags = alc_core::Diagnostics::default();
    log.read_raw(&Selection::All, &mut diags, &mut |ev| {
        match ev {
            SourceEvent::Channel(c) => {
                ids.insert(c.id, (w.copy_channel(c).expect("channel"), c.topic.ends_with("image")));
            }
            SourceEvent::Message(m) => {
                let (id, image) = ids[&m.channel_id];
                let mut data = m.data.to_vec();
                images += usize::from(image);
                if image
                    && images % 3 == 0
                    && let Some(at) = data.windows(2).position(|p| p == [0xFF, 0xC0])
                {
                    data[at + 5..at + 7].copy_from_slice(&side.to_be_bytes());
                    data[at + 7..at + 9].copy_from_slice(&side.to_be_bytes());
                    patched += 1;
                }
                w.write_raw(id, m.log_time, m.publish_time.unwrap_or(m.log_time), &data).expect("writes");
            }
        }
        std::ops::ControlFlow::Continue(())
    })
    .expect("reads");
    w.finish().expect("finishes");
    patched
}

#[test]
fn camera_frames_claiming_65535_squared_pixels_are_refused_within_one_gib() {
    let dir = scratch("reliability-frames");
    let src = dir.join("camera.mcap");
    let o = bin().args(["simulate", "--duration-s", "2", "--camera", "-o"]).arg(&src).output().expect("runs");
    assert!(o.status.success(), "{}", text(&o));
    let log = dir.join("huge-frames.mcap");
    let frames = with_huge_frames(&src, &log, 65535);
    assert!(frames >= 10, "{frames} frames patched");
    let model = repo_root().join("fixtures/model/lane_mlp.onnx");
    let out = dir.join("out");
    let o = Command::new("bash")
        .current_dir(repo_root())
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" \"$@\"")
        .arg(exe())
        .args([
            "analyze",
            log.to_str().expect("utf8"),
            "--model",
            model.to_str().expect("utf8"),
            "--no-plots",
            "--quiet",
            "-o",
            out.to_str().expect("utf8"),
        ])
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", text(&o));
    let report: J = serde_json::from_slice(&std::fs::read(out.join("report.json")).expect("report")).expect("json");
    let d = report["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .find(|d| d["kind"] == "limit_exceeded")
        .unwrap_or_else(|| panic!("no limit_exceeded: {}", report["diagnostics"]))
        .clone();
    assert_eq!(d["count"].as_u64(), Some(frames as u64), "{d}");
    assert!(
        d["message"].as_str().expect("message").contains("65535×65535")
            && d["message"].as_str().expect("message").contains("limits.max_image_side allows 16384"),
        "{d}"
    );
    // The limit is what keeps it alive: raised past the claim, the decoder's 4 GiB allocation
    // fails under the same memory limit and the process aborts.
    let raised = dir.join("raised.toml");
    std::fs::write(&raised, "[limits]\nmax_image_side = 65535\nmax_image_pixels = 4294836225\n").expect("writes");
    let o = Command::new("bash")
        .current_dir(repo_root())
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" \"$@\"")
        .arg(exe())
        .args([
            "analyze",
            log.to_str().expect("utf8"),
            "--model",
            model.to_str().expect("utf8"),
            "--no-plots",
            "--quiet",
            "--config",
            raised.to_str().expect("utf8"),
            "-o",
            dir.join("raised").to_str().expect("utf8"),
        ])
        .output()
        .expect("runs");
    assert!(!o.status.success(), "without the limit the frames are decoded: {}", text(&o));
    assert!(!dir.join("raised").exists(), "and no output is left");
}
