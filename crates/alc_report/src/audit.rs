//! `audit`: many logs analysed in parallel, one output folder each, a summary table (Parquet,
//! Markdown, JSON), JUnit XML and a pass/fail policy for CI.

use crate::doc::Doc;
use crate::error::ReportError;
use crate::staging::{Staged, write_atomic};
use crate::{OutputOptions, stage_outputs};
use alc_analyze::{Analysis, AnalyzeConfig, Pipeline, analyze};
use alc_core::{DiagnosticKind, TimeNs, error_chain};
use polars::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// What makes a log fail the audit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, schemars::JsonSchema)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum FailOn {
    /// An attack window was flagged.
    Attack,
    /// The logged drive left its lane.
    Departure,
    /// Even the mitigated counterfactual (the policy pipeline) leaves the lane.
    MitigatedDeparture,
}

impl FailOn {
    pub fn name(self) -> &'static str {
        match self {
            FailOn::Attack => "attack",
            FailOn::Departure => "departure",
            FailOn::MitigatedDeparture => "mitigated-departure",
        }
    }
}

/// A criticality metric a policy may threshold (`--fail-if`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Metric {
    /// Minimum time to lane crossing, s (never approaching a line: +∞).
    Ttlc,
    /// Time outside the lane, s.
    TimeOutside,
    /// Distance travelled outside the lane, m.
    DistanceOutside,
    /// Max |deviation| from the lane centre, m.
    MaxDeviation,
    /// Max |lateral acceleration|, m/s².
    LateralAccel,
    /// Max |lateral jerk|, m/s³.
    LateralJerk,
    /// Max |steering-wheel angle|, degrees.
    SteeringAngle,
    /// Max |steering-wheel rate|, degrees/s.
    SteeringRate,
    /// Minimum speed, m/s.
    MinSpeed,
}

impl Metric {
    pub const ALL: [Metric; 9] = [
        Metric::Ttlc,
        Metric::TimeOutside,
        Metric::DistanceOutside,
        Metric::MaxDeviation,
        Metric::LateralAccel,
        Metric::LateralJerk,
        Metric::SteeringAngle,
        Metric::SteeringRate,
        Metric::MinSpeed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Metric::Ttlc => "ttlc",
            Metric::TimeOutside => "time-outside",
            Metric::DistanceOutside => "distance-outside",
            Metric::MaxDeviation => "max-deviation",
            Metric::LateralAccel => "lateral-accel",
            Metric::LateralJerk => "lateral-jerk",
            Metric::SteeringAngle => "steering-angle",
            Metric::SteeringRate => "steering-rate",
            Metric::MinSpeed => "min-speed",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Metric::Ttlc | Metric::TimeOutside => "s",
            Metric::DistanceOutside | Metric::MaxDeviation => "m",
            Metric::LateralAccel => "m/s²",
            Metric::LateralJerk => "m/s³",
            Metric::SteeringAngle => "°",
            Metric::SteeringRate => "°/s",
            Metric::MinSpeed => "m/s",
        }
    }

    /// The drive's value; `None`: not computable for it.
    pub fn of(self, m: &alc_analyze::DriveMetrics) -> Option<f64> {
        let c = &m.criticality;
        match self {
            // Never approaching a line: the crossing is infinitely far (only with a centre).
            Metric::Ttlc => c.min_ttlc_s.or(c.time_outside_lane_s.map(|_| f64::INFINITY)),
            Metric::TimeOutside => c.time_outside_lane_s,
            Metric::DistanceOutside => c.distance_outside_lane_m,
            Metric::MaxDeviation => m.max_abs_deviation_m,
            Metric::LateralAccel => c.max_abs_lateral_accel_mps2,
            Metric::LateralJerk => c.max_abs_lateral_jerk_mps3,
            Metric::SteeringAngle => c.max_abs_steering_angle_rad.map(f64::to_degrees),
            Metric::SteeringRate => c.max_abs_steering_rate_rps.map(f64::to_degrees),
            Metric::MinSpeed => m.min_speed_mps,
        }
    }
}

/// A threshold policy on one drive's metric: `[PIPELINE.]METRIC<VALUE` or `>VALUE`; the
/// drive is the logged one unless a replayed pipeline is named (`openpilot.ttlc<1.0`).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
pub struct MetricRule {
    /// `None`: the logged drive.
    pub pipeline: Option<Pipeline>,
    pub metric: Metric,
    /// True: fails when the value is below `value`; false: above it.
    pub below: bool,
    pub value: f64,
}

impl std::fmt::Display for MetricRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some(p) = self.pipeline {
            write!(f, "{p}.")?;
        }
        write!(f, "{}{}{}", self.metric.name(), if self.below { '<' } else { '>' }, self.value)
    }
}

impl std::str::FromStr for MetricRule {
    type Err = String;

    fn from_str(s: &str) -> Result<MetricRule, String> {
        let s = s.trim();
        let at = s.find(['<', '>']).ok_or_else(|| {
            format!("`{s}` is not METRIC<VALUE or METRIC>VALUE (metrics: {})", Metric::ALL.map(Metric::name).join(", "))
        })?;
        let (lhs, rest) = s.split_at(at);
        let below = rest.starts_with('<');
        let value: f64 =
            rest[1..].trim().parse().map_err(|_| format!("`{}` in `{s}` is not a number", rest[1..].trim()))?;
        if !value.is_finite() {
            return Err(format!("`{s}`: the threshold must be finite"));
        }
        let (pipeline, metric) = match lhs.trim().rsplit_once('.') {
            Some((p, m)) => (
                Some(Pipeline::from_name(p).ok_or_else(|| {
                    format!(
                        "`{p}` in `{s}` is not a pipeline (pipelines: {})",
                        Pipeline::ALL.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ")
                    )
                })?),
                m,
            ),
            None => (None, lhs.trim()),
        };
        let metric = Metric::ALL.into_iter().find(|m| m.name() == metric).ok_or_else(|| {
            format!("`{metric}` in `{s}` is not a metric (metrics: {})", Metric::ALL.map(Metric::name).join(", "))
        })?;
        Ok(MetricRule { pipeline, metric, below, value })
    }
}

