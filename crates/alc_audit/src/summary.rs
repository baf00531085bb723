//! The audit's summary: the judged cases in input order, as `summary.json`, `summary.md` (with
//! the fleet figure), `summary.parquet` and `fleet.png`.

use crate::case::{AuditCase, AuditOptions};
use crate::error::AuditError;
use crate::policy::FailOn;
use alc_analyze::Pipeline;
use alc_report::doc::Doc;
use alc_report::staging::write_atomic;
use polars::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format of `summary.json` (and the metadata of `summary.parquet`).
pub const AUDIT_SUMMARY: alc_report::contract::Format = alc_report::contract::Format {
    name: "alc-forensics.audit-summary",
    version: "1.3",
    schema_file: "summary.schema.json",
    value_schema: || schemars::schema_for!(AuditSummary),
};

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

/// The summary as a table (one row per log).
pub fn summary_dataframe(s: &AuditSummary) -> Result<DataFrame, AuditError> {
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
                    alc_core::escape::md_cell_code(&c.log),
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
                    alc_core::escape::md_text(
                        &c.error.iter().chain(&c.failures).cloned().collect::<Vec<_>>().join("; "),
                    ),
                ]
            })
            .collect(),
    );
    if !s.skipped.is_empty() {
        d.h(2, "Skipped inputs");
        d.list(s.skipped.iter().map(|x| alc_core::escape::md_text(x)).collect());
    }
    d
}

/// Writes `summary.parquet`, `summary.md` (with the fleet figure), `summary.json` and
/// `fleet.png` into `out`.
pub fn write_summary(s: &AuditSummary, out: &Path) -> Result<Vec<PathBuf>, AuditError> {
    let mut files = Vec::new();
    let pq = out.join("summary.parquet");
    let mut df = summary_dataframe(s)?;
    let meta = vec![
        ("alc_forensics.tool".into(), s.tool.clone()),
        ("alc_forensics.format".into(), format!("{} {}", AUDIT_SUMMARY.name, AUDIT_SUMMARY.version)),
    ];
    alc_report::staging::write_atomic_with(&pq, |tmp| alc_report::table::write_parquet(&mut df, tmp, meta))?;
    files.push(pq);
    // The fleet figure, embedded in summary.md.
    let fleet = crate::fleet::fleet(s)?;
    let fp = out.join(crate::fleet::FLEET.file);
    write_atomic(&fp, &fleet.png)?;
    files.push(fp);
    let mut doc = summary_doc(s);
    doc.h(2, "Fleet");
    doc.blocks.push(alc_report::doc::Block::Image {
        alt: crate::fleet::FLEET.title.to_owned(),
        path: crate::fleet::FLEET.file.to_owned(),
        png: fleet.png,
    });
    for (name, text) in [
        ("summary.md", doc.markdown()),
        ("summary.json", alc_report::contract::to_string_pretty(AUDIT_SUMMARY, serde_json::to_value(s)?, None)),
    ] {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes())?;
        files.push(p);
    }
    Ok(files)
}
