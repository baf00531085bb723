//! JUnit XML of an audit, for CI.

use crate::summary::AuditSummary;
use std::fmt::Write as _;
use std::path::Path;

/// Text or an attribute value of the XML (log names and messages are untrusted: control
/// characters XML 1.0 cannot hold are shown as escapes, not dropped).
fn xml(s: &str) -> String {
    alc_core::escape::xml(s)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_escapes_and_shows_control_characters() {
        assert_eq!(xml("a<b & \"c\" \u{1}"), "a&lt;b &amp; &quot;c&quot; \\x01");
    }
}