/// How an audit runs.
#[derive(Debug, Clone)]
pub struct AuditOptions {
    pub config: AnalyzeConfig,
    pub outputs: OutputOptions,
    pub jobs: usize,
    pub fail_on: Vec<FailOn>,
    /// Threshold policies on criticality metrics (`--fail-if`).
    pub fail_if: Vec<MetricRule>,
    /// The pipeline `mitigated-departure` judges: `mitigated` (the paper's method) or a variant.
    pub policy_pipeline: Pipeline,
    /// How each log's analysis runs (its threads); the results are the same for any.
    pub run: alc_analyze::RunOptions,
}

impl AuditOptions {
    /// Every log analysed with `config`, one job per CPU, every output, no policy, and
    /// `mitigated-departure` judged on the paper's method.
    pub fn new(config: AnalyzeConfig) -> AuditOptions {
        AuditOptions {
            config,
            outputs: OutputOptions::default(),
            jobs: std::thread::available_parallelism().map_or(1, usize::from),
            fail_on: Vec::new(),
            fail_if: Vec::new(),
            policy_pipeline: Pipeline::MITIGATED,
            run: alc_analyze::RunOptions::with_threads(1),
        }
    }

    /// Refuses a policy pipeline the configuration does not replay.
    pub fn validate(&self) -> Result<(), ReportError> {
        let replayed: Vec<Pipeline> = self.config.pipelines().into_iter().map(|(p, _)| p).collect();
        for p in std::iter::once(self.policy_pipeline).chain(self.fail_if.iter().filter_map(|r| r.pipeline)) {
            if !replayed.contains(&p) {
                return Err(ReportError::Policy {
                    pipeline: p,
                    replayed: replayed.iter().map(|p| p.name()).collect::<Vec<_>>().join(", "),
                });
            }
        }
        Ok(())
    }
}

/// One log's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct AuditCase {
    pub log: String,
    /// Its output folder, relative to the audit's output directory (`null` when the log could
    /// not be analysed).
    pub output_dir: Option<String>,
    /// `ok`, `fail` (policy) or `error`: unreadable or not analysable, or damaged (truncated,
    /// corrupt, checksum mismatch, messages lost) — a damaged log is still analysed as far as
    /// it can be read, its outputs written and its metrics listed.
    #[schemars(regex(pattern = r"^(ok|fail|error)$"))]
    pub status: String,
    /// `unreadable` or `damaged`, with `error`.
    #[schemars(regex(pattern = r"^(unreadable|damaged)$"))]
    pub error_kind: Option<String>,
    pub error: Option<String>,
    /// Why the policy failed the log.
    pub failures: Vec<String>,
    pub frames: Option<u64>,
    pub attack_windows: Option<u64>,
    pub first_window_s: Option<f64>,
    pub min_confidence: Option<f64>,
    pub diagnostics: Option<u64>,
    pub logged_max_abs_deviation_m: Option<f64>,
    pub logged_departure: Option<bool>,
    pub openpilot_max_abs_deviation_m: Option<f64>,
    pub openpilot_departure: Option<bool>,
    pub mitigated_max_abs_deviation_m: Option<f64>,
    pub mitigated_departure: Option<bool>,
    pub deviation_reduction_pct: Option<f64>,
    pub best_mitigation: Option<Pipeline>,
    pub best_max_abs_deviation_m: Option<f64>,
    pub best_departure: Option<bool>,
    /// Wall time of this log's analysis and outputs, s (not in the deterministic outputs).
    #[serde(skip)]
    pub wall_s: f64,
}

/// The whole audit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct AuditSummary {
    pub tool: String,
    pub fail_on: Vec<FailOn>,
    pub fail_if: Vec<String>,
    pub policy_pipeline: Pipeline,
    pub logs: u64,
    pub ok: u64,
    pub failed: u64,
    pub errors: u64,
    pub cases: Vec<AuditCase>,
    /// Inputs that were not logs (and why), so nothing is dropped silently.
    pub skipped: Vec<String>,
    /// Set when the audit was interrupted (SIGINT/SIGTERM): `cases` are the logs finished
    /// before it stopped, `not_analysed` the rest.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub incomplete: bool,
    /// The logs an interrupted audit did not analyse.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub not_analysed: Vec<String>,
}

/// The log-like extensions a directory walk picks up.
const LOG_EXTENSIONS: [&str; 3] = ["mcap", "bag", "db3"];

/// Expands files, directories (recursively; a directory with `metadata.yaml` is one ROS 2 bag)
/// and glob patterns into logs, in a stable order. Returns the logs and the skipped entries.
pub fn expand_inputs(inputs: &[String]) -> Result<(Vec<PathBuf>, Vec<String>), ReportError> {
    let mut logs = Vec::new();
    let mut skipped = Vec::new();
    let mut walk = Walk::default();
    for input in inputs {
        let path = Path::new(input);
        if path.exists() {
            walk.collect(path, true, &mut logs, &mut skipped);
            continue;
        }
        if input.contains(['*', '?', '[']) {
            let paths = glob::glob(input).map_err(|source| ReportError::Glob { pattern: input.clone(), source })?;
            let mut matched: Vec<PathBuf> = paths.filter_map(Result::ok).collect();
            matched.sort();
            if matched.is_empty() {
                return Err(ReportError::NoInput { input: input.clone(), why: "matches no file" });
            }
            for m in matched {
                walk.collect(&m, true, &mut logs, &mut skipped);
            }
            continue;
        }
        return Err(ReportError::NoInput { input: input.clone(), why: "does not exist" });
    }
    let mut seen = std::collections::BTreeSet::new();
    logs.retain(|p| seen.insert(p.clone()));
    Ok((logs, skipped))
}

