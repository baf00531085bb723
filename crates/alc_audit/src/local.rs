//! The local audit: every log is analysed in a worker process of its own (`audit --only-case`
//! on a plan in the output directory), `--jobs` at a time. A log that crashes the analysis,
//! exhausts memory or hangs costs only its own case: a worker that dies is an error case with
//! its exit status and last words, one that runs past its timeout is killed and reported with
//! how far it had read. A stop (SIGINT/SIGTERM in the CLI) ends the batch cleanly: no new log
//! starts, running workers are killed (their output folders are written atomically, so nothing
//! is left looking complete), and the summary of the finished logs is marked incomplete.
//! `resume` keeps the cases whose complete folders match the input's SHA-256 and the
//! configuration.
//!
//! A worker is the program `Workers::exe` run as `audit --only-case INDEX -o DIR --config
//! DIR/.audit-config.toml --quiet --threads N --progress-lines` plus `Workers::flags`: the same
//! protocol a cluster driver uses (one task per log, then `--merge`).

use crate::case::{AuditCase, AuditOptions, CASE_FILE, config_fingerprint, error_case, finished_case, read_case};
use crate::error::AuditError;
use crate::plan::AuditPlan;
use crate::summary::{AuditSummary, summarise};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The configuration every worker reads, in the output directory.
pub const WORKER_CONFIG: &str = ".audit-config.toml";
/// The prefix of a worker's progress lines on its stderr.
pub const PROGRESS_PREFIX: &str = "progress: ";

/// Why an audit stopped before its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// SIGINT.
    Interrupt,
    /// SIGTERM.
    Terminate,
}

/// How the local audit runs its workers.
#[derive(Debug, Clone)]
pub struct Workers {
    /// The program each worker runs (the CLI passes itself).
    pub exe: PathBuf,
    /// The flags every worker gets besides the protocol's: the outputs asked for and the policy.
    pub flags: Vec<String>,
    /// Threads per worker; `None`: the CPUs shared among the jobs.
    pub threads: Option<usize>,
    /// A worker running longer is killed and its log reported as an error case.
    pub timeout: Option<Duration>,
    /// Keep the finished cases of an earlier run (same input and configuration).
    pub resume: bool,
}

/// What the batch gave.
#[derive(Debug)]
pub struct Batch {
    pub summary: AuditSummary,
    pub jobs: usize,
    pub stopped: Option<Stop>,
    pub resumed: usize,
}

/// How one worker ended.
enum Outcome {
    Case(Box<AuditCase>),
    Stopped,
}

struct Worker<'a> {
    exe: &'a Path,
    output: &'a Path,
    config: PathBuf,
    flags: &'a [String],
    threads: usize,
    timeout: Option<Duration>,
    stop: &'a (dyn Fn() -> Option<Stop> + Sync),
}

impl Worker<'_> {
    fn run(&self, index: usize, log: &Path, folder: &str) -> Outcome {
        let started = Instant::now();
        // A stale case file must not stand in for this run's result.
        let _ = std::fs::remove_file(self.output.join(folder).join(CASE_FILE));
        let mut cmd = Command::new(self.exe);
        cmd.arg("audit")
            .arg("--only-case")
            .arg(index.to_string())
            .arg("-o")
            .arg(self.output)
            .arg("--config")
            .arg(&self.config);
        cmd.args(["--quiet", "--threads", &self.threads.to_string()]).args(self.flags);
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
            if (self.stop)().is_some() {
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
        if (self.stop)().is_some() && !matches!(read_case(self.output, folder), Ok(Some(_))) {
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

/// Runs the audit of `plan` into `output` on this machine: each log in a worker process of
/// `workers.exe` (`audit --only-case`), `opts.jobs` at a time; `on_case` as each log finishes
/// (in completion order); `stop` is asked between logs and while a worker runs (a signal
/// handler's flag: no new worker starts, running ones are killed, and the summary of the finished
/// logs is marked incomplete).
pub fn run_local(
    plan: &AuditPlan,
    output: &Path,
    opts: &AuditOptions,
    workers: &Workers,
    on_case: &(dyn Fn(&AuditCase) + Sync),
    stop: &(dyn Fn() -> Option<Stop> + Sync),
) -> Result<Batch, AuditError> {
    plan.write(output)?;
    let config = output.join(WORKER_CONFIG);
    let toml = opts.config.to_toml().map_err(|e| AuditError::io(&config, std::io::Error::other(e)))?;
    alc_report::staging::write_atomic(&config, toml.as_bytes())?;
    let fingerprint = config_fingerprint(opts);
    let kept: Vec<Option<AuditCase>> = plan
        .logs
        .iter()
        .map(|p| if workers.resume { finished_case(&p.path(), &p.folder, output, &fingerprint) } else { None })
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
        exe: &workers.exe,
        output,
        config,
        flags: &workers.flags,
        threads: workers.threads.unwrap_or((cpus / jobs).max(1)),
        timeout: workers.timeout,
        stop,
    };
    alc_core::par::pull(jobs, todo.len(), |k| {
        if stop().is_some() {
            return std::ops::ControlFlow::Break(());
        }
        let (i, p) = (todo[k], &plan.logs[todo[k]]);
        if let Outcome::Case(case) = worker.run(i, &p.path(), &p.folder) {
            on_case(&case);
            if let Ok(mut r) = results.lock() {
                r[i] = Some(*case);
            }
        }
        std::ops::ControlFlow::Continue(())
    });
    let results = results.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    let stopped = stop();
    let summary = if stopped.is_some() {
        let mut not_analysed = Vec::new();
        let mut cases = Vec::new();
        for (p, c) in plan.logs.iter().zip(results) {
            match c {
                Some(c) => cases.push(c),
                None => not_analysed.push(p.log.clone()),
            }
        }
        AuditSummary { incomplete: true, not_analysed, ..summarise(cases, plan.skipped.clone(), opts) }
    } else {
        let cases = plan
            .logs
            .iter()
            .zip(results)
            .map(|(p, c)| c.unwrap_or_else(|| error_case(&p.path(), "the worker analysing it gave no result".into())))
            .collect();
        summarise(cases, plan.skipped.clone(), opts)
    };
    Ok(Batch { summary, jobs, stopped, resumed })
}
