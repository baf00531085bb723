//! A distributed audit's plan: `--plan` writes it, each task (`--only-case INDEX`) runs one of
//! its logs, `--merge` gathers the cases.

use crate::case::{AuditCase, AuditOptions, audit_case, error_case, read_case};
use crate::error::AuditError;
use crate::inputs::{expand_inputs, folder_names};
use crate::summary::{AuditSummary, summarise};
use alc_report::staging::write_atomic;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file a distributed audit's plan is kept in, in the output directory.
pub const PLAN_FILE: &str = "audit-plan.json";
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlannedLog {
    /// The log's path as text (a byte sequence that is not UTF-8 as U+FFFD).
    pub log: String,
    /// The path's bytes in base64, present only when `log` does not hold them exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_base64: Option<String>,
    pub folder: String,
}

impl PlannedLog {
    fn new(log: &Path, folder: String) -> PlannedLog {
        PlannedLog { log: alc_core::lossless::display(log), log_base64: alc_core::lossless::path_base64(log), folder }
    }

    /// The log, byte for byte.
    pub fn path(&self) -> PathBuf {
        alc_core::lossless::path_from(&self.log, self.log_base64.as_deref())
    }
}

impl AuditPlan {
    /// Expands `inputs` as a local audit does.
    pub fn of<S: AsRef<std::ffi::OsStr>>(inputs: &[S]) -> Result<AuditPlan, AuditError> {
        let (logs, skipped) = expand_inputs(inputs)?;
        let folders = folder_names(&logs);
        Ok(AuditPlan {
            logs: logs.into_iter().zip(folders).map(|(log, folder)| PlannedLog::new(&log, folder)).collect(),
            skipped,
        })
    }

    pub fn write(&self, out: &Path) -> Result<PathBuf, AuditError> {
        std::fs::create_dir_all(out).map_err(|e| AuditError::io(out, e))?;
        let path = out.join(PLAN_FILE);
        write_atomic(&path, (serde_json::to_string_pretty(self)? + "\n").as_bytes())?;
        Ok(path)
    }

    pub fn read(out: &Path) -> Result<AuditPlan, AuditError> {
        let path = out.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| AuditError::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| AuditError::BadFile { path, why: e.to_string() })
    }

    /// Runs task `index`: analyses that log into its folder, case file included (atomically:
    /// a task killed mid-write leaves no half folder for `merge` to read).
    pub fn run_case(
        &self,
        index: usize,
        out: &Path,
        opts: &AuditOptions,
        progress: &mut dyn FnMut(alc_analyze::Progress),
    ) -> Result<AuditCase, AuditError> {
        let Some(planned) = self.logs.get(index) else {
            return Err(AuditError::BadFile {
                path: out.join(PLAN_FILE),
                why: format!("has {} logs, no index {index}", self.logs.len()),
            });
        };
        Ok(audit_case(&planned.path(), &planned.folder, out, opts, progress))
    }

    /// Gathers every task's case (in plan order) into the summary a local audit of the same
    /// inputs gives. A log without a case file is an `error` case, with the driver's reason
    /// from `audit-task-failures.json` where it gave one.
    pub fn merge(&self, out: &Path, opts: &AuditOptions) -> Result<AuditSummary, AuditError> {
        let failures_path = out.join(TASK_FAILURES_FILE);
        let failures: BTreeMap<String, String> = match std::fs::read_to_string(&failures_path) {
            Ok(text) => serde_json::from_str(&text)
                .map_err(|e| AuditError::BadFile { path: failures_path.clone(), why: e.to_string() })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
            Err(e) => return Err(AuditError::io(&failures_path, e)),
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
                    error_case(&planned.path(), format!("not analysed: {why}"))
                }
            };
            cases.push(case);
        }
        Ok(summarise(cases, self.skipped.clone(), opts))
    }
}
