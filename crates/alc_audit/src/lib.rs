//! `audit`: many logs analysed for CI, one output folder each, judged by a pass/fail policy,
//! with a summary (Parquet, Markdown with the fleet figure, JSON), JUnit XML and, on one machine,
//! each log in a worker process of its own; across machines the same steps as a plan, one task
//! per log, and a merge.
//!
//! ```no_run
//! use alc_audit::{AuditOptions, AuditPlan, Workers, run_local, write_summary};
//!
//! let plan = AuditPlan::of(&["fixtures/sim".to_owned()])?;
//! let opts = AuditOptions::new(alc_analyze::AnalyzeConfig::default());
//! let workers = Workers { exe: "alc-forensics".into(), flags: vec![], threads: None, timeout: None, resume: false };
//! let batch = run_local(&plan, "out/audit".as_ref(), &opts, &workers, &|_| {}, &|| None)?;
//! write_summary(&batch.summary, "out/audit".as_ref())?;
//! # Ok::<(), alc_audit::AuditError>(())
//! ```

mod case;
mod error;
mod fleet;
mod inputs;
mod junit;
mod local;
mod plan;
mod policy;
mod summary;

pub use case::{
    AuditCase, AuditOptions, CASE_FILE, audit_case, config_fingerprint, error_case, finished_case, read_case,
};
pub use error::AuditError;
pub use fleet::{FLEET, fleet, fleet_as};
pub use inputs::{expand_inputs, folder_names};
pub use junit::junit_xml;
pub use local::{Batch, PROGRESS_PREFIX, Stop, WORKER_CONFIG, Workers, run_local};
pub use plan::{AuditPlan, PLAN_FILE, PlannedLog, TASK_FAILURES_FILE};
pub use policy::{FailOn, Metric, MetricRule};
pub use summary::{AUDIT_SUMMARY, AuditSummary, summarise, summary_dataframe, summary_doc, write_summary};
