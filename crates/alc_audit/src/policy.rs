//! The pass/fail policy: what fails a log (`--fail-on` events, `--fail-if` metric thresholds)
//! and how a log's analysis is judged by it.

use crate::case::{AuditCase, AuditOptions};
use alc_analyze::{Analysis, Pipeline};
use alc_core::{DiagnosticKind, TimeNs};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

/// Judges one analysed log by the policy: its case.
pub(crate) fn case_of(log: &Path, folder: &str, a: &Analysis, opts: &AuditOptions) -> AuditCase {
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
                None => failures.push(match &r.replays_not_judged {
                    Some(why) => format!("mitigated-departure: the replays are not judged on this log ({why})"),
                    None => format!("mitigated-departure: the pipeline `{}` did not run (no replay possible for this log)", opts.policy_pipeline),
                }),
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
        log: alc_core::lossless::display(log),
        log_base64: alc_core::lossless::path_base64(log),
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
}
