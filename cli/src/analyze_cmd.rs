//! `alc-forensics analyze` and `alc-forensics audit`.

use crate::args::{
    AnalysisArgs, AnalyzeArgs, AuditArgs, BoundFitArg, ConfigArgs, FailOnArg, FrameMappingArg, MpcArg, PlantArg,
    ReperceptionArg, VariantArg,
};
use crate::exit::{Failure, OK};
use alc_analyze::{AnalyzeConfig, NeuralConfig, Pipeline, Report, analyze};
use alc_ingest::TopicMap;
use alc_plan::{BoundFit, FrameSourceMode};
use alc_report::audit::{AuditOptions, AuditPlan, FailOn, junit_xml, write_summary};
use alc_report::{OutputOptions, write_outputs};
use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// The analysis configuration: the file's (`--config`) or the library's defaults, then every
/// flag the user gave.
pub fn config(a: &AnalysisArgs) -> Result<AnalyzeConfig, Failure> {
    let mut cfg = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading the configuration `{}`", path.display()))
                .map_err(Failure::input)?;
            AnalyzeConfig::from_toml(&text)
                .with_context(|| format!("configuration `{}`", path.display()))
                .map_err(Failure::input)?
        }
        None => AnalyzeConfig::default(),
    };
    let mut topics = TopicMap::default();
    for spec in &a.topics {
        topics.apply_spec(spec).map_err(Failure::input)?;
    }
    cfg.topics.extend(topics.explicit().iter().map(|(k, t)| (k.key().to_owned(), t.clone())));
    set(&mut cfg.log_profile, a.profile);
    if let Some(list) = &a.variants {
        cfg.variants = variants(list);
    }
    let d = &mut cfg.detector;
    set(&mut d.enter_confidence, a.enter_confidence);
    set(&mut d.exit_confidence, a.exit_confidence);
    if a.enter_sigma_m.is_some() {
        d.enter_sigma_m = a.enter_sigma_m;
    }
    set(&mut d.min_duration_s, a.min_window_s);
    set(&mut d.merge_gap_s, a.merge_gap_s);
    let m = &mut cfg.mitigation;
    set(&mut m.conf_threshold, a.conf_threshold);
    if let Some(t) = a.sigma_trigger_m {
        m.sigma_trigger_m = t.0;
    }
    if a.alpha_max.is_some() || a.v_min.is_some() {
        let mut s = m.speed_adaptation.unwrap_or_default();
        set(&mut s.alpha_max_mps2, a.alpha_max);
        set(&mut s.v_min_mps, a.v_min);
        m.speed_adaptation = Some(s);
    }
    if a.cache_size.is_some() || a.no_reproject {
        let FrameSourceMode::Cache { size, reproject } = &mut m.source else {
            return Err(Failure::input(anyhow!(
                "--cache-size and --no-reproject set the state cache, but the configured frame source is {:?}",
                m.source
            )));
        };
        set(size, a.cache_size);
        if a.no_reproject {
            *reproject = false;
        }
    }
    if let Some(b) = a.bound_fit {
        m.bounds = Some(match b {
            BoundFitArg::L1 => BoundFit::L1,
            BoundFitArg::Wls => BoundFit::Wls,
        });
    }
    if a.departure_threshold_m.is_some() {
        cfg.departure_threshold_m = a.departure_threshold_m;
    }
    set(&mut cfg.lane_width_m, a.lane_width_m);
    if let Some(f) = a.frame_mapping {
        cfg.replay.mapping = match f {
            FrameMappingArg::SameDistance => alc_replay::FrameMapping::SameDistance,
            FrameMappingArg::SameTime => alc_replay::FrameMapping::SameTime,
        };
    }
    if let Some(p) = a.plant {
        cfg.replay.plant = p.model();
    }
    if let Some(m) = a.mpc {
        cfg.replay.mpc_mode = m.mode();
    }
    if let Some(model) = &a.neural.model {
        let model = model.display().to_string();
        match &mut cfg.neural {
            Some(n) => n.model = model,
            None => cfg.neural = Some(NeuralConfig::new(model)),
        }
    }
    let neural_given = a.neural.any_mc()
        || a.reperception.is_some()
        || a.mismatch_threshold_m.is_some()
        || a.camera_height_m.is_some();
    match &mut cfg.neural {
        Some(n) => {
            n.mc = a.neural.apply(n.mc);
            if let Some(r) = a.reperception {
                n.reperception = match r {
                    ReperceptionArg::Image => alc_analyze::Reperception::Image,
                    ReperceptionArg::Geometric => alc_analyze::Reperception::Geometric,
                };
            }
            set(&mut n.mismatch_threshold_m, a.mismatch_threshold_m);
            if a.camera_height_m.is_some() {
                n.camera_height_m = a.camera_height_m;
            }
        }
        None if neural_given => {
            return Err(Failure::input(anyhow!(
                "--mc-samples, --dropout-rate, --mc-seed, --reperception, --mismatch-threshold-m and --camera-height-m need --model"
            )));
        }
        None => {}
    }
    cfg.validate().map_err(Failure::input)?;
    alc_core::limits::set(cfg.limits);
    Ok(cfg)
}

