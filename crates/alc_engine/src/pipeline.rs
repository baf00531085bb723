//! The registry of pipelines: every stack the toolkit can drive or replay, by one name used
//! everywhere (the CLI's `--stack`, `--variants`, `--policy-pipeline`, `report.json`, the
//! Parquet columns, the plots, `audit`).
//!
//! A pipeline is a name, a role and a rule that turns the configured paper's method
//! ([`MitigationConfig`]) into its stack; its description is generated from that stack's actual
//! configuration ([`describe`]). Adding a variant is one entry in [`DEFS`] (plus its planner
//! code; CONTRIBUTING.md has the recipe, and `test_probe.rs` a test-only pipeline added by it).

use crate::error::UnknownPipeline;
use alc_plan::{BoundFit, DesiredPathMode, FrameSourceMode, MitigationConfig};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// What a stack is: the original OpenPilot planner and MPC, or the uncertainty-aware planner
/// and MPC with a mitigation configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", tag = "stack")]
pub enum StackKind {
    /// The original OpenPilot v0.6.6 planner and MPC.
    OpenPilot,
    /// The uncertainty-aware planner and MPC (with speed adaptation when configured).
    Mitigated { config: MitigationConfig },
}

/// Where a pipeline stands relative to the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The original OpenPilot stack: the attacked baseline.
    Baseline,
    /// The paper's method, faithfully.
    Paper,
    /// The paper's method with one component removed, or its listing as printed.
    Ablation,
    /// Beyond the paper: designed after seeing where the faithful method fails.
    BeyondPaper,
}

impl Role {
    /// Whether the pipeline mitigates (the paper's method or a variant beyond it; ablations and
    /// the baseline do not compete for the best mitigation).
    pub fn mitigates(self) -> bool {
        matches!(self, Role::Paper | Role::BeyondPaper)
    }
}

/// One registry entry.
#[derive(Debug, Clone, Copy)]
pub struct PipelineDef {
    pub name: &'static str,
    pub role: Role,
    /// What it changes, in a few words (for help texts; the report's description is generated).
    pub what: &'static str,
    /// The stack, from the configured paper's method.
    pub stack: fn(&MitigationConfig) -> StackKind,
}

fn mitigated(config: MitigationConfig) -> StackKind {
    StackKind::Mitigated { config }
}

/// Every pipeline, in report order.
pub const DEFS: &[PipelineDef] = &[
    PipelineDef {
        name: "openpilot",
        role: Role::Baseline,
        what: "the original OpenPilot stack",
        stack: |_| StackKind::OpenPilot,
    },
    PipelineDef { name: "mitigated", role: Role::Paper, what: "the paper's method", stack: |m| mitigated(*m) },
    PipelineDef {
        name: "no-cache",
        role: Role::Ablation,
        what: "the paper's method without its state cache",
        stack: |m| mitigated(MitigationConfig { source: FrameSourceMode::Current, ..*m }),
    },
    PipelineDef {
        name: "no-speed-adaptation",
        role: Role::Ablation,
        what: "the paper's method without speed adaptation",
        stack: |m| mitigated(MitigationConfig { speed_adaptation: None, ..*m }),
    },
    PipelineDef {
        name: "no-bounds",
        role: Role::Ablation,
        what: "the paper's method without uncertainty bounds",
        stack: |m| mitigated(MitigationConfig { bounds: None, ..*m }),
    },
    PipelineDef {
        name: "literal-alg2",
        role: Role::Ablation,
        what: "the paper's method with Algorithm 2 as printed",
        stack: |m| mitigated(MitigationConfig { desired_path: DesiredPathMode::Literal, ..*m }),
    },
    PipelineDef {
        name: "centred-bounds",
        role: Role::BeyondPaper,
        what: "beyond the paper: bounds shifted to the centre before weighting",
        stack: |m| mitigated(MitigationConfig { desired_path: DesiredPathMode::CentredBounds, ..*m }),
    },
    PipelineDef {
        name: "hold-blend",
        role: Role::BeyondPaper,
        what: "beyond the paper: holds the last confident lanes",
        stack: |m| mitigated(MitigationConfig { source: FrameSourceMode::HOLD_BLEND, ..*m }),
    },
    PipelineDef {
        name: "hold-best",
        role: Role::BeyondPaper,
        what: "beyond the paper: holds the best frame from before the attack",
        stack: |m| mitigated(MitigationConfig { source: FrameSourceMode::HOLD_BEST, ..*m }),
    },
    #[cfg(test)]
    crate::test_probe::DEF,
];

