//! `alc-forensics analyze`.

use crate::args::AnalyzeArgs;
use crate::config_cmd::{config, print_toml};
use crate::exit::{Failure, OK};
use alc_analyze::{Report, analyze};
use alc_report::write_outputs;
use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

pub fn show_progress(quiet: bool) -> bool {
    !quiet && std::io::stderr().is_terminal()
}

/// The machine summary of one analysis (`analyze --json`).
fn json_summary(r: &Report, out: &std::path::Path, files: &[std::path::PathBuf], wall_s: f64) -> serde_json::Value {
    let s = alc_report::contract::AnalyzeSummary {
        log: r.input.path.clone(),
        log_base64: r.input.path_base64.clone(),
        output_dir: out.display().to_string(),
        files: files.iter().map(|f| f.display().to_string()).collect(),
        frames: r.perception.frames,
        attack_windows: r.attack_windows.clone(),
        detection: r.detection.clone(),
        pipelines: r.pipelines.clone(),
        deviation_reduction_pct: r.deviation_reduction_pct,
        best_mitigation: r.best_mitigation.clone(),
        missing_streams: r.missing_streams.clone(),
        diagnostics: r.diagnostics.iter().map(|d| d.count).sum(),
        notes: r.notes.clone(),
        wall_s,
    };
    alc_report::contract::to_contract(
        alc_report::contract::ANALYZE_SUMMARY,
        serde_json::to_value(s).unwrap_or_default(),
        r.input.start_time_ns.map(|t| t.0),
    )
}

/// Strings from the log, shown in a terminal (`alc_core::escape::terminal`).
fn t(s: &str) -> String {
    alc_core::escape::terminal(s)
}

pub fn run_analyze(a: &AnalyzeArgs) -> Result<u8, Failure> {
    let cfg = config(&a.analysis)?;
    if a.analysis.print_config {
        return print_toml(cfg.to_toml());
    }
    let run = a.analysis.run.options(alc_analyze::RunOptions::every_cpu().threads);
    let (Some(log), Some(output)) = (&a.log, &a.output) else {
        return Err(Failure::input(anyhow!("analyze needs LOG and -o DIR")));
    };
    let started = Instant::now();
    let bar = show_progress(a.analysis.run.quiet).then(|| {
        let b = ProgressBar::new_spinner();
        b.set_style(
            ProgressStyle::with_template("{spinner} analysing {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        b.enable_steady_tick(Duration::from_millis(120));
        b
    });
    let mut t0 = None;
    let analysis = analyze(log, &cfg, &run, &mut |p| {
        if let Some(b) = &bar {
            let first = *t0.get_or_insert(p.stamp);
            b.set_message(format!(
                "{}: {} frames, {:.1} s of drive",
                log.display(),
                p.frames,
                p.stamp.secs_since(first)
            ));
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let analysis = analysis.map_err(Failure::input)?;
    let r = &analysis.report;
    for m in &r.missing_streams {
        eprintln!(
            "warning: `{}` has no {} stream: {}",
            t(&log.display().to_string()),
            m.stream.key(),
            t(&m.consequence)
        );
    }
    let written = write_outputs(&analysis, output, a.analysis.outputs.options(), &run).map_err(Failure::output)?;
    let wall_s = started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer(&mut out, &json_summary(r, output, &written.files, wall_s))
            .context("writing the summary")?;
        writeln!(out).context("writing the summary")?;
    } else {
        writeln!(out, "{}: {} frames analysed in {wall_s:.2} s", t(&log.display().to_string()), r.perception.frames)
            .context("writing the summary")?;
        for line in alc_report::findings(r) {
            writeln!(out, "  {}", t(&line.replace("**", ""))).context("writing the summary")?;
        }
        for n in &r.notes {
            writeln!(out, "  note: {}", t(n)).context("writing the summary")?;
        }
        let diags: u64 = r.diagnostics.iter().map(|d| d.count).sum();
        if diags > 0 {
            writeln!(out, "  {diags} diagnostics (see report.md)").context("writing the summary")?;
        }
        writeln!(out, "report: {}", output.join("report.md").display()).context("writing the summary")?;
    }
    Ok(OK)
}