fn set<T>(field: &mut T, given: Option<T>) {
    if let Some(v) = given {
        *field = v;
    }
}

fn variants(list: &[VariantArg]) -> Vec<Pipeline> {
    if list.contains(&VariantArg::All) {
        return Pipeline::variants().collect();
    }
    // In registry order, each once.
    Pipeline::variants().filter(|p| list.contains(&VariantArg::Only(*p))).collect()
}

/// The library's defaults of the analysis flags, for their help texts.
pub fn help_defaults() -> Vec<(&'static str, String)> {
    let d = AnalyzeConfig::default();
    let m = &d.mitigation;
    let speed = m.speed_adaptation.unwrap_or_default();
    let mc = alc_perceive::McDropout::default();
    let car = alc_control::VehicleParams::rav4();
    let cache = match m.source {
        FrameSourceMode::Cache { size, .. } => size.to_string(),
        other => format!("{other:?}"),
    };
    let variants = if d.variants == Pipeline::variants().collect::<Vec<_>>() {
        "all".to_owned()
    } else {
        d.variants.iter().map(|p| p.name()).collect::<Vec<_>>().join(",")
    };
    vec![
        ("variants", variants),
        ("enter_confidence", d.detector.enter_confidence.to_string()),
        ("exit_confidence", d.detector.exit_confidence.to_string()),
        ("enter_sigma_m", d.detector.enter_sigma_m.map_or_else(|| "off: confidence only".to_owned(), |v| v.to_string())),
        ("min_window_s", d.detector.min_duration_s.to_string()),
        ("merge_gap_s", d.detector.merge_gap_s.to_string()),
        ("conf_threshold", m.conf_threshold.to_string()),
        ("sigma_trigger_m", m.sigma_trigger_m.map_or_else(|| "off: confidence only".to_owned(), |v| v.to_string())),
        ("alpha_max", speed.alpha_max_mps2.to_string()),
        ("v_min", speed.v_min_mps.to_string()),
        ("cache_size", cache),
        ("bound_fit", m.bounds.map_or_else(|| "off".to_owned(), |b| match b { BoundFit::L1 => "l1".to_owned(), BoundFit::Wls => "wls".to_owned() })),
        (
            "departure_threshold_m",
            d.departure_threshold_m.map_or_else(
                || format!("(lane width − vehicle width)/2; the lane width from the log's ground truth, else --lane-width-m: {} m for a {} m lane and the {} ({} m)", alc_world::departure_threshold_m(d.lane_width_m, car.width_m), d.lane_width_m, car.name, car.width_m),
                |t| t.to_string(),
            ),
        ),
        ("lane_width_m", d.lane_width_m.to_string()),
        ("frame_mapping", match d.replay.mapping { alc_replay::FrameMapping::SameDistance => "same-distance".to_owned(), alc_replay::FrameMapping::SameTime => "same-time".to_owned() }),
        ("plant", PlantArg::name_of(d.replay.plant).to_owned()),
        ("mpc", MpcArg::name_of(d.replay.mpc_mode).to_owned()),
        ("mc_samples", mc.samples.to_string()),
        ("dropout_rate", mc.rate.to_string()),
        ("mc_seed", mc.seed.to_string()),
        ("reperception", match alc_analyze::Reperception::default() { alc_analyze::Reperception::Image => "image".to_owned(), alc_analyze::Reperception::Geometric => "geometric".to_owned() }),
        ("mismatch_threshold_m", NeuralConfig::default_mismatch_threshold_m().to_string()),
        ("camera_height_m", alc_world::Camera::default().height_m.to_string()),
    ]
}