/// A pipeline of the registry, by index into [`DEFS`]; serialised as its name.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Pipeline(u8);

const fn all() -> [Pipeline; DEFS.len()] {
    let mut out = [Pipeline(0); DEFS.len()];
    let mut i = 0;
    while i < DEFS.len() {
        out[i] = Pipeline(i as u8);
        i += 1;
    }
    out
}

impl Pipeline {
    /// Every pipeline, in report order.
    pub const ALL: [Pipeline; DEFS.len()] = all();
    /// The original OpenPilot stack.
    pub const OPENPILOT: Pipeline = Pipeline(0);
    /// The paper's method.
    pub const MITIGATED: Pipeline = Pipeline(1);

    /// The pipeline's place in the registry (stable: seeds keyed by pipeline use it).
    pub fn index(self) -> usize {
        usize::from(self.0)
    }

    pub fn def(self) -> &'static PipelineDef {
        &DEFS[usize::from(self.0)]
    }

    pub fn name(self) -> &'static str {
        self.def().name
    }

    pub fn role(self) -> Role {
        self.def().role
    }

    pub fn from_name(name: &str) -> Option<Pipeline> {
        Pipeline::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The names of every pipeline, comma-separated (for messages).
    pub fn known_names() -> String {
        Pipeline::ALL.map(Pipeline::name).join(", ")
    }

    /// The pipelines beyond OpenPilot and the paper's method (what `variants` selects from).
    pub fn variants() -> impl Iterator<Item = Pipeline> {
        Pipeline::ALL.into_iter().filter(|p| !matches!(p.role(), Role::Baseline | Role::Paper))
    }

    /// This pipeline's stack, given the configured paper's method.
    pub fn stack(self, paper: &MitigationConfig) -> StackKind {
        (self.def().stack)(paper)
    }

    /// What the pipeline is, generated from its actual stack.
    pub fn describe(self, paper: &MitigationConfig) -> String {
        let what = describe(&self.stack(paper));
        match self.role() {
            Role::Baseline => what,
            Role::Paper => format!("the paper's method: {what}"),
            Role::Ablation => format!("ablation of the paper's method: {what}"),
            Role::BeyondPaper => format!("beyond the paper: {what}"),
        }
    }
}

/// The registry's names as a flag's values (`--stack`, `--policy-pipeline`).
#[cfg(feature = "clap")]
impl clap::ValueEnum for Pipeline {
    fn value_variants<'a>() -> &'a [Self] {
        &Pipeline::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()).help(self.def().what))
    }
}

impl fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Display for Pipeline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Pipeline {
    type Err = UnknownPipeline;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Pipeline::from_name(s).ok_or_else(|| UnknownPipeline { name: s.to_owned() })
    }
}

