//! The configuration of an analysis, recorded in the report.

use alc_detect::DetectorConfig;
use alc_plan::{DesiredPathMode, FrameSourceMode, MitigationConfig};
use alc_engine::{Pipeline, StackKind};
use alc_replay::ReplayConfig;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The pipelines besides OpenPilot and the paper's method that can be replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Ablation: the paper's method without the state cache.
    NoCache,
    /// Ablation: without speed adaptation.
    NoSpeedAdaptation,
    /// Ablation: without the uncertainty bounds (OpenPilot's own lane fits).
    NoBounds,
    /// Algorithm 2 exactly as printed (its branch inverted).
    LiteralAlg2,
    /// The paper's method with each bound shifted half a lane towards the centre before
    /// Algorithm 2's weighting (DESIGN.md §5.5's suggested variant).
    CentredBounds,
    /// Beyond the paper: hold the last confident lanes (≤ 2 s, re-projected) blended 0.9/0.1
    /// with the current frame, instead of the 7-frame cache.
    HoldBlend,
    /// Beyond the paper: when confidence falls, hold the most confident frame of the second
    /// before (≤ 3 s, re-projected), blended 0.9/0.1 with the current frame.
    HoldBest,
}

impl Variant {
    pub const ALL: [Variant; 7] = [Variant::NoCache, Variant::NoSpeedAdaptation, Variant::NoBounds, Variant::LiteralAlg2, Variant::CentredBounds, Variant::HoldBlend, Variant::HoldBest];

    pub fn name(self) -> &'static str {
        match self {
            Variant::NoCache => "no-cache",
            Variant::NoSpeedAdaptation => "no-speed-adaptation",
            Variant::NoBounds => "no-bounds",
            Variant::LiteralAlg2 => "literal-alg2",
            Variant::CentredBounds => "centred-bounds",
            Variant::HoldBlend => "hold-blend",
            Variant::HoldBest => "hold-best",
        }
    }

    pub fn from_name(s: &str) -> Option<Variant> {
        Variant::ALL.into_iter().find(|v| v.name() == s)
    }

    /// Whether this variant goes beyond the paper (an improvement rather than an ablation).
    pub fn is_improvement(self) -> bool {
        matches!(self, Variant::CentredBounds | Variant::HoldBlend | Variant::HoldBest)
    }

    /// The variant's mitigation configuration, derived from the paper's.
    pub fn config(self, paper: &MitigationConfig) -> MitigationConfig {
        match self {
            Variant::NoCache => MitigationConfig { source: FrameSourceMode::Current, ..*paper },
            Variant::NoSpeedAdaptation => MitigationConfig { speed_adaptation: None, ..*paper },
            Variant::NoBounds => MitigationConfig { bounds: None, ..*paper },
            Variant::LiteralAlg2 => MitigationConfig { desired_path: DesiredPathMode::Literal, ..*paper },
            Variant::CentredBounds => MitigationConfig { desired_path: DesiredPathMode::CentredBounds, ..*paper },
            Variant::HoldBlend => MitigationConfig { source: FrameSourceMode::HoldBlend { max_hold_s: 2.0, weight: 0.9 }, ..*paper },
            Variant::HoldBest => MitigationConfig { source: FrameSourceMode::HoldBest { lookback_s: 1.0, max_hold_s: 3.0, weight: 0.9 }, ..*paper },
        }
    }
}

/// Everything an analysis depends on (recorded verbatim in `report.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AnalyzeConfig {
    /// Explicit stream → topic mappings (defaults and type matching apply to the rest).
    pub topics: BTreeMap<String, String>,
    pub detector: DetectorConfig,
    pub replay: ReplayConfig,
    /// The paper's method (`mitigated_replay`).
    pub mitigation: MitigationConfig,
    /// Extra pipelines, reported under `variants`.
    pub variants: Vec<Variant>,
    /// |deviation| beyond this is a lane departure, m (highway: (3.6 − 2.13)/2).
    pub departure_threshold_m: f64,
    /// Lane width assumed for the reconstructed centre, m.
    pub lane_width_m: f64,
    /// Bin width of the uncertainty-vs-distance profiles, m.
    pub profile_bin_m: f64,
    /// Seed for anything random (recorded for reproducibility; the geometric replay uses none).
    pub seed: u64,
    /// Neural perception from the logged camera frames (`--model`).
    pub neural: Option<crate::neural::NeuralConfig>,
}

impl Default for AnalyzeConfig {
    fn default() -> Self {
        AnalyzeConfig {
            topics: BTreeMap::new(),
            detector: DetectorConfig::default(),
            replay: ReplayConfig::default(),
            mitigation: MitigationConfig::paper(),
            variants: Variant::ALL.to_vec(),
            departure_threshold_m: 0.735,
            lane_width_m: 3.6,
            profile_bin_m: 10.0,
            seed: 0,
            neural: None,
        }
    }
}

impl AnalyzeConfig {
    /// The pipelines to replay: OpenPilot, the paper's method, then the variants.
    pub fn pipelines(&self) -> Vec<(Pipeline, StackKind)> {
        let mut v = vec![Pipeline::OPENPILOT, Pipeline::MITIGATED];
        v.extend(self.variants.iter().filter_map(|var| Pipeline::from_name(var.name())));
        v.into_iter().map(|p| (p, p.stack(&self.mitigation))).collect()
    }

    /// Validates values a user may set (NaN fails every check).
    #[expect(clippy::neg_cmp_op_on_partial_ord, reason = "a NaN setting must fail the range checks")]
    pub fn validate(&self) -> Result<(), String> {
        let m = &self.mitigation;
        if !(0.0..=1.0).contains(&m.conf_threshold) {
            return Err(format!("conf_threshold {} is not in 0..1", m.conf_threshold));
        }
        if let Some(s) = m.speed_adaptation {
            if !(s.alpha_max_mps2 > 0.0 && s.alpha_max_mps2 <= 10.0) {
                return Err(format!("alpha_max {} m/s² is not in (0, 10]", s.alpha_max_mps2));
            }
            if !(s.v_min_mps >= 0.0) {
                return Err(format!("v_min {} m/s is negative", s.v_min_mps));
            }
        }
        let d = &self.detector;
        if d.exit_confidence < d.enter_confidence {
            return Err(format!("exit confidence {} is below the enter confidence {}", d.exit_confidence, d.enter_confidence));
        }
        if !(self.departure_threshold_m > 0.0) {
            return Err("the departure threshold must be positive".into());
        }
        if let Some(n) = &self.neural {
            if !(n.mismatch_threshold_m > 0.0) {
                return Err(format!("the mismatch threshold {} m must be positive", n.mismatch_threshold_m));
            }
            if let Some(h) = n.camera_height_m
                && !(0.2..=5.0).contains(&h)
            {
                return Err(format!("camera height {h} m is not in 0.2..5 m"));
            }
        }
        Ok(())
    }
}