/// The directories a walk has entered (by identity), so that a symlink loop or a directory
/// reached twice is searched once.
#[derive(Default)]
struct Walk {
    entered: std::collections::BTreeSet<PathBuf>,
}

impl Walk {
    fn collect(&mut self, path: &Path, explicit: bool, logs: &mut Vec<PathBuf>, skipped: &mut Vec<String>) {
        if path.is_dir() {
            let real = match std::fs::canonicalize(path) {
                Ok(r) => r,
                Err(e) => {
                    skipped.push(format!("{}: cannot resolve ({e})", path.display()));
                    return;
                }
            };
            if !self.entered.insert(real.clone()) {
                skipped.push(format!(
                    "{}: already searched (as {}; a symlink loop or a second link)",
                    path.display(),
                    real.display()
                ));
                return;
            }
            if path.join("metadata.yaml").is_file() {
                logs.push(path.to_owned());
                return;
            }
            let mut entries: Vec<PathBuf> = match std::fs::read_dir(path) {
                Ok(rd) => rd.filter_map(Result::ok).map(|e| e.path()).collect(),
                Err(e) => {
                    skipped.push(format!("{}: cannot list ({e})", path.display()));
                    return;
                }
            };
            entries.sort();
            for e in entries {
                self.collect(&e, false, logs, skipped);
            }
        } else if !path.exists() {
            skipped.push(format!("{}: a broken link or a vanished file", path.display()));
        } else if explicit || path.extension().and_then(|e| e.to_str()).is_some_and(|e| LOG_EXTENSIONS.contains(&e)) {
            logs.push(path.to_owned());
        } else {
            skipped.push(format!("{}: not a log extension ({})", path.display(), LOG_EXTENSIONS.join(", ")));
        }
    }
}

/// Names the audit itself writes in its output directory, which no log folder may take.
const RESERVED: [&str; 8] =
    ["summary", "summary.json", "summary.md", "summary.parquet", "fleet", "fleet.png", PLAN_FILE, TASK_FAILURES_FILE];

/// The longest folder name stem (file systems allow 255 bytes; the suffix and staging prefix
/// need some).
const MAX_FOLDER_CHARS: usize = 80;

/// A unique, readable output folder name per log: the file stem with anything but ASCII
/// letters, digits, `-`, `_` and inner `.` replaced by `_`, never starting with `.` or `-`
/// (no hidden folder, no `..`, nothing a shell takes for an option), never a name the audit
/// writes itself, and numbered (`-2`, `-3`, …) where two logs would share one. Every name is a
/// single path component inside the output directory.
pub fn folder_names(logs: &[PathBuf]) -> Vec<String> {
    let mut used = std::collections::BTreeSet::<String>::new();
    logs.iter()
        .map(|p| {
            let stem = p.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned());
            let mut clean: String = stem
                .chars()
                .take(MAX_FOLDER_CHARS)
                .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' { c } else { '_' })
                .collect();
            if clean.starts_with(['.', '-']) {
                clean.replace_range(..1, "_");
            }
            if clean.is_empty() {
                clean = "log".into();
            }
            let mut name = clean.clone();
            let mut n = 1;
            while used.contains(&name.to_ascii_lowercase()) || RESERVED.contains(&name.as_str()) {
                n += 1;
                name = format!("{clean}-{n}");
            }
            used.insert(name.to_ascii_lowercase());
            name
        })
        .collect()
}

