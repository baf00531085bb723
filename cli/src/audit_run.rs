//! The local audit: every log is analysed in a worker process of its own (`audit --only-case`
//! on a plan in the output directory), `--jobs` at a time. A log that crashes the analysis,
//! exhausts memory or hangs costs only its own case: a worker that dies is an error case with
//! its exit status and last words, one that runs past `--timeout-per-log` is killed and reported
//! with how far it had read. SIGINT/SIGTERM stop the batch cleanly: no new log starts, running
//! workers are killed (their output folders are written atomically, so nothing is left looking
//! complete), and the summary of the finished logs is written marked incomplete. `--resume`
//! keeps the cases whose complete folders match the input's SHA-256 and the configuration.

use crate::args::AuditArgs;
use crate::exit::Failure;
use alc_report::audit::{
    AuditCase, AuditOptions, AuditPlan, AuditSummary, CASE_FILE, config_fingerprint, error_case, finished_case,
    read_case, summarise,
};
use anyhow::{Context, anyhow};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The configuration every worker reads, in the output directory.
pub const WORKER_CONFIG: &str = ".audit-config.toml";
/// The prefix of a worker's progress lines.
pub const PROGRESS_PREFIX: &str = "progress: ";

/// Which signal stopped the audit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    Interrupt,
    Terminate,
}

/// The signal flags: set by SIGINT and SIGTERM; a second one ends the process at once.
#[derive(Debug, Clone)]
pub struct Signals {
    interrupt: Arc<AtomicBool>,
    terminate: Arc<AtomicBool>,
}

impl Signals {
    pub fn install() -> Result<Signals, Failure> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let s = Signals { interrupt: Arc::new(AtomicBool::new(false)), terminate: Arc::new(AtomicBool::new(false)) };
        let armed = |e: std::io::Error| Failure::from(anyhow!(e).context("installing the signal handlers"));
        // The shutdown is registered first, so it only fires on the second signal.
        signal_hook::flag::register_conditional_shutdown(SIGINT, 130, Arc::clone(&s.interrupt)).map_err(armed)?;
        signal_hook::flag::register(SIGINT, Arc::clone(&s.interrupt)).map_err(armed)?;
        signal_hook::flag::register_conditional_shutdown(SIGTERM, 143, Arc::clone(&s.terminate)).map_err(armed)?;
        signal_hook::flag::register(SIGTERM, Arc::clone(&s.terminate)).map_err(armed)?;
        Ok(s)
    }

    pub fn stop(&self) -> Option<Stop> {
        if self.interrupt.load(Ordering::SeqCst) {
            Some(Stop::Interrupt)
        } else if self.terminate.load(Ordering::SeqCst) {
            Some(Stop::Terminate)
        } else {
            None
        }
    }
}

/// What the batch gave.
#[derive(Debug)]
pub struct Batch {
    pub summary: AuditSummary,
    pub jobs: usize,
    pub stopped: Option<Stop>,
    pub resumed: usize,
}

/// The flags a worker needs besides the configuration file: the outputs asked for and the policy.
fn worker_flags(a: &AuditArgs) -> Vec<String> {
    fn name(v: &impl clap::ValueEnum) -> String {
        v.to_possible_value().map(|p| p.get_name().to_owned()).unwrap_or_default()
    }
    let x = &a.analysis.outputs;
    let mut f = Vec::new();
    for (on, flag) in [
        (x.no_plots, "--no-plots"),
        (x.no_parquet, "--no-parquet"),
        (x.no_html, "--no-html"),
        (x.no_annotated_mcap, "--no-annotated-mcap"),
        (a.analysis.run.no_replay_sharing, "--no-replay-sharing"),
    ] {
        if on {
            f.push(flag.to_owned());
        }
    }
    if let Some(list) = &x.plot_format {
        f.push(format!("--plot-format={}", list.iter().map(name).collect::<Vec<_>>().join(",")));
    }
    if let Some(m) = &x.annotated_mcap {
        f.push(format!("--annotated-mcap={}", name(m)));
    }
    for r in &a.fail_on {
        f.push(format!("--fail-on={}", name(r)));
    }
    for r in &a.fail_if {
        f.push(format!("--fail-if={r}"));
    }
    if let Some(p) = a.policy_pipeline {
        f.push(format!("--policy-pipeline={p}"));
    }
    f
}

/// How one worker ended.
enum Outcome {
    Case(Box<AuditCase>),
    Stopped,
}

struct Worker<'a> {
    exe: PathBuf,
    output: &'a Path,
    config: PathBuf,
    flags: Vec<String>,
    threads: usize,
    timeout: Option<Duration>,
    signals: &'a Signals,
}

