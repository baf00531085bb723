//! `alc-forensics audit`.

use crate::args::AuditArgs;
use crate::exit::{Failure, OK};
use alc_audit::{AuditOptions, AuditPlan, Batch, Stop, Workers, junit_xml, write_summary};
use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// Strings from the logs, shown in a terminal (`alc_core::escape::terminal`).
fn t(s: &str) -> String {
    alc_core::escape::terminal(s)
}

pub fn run_audit_cmd(a: &AuditArgs) -> Result<u8, Failure> {
    let cfg = crate::config_cmd::config(&a.analysis)?;
    if a.analysis.print_config {
        return crate::config_cmd::print_toml(cfg.to_toml());
    }
    let Some(output) = &a.output else {
        return Err(Failure::input(anyhow!("audit needs -o DIR")));
    };
    let mut opts = AuditOptions::new(cfg);
    opts.outputs = a.analysis.outputs.options();
    if let Some(j) = a.jobs {
        opts.jobs = j.max(1);
    }
    if let Some(p) = a.policy_pipeline {
        opts.policy_pipeline = p;
    }
    opts.fail_on = a.fail_on.clone();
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
        opts.run = a.analysis.run.options(1);
        // A worker of a local audit reports its progress for the driver's timeout message.
        let report = a.progress_lines;
        let mut last = Instant::now();
        let mut t0 = None;
        let case = plan
            .run_case(index, output, &opts, &mut |p| {
                let first = *t0.get_or_insert(p.stamp);
                if report && last.elapsed() > Duration::from_millis(100) {
                    last = Instant::now();
                    eprintln!(
                        "{}{} frames, {:.1} s of drive",
                        alc_audit::PROGRESS_PREFIX,
                        p.frames,
                        p.stamp.secs_since(first)
                    );
                }
            })
            .map_err(Failure::input)?;
        if !a.analysis.run.quiet {
            println!("{:5}  {}", case.status.to_uppercase(), t(&case.log));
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
            alc_audit::AUDIT_SUMMARY,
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
                t(&c.log),
                if why.is_empty() { String::new() } else { format!(": {}", t(&why)) }
            )
            .context("writing the summary")?;
        }
        for s in &summary.skipped {
            writeln!(out, "skip   {}", t(s)).context("writing the summary")?;
        }
        for s in &summary.not_analysed {
            writeln!(out, "todo   {}", t(s)).context("writing the summary")?;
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
        Some(Stop::Interrupt) => {
            eprintln!(
                "audit interrupted: {} of {} logs not analysed; the summary is marked incomplete (`--resume` goes on)",
                summary.not_analysed.len(),
                summary.logs as usize + summary.not_analysed.len()
            );
            return Ok(crate::exit::INTERRUPTED);
        }
        Some(Stop::Terminate) => return Ok(crate::exit::TERMINATED),
        None => {}
    }
    Ok((if summary.failed > 0 { crate::exit::POLICY } else { OK })
        | (if summary.errors > 0 { crate::exit::UNREADABLE } else { OK }))
}

/// The inputs expanded into logs and their output folders; refuses inputs that hold no log.
fn plan_of(a: &AuditArgs) -> Result<AuditPlan, Failure> {
    let plan = AuditPlan::of(&a.inputs).map_err(Failure::input)?;
    if plan.logs.is_empty() {
        return Err(Failure::input(anyhow!(
            "no log found in {}",
            a.inputs.iter().map(|i| i.to_string_lossy()).collect::<Vec<_>>().join(" ")
        )));
    }
    Ok(plan)
}

/// The audit on this machine: the logs over `--jobs` worker processes of this program
/// (`alc_audit::run_local`), stopped by SIGINT/SIGTERM.
fn local_audit(a: &AuditArgs, output: &Path, opts: &AuditOptions) -> Result<Batch, Failure> {
    let plan = plan_of(a)?;
    let signals = crate::audit_run::Signals::install()?;
    let bar = crate::analyze_cmd::show_progress(a.analysis.run.quiet).then(|| {
        let b = ProgressBar::new(plan.logs.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{spinner} auditing [{bar:30}] {pos}/{len} logs ({elapsed}) {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.enable_steady_tick(Duration::from_millis(120));
        b
    });
    let workers = Workers {
        exe: std::env::current_exe().context("locating this program for the worker processes")?,
        flags: crate::audit_run::worker_flags(a),
        threads: a.analysis.run.threads.map(|t| t as usize),
        timeout: a.timeout_per_log.map(Duration::from_secs_f64),
        resume: a.resume,
    };
    let on_case = |case: &alc_audit::AuditCase| {
        if let Some(b) = &bar {
            b.inc(1);
            b.set_message(case.log.clone());
        }
    };
    let batch = alc_audit::run_local(&plan, output, opts, &workers, &on_case, &|| signals.stop());
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    batch.map_err(Failure::output)
}