fn case_of(log: &Path, folder: &str, a: &Analysis, opts: &AuditOptions) -> AuditCase {
    let r = &a.report;
    let p = &r.pipelines;
    let t0 = r.input.start_time_ns.unwrap_or(TimeNs(0));
    let policy = p.replay(opts.policy_pipeline).map(|m| &m.drive);
    let mut failures = Vec::new();
    for rule in &opts.fail_on {
        match rule {
            FailOn::Attack if !r.attack_windows.is_empty() => {
                let w = &r.attack_windows[0];
                failures.push(format!(
                    "attack: {} attack window(s) flagged, the first at {:.2} s for {:.2} s (min confidence {:.3})",
                    r.attack_windows.len(),
                    w.start_time_ns.secs_since(t0),
                    w.duration_s,
                    w.min_confidence
                ));
            }
            FailOn::Departure => {
                if let Some(m) = p.logged.as_ref().filter(|m| m.lane_departure) {
                    failures.push(format!(
                        "departure: the logged drive leaves its lane at {:.2} s (max |deviation| {:.3} m > {:.3} m)",
                        m.first_departure_time_ns.map_or(f64::NAN, |t| t.secs_since(t0)),
                        m.max_abs_deviation_m.unwrap_or(f64::NAN),
                        r.reference.departure_threshold_m
                    ));
                }
            }
            FailOn::MitigatedDeparture => match policy {
                Some(m) if m.lane_departure => failures.push(format!(
                    "mitigated-departure: even the mitigated replay (`{}`) leaves the lane at {:.2} s (max |deviation| {:.3} m)",
                    opts.policy_pipeline,
                    m.first_departure_time_ns.map_or(f64::NAN, |t| t.secs_since(t0)),
                    m.max_abs_deviation_m.unwrap_or(f64::NAN)
                )),
                Some(_) => {}
                None => failures.push(format!("mitigated-departure: the pipeline `{}` did not run (no replay possible for this log)", opts.policy_pipeline)),
            },
            FailOn::Attack => {}
        }
    }
    for rule in &opts.fail_if {
        let (drive, whose) = match rule.pipeline {
            None => (p.logged.as_ref(), "the logged drive".to_owned()),
            Some(pl) => (p.replay(pl).map(|m| &m.drive), format!("the `{pl}` replay")),
        };
        match drive.map(|d| rule.metric.of(d)) {
            Some(Some(v)) if (rule.below && v < rule.value) || (!rule.below && v > rule.value) => {
                failures.push(format!("{rule}: {whose} has {} = {v:.3} {}", rule.metric.name(), rule.metric.unit()));
            }
            Some(Some(_)) => {}
            Some(None) => failures.push(format!(
                "{rule}: {} cannot be computed for {whose} (no lane centre or too few frames)",
                rule.metric.name()
            )),
            None => failures
                .push(format!("{rule}: {whose} is not in this analysis (no replay possible, or no logged track)")),
        }
    }
    let best = r.best_mitigation.as_ref();
    let damage: Vec<String> = r
        .diagnostics
        .iter()
        .filter(|d| {
            matches!(
                d.kind,
                DiagnosticKind::Corrupt
                    | DiagnosticKind::Truncated
                    | DiagnosticKind::CrcMismatch
                    | DiagnosticKind::Lost
                    | DiagnosticKind::LimitExceeded
            )
        })
        .map(|d| format!("{} ×{}: {}", d.kind.name(), d.count, d.message))
        .collect();
    let status = if !damage.is_empty() {
        "error"
    } else if failures.is_empty() {
        "ok"
    } else {
        "fail"
    };
    AuditCase {
        log: log.display().to_string(),
        output_dir: Some(folder.to_owned()),
        status: status.into(),
        error_kind: (!damage.is_empty()).then(|| "damaged".into()),
        error: (!damage.is_empty())
            .then(|| format!("damaged log ({}); what was readable was analysed", damage.join("; "))),
        failures,
        frames: Some(r.perception.frames),
        attack_windows: Some(r.attack_windows.len() as u64),
        first_window_s: r.attack_windows.first().map(|w| w.start_time_ns.secs_since(t0)),
        min_confidence: r.perception.confidence.map(|s| s.min),
        diagnostics: Some(r.diagnostics.iter().map(|d| d.count).sum()),
        logged_max_abs_deviation_m: p.logged.as_ref().and_then(|m| m.max_abs_deviation_m),
        logged_departure: p.logged.as_ref().map(|m| m.lane_departure),
        openpilot_max_abs_deviation_m: p.replay(Pipeline::OPENPILOT).and_then(|m| m.drive.max_abs_deviation_m),
        openpilot_departure: p.replay(Pipeline::OPENPILOT).map(|m| m.drive.lane_departure),
        mitigated_max_abs_deviation_m: p.replay(Pipeline::MITIGATED).and_then(|m| m.drive.max_abs_deviation_m),
        mitigated_departure: p.replay(Pipeline::MITIGATED).map(|m| m.drive.lane_departure),
        deviation_reduction_pct: r.deviation_reduction_pct,
        best_mitigation: best.map(|b| b.pipeline),
        best_max_abs_deviation_m: best.map(|b| b.max_abs_deviation_m),
        best_departure: best.map(|b| b.lane_departure),
        wall_s: 0.0,
    }
}

/// The case of a log that could not be analysed.
pub fn error_case(log: &Path, error: String) -> AuditCase {
    AuditCase {
        log: log.display().to_string(),
        output_dir: None,
        status: "error".into(),
        error_kind: Some("unreadable".into()),
        error: Some(error),
        failures: Vec::new(),
        frames: None,
        attack_windows: None,
        first_window_s: None,
        min_confidence: None,
        diagnostics: None,
        logged_max_abs_deviation_m: None,
        logged_departure: None,
        openpilot_max_abs_deviation_m: None,
        openpilot_departure: None,
        mitigated_max_abs_deviation_m: None,
        mitigated_departure: None,
        deviation_reduction_pct: None,
        best_mitigation: None,
        best_max_abs_deviation_m: None,
        best_departure: None,
        wall_s: 0.0,
    }
}

/// Runs the audit over `logs`, writing each log's outputs under `out/<name>/`. `on_case` is
/// called as each log finishes (from worker threads, in completion order); the summary lists
/// the cases in input order. A log that cannot be analysed is an `error` case; the batch goes on.
pub fn run_audit(
    logs: &[PathBuf],
    skipped: Vec<String>,
    out: &Path,
    opts: &AuditOptions,
    on_case: &(dyn Fn(&AuditCase) + Sync),
) -> Result<AuditSummary, ReportError> {
    std::fs::create_dir_all(out).map_err(|e| ReportError::io(out, e))?;
    let names = folder_names(logs);
    let results: Mutex<Vec<Option<AuditCase>>> = Mutex::new(vec![None; logs.len()]);
    alc_core::par::pull(opts.jobs, logs.len(), |i| {
        let case = audit_case(&logs[i], &names[i], out, opts, &mut |_| {});
        on_case(&case);
        if let Ok(mut r) = results.lock() {
            r[i] = Some(case);
        }
        std::ops::ControlFlow::Continue(())
    });
    let cases: Vec<AuditCase> = results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .zip(logs)
        .map(|(c, log)| c.unwrap_or_else(|| error_case(log, "the worker analysing it stopped unexpectedly".into())))
        .collect();
    Ok(summarise(cases, skipped, opts))
}

