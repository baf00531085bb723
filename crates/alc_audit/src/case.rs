//! One log of an audit: its options, its judged case, its case file (what `--resume` and
//! `--merge` read).

use crate::error::AuditError;
use crate::policy::{FailOn, MetricRule};
use alc_analyze::{AnalyzeConfig, Pipeline, analyze};
use alc_core::error_chain;
use alc_report::staging::Staged;
use alc_report::{OutputOptions, stage_outputs};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// The file one log's judged case is kept in, in its output folder.
pub use alc_report::staging::CASE_FILE;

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
    pub fn validate(&self) -> Result<(), AuditError> {
        let replayed: Vec<Pipeline> = self.config.pipelines().into_iter().map(|(p, _)| p).collect();
        for p in std::iter::once(self.policy_pipeline).chain(self.fail_if.iter().filter_map(|r| r.pipeline)) {
            if !replayed.contains(&p) {
                return Err(AuditError::Policy {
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
    /// The path's bytes in base64, present only when the path is not UTF-8 (then `log` shows
    /// each invalid sequence as U+FFFD).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_base64: Option<String>,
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

/// The case of a log that could not be analysed.
pub fn error_case(log: &Path, error: String) -> AuditCase {
    AuditCase {
        log: alc_core::lossless::display(log),
        log_base64: alc_core::lossless::path_base64(log),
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

/// Analyses one log of an audit into `out/<folder>/` and judges it by the policy: what each
/// worker process of a local audit does per log, and what one task of a distributed audit does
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
            Ok(staged) => {
                (crate::policy::case_of(log, folder, &a, opts), Some(staged), Some(a.report.input.sha256.clone()))
            }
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
    let commit = |staged: Option<Staged>| -> Result<(), AuditError> {
        let mut staged = match staged {
            Some(s) => s,
            None => Staged::begin(&dir)?,
        };
        staged.add(CASE_FILE, (serde_json::to_string_pretty(&file)? + "\n").as_bytes())?;
        staged.commit().map(|_| ()).map_err(AuditError::from)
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
pub fn read_case(out: &Path, folder: &str) -> Result<Option<AuditCase>, AuditError> {
    let path = out.join(folder).join(CASE_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let file: CaseFile = serde_json::from_str(&text)
                .map_err(|e| AuditError::BadFile { path: path.clone(), why: e.to_string() })?;
            Ok(Some(AuditCase { wall_s: file.wall_s, ..file.case }))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(AuditError::io(&path, e)),
    }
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