impl Serialize for Pipeline {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Pipeline {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

impl JsonSchema for Pipeline {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Pipeline".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let names: Vec<&str> = Pipeline::ALL.iter().map(|p| p.name()).collect();
        schemars::json_schema!({ "type": "string", "enum": names, "description": "A pipeline of the registry, by name." })
    }
}

/// A stack in words, generated from its configuration.
pub fn describe(stack: &StackKind) -> String {
    let m = match stack {
        StackKind::OpenPilot => return "the original OpenPilot v0.6.6 planner and MPC".into(),
        StackKind::Mitigated { config } => config,
    };
    let source = match m.source {
        FrameSourceMode::Current => "no state cache (the current frame)".to_owned(),
        FrameSourceMode::Cache { size, reproject } => {
            format!("{size}-frame state cache ({})", if reproject { "re-projected" } else { "not re-projected" })
        }
        FrameSourceMode::HoldBlend { max_hold_s, weight } => format!(
            "the last confident lanes held ≤ {max_hold_s} s, re-projected, blended {weight}/{} with the current frame",
            round(1.0 - weight)
        ),
        FrameSourceMode::HoldBest { lookback_s, max_hold_s, weight } => format!(
            "when it engages, the most confident frame of the {lookback_s} s before held ≤ {max_hold_s} s, re-projected, blended {weight}/{} with the current frame",
            round(1.0 - weight)
        ),
    };
    let bounds = match m.bounds {
        Some(BoundFit::L1) => "L1-bounded lanes",
        Some(BoundFit::Wls) => "WLS-bounded lanes",
        None => "no uncertainty bounds (OpenPilot's lane fits)",
    };
    let desired = match m.desired_path {
        DesiredPathMode::AsIntended => "Algorithm 2 as intended",
        DesiredPathMode::Literal => "Algorithm 2 as printed (its branch inverted)",
        DesiredPathMode::CentredBounds => "Algorithm 2 with each bound shifted half a lane towards the centre",
    };
    let speed = match m.speed_adaptation {
        Some(s) => format!("speed adaptation (α_max {} m/s², v_min {} m/s)", s.alpha_max_mps2, s.v_min_mps),
        None => "no speed adaptation".to_owned(),
    };
    let sigma = m.sigma_trigger_m.map_or_else(String::new, |t| format!(" or above near-range σ_total {t} m"));
    format!(
        "{source}, {bounds}, {desired}, uncertainty-aware MPC, {speed}; engaged below confidence {}{sigma}",
        m.conf_threshold
    )
}

/// Rounds to 12 decimals, so `1 − 0.9` reads 0.1.
fn round(x: f64) -> f64 {
    (x * 1e12).round() / 1e12
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_round_trip() {
        for (i, p) in Pipeline::ALL.iter().enumerate() {
            assert_eq!(usize::from(p.0), i);
            assert_eq!(Pipeline::from_name(p.name()), Some(*p));
            assert_eq!(p.name().parse::<Pipeline>(), Ok(*p));
            let json = serde_json::to_string(p).expect("serialises");
            assert_eq!(json, format!("\"{}\"", p.name()));
            assert_eq!(serde_json::from_str::<Pipeline>(&json).expect("parses"), *p);
            assert_eq!(Pipeline::ALL.iter().filter(|q| q.name() == p.name()).count(), 1);
        }
        assert_eq!(Pipeline::OPENPILOT.name(), "openpilot");
        assert_eq!(Pipeline::MITIGATED.name(), "mitigated");
        let err = "hold_best".parse::<Pipeline>().expect_err("not a name");
        assert!(
            err.to_string().contains("unknown pipeline `hold_best`") && err.to_string().contains("hold-best"),
            "{err}"
        );
        assert!(serde_json::from_str::<Pipeline>("\"nope\"").is_err());
    }

    #[test]
    fn descriptions_follow_the_configuration() {
        let paper = MitigationConfig::paper();
        let d = Pipeline::MITIGATED.describe(&paper);
        assert!(
            d.starts_with(
                "the paper's method: 7-frame state cache (re-projected), L1-bounded lanes, Algorithm 2 as intended"
            ),
            "{d}"
        );
        assert!(d.contains("α_max 2.5 m/s², v_min 15 m/s") && d.ends_with("engaged below confidence 0.9"), "{d}");
        let other = MitigationConfig {
            source: FrameSourceMode::Cache { size: 5, reproject: false },
            bounds: Some(BoundFit::Wls),
            ..paper
        };
        let d = Pipeline::MITIGATED.describe(&other);
        assert!(d.contains("5-frame state cache (not re-projected), WLS-bounded lanes"), "{d}");
        // A variant derives from the configured method: its cache follows the setting too.
        let d = Pipeline::from_name("no-bounds").expect("registered").describe(&other);
        assert!(
            d.starts_with("ablation of the paper's method: 5-frame state cache") && d.contains("no uncertainty bounds"),
            "{d}"
        );
        let sigma = Pipeline::MITIGATED.describe(&MitigationConfig { sigma_trigger_m: Some(0.23), ..paper });
        assert!(sigma.ends_with("engaged below confidence 0.9 or above near-range σ_total 0.23 m"), "{sigma}");
        let d = Pipeline::from_name("hold-best").expect("registered").describe(&paper);
        assert!(d.contains("the 1 s before held ≤ 3 s, re-projected, blended 0.9/0.1"), "{d}");
        assert_eq!(Pipeline::OPENPILOT.describe(&paper), "the original OpenPilot v0.6.6 planner and MPC");
    }

    #[test]
    fn variants_are_everything_but_the_baseline_and_the_method() {
        let v: Vec<&str> = Pipeline::variants().map(Pipeline::name).collect();
        assert_eq!(
            v,
            [
                "no-cache",
                "no-speed-adaptation",
                "no-bounds",
                "literal-alg2",
                "centred-bounds",
                "hold-blend",
                "hold-best",
                #[cfg(test)]
                "test-probe",
            ]
        );
        assert!(Pipeline::from_name("hold-best").expect("registered").role().mitigates());
        assert!(!Pipeline::from_name("no-cache").expect("registered").role().mitigates());
    }
}