/// Analyses one log of an audit into `out/<folder>/` and judges it by the policy: what each
/// worker of `run_audit` does per log, and what one task of a distributed audit does
/// (`audit --only-case`). The folder is written atomically with its case file
/// ([`CASE_FILE`]) inside, so a folder with a case file is complete; a log that cannot be
/// analysed gets a folder with the case file only.
pub fn audit_case(
    log: &Path,
    folder: &str,
    out: &Path,
    opts: &AuditOptions,
    progress: &mut dyn FnMut(alc_analyze::Progress),
) -> AuditCase {
    let started = Instant::now();
    let dir = out.join(folder);
    let config_sha256 = config_fingerprint(opts);
    let (mut case, staged, input_sha256) = match analyze(log, &opts.config, &opts.run, progress) {
        Ok(a) => match stage_outputs(&a, &dir, opts.outputs, &opts.run) {
            Ok(staged) => (case_of(log, folder, &a, opts), Some(staged), Some(a.report.input.sha256.clone())),
            Err(e) => (
                error_case(log, format!("analysed, but the outputs could not be written: {}", error_chain(&e))),
                None,
                Some(a.report.input.sha256.clone()),
            ),
        },
        Err(e) => (error_case(log, error_chain(&e)), None, alc_analyze::input_sha256(log).ok()),
    };
    case.wall_s = started.elapsed().as_secs_f64();
    let file = CaseFile { case: case.clone(), wall_s: case.wall_s, input_sha256, config_sha256: Some(config_sha256) };
    let commit = |staged: Option<Staged>| -> Result<(), ReportError> {
        let mut staged = match staged {
            Some(s) => s,
            None => Staged::begin(&dir)?,
        };
        staged.add(CASE_FILE, (serde_json::to_string_pretty(&file)? + "\n").as_bytes())?;
        staged.commit().map(|_| ())
    };
    if let Err(e) = commit(staged) {
        case = error_case(log, format!("the outputs could not be written: {}", error_chain(&e)));
        case.wall_s = started.elapsed().as_secs_f64();
    }
    case
}

/// What a case's outputs depend on besides the input: the configuration, the outputs asked for
/// and the policy, as the SHA-256 of their canonical text (stored in each case file; `audit
/// --resume` reuses a case only where it matches).
pub fn config_fingerprint(opts: &AuditOptions) -> String {
    use sha2::Digest;
    let text = format!(
        "{}\n{:?}\n{:?}\n{:?}\n{}\n{}",
        opts.config.to_toml().unwrap_or_default(),
        opts.outputs,
        opts.fail_on,
        opts.fail_if.iter().map(ToString::to_string).collect::<Vec<_>>(),
        opts.policy_pipeline,
        env!("CARGO_PKG_VERSION")
    );
    sha2::Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

/// The case of a log whose complete outputs are already in `out/<folder>/` for this input (same
/// SHA-256) and this configuration (same [`config_fingerprint`]): what `audit --resume` keeps.
pub fn finished_case(log: &Path, folder: &str, out: &Path, fingerprint: &str) -> Option<AuditCase> {
    let text = std::fs::read_to_string(out.join(folder).join(CASE_FILE)).ok()?;
    let file: CaseFile = serde_json::from_str(&text).ok()?;
    if file.case.log != log.display().to_string()
        || file.config_sha256.as_deref() != Some(fingerprint)
        || file.case.status == "error" && file.case.output_dir.is_none()
    {
        return None;
    }
    let sha = alc_analyze::input_sha256(log).ok()?;
    (file.input_sha256.as_deref() == Some(sha.as_str())).then_some(AuditCase { wall_s: file.wall_s, ..file.case })
}

/// Reads the case file of `out/<folder>/`, when there is one.
pub fn read_case(out: &Path, folder: &str) -> Result<Option<AuditCase>, ReportError> {
    let path = out.join(folder).join(CASE_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let file: CaseFile = serde_json::from_str(&text)
                .map_err(|e| ReportError::BadFile { path: path.clone(), why: e.to_string() })?;
            Ok(Some(AuditCase { wall_s: file.wall_s, ..file.case }))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ReportError::io(&path, e)),
    }
}

/// The summary of judged cases (in input order).
pub fn summarise(cases: Vec<AuditCase>, skipped: Vec<String>, opts: &AuditOptions) -> AuditSummary {
    let count = |s: &str| cases.iter().filter(|c| c.status == s).count() as u64;
    AuditSummary {
        tool: concat!("alc-forensics ", env!("CARGO_PKG_VERSION")).into(),
        fail_on: opts.fail_on.clone(),
        fail_if: opts.fail_if.iter().map(ToString::to_string).collect(),
        policy_pipeline: opts.policy_pipeline,
        logs: cases.len() as u64,
        ok: count("ok"),
        failed: count("fail"),
        errors: count("error"),
        cases,
        skipped,
        incomplete: false,
        not_analysed: Vec::new(),
    }
}

/// The file a distributed audit's plan is kept in, in the output directory.
pub const PLAN_FILE: &str = "audit-plan.json";
/// The file one log's judged case is kept in, in its output folder.
pub const CASE_FILE: &str = "audit-case.json";
/// The file a distributed audit's driver lists the tasks that gave no result in (index → why).
pub const TASK_FAILURES_FILE: &str = "audit-task-failures.json";

/// A distributed audit's plan: the logs the inputs expand to, each with its output folder (the
/// same names a local audit gives), and the inputs skipped. Written by `audit --plan`, read by
/// each task (`--only-case INDEX`) and by `--merge`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AuditPlan {
    pub logs: Vec<PlannedLog>,
    pub skipped: Vec<String>,
}

/// One task's result: the judged case and its wall time (for the JUnit times).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFile {
    case: AuditCase,
    wall_s: f64,
    /// The input's SHA-256 (`null` when it could not be read).
    #[serde(default)]
    input_sha256: Option<String>,
    /// [`config_fingerprint`] of the run that wrote it.
    #[serde(default)]
    config_sha256: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlannedLog {
    pub log: PathBuf,
    pub folder: String,
}