fn outputs(a: &AnalysisArgs) -> OutputOptions {
    let annotated = (!a.no_annotated_mcap).then(|| a.annotated_mcap.map(Into::into).unwrap_or_default());
    let svg = a.plot_format.as_ref().is_some_and(|f| f.contains(&crate::args::PlotFormatArg::Svg));
    OutputOptions {
        plots: !a.no_plots,
        parquet: !a.no_parquet,
        html: !a.no_html,
        svg,
        annotated,
        ..OutputOptions::default()
    }
}

fn show_progress(quiet: bool) -> bool {
    !quiet && std::io::stderr().is_terminal()
}

/// The machine summary of one analysis (`analyze --json`).
fn json_summary(r: &Report, out: &std::path::Path, files: &[std::path::PathBuf], wall_s: f64) -> serde_json::Value {
    let s = alc_report::contract::AnalyzeSummary {
        log: r.input.path.clone(),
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

/// `--print-config`: the effective configuration as TOML.
fn print_config(cfg: &AnalyzeConfig) -> Result<u8, Failure> {
    let text = cfg.to_toml().context("writing the configuration as TOML")?;
    std::io::stdout().lock().write_all(text.as_bytes()).context("writing the configuration")?;
    Ok(OK)
}

/// `alc-forensics config [--from-report REPORT.json]`.
pub fn run_config(a: &ConfigArgs) -> Result<u8, Failure> {
    let cfg = match &a.from_report {
        None => AnalyzeConfig::default(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading `{}`", path.display()))
                .map_err(Failure::input)?;
            let report: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("`{}` is not JSON", path.display()))
                .map_err(Failure::input)?;
            let version = report.get("report_version").and_then(|v| v.as_str()).unwrap_or("?");
            if version != alc_analyze::REPORT_VERSION {
                return Err(Failure::input(anyhow!(
                    "`{}` is a report of format {version}; this tool reads the configuration of format {} reports",
                    path.display(),
                    alc_analyze::REPORT_VERSION
                )));
            }
            let config = report
                .get("config")
                .cloned()
                .ok_or_else(|| Failure::input(anyhow!("`{}` has no `config`", path.display())))?;
            serde_json::from_value(config)
                .with_context(|| format!("the configuration in `{}`", path.display()))
                .map_err(Failure::input)?
        }
    };
    print_config(&cfg)
}

pub fn run_analyze(a: &AnalyzeArgs) -> Result<u8, Failure> {
    let cfg = config(&a.analysis)?;
    if a.analysis.print_config {
        return print_config(&cfg);
    }
    if let Some(n) = a.analysis.threads {
        alc_analyze::set_threads(n as usize);
    }
    let (Some(log), Some(output)) = (&a.log, &a.output) else {
        return Err(Failure::input(anyhow!("analyze needs LOG and -o DIR")));
    };
    let started = Instant::now();
    let bar = show_progress(a.analysis.quiet).then(|| {
        let b = ProgressBar::new_spinner();
        b.set_style(
            ProgressStyle::with_template("{spinner} analysing {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        b.enable_steady_tick(Duration::from_millis(120));
        b
    });
    let mut t0 = None;
    let analysis = analyze(log, &cfg, &mut |p| {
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
        eprintln!("warning: `{}` has no {} stream: {}", log.display(), m.stream.key(), m.consequence);
    }
    let written = write_outputs(&analysis, output, outputs(&a.analysis)).map_err(Failure::output)?;
    let wall_s = started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer(&mut out, &json_summary(r, output, &written.files, wall_s))
            .context("writing the summary")?;
        writeln!(out).context("writing the summary")?;
    } else {
        writeln!(out, "{}: {} frames analysed in {wall_s:.2} s", log.display(), r.perception.frames)
            .context("writing the summary")?;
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
        writeln!(out, "report: {}", output.join("report.md").display()).context("writing the summary")?;
    }
    Ok(OK)
}

pub fn run_audit_cmd(a: &AuditArgs) -> Result<u8, Failure> {
    let cfg = config(&a.analysis)?;
    if a.analysis.print_config {
        return print_config(&cfg);
    }
    let Some(output) = &a.output else {
        return Err(Failure::input(anyhow!("audit needs -o DIR")));
    };
    let mut opts = AuditOptions::new(cfg);
    opts.outputs = outputs(&a.analysis);
    if let Some(j) = a.jobs {
        opts.jobs = j.max(1);
    }
    if let Some(p) = a.policy_pipeline {
        opts.policy_pipeline = p.0;
    }
    opts.fail_on = a
        .fail_on
        .iter()
        .map(|f| match f {
            FailOnArg::Attack => FailOn::Attack,
            FailOnArg::Departure => FailOn::Departure,
            FailOnArg::MitigatedDeparture => FailOn::MitigatedDeparture,
        })
        .collect();
    opts.fail_on.sort();
    opts.fail_on.dedup();
    opts.fail_if = a.fail_if.clone();
    opts.validate().map_err(Failure::input)?;
    if a.plan {
        let plan = plan_of(a)?;
        plan.write(output).map_err(Failure::output)?;
        let mut out = std::io::stdout().lock();
        serde_json::to_writer(&mut out, &plan).context("writing the plan")?;
        writeln!(out).context("writing the plan")?;
        return Ok(OK);
    }
    if let Some(index) = a.only_case {
        // One task of a distributed audit: this process is one job.
        let plan = AuditPlan::read(output).map_err(Failure::input)?;
        alc_analyze::set_threads(a.analysis.threads.map_or(1, |n| n as usize));
        // A worker of a local audit reports its progress for the driver's timeout message.
        let report = std::env::var_os(crate::audit_run::PROGRESS_ENV).is_some();
        let mut last = Instant::now();
        let mut t0 = None;
        let case = plan
            .run_case(index, output, &opts, &mut |p| {
                let first = *t0.get_or_insert(p.stamp);
                if report && last.elapsed() > Duration::from_millis(100) {
                    last = Instant::now();
                    eprintln!(
                        "{}{} frames, {:.1} s of drive",
                        crate::audit_run::PROGRESS_PREFIX,
                        p.frames,
                        p.stamp.secs_since(first)
                    );
                }
            })
            .map_err(Failure::input)?;
        if !a.analysis.quiet {
            println!("{:5}  {}", case.status.to_uppercase(), case.log);
        }
        return Ok(OK);
    }
    let started = Instant::now();
    let (summary, jobs, stopped, resumed) = if a.merge {
        let plan = AuditPlan::read(output).map_err(Failure::input)?;
        (plan.merge(output, &opts).map_err(Failure::input)?, 0, None, 0)
    } else {
        let b = local_audit(a, output, &opts)?;
        (b.summary, b.jobs, b.stopped, b.resumed)
    };
    write_summary(&summary, output).map_err(Failure::output)?;
    if let Some(j) = &a.junit {
        alc_report::staging::write_atomic(j, junit_xml(&summary, output).as_bytes())
            .with_context(|| format!("writing {}", j.display()))
            .map_err(Failure::output)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if a.json {
        let v = alc_report::contract::to_contract(
            alc_report::contract::AUDIT_SUMMARY,
            serde_json::to_value(&summary).context("writing the summary")?,
            None,
        );
        serde_json::to_writer(&mut out, &v).context("writing the summary")?;
        writeln!(out).context("writing the summary")?;
    } else {
        for c in &summary.cases {
            let why = c.error.clone().unwrap_or_else(|| c.failures.join("; "));
            writeln!(
                out,
                "{:5}  {}{}",
                c.status.to_uppercase(),
                c.log,
                if why.is_empty() { String::new() } else { format!(": {why}") }
            )
            .context("writing the summary")?;
        }
        for s in &summary.skipped {
            writeln!(out, "skip   {s}").context("writing the summary")?;
        }
        for s in &summary.not_analysed {
            writeln!(out, "todo   {s}").context("writing the summary")?;
        }
        let how = if a.merge {
            "merged".to_owned()
        } else {
            format!(
                "in {wall_s:.2} s with {jobs} jobs{}",
                if resumed > 0 { format!(", {resumed} kept from the previous run (--resume)") } else { String::new() }
            )
        };
        writeln!(
            out,
            "{} logs {how}: {} ok, {} failed, {} errors; summary: {}",
            summary.logs,
            summary.ok,
            summary.failed,
            summary.errors,
            output.join("summary.md").display()
        )
        .context("writing the summary")?;
    }
    match stopped {
        Some(crate::audit_run::Stop::Interrupt) => {
            eprintln!(
                "audit interrupted: {} of {} logs not analysed; the summary is marked incomplete (`--resume` goes on)",
                summary.not_analysed.len(),
                summary.logs as usize + summary.not_analysed.len()
            );
            return Ok(crate::exit::INTERRUPTED);
        }
        Some(crate::audit_run::Stop::Terminate) => return Ok(crate::exit::TERMINATED),
        None => {}
    }
    Ok((if summary.failed > 0 { crate::exit::POLICY } else { OK })
        | (if summary.errors > 0 { crate::exit::UNREADABLE } else { OK }))
}

/// The inputs expanded into logs and their output folders; refuses inputs that hold no log.
fn plan_of(a: &AuditArgs) -> Result<AuditPlan, Failure> {
    let plan = AuditPlan::of(&a.inputs).map_err(Failure::input)?;
    if plan.logs.is_empty() {
        return Err(Failure::input(anyhow!("no log found in {}", a.inputs.join(" "))));
    }
    Ok(plan)
}

/// The audit on this machine: the logs over `--jobs` worker processes ([`crate::audit_run`]).
fn local_audit(a: &AuditArgs, output: &Path, opts: &AuditOptions) -> Result<crate::audit_run::Batch, Failure> {
    let plan = plan_of(a)?;
    let signals = crate::audit_run::Signals::install()?;
    let bar = show_progress(a.analysis.quiet).then(|| {
        let b = ProgressBar::new(plan.logs.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{spinner} auditing [{bar:30}] {pos}/{len} logs ({elapsed}) {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.enable_steady_tick(Duration::from_millis(120));
        b
    });
    let batch = crate::audit_run::local_audit(
        a,
        &plan,
        output,
        opts,
        &|case| {
            if let Some(b) = &bar {
                b.inc(1);
                b.set_message(case.log.clone());
            }
        },
        &signals,
    );
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    batch
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::{Cli, Command};
    use clap::Parser;

    fn analysis_args(extra: &[&str]) -> AnalysisArgs {
        let mut argv = vec!["alc-forensics", "analyze", "drive.mcap", "-o", "out"];
        argv.extend_from_slice(extra);
        match Cli::try_parse_from(argv).expect("parses").command {
            Command::Analyze(a) => a.analysis,
            other => panic!("analyze: {other:?}"),
        }
    }

    #[test]
    fn without_flags_the_configuration_is_the_librarys_default() {
        assert_eq!(config(&analysis_args(&[])).expect("valid"), AnalyzeConfig::default());
    }

    #[test]
    fn a_configuration_file_is_kept_where_no_flag_is_given() {
        // Every setting away from its default: a flag with a default of its own would
        // overwrite one of them.
        let mut want = AnalyzeConfig::default();
        want.topics.insert("perception".into(), "/lanes".into());
        want.detector = alc_analyze::DetectorConfig {
            enter_confidence: 0.8,
            exit_confidence: 0.85,
            enter_sigma_m: Some(0.2),
            min_duration_s: 0.3,
            merge_gap_s: 0.2,
        };
        want.mitigation.conf_threshold = 0.7;
        want.mitigation.sigma_trigger_m = Some(0.25);
        want.mitigation.source = FrameSourceMode::Cache { size: 4, reproject: false };
        want.mitigation.bounds = Some(BoundFit::Wls);
        want.mitigation.speed_adaptation = Some(alc_plan::SpeedAdaptation { alpha_max_mps2: 1.5, v_min_mps: 18.0 });
        want.variants = vec![Pipeline::from_name("hold-best").expect("registered")];
        want.replay = alc_replay::ReplayConfig {
            plant: alc_control::PlantModel::KinematicBicycle,
            mpc_mode: alc_control::MpcMode::CONVERGE,
            mapping: alc_replay::FrameMapping::SameTime,
            history_s: 12.0,
        };
        want.lane_width_m = 3.4;
        want.departure_threshold_m = Some(0.6);
        want.profile_bin_m = 5.0;
        want.neural = Some(NeuralConfig {
            mc: alc_perceive::McDropout { samples: 8, rate: 0.1, seed: 3 },
            reperception: alc_analyze::Reperception::Geometric,
            mismatch_threshold_m: 0.4,
            camera_height_m: Some(1.3),
            ..NeuralConfig::new("m.onnx".into())
        });
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cfg.toml");
        std::fs::write(&path, want.to_toml().expect("toml")).expect("writes");
        let got = config(&analysis_args(&["--config", path.to_str().expect("utf8")])).expect("valid");
        assert_eq!(got, want);
        // A flag overrides the file, and only where it is given.
        let got = config(&analysis_args(&[
            "--config",
            path.to_str().expect("utf8"),
            "--enter-confidence",
            "0.6",
            "--mc-samples",
            "4",
        ]))
        .expect("valid");
        assert_eq!(got.detector.enter_confidence, 0.6);
        assert_eq!(got.detector.exit_confidence, 0.85);
        assert_eq!(got.neural.as_ref().expect("neural").mc, alc_perceive::McDropout { samples: 4, rate: 0.1, seed: 3 });
    }

    #[test]
    fn flags_set_what_they_name() {
        let got = config(&analysis_args(&[
            "--variants",
            "hold-best,no-cache",
            "--cache-size",
            "5",
            "--no-reproject",
            "--bound-fit",
            "wls",
            "--mpc",
            "converge",
            "--departure-threshold-m",
            "0.5",
        ]))
        .expect("valid");
        assert_eq!(
            got.variants.iter().map(|p| p.name()).collect::<Vec<_>>(),
            ["no-cache", "hold-best"],
            "registry order"
        );
        assert_eq!(got.mitigation.source, FrameSourceMode::Cache { size: 5, reproject: false });
        assert_eq!(got.mitigation.bounds, Some(BoundFit::Wls));
        assert_eq!(got.replay.mpc_mode, alc_control::MpcMode::CONVERGE);
        assert_eq!(got.departure_threshold_m, Some(0.5));
        assert!(config(&analysis_args(&["--variants", "none"])).expect("valid").variants.is_empty());
        assert!(config(&analysis_args(&["--mc-samples", "5"])).is_err(), "needs --model");
        assert_eq!(
            config(&analysis_args(&["--sigma-trigger-m", "0.23"])).expect("valid").mitigation.sigma_trigger_m,
            Some(0.23)
        );
        let file_has_one = AnalyzeConfig {
            mitigation: alc_plan::MitigationConfig { sigma_trigger_m: Some(0.3), ..Default::default() },
            ..AnalyzeConfig::default()
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cfg.toml");
        std::fs::write(&path, file_has_one.to_toml().expect("toml")).expect("writes");
        assert_eq!(
            config(&analysis_args(&["--config", path.to_str().expect("utf8"), "--sigma-trigger-m", "off"]))
                .expect("valid")
                .mitigation
                .sigma_trigger_m,
            None,
            "`off` turns it off"
        );
        assert!(config(&analysis_args(&["--sigma-trigger-m=-1"])).is_err(), "must be positive");
        assert!(
            crate::args::Cli::try_parse_from([
                "alc-forensics",
                "analyze",
                "x.mcap",
                "-o",
                "d",
                "--sigma-trigger-m",
                "high"
            ])
            .is_err()
        );
    }
}
