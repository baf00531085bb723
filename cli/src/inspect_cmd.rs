//! `alc-forensics inspect`.

use crate::args::InspectArgs;
use crate::exit::{Failure, OK};
use alc_ingest::{CrcStatus, InspectReport, inspect};
use anyhow::Context;
use std::io::Write;

pub fn run(args: &InspectArgs) -> Result<u8, Failure> {
    // The topics, layouts and limits of an analysis configuration (`--config`, the flags).
    let cfg = crate::config_cmd::analysis_config(args.config.config.as_deref(), &args.settings.0)?;
    let (topics, limits) = (cfg.topic_map().map_err(Failure::input)?, cfg.limits);
    let report = inspect(&args.log, &topics, &limits).map_err(Failure::input)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        let v = serde_json::to_value(&report).context("writing JSON")?;
        let v = alc_report::contract::to_contract(alc_report::contract::INSPECT, v, report.start_time_ns.map(|t| t.0));
        serde_json::to_writer_pretty(&mut out, &v).context("writing JSON")?;
        writeln!(out).context("writing JSON")?;
    } else {
        write_human(&mut out, &report).context("writing the summary")?;
    }
    Ok(OK)
}

fn human_size(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 { format!("{bytes} B") } else { format!("{v:.1} {}", UNITS[unit]) }
}

fn crc(status: CrcStatus) -> &'static str {
    match status {
        CrcStatus::Verified => "verified",
        CrcStatus::Absent => "absent (stored as 0)",
        CrcStatus::Mismatched => "MISMATCHED",
        CrcStatus::NotPresent => "not present",
        CrcStatus::NotChecked => "not checked",
    }
}

/// The human summary. Every string the log supplies is shown through
/// `alc_core::escape::terminal`: a topic named with ANSI sequences cannot clear the screen or
/// forge a line.
fn write_human(out: &mut impl Write, r: &InspectReport) -> std::io::Result<()> {
    use alc_core::escape::terminal as t;
    writeln!(out, "{}", t(&r.path))?;
    writeln!(out, "  format      {} ({})", r.format.name(), human_size(r.size_bytes))?;
    if let Some(w) = &r.writer {
        writeln!(out, "  writer      {}", t(w))?;
    }
    match (r.start_time_ns, r.end_time_ns) {
        (Some(s), Some(e)) => {
            writeln!(out, "  time span   {s} .. {e} s ({:.3} s, {} clock)", e.saturating_sub(s).as_secs_f64(), r.clock)?
        }
        _ => writeln!(out, "  time span   (no messages)")?,
    }
    writeln!(out, "  messages    {}", r.message_count)?;
    writeln!(out)?;
    let w = r.topics.iter().map(|x| t(&x.name).chars().count()).max().unwrap_or(5).max(5);
    let tw = r.topics.iter().map(|x| t(&x.type_name).chars().count()).max().unwrap_or(4).max(4);
    writeln!(
        out,
        "  {:w$}  {:tw$}  {:8}  {:>8}  {:>8}  {:>9}",
        "topic", "type", "encoding", "count", "decoded", "rate"
    )?;
    for topic in &r.topics {
        let rate = match (topic.first_time_ns, topic.last_time_ns) {
            (Some(a), Some(b)) if topic.count > 1 && b > a => {
                format!("{:.1} Hz", (topic.count - 1) as f64 / b.saturating_sub(a).as_secs_f64())
            }
            _ => "-".into(),
        };
        writeln!(
            out,
            "  {:w$}  {:tw$}  {:8}  {:>8}  {:>8}  {:>9}",
            t(&topic.name),
            t(&topic.type_name),
            t(&topic.message_encoding),
            topic.count,
            topic.decoded,
            rate
        )?;
    }
    writeln!(out)?;
    writeln!(out, "  ALC streams")?;
    if r.streams.is_empty() {
        writeln!(out, "    none recognised (hint: map topics with --topic STREAM=TOPIC or a [topics] config)")?;
    }
    for s in &r.streams {
        writeln!(
            out,
            "    {:14} {} ({}): {} valid of {}",
            s.stream.key(),
            t(&s.topic),
            s.matched_by,
            s.valid,
            s.count
        )?;
    }
    let i = &r.integrity;
    writeln!(out)?;
    if i.format_has_checksums {
        writeln!(
            out,
            "  integrity   {} chunks: CRC {} verified, {} absent, {} mismatched; {} unreadable; data section CRC {}; summary CRC {}",
            i.chunks,
            i.chunk_crc_verified,
            i.chunk_crc_absent,
            i.chunk_crc_mismatched,
            i.chunks_unreadable,
            crc(i.data_section_crc),
            crc(i.summary_crc)
        )?;
    } else {
        writeln!(
            out,
            "  integrity   {} chunks, {} unreadable; the format has no checksums",
            i.chunks, i.chunks_unreadable
        )?;
    }
    writeln!(
        out,
        "  complete    {}",
        if i.complete { "yes" } else { "NO: the log is damaged or truncated, see diagnostics" }
    )?;
    if !r.diagnostics.is_empty() {
        writeln!(out)?;
        writeln!(out, "  diagnostics ({})", r.diagnostics.len())?;
        for d in &r.diagnostics {
            writeln!(out, "    {}", t(&d.to_string()))?;
        }
    }
    Ok(())
}