impl AuditPlan {
    /// Expands `inputs` as a local audit does.
    pub fn of(inputs: &[String]) -> Result<AuditPlan, ReportError> {
        let (logs, skipped) = expand_inputs(inputs)?;
        let folders = folder_names(&logs);
        Ok(AuditPlan {
            logs: logs.into_iter().zip(folders).map(|(log, folder)| PlannedLog { log, folder }).collect(),
            skipped,
        })
    }

    pub fn write(&self, out: &Path) -> Result<PathBuf, ReportError> {
        std::fs::create_dir_all(out).map_err(|e| ReportError::io(out, e))?;
        let path = out.join(PLAN_FILE);
        write_atomic(&path, (serde_json::to_string_pretty(self)? + "\n").as_bytes())?;
        Ok(path)
    }

    pub fn read(out: &Path) -> Result<AuditPlan, ReportError> {
        let path = out.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| ReportError::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| ReportError::BadFile { path, why: e.to_string() })
    }

    /// Runs task `index`: analyses that log into its folder, case file included (atomically:
    /// a task killed mid-write leaves no half folder for `merge` to read).
    pub fn run_case(
        &self,
        index: usize,
        out: &Path,
        opts: &AuditOptions,
        progress: &mut dyn FnMut(alc_analyze::Progress),
    ) -> Result<AuditCase, ReportError> {
        let Some(planned) = self.logs.get(index) else {
            return Err(ReportError::BadFile {
                path: out.join(PLAN_FILE),
                why: format!("has {} logs, no index {index}", self.logs.len()),
            });
        };
        Ok(audit_case(&planned.log, &planned.folder, out, opts, progress))
    }

    /// Gathers every task's case (in plan order) into the summary a local audit of the same
    /// inputs gives. A log without a case file is an `error` case, with the driver's reason
    /// from `audit-task-failures.json` where it gave one.
    pub fn merge(&self, out: &Path, opts: &AuditOptions) -> Result<AuditSummary, ReportError> {
        let failures_path = out.join(TASK_FAILURES_FILE);
        let failures: BTreeMap<String, String> = match std::fs::read_to_string(&failures_path) {
            Ok(text) => serde_json::from_str(&text)
                .map_err(|e| ReportError::BadFile { path: failures_path.clone(), why: e.to_string() })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
            Err(e) => return Err(ReportError::io(&failures_path, e)),
        };
        let mut cases = Vec::with_capacity(self.logs.len());
        for (i, planned) in self.logs.iter().enumerate() {
            let case = match read_case(out, &planned.folder)? {
                Some(case) => case,
                None => {
                    let why = failures
                        .get(&i.to_string())
                        .cloned()
                        .unwrap_or_else(|| "the task analysing it gave no result".into());
                    error_case(&planned.log, format!("not analysed: {why}"))
                }
            };
            cases.push(case);
        }
        Ok(summarise(cases, self.skipped.clone(), opts))
    }
}

/// The summary as a table (one row per log).
pub fn summary_dataframe(s: &AuditSummary) -> Result<DataFrame, ReportError> {
    let c = &s.cases;
    let fo = |f: fn(&AuditCase) -> Option<f64>| c.iter().map(f).collect::<Vec<Option<f64>>>();
    let bo = |f: fn(&AuditCase) -> Option<bool>| c.iter().map(f).collect::<Vec<Option<bool>>>();
    let cols = vec![
        Column::new("log".into(), c.iter().map(|x| x.log.clone()).collect::<Vec<String>>()),
        Column::new("status".into(), c.iter().map(|x| x.status.clone()).collect::<Vec<String>>()),
        Column::new("error_kind".into(), c.iter().map(|x| x.error_kind.clone()).collect::<Vec<Option<String>>>()),
        Column::new("error".into(), c.iter().map(|x| x.error.clone()).collect::<Vec<Option<String>>>()),
        Column::new(
            "failures".into(),
            c.iter().map(|x| (!x.failures.is_empty()).then(|| x.failures.join("; "))).collect::<Vec<Option<String>>>(),
        ),
        Column::new("output_dir".into(), c.iter().map(|x| x.output_dir.clone()).collect::<Vec<Option<String>>>()),
        Column::new("frames".into(), c.iter().map(|x| x.frames).collect::<Vec<Option<u64>>>()),
        Column::new("attack_windows".into(), c.iter().map(|x| x.attack_windows).collect::<Vec<Option<u64>>>()),
        Column::new("first_window_s".into(), fo(|x| x.first_window_s)),
        Column::new("min_confidence".into(), fo(|x| x.min_confidence)),
        Column::new("diagnostics".into(), c.iter().map(|x| x.diagnostics).collect::<Vec<Option<u64>>>()),
        Column::new("logged_max_abs_deviation_m".into(), fo(|x| x.logged_max_abs_deviation_m)),
        Column::new("logged_departure".into(), bo(|x| x.logged_departure)),
        Column::new("openpilot_max_abs_deviation_m".into(), fo(|x| x.openpilot_max_abs_deviation_m)),
        Column::new("openpilot_departure".into(), bo(|x| x.openpilot_departure)),
        Column::new("mitigated_max_abs_deviation_m".into(), fo(|x| x.mitigated_max_abs_deviation_m)),
        Column::new("mitigated_departure".into(), bo(|x| x.mitigated_departure)),
        Column::new("deviation_reduction_pct".into(), fo(|x| x.deviation_reduction_pct)),
        Column::new(
            "best_mitigation".into(),
            c.iter().map(|x| x.best_mitigation.map(|p| p.name().to_owned())).collect::<Vec<Option<String>>>(),
        ),
        Column::new("best_max_abs_deviation_m".into(), fo(|x| x.best_max_abs_deviation_m)),
        Column::new("best_departure".into(), bo(|x| x.best_departure)),
    ];
    Ok(DataFrame::new(c.len(), cols)?)
}