impl Worker<'_> {
    fn run(&self, index: usize, log: &Path, folder: &str) -> Outcome {
        let started = Instant::now();
        // A stale case file must not stand in for this run's result.
        let _ = std::fs::remove_file(self.output.join(folder).join(CASE_FILE));
        let mut cmd = Command::new(&self.exe);
        cmd.arg("audit")
            .arg("--only-case")
            .arg(index.to_string())
            .arg("-o")
            .arg(self.output)
            .arg("--config")
            .arg(&self.config);
        cmd.args(["--quiet", "--threads", &self.threads.to_string()]).args(&self.flags);
        cmd.arg("--progress-lines").stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::piped());
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                return Outcome::Case(Box::new(error_case(
                    log,
                    format!("cannot start the analysis process `{}`: {e}", self.exe.display()),
                )));
            }
        };
        // The worker's stderr: the newest progress line and the last other lines.
        let said: Arc<Mutex<(Option<String>, Vec<String>)>> = Arc::default();
        let reader = child.stderr.take().map(|err| {
            let said = Arc::clone(&said);
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                    if let Ok(mut s) = said.lock() {
                        match line.strip_prefix(PROGRESS_PREFIX) {
                            Some(p) => s.0 = Some(p.to_owned()),
                            None => {
                                s.1.push(line);
                                if s.1.len() > 8 {
                                    s.1.remove(0);
                                }
                            }
                        }
                    }
                }
            })
        });
        let ended = loop {
            match child.try_wait() {
                Ok(Some(status)) => break Ok(status),
                Ok(None) => {}
                Err(e) => break Err(format!("cannot wait for the analysis process: {e}")),
            }
            if self.signals.stop().is_some() {
                let _ = child.kill();
                let _ = child.wait();
                // A worker that committed its folder before the stop has a complete case.
                return match read_case(self.output, folder) {
                    Ok(Some(case)) => Outcome::Case(Box::new(case)),
                    _ => Outcome::Stopped,
                };
            }
            if let Some(limit) = self.timeout
                && started.elapsed() > limit
            {
                let _ = child.kill();
                let _ = child.wait();
                if let Some(r) = reader {
                    let _ = r.join();
                }
                let read = said.lock().ok().and_then(|s| s.0.clone()).unwrap_or_else(|| "no frame analysed yet".into());
                let mut case = error_case(
                    log,
                    format!(
                        "timed out after {:.1} s (--timeout-per-log {}); read so far: {read}; the analysis was stopped and its outputs discarded",
                        started.elapsed().as_secs_f64(),
                        limit.as_secs_f64()
                    ),
                );
                case.wall_s = started.elapsed().as_secs_f64();
                return Outcome::Case(Box::new(case));
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        if let Some(r) = reader {
            let _ = r.join();
        }
        if self.signals.stop().is_some() && !matches!(read_case(self.output, folder), Ok(Some(_))) {
            return Outcome::Stopped; // a terminal's Ctrl-C reaches the workers too
        }
        let last_words = || said.lock().map(|s| s.1.join(" | ")).unwrap_or_default();
        let case = match (ended, read_case(self.output, folder)) {
            (Ok(status), Ok(Some(case))) if status.success() => case,
            (Ok(status), _) => {
                use std::os::unix::process::ExitStatusExt;
                let how = match (status.code(), status.signal()) {
                    (Some(c), _) => format!("exit code {c}"),
                    (None, Some(s)) => format!("killed by signal {s}"),
                    _ => status.to_string(),
                };
                let mut c = error_case(log, format!("the analysis process failed ({how}): {}", last_words()));
                c.wall_s = started.elapsed().as_secs_f64();
                c
            }
            (Err(e), _) => error_case(log, e),
        };
        Outcome::Case(Box::new(case))
    }
}

/// Runs the audit of `plan` (the expansion of `a.inputs`) into `output`.
pub fn local_audit(
    a: &AuditArgs,
    plan: &AuditPlan,
    output: &Path,
    opts: &AuditOptions,
    on_case: &(dyn Fn(&AuditCase) + Sync),
    signals: &Signals,
) -> Result<Batch, Failure> {
    plan.write(output).map_err(Failure::output)?;
    let config = output.join(WORKER_CONFIG);
    let toml = opts.config.to_toml().context("writing the configuration as TOML")?;
    alc_report::staging::write_atomic(&config, toml.as_bytes()).map_err(Failure::output)?;
    let fingerprint = config_fingerprint(opts);
    let kept: Vec<Option<AuditCase>> = plan
        .logs
        .iter()
        .map(|p| if a.resume { finished_case(&p.log, &p.folder, output, &fingerprint) } else { None })
        .collect();
    for case in kept.iter().flatten() {
        on_case(case);
    }
    let resumed = kept.iter().flatten().count();
    let todo: Vec<usize> = (0..kept.len()).filter(|&i| kept[i].is_none()).collect();
    let results = Mutex::new(kept);
    let cpus = std::thread::available_parallelism().map_or(1, usize::from);
    let jobs = opts.jobs.clamp(1, todo.len().max(1));
    let worker = Worker {
        exe: std::env::current_exe().context("locating this program for the worker processes")?,
        output,
        config,
        flags: worker_flags(a),
        threads: a.analysis.run.threads.map_or((cpus / jobs).max(1), |t| t as usize),
        timeout: a.timeout_per_log.map(Duration::from_secs_f64),
        signals,
    };
    alc_core::par::pull(jobs, todo.len(), |k| {
        if signals.stop().is_some() {
            return std::ops::ControlFlow::Break(());
        }
        let (i, p) = (todo[k], &plan.logs[todo[k]]);
        if let Outcome::Case(case) = worker.run(i, &p.log, &p.folder) {
            on_case(&case);
            if let Ok(mut r) = results.lock() {
                r[i] = Some(*case);
            }
        }
        std::ops::ControlFlow::Continue(())
    });
    let results = results.into_inner().map_err(|_| anyhow!("results lock"))?;
    let stopped = signals.stop();
    let summary = if stopped.is_some() {
        let mut not_analysed = Vec::new();
        let mut cases = Vec::new();
        for (p, c) in plan.logs.iter().zip(results) {
            match c {
                Some(c) => cases.push(c),
                None => not_analysed.push(p.log.display().to_string()),
            }
        }
        AuditSummary { incomplete: true, not_analysed, ..summarise(cases, plan.skipped.clone(), opts) }
    } else {
        let cases = plan
            .logs
            .iter()
            .zip(results)
            .map(|(p, c)| c.unwrap_or_else(|| error_case(&p.log, "the worker analysing it gave no result".into())))
            .collect();
        summarise(cases, plan.skipped.clone(), opts)
    };
    Ok(Batch { summary, jobs, stopped, resumed })
}
