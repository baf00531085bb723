//! `alc-forensics analyze` and `alc-forensics audit`.

use crate::args::{AnalysisArgs, AnalyzeArgs, AuditArgs, BoundFitArg, FailOnArg, FrameMappingArg, MpcArg, PlantArg, ReperceptionArg};
use crate::exit::{Failure, OK};
use alc_analyze::{analyze, AnalyzeConfig, AnalyzeError, Report, Variant};
use alc_plan::{BoundFit, FrameSourceMode, MitigationConfig, SpeedAdaptation};
use alc_report::audit::{expand_inputs, junit_xml, run_audit, write_summary, AuditOptions, FailOn};
use alc_report::{write_outputs, OutputOptions};
use anyhow::{anyhow, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// The analysis configuration from the command line.
pub fn config(a: &AnalysisArgs) -> Result<AnalyzeConfig, Failure> {
    let topics = a.topics.topic_map()?;
    let variants = match a.variants.as_str() {
        "all" => Variant::ALL.to_vec(),
        "none" | "" => Vec::new(),
        list => list
            .split(',')
            .map(|n| Variant::from_name(n.trim()).ok_or_else(|| Failure::input(anyhow!("unknown variant `{}` (known: {})", n.trim(), Variant::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ")))))
            .collect::<Result<Vec<_>, _>>()?,
    };
    if a.cache_size == 0 {
        return Err(Failure::input(anyhow!("--cache-size must be at least 1")));
    }
    let mitigation = MitigationConfig {
        conf_threshold: a.conf_threshold,
        source: FrameSourceMode::Cache { size: a.cache_size, reproject: !a.no_reproject },
        bounds: Some(match a.bound_fit {
            BoundFitArg::L1 => BoundFit::L1,
            BoundFitArg::Wls => BoundFit::Wls,
        }),
        speed_adaptation: Some(SpeedAdaptation { alpha_max_mps2: a.alpha_max, v_min_mps: a.v_min }),
        ..MitigationConfig::paper()
    };
    let mut cfg = AnalyzeConfig {
        topics: topics.explicit().iter().map(|(k, t)| (k.key().to_owned(), t.clone())).collect(),
        mitigation,
        variants,
        departure_threshold_m: a.departure_threshold_m,
        lane_width_m: a.lane_width_m,
        ..AnalyzeConfig::default()
    };
    cfg.detector.enter_confidence = a.enter_confidence;
    cfg.detector.exit_confidence = a.exit_confidence;
    cfg.detector.enter_sigma_m = a.enter_sigma_m;
    cfg.detector.min_duration_s = a.min_window_s;
    cfg.detector.merge_gap_s = a.merge_gap_s;
    cfg.replay.mapping = match a.frame_mapping {
        FrameMappingArg::SameDistance => alc_replay::FrameMapping::SameDistance,
        FrameMappingArg::SameTime => alc_replay::FrameMapping::SameTime,
    };
    cfg.replay.plant = match a.plant {
        PlantArg::DynamicBicycle => alc_control::PlantModel::DynamicBicycle,
        PlantArg::KinematicBicycle => alc_control::PlantModel::KinematicBicycle,
    };
    cfg.replay.mpc_mode = match a.mpc {
        MpcArg::Rti => alc_control::MpcMode::Rti,
        MpcArg::Converge => alc_control::MpcMode::Converge { max_iter: 10, tol: 1e-6 },
    };
    cfg.neural = match &a.neural.model {
        Some(m) => Some(alc_analyze::NeuralConfig {
            model: m.display().to_string(),
            mc: a.neural.mc()?,
            reperception: match a.reperception {
                ReperceptionArg::Image => alc_analyze::Reperception::Image,
                ReperceptionArg::Geometric => alc_analyze::Reperception::Geometric,
            },
            mismatch_threshold_m: a.mismatch_threshold_m,
            camera_height_m: a.camera_height_m,
        }),
        None => None,
    };
    cfg.seed = a.neural.mc_seed;
    cfg.validate().map_err(|e| Failure::input(anyhow!("invalid setting: {e}")))?;
    Ok(cfg)
}

fn outputs(a: &AnalysisArgs) -> OutputOptions {
    OutputOptions { plots: !a.no_plots, parquet: !a.no_parquet, html: !a.no_html, ..OutputOptions::default() }
}

fn show_progress(quiet: bool) -> bool {
    !quiet && std::io::stderr().is_terminal()
}

fn analyze_failure(e: AnalyzeError) -> Failure {
    match e {
        AnalyzeError::Config(_) | AnalyzeError::Input(_) | AnalyzeError::Io { .. } | AnalyzeError::NoPerception { .. } | AnalyzeError::NoImages { .. } | AnalyzeError::Neural(_) => Failure::input(e),
    }
}

/// The machine summary of one analysis (`analyze --json`).
fn json_summary(r: &Report, out: &std::path::Path, files: &[std::path::PathBuf], wall_s: f64) -> serde_json::Value {
    serde_json::json!({
        "log": r.input.path,
        "output_dir": out.display().to_string(),
        "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "frames": r.perception.frames,
        "attack_windows": r.attack_windows,
        "detection": r.detection,
        "pipelines": r.pipelines,
        "deviation_reduction_pct": r.deviation_reduction_pct,
        "best_mitigation": r.best_mitigation,
        "missing_streams": r.missing_streams,
        "diagnostics": r.diagnostics.iter().map(|d| d.count).sum::<u64>(),
        "notes": r.notes,
        "wall_s": wall_s,
    })
}

pub fn run_analyze(a: &AnalyzeArgs) -> Result<u8, Failure> {
    let cfg = config(&a.analysis)?;
    let started = Instant::now();
    let bar = show_progress(a.analysis.quiet).then(|| {
        let b = ProgressBar::new_spinner();
        b.set_style(ProgressStyle::with_template("{spinner} analysing {msg} ({elapsed})").unwrap_or_else(|_| ProgressStyle::default_spinner()));
        b.enable_steady_tick(Duration::from_millis(120));
        b
    });
    let mut t0 = None;
    let analysis = analyze(&a.log, &cfg, &mut |p| {
        if let Some(b) = &bar {
            let first = *t0.get_or_insert(p.stamp.0);
            b.set_message(format!("{}: {} frames, {:.1} s of drive", a.log.display(), p.frames, (p.stamp.0 - first) as f64 * 1e-9));
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let analysis = analysis.map_err(analyze_failure)?;
    let r = &analysis.report;
    for m in &r.missing_streams {
        eprintln!("warning: `{}` has no {} stream: {}", a.log.display(), m.stream.key(), m.consequence);
    }
    let written = write_outputs(&analysis, &a.output, outputs(&a.analysis)).map_err(Failure::input)?;
    let wall_s = started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer(&mut out, &json_summary(r, &a.output, &written.files, wall_s)).context("writing the summary")?;
        writeln!(out).context("writing the summary")?;
    } else {
        writeln!(out, "{}: {} frames analysed in {wall_s:.2} s", a.log.display(), r.perception.frames).context("writing the summary")?;
        for line in alc_report::findings(r) {
            writeln!(out, "  {}", line.replace("**", "")).context("writing the summary")?;
        }
        for n in &r.notes {
            writeln!(out, "  note: {n}").context("writing the summary")?;
        }
        let diags: u64 = r.diagnostics.iter().map(|d| d.count).sum();
        if diags > 0 {
            writeln!(out, "  {diags} diagnostics (see report.md)").context("writing the summary")?;
        }
        writeln!(out, "report: {}", a.output.join("report.md").display()).context("writing the summary")?;
    }
    Ok(OK)
}

pub fn run_audit_cmd(a: &AuditArgs) -> Result<u8, Failure> {
    let cfg = config(&a.analysis)?;
    let known = ["mitigated"].into_iter().chain(cfg.variants.iter().map(|v| v.name()));
    if !known.clone().any(|n| n == a.policy_pipeline) {
        return Err(Failure::input(anyhow!("--policy-pipeline `{}` is not replayed (replayed: {})", a.policy_pipeline, known.collect::<Vec<_>>().join(", "))));
    }
    let (logs, skipped) = expand_inputs(&a.inputs).map_err(|e| Failure::input(anyhow!(e)))?;
    if logs.is_empty() {
        return Err(Failure::input(anyhow!("no log found in {}", a.inputs.join(" "))));
    }
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)).max(1);
    let mut fail_on: Vec<FailOn> = a
        .fail_on
        .iter()
        .map(|f| match f {
            FailOnArg::Attack => FailOn::Attack,
            FailOnArg::Departure => FailOn::Departure,
            FailOnArg::MitigatedDeparture => FailOn::MitigatedDeparture,
        })
        .collect();
    fail_on.sort();
    fail_on.dedup();
    let opts = AuditOptions { config: cfg, outputs: outputs(&a.analysis), jobs, fail_on, policy_pipeline: a.policy_pipeline.clone() };
    let bar = show_progress(a.analysis.quiet).then(|| {
        let b = ProgressBar::new(logs.len() as u64);
        b.set_style(ProgressStyle::with_template("{spinner} auditing [{bar:30}] {pos}/{len} logs ({elapsed}) {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
        b.enable_steady_tick(Duration::from_millis(120));
        b
    });
    let started = Instant::now();
    let summary = run_audit(&logs, skipped, &a.output, &opts, &|case| {
        if let Some(b) = &bar {
            b.inc(1);
            b.set_message(case.log.clone());
        }
    })
    .map_err(Failure::input)?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    write_summary(&summary, &a.output).map_err(Failure::input)?;
    if let Some(j) = &a.junit {
        std::fs::write(j, junit_xml(&summary, &a.output)).with_context(|| format!("writing {}", j.display())).map_err(Failure::input)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer(&mut out, &summary).context("writing the summary")?;
        writeln!(out).context("writing the summary")?;
    } else {
        for c in &summary.cases {
            let why = c.error.clone().unwrap_or_else(|| c.failures.join("; "));
            writeln!(out, "{:5}  {}{}", c.status.to_uppercase(), c.log, if why.is_empty() { String::new() } else { format!(": {why}") }).context("writing the summary")?;
        }
        for s in &summary.skipped {
            writeln!(out, "skip   {s}").context("writing the summary")?;
        }
        writeln!(out, "{} logs in {wall_s:.2} s with {jobs} jobs: {} ok, {} failed, {} errors; summary: {}", summary.logs, summary.ok, summary.failed, summary.errors, a.output.join("summary.md").display()).context("writing the summary")?;
    }
    Ok(if summary.exit_code() == 0 { OK } else { crate::exit::POLICY })
}
