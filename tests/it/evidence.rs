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

/// The hostile log (tests/interop/hostile_log.py): its path and the strings it holds.
fn hostile(dir: &Path) -> (PathBuf, serde_json::Value) {
    let o = std::process::Command::new(crate::common::python())
        .arg(repo_root().join("tests/interop/hostile_log.py"))
        .arg(repo_root().join("fixtures/sim/straight-drp-left.mcap"))
        .arg(dir)
        .output()
        .expect("python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    (PathBuf::from(info["path"].as_str().expect("path")), info)
}

/// No character that acts in a terminal or hides (controls but line ends and tabs, bidi
/// overrides, zero-width characters).
fn inert_for_terminals(what: &str, text: &str) {
    let bad: Vec<char> = text
        .chars()
        .filter(|c| {
            (c.is_control() && !matches!(c, '\n' | '\t'))
                || matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
        })
        .collect();
    assert!(bad.is_empty(), "{what} holds {bad:?}");
}

/// Markdown without its code spans (a span holds raw text as text) and its escapes.
fn without_code_spans(line: &str) -> String {
    let chars: Vec<char> = line.chars().collect();
    let (mut out, mut i) = (String::new(), 0);
    while i < chars.len() {
        // An escaped character is text, not markup.
        if chars[i] == '\\' && i + 1 < chars.len() {
            out.push('E');
            i += 2;
            continue;
        }
        if chars[i] == '`' {
            let n = chars[i..].iter().take_while(|c| **c == '`').count();
            let mut j = i + n;
            let mut close = None;
            while j < chars.len() {
                let m = chars[j..].iter().take_while(|c| **c == '`').count();
                if m == n {
                    close = Some(j);
                    break;
                }
                j += m.max(1);
            }
            if let Some(j) = close {
                out.push_str("CODE");
                i = j + n;
                continue;
            }
        }
        out.push(chars[i]);
        i += 1;
    }
    out
}

/// Every table of a Markdown document has as many cells in each row as in its header.
fn tables_keep_their_columns(what: &str, md: &str) {
    let cells = |l: &str| {
        let chars: Vec<char> = l.chars().collect();
        (0..chars.len()).filter(|&i| chars[i] == '|' && (i == 0 || chars[i - 1] != '\\')).count()
    };
    let mut want = None;
    for l in md.lines() {
        if l.starts_with('|') {
            let n = cells(l);
            let w = *want.get_or_insert(n);
            assert_eq!(n, w, "{what}: a row with {n} separators in a table of {w}: {l}");
        } else {
            want = None;
        }
    }
}

/// Markup that must not form from a log's strings in a Markdown document.
fn inert_markdown(what: &str, md: &str) {
    inert_for_terminals(what, md);
    tables_keep_their_columns(what, md);
    for l in md.lines() {
        let text = without_code_spans(l);
        for raw in ["<img", "<script", "</td", "](javascript", "![b](", "]8;;"] {
            assert!(!text.contains(raw), "{what}: `{raw}` outside a code span: {l}");
        }
    }
}

/// What a third-party CommonMark parser (markdown-it-py, raw HTML passed through) makes of a
/// Markdown file: raw HTML, link and image targets, the tables, the rendered page.
fn markdown_check(what: &str, path: &Path) -> serde_json::Value {
    let o = std::process::Command::new(crate::common::python())
        .arg(repo_root().join("tests/interop/md_check.py"))
        .arg(path)
        .output()
        .expect("python");
    assert!(o.status.success(), "{what}: {}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(r["raw_html"], serde_json::json!([]), "{what}: raw HTML would reach the page");
    for target in r["links"].as_array().expect("links").iter().chain(r["images"].as_array().expect("images")) {
        let t = target.as_str().unwrap_or_default();
        assert!(!t.contains(':') && !t.starts_with("//") && !t.starts_with('/'), "{what}: a link or image to {t}");
        assert!(path.parent().expect("dir").join(t).is_file(), "{what}: a link or image to {t}, not one of its files");
    }
    let html = r["html"].as_str().expect("html");
    for raw in ["<script", "<img src=x", "</td><script", "href=\"javascript", "src=\"http"] {
        assert!(!html.contains(raw), "{what}: the rendered page holds {raw}");
    }
    let delimiters = std::fs::read_to_string(path).expect("reads").lines().filter(|l| l.starts_with("|---")).count();
    assert_eq!(r["tables"].as_array().expect("tables").len(), delimiters, "{what}: a table did not form");
    r
}

/// Every SVG plot parses as XML (Python's own parser) and holds no control character; every
/// PNG's text chunks are Latin-1 without controls, as the PNG specification asks.
fn plots_are_inert(dir: &Path) {
    let mut svgs = 0;
    for entry in std::fs::read_dir(dir).expect("plots") {
        let path = entry.expect("entry").path();
        match path.extension().and_then(|e| e.to_str()) {
            Some("svg") => {
                svgs += 1;
                let text = std::fs::read_to_string(&path).expect("UTF-8");
                inert_for_terminals(&path.display().to_string(), &text);
                let o = std::process::Command::new(crate::common::python())
                    .args(["-c", "import sys, xml.etree.ElementTree as E; E.parse(sys.argv[1])"])
                    .arg(&path)
                    .output()
                    .expect("python");
                assert!(o.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&o.stderr));
            }
            Some("png") => {
                let png = std::fs::read(&path).expect("reads");
                let mut at = 8;
                while at + 8 <= png.len() {
                    let len = u32::from_be_bytes(png[at..at + 4].try_into().expect("4")) as usize;
                    let kind = &png[at + 4..at + 8];
                    let body = &png[at + 8..at + 8 + len];
                    if kind == b"tEXt" {
                        assert!(
                            body.iter().all(|&b| b == 0 || b == b'\n' || (0x20..0x7f).contains(&b) || b >= 0xa0),
                            "{}: a control byte in a text chunk: {:?}",
                            path.display(),
                            String::from_utf8_lossy(body)
                        );
                    }
                    at += 12 + len;
                }
            }
            _ => {}
        }
    }
    assert!(svgs >= 6, "the SVG plots are there");
}

/// The parser check can fail: the same log's strings written into Markdown raw, as report.md
/// held them before they were escaped, give raw HTML, a `javascript:` link and a remote image.
#[test]
fn the_markdown_check_sees_raw_strings() {
    let dir = scratch("evidence-md-negative");
    std::fs::create_dir_all(&dir).expect("dir");
    let page = dir.join("raw.md");
    std::fs::write(
        &page,
        "| key | value |\n|---|---|\n| <img src=x onerror=alert(3)> | [x](javascript:alert(1)) ![b](http://evil.invalid/beacon.png) |\n",
    )
    .expect("writes");
    let o = std::process::Command::new(crate::common::python())
        .arg(repo_root().join("tests/interop/md_check.py"))
        .arg(&page)
        .output()
        .expect("python");
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(r["raw_html"][0], "<img src=x onerror=alert(3)>", "{r}");
    assert_eq!(r["links"][0], "javascript:alert(1)", "{r}");
    assert_eq!(r["images"][0], "http://evil.invalid/beacon.png", "{r}");
}

/// The hostile log under a file name a Linux file system allows and no text holds: an invalid
/// UTF-8 byte, a line break, a Markdown fence, a shell substitution, an escape sequence.
#[cfg(unix)]
fn hostile_name(log: &Path) -> PathBuf {
    use std::os::unix::ffi::OsStrExt as _;
    let mut name = log.file_name().expect("name").as_bytes().to_vec();
    name.extend_from_slice(b"\xff\n```\n$(touch pwned)\x1b[2J.mcap");
    let renamed = log.with_file_name(std::ffi::OsStr::from_bytes(&name));
    std::fs::rename(log, &renamed).expect("renames");
    renamed
}

#[cfg(unix)]
#[test]
fn strings_from_a_hostile_log_stay_inert_in_every_output() {
    let dir = scratch("evidence-hostile");
    let (log, info) = hostile(&dir.join("log"));
    let log = hostile_name(&log);
    let vehicle = info["vehicle_topic"].as_str().expect("topic");
    // inspect, as a person reads it, and as a tool does.
    let o = bin().arg("inspect").arg(&log).output().expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).expect("UTF-8");
    inert_for_terminals("inspect's output", &stdout);
    assert!(stdout.contains("\\x1b[2J") && stdout.contains("\\u{202e}"), "shown as escapes: {stdout}");
    let o = bin().arg("inspect").arg("--json").arg(&log).output().expect("runs");
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("inspect --json");
    let kept = |display: &serde_json::Value, b64: &serde_json::Value| {
        alc_core::lossless::path_from(display.as_str().expect("path"), b64.as_str())
    };
    assert_eq!(kept(&j["path"], &j["path_base64"]), log, "inspect --json keeps the name's bytes");
    // analyze: the terminal, the Markdown, the HTML, and report.json keeping every string.
    let out = dir.join("out");
    let o =
        bin().arg("analyze").arg(&log).arg("-o").arg(&out).args(["--plot-format", "png,svg"]).output().expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    inert_for_terminals("analyze's output", &String::from_utf8_lossy(&o.stdout));
    plots_are_inert(&out.join("plots"));
    inert_for_terminals("analyze's messages", &String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    inert_markdown("report.md", &md);
    assert!(md.contains("&lt;img src=x onerror=alert(3)&gt;"), "the metadata is there, as text");
    let rendered = markdown_check("report.md", &out.join("report.md"));
    assert!(rendered["html"].as_str().expect("html").contains("&lt;img src=x onerror=alert(3)&gt;"));
    assert_eq!(rendered["images"].as_array().map(Vec::len), Some(6), "the plots, and only them");
    let html = std::fs::read_to_string(out.join("report.html")).expect("report.html");
    inert_for_terminals("report.html", &html);
    assert!(html.contains("Content-Security-Policy") && html.contains("default-src 'none'"));
    assert!(!html.contains("<script") && !html.contains("</td><script"), "no script in the page");
    assert!(html.match_indices("<img").all(|(i, _)| html[i..].starts_with("<img alt=")), "only the plots are images");
    assert!(html.matches("<img").count() == html.matches("src=\"data:image/png;base64,").count());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report.json")).expect("JSON");
    assert_eq!(
        kept(&report["input"]["path"], &report["input"]["path_base64"]),
        log,
        "report.json keeps the name's bytes"
    );
    let topics: Vec<&str> =
        report["streams"].as_array().expect("streams").iter().filter_map(|s| s["topic"].as_str()).collect();
    assert!(topics.contains(&vehicle), "report.json keeps the topic exactly");
    let long = info["long_topic"].as_str().expect("topic");
    assert!(stdout.contains(&alc_core::escape::terminal(long)), "inspect shows the long topic whole");
    let meta = serde_json::to_string(&report["input"]["metadata"]).expect("JSON");
    for h in info["hostile"].as_array().expect("hostile") {
        let h = serde_json::to_string(h).expect("JSON");
        assert!(meta.contains(h.trim_matches('"')), "report.json keeps {h} exactly");
    }
    // The report's reproduce command, run by bash as a reader would paste it: one line, the
    // name one word (nothing substituted), and the same report again.
    let fence = md.lines().position(|l| l.starts_with("alc-forensics analyze ")).expect("the reproduce command");
    let lines: Vec<&str> = md.lines().collect();
    assert!(lines[fence - 1].starts_with("```") && lines[fence + 1] == lines[fence - 1], "one line in its fence");
    let before = std::fs::read(out.join("report.json")).expect("reads");
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_alc-forensics")).parent().expect("dir").to_owned();
    let path = format!("{}:{}", bin_dir.display(), std::env::var("PATH").unwrap_or_default());
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(lines[fence])
        .current_dir(&dir)
        .env("PATH", path)
        .output()
        .expect("bash");
    assert!(o.status.success(), "{}: {}", lines[fence], String::from_utf8_lossy(&o.stderr));
    assert!(!dir.join("pwned").exists(), "the shell substituted part of the name");
    assert!(std::fs::read(out.join("report.json")).expect("reads") == before, "the command reproduces report.json");
    // audit: the summary and JUnit (a real JUnit parser reads it).
    let audit = dir.join("audit");
    let junit = dir.join("junit.xml");
    let o = bin().arg("audit").arg(&log).arg("-o").arg(&audit).arg("--junit").arg(&junit).output().expect("runs");
    assert!(o.status.code().is_some_and(|c| c == 0 || c == 4), "{}", String::from_utf8_lossy(&o.stderr));
    inert_for_terminals("audit's output", &String::from_utf8_lossy(&o.stdout));
    inert_markdown("summary.md", &std::fs::read_to_string(audit.join("summary.md")).expect("summary.md"));
    markdown_check("summary.md", &audit.join("summary.md"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(audit.join("summary.json")).expect("summary.json"))
            .expect("JSON");
    let case = &summary["cases"][0];
    assert_eq!(kept(&case["log"], &case["log_base64"]), log, "summary.json keeps the name's bytes");
    let xml = std::fs::read_to_string(&junit).expect("junit.xml");
    inert_for_terminals("junit.xml", &xml);
    let parsed = std::process::Command::new(crate::common::python())
        .arg(repo_root().join("tests/interop/junit_check.py"))
        .arg(&junit)
        .output()
        .expect("python");
    assert!(parsed.status.success(), "the JUnit parser rejected it: {}", String::from_utf8_lossy(&parsed.stderr));
}