fn opt(v: Option<f64>, d: usize) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{x:.d$}"))
}

fn yn(v: Option<bool>) -> String {
    match v {
        Some(true) => "**yes**".into(),
        Some(false) => "no".into(),
        None => "–".into(),
    }
}

/// The Markdown summary.
pub fn summary_doc(s: &AuditSummary) -> Doc {
    let mut d = Doc::new("ALC forensic audit");
    let rules: Vec<String> =
        s.fail_on.iter().map(|f| format!("`{}`", f.name())).chain(s.fail_if.iter().map(|r| format!("`{r}`"))).collect();
    let policy = if rules.is_empty() { "none (report only)".to_owned() } else { rules.join(", ") };
    d.p(format!(
        "{} · {} logs: {} ok, {} failed the policy, {} could not be analysed · policy: {policy} · mitigated-departure judged on `{}`.",
        s.tool, s.logs, s.ok, s.failed, s.errors, s.policy_pipeline
    ));
    d.table(
        &[
            "log",
            "report",
            "status",
            "windows",
            "first window (s)",
            "min conf.",
            "logged max |dev| (m)",
            "logged departs",
            "OpenPilot max |dev| (m)",
            "OpenPilot departs",
            "mitigated max |dev| (m)",
            "mitigated departs",
            "reduction (%)",
            "best mitigation",
            "best max |dev| (m)",
            "why",
        ],
        s.cases
            .iter()
            .map(|c| {
                vec![
                    format!("`{}`", c.log),
                    c.output_dir.as_ref().map_or_else(|| "–".into(), |d| format!("[{d}]({d}/report.md)")),
                    c.status.clone(),
                    c.attack_windows.map_or_else(|| "–".into(), |n| n.to_string()),
                    opt(c.first_window_s, 2),
                    opt(c.min_confidence, 3),
                    opt(c.logged_max_abs_deviation_m, 3),
                    yn(c.logged_departure),
                    opt(c.openpilot_max_abs_deviation_m, 3),
                    yn(c.openpilot_departure),
                    opt(c.mitigated_max_abs_deviation_m, 3),
                    yn(c.mitigated_departure),
                    opt(c.deviation_reduction_pct, 1),
                    c.best_mitigation.map_or_else(|| "–".into(), |p| p.name().to_owned()),
                    opt(c.best_max_abs_deviation_m, 3),
                    c.error.iter().chain(&c.failures).cloned().collect::<Vec<_>>().join("; "),
                ]
            })
            .collect(),
    );
    if !s.skipped.is_empty() {
        d.h(2, "Skipped inputs");
        d.list(s.skipped.clone());
    }
    d
}

fn xml(s: &str) -> String {
    s.chars()
        .filter(|&c| c == '\t' || c == '\n' || c == '\r' || c >= ' ')
        .collect::<String>()
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// JUnit XML: one test case per log; a policy failure is a `<failure>`, an unreadable log an
/// `<error>`, each with a message that says why.
/// `out` is the audit's output directory (the reports are named under it).
pub fn junit_xml(s: &AuditSummary, out: &Path) -> String {
    let total: f64 = s.cases.iter().map(|c| c.wall_s).sum();
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        "<testsuites name=\"alc-forensics audit\" tests=\"{}\" failures=\"{}\" errors=\"{}\" time=\"{total:.3}\">",
        s.logs, s.failed, s.errors
    );
    let _ = writeln!(
        x,
        "  <testsuite name=\"alc-forensics audit\" tests=\"{}\" failures=\"{}\" errors=\"{}\" skipped=\"0\" time=\"{total:.3}\">",
        s.logs, s.failed, s.errors
    );
    let policy =
        s.fail_on.iter().map(|f| f.name().to_owned()).chain(s.fail_if.iter().cloned()).collect::<Vec<_>>().join(",");
    let _ = writeln!(
        x,
        "    <properties><property name=\"fail_on\" value=\"{}\"/><property name=\"policy_pipeline\" value=\"{}\"/></properties>",
        xml(&policy),
        xml(s.policy_pipeline.name())
    );
    for c in &s.cases {
        let _ = write!(
            x,
            "    <testcase classname=\"alc-forensics.audit\" name=\"{}\" time=\"{:.3}\"",
            xml(&c.log),
            c.wall_s
        );
        match c.status.as_str() {
            "error" => {
                let msg = c.error.clone().unwrap_or_default();
                let kind = c.error_kind.as_deref().unwrap_or("unreadable");
                let _ = writeln!(
                    x,
                    ">\n      <error type=\"{}\" message=\"{}\">{}</error>",
                    xml(kind),
                    xml(&msg),
                    xml(&msg)
                );
                for f in &c.failures {
                    let _ = writeln!(
                        x,
                        "      <failure type=\"{}\" message=\"{}\">{}</failure>",
                        xml(f.split(':').next().unwrap_or("policy")),
                        xml(f),
                        xml(f)
                    );
                }
                x.push_str("    </testcase>\n");
            }
            "fail" => {
                x.push_str(">\n");
                for f in &c.failures {
                    let kind = f.split(':').next().unwrap_or("policy");
                    let _ = writeln!(
                        x,
                        "      <failure type=\"{}\" message=\"{}\">{}</failure>",
                        xml(kind),
                        xml(f),
                        xml(f)
                    );
                }
                if let Some(d) = &c.output_dir {
                    let _ = writeln!(
                        x,
                        "      <system-out>report: {}</system-out>",
                        xml(&out.join(d).join("report.md").display().to_string())
                    );
                }
                x.push_str("    </testcase>\n");
            }
            _ => match &c.output_dir {
                Some(d) => {
                    let _ = writeln!(
                        x,
                        ">\n      <system-out>report: {}</system-out>\n    </testcase>",
                        xml(&out.join(d).join("report.md").display().to_string())
                    );
                }
                None => x.push_str("/>\n"),
            },
        }
    }
    x.push_str("  </testsuite>\n</testsuites>\n");
    x
}

/// Writes `summary.parquet`, `summary.md` (with the fleet figure), `summary.json` and
/// `fleet.png` into `out`.
pub fn write_summary(s: &AuditSummary, out: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    let pq = out.join("summary.parquet");
    let mut df = summary_dataframe(s)?;
    let meta = vec![
        ("alc_forensics.tool".into(), s.tool.clone()),
        (
            "alc_forensics.format".into(),
            format!("{} {}", crate::contract::AUDIT_SUMMARY.name, crate::contract::AUDIT_SUMMARY.version),
        ),
    ];
    crate::staging::write_atomic_with(&pq, |tmp| crate::table::write_parquet(&mut df, tmp, meta))?;
    files.push(pq);
    // The fleet figure, embedded in summary.md.
    let fleet = crate::plots::fleet(s)?;
    let fp = out.join(crate::plots::FLEET.file);
    write_atomic(&fp, &fleet.png)?;
    files.push(fp);
    let mut doc = summary_doc(s);
    doc.h(2, "Fleet");
    doc.blocks.push(crate::doc::Block::Image {
        alt: crate::plots::FLEET.title.to_owned(),
        path: crate::plots::FLEET.file.to_owned(),
        png: fleet.png,
    });
    for (name, text) in [
        ("summary.md", doc.markdown()),
        (
            "summary.json",
            crate::contract::to_string_pretty(crate::contract::AUDIT_SUMMARY, serde_json::to_value(s)?, None),
        ),
    ] {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes())?;
        files.push(p);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_rules_parse_print_and_refuse_what_they_cannot_mean() {
        let r: MetricRule = "openpilot.ttlc<1.5".parse().expect("parses");
        assert_eq!((r.pipeline, r.metric, r.below, r.value), (Some(Pipeline::OPENPILOT), Metric::Ttlc, true, 1.5));
        assert_eq!(r.to_string(), "openpilot.ttlc<1.5");
        let r: MetricRule = " lateral-accel > 3 ".parse().expect("parses");
        assert_eq!(
            (r.pipeline, r.metric, r.below, r.to_string()),
            (None, Metric::LateralAccel, false, "lateral-accel>3".to_owned())
        );
        for (bad, why) in [
            ("ttlc=1", "METRIC<VALUE"),
            ("ttlc<soon", "not a number"),
            ("speed<3", "not a metric"),
            ("nobody.ttlc<1", "not a pipeline"),
            ("ttlc<inf", "finite"),
        ] {
            let e = bad.parse::<MetricRule>().expect_err(bad);
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn metric_values_of_a_drive() {
        let m = alc_analyze::DriveMetrics {
            frames: 3,
            max_abs_deviation_m: Some(0.5),
            time_of_max_ns: None,
            deviation_at_max_m: None,
            lane_departure: false,
            first_departure_time_ns: None,
            mean_abs_deviation_m: None,
            min_speed_mps: Some(20.0),
            criticality: alc_analyze::Criticality {
                time_outside_lane_s: Some(0.0),
                max_abs_steering_angle_rad: Some(std::f64::consts::PI),
                ..Default::default()
            },
        };
        assert_eq!(Metric::Ttlc.of(&m), Some(f64::INFINITY), "never approaching a line: no crossing ahead");
        assert_eq!(Metric::SteeringAngle.of(&m), Some(180.0));
        assert_eq!(Metric::LateralJerk.of(&m), None);
        let blind = alc_analyze::DriveMetrics { criticality: Default::default(), ..m };
        assert_eq!(Metric::Ttlc.of(&blind), None, "without a centre nothing is claimed");
    }

    #[test]
    fn folder_names_are_unique() {
        let logs = [PathBuf::from("a/x.mcap"), PathBuf::from("b/x.mcap"), PathBuf::from("c/y z.bag")];
        assert_eq!(folder_names(&logs), ["x", "x-2", "y_z"]);
    }

    #[test]
    fn hostile_names_give_distinct_folders_inside_the_output() {
        let logs: Vec<PathBuf> = [
            "a/x.mcap",
            "b/x.mcap",
            "x-2.mcap",
            "X.mcap",
            "...mcap",
            "..mcap",
            "-rf.bag",
            "--help.mcap",
            "ünï cødé.mcap",
            "a b.mcap",
            "a_b.mcap",
            "summary.json.mcap",
            "audit-plan.json.mcap",
            ".hidden.mcap",
            "/",
            "..",
            &"l".repeat(300),
        ]
        .iter()
        .map(PathBuf::from)
        .collect();
        let names = folder_names(&logs);
        let lower: std::collections::BTreeSet<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
        assert_eq!(lower.len(), names.len(), "distinct even on a case-insensitive file system: {names:?}");
        for n in &names {
            assert!(!n.is_empty() && !n.starts_with(['.', '-']) && n.len() <= MAX_FOLDER_CHARS + 4, "{n:?}");
            assert!(n.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)), "{n:?}");
            assert!(!RESERVED.contains(&n.as_str()), "{n:?}");
            assert_eq!(Path::new(n).components().count(), 1, "{n:?}");
            assert!(matches!(Path::new(n).components().next(), Some(std::path::Component::Normal(_))), "{n:?}");
        }
        assert_eq!(&names[..4], ["x", "x-2", "x-2-2", "X-3"]);
    }

    #[test]
    fn xml_escapes_and_drops_control_characters() {
        assert_eq!(xml("a<b & \"c\" \u{1}"), "a&lt;b &amp; &quot;c&quot; ");
    }
}
