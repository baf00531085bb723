//! The configuration of an analysis: every default lives here (and in the config types of the
//! crates it is made of), the command line only overrides what the user gives. It is recorded
//! verbatim in `report.json`, and reads and writes as TOML ([`AnalyzeConfig::from_toml`],
//! [`AnalyzeConfig::to_toml`]) so that a report's configuration can be fed back in.

use crate::error::AnalyzeError;
use alc_core::StreamKind;
use alc_detect::DetectorConfig;
use alc_engine::{Pipeline, Role, StackKind};
use alc_plan::MitigationConfig;
use alc_replay::ReplayConfig;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Everything an analysis depends on (recorded verbatim in `report.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct AnalyzeConfig {
    /// Explicit stream → topic mappings (defaults and type matching apply to the rest).
    pub topics: BTreeMap<String, String>,
    /// Which log layouts are read: the canonical streams, OpenPilot's converter layouts, or
    /// both where recognisable (`auto`); or a profile file (`FILE.toml`, docs/profiles.md)
    /// mapping a stack's own messages onto the canonical streams.
    pub log_profile: alc_ingest::ProfileChoice,
    pub detector: DetectorConfig,
    /// The paper's method (the `mitigated` pipeline); the variants derive from it.
    pub mitigation: MitigationConfig,
    /// Pipelines replayed besides `openpilot` and `mitigated` (which always are).
    pub variants: Vec<Pipeline>,
    pub replay: ReplayConfig,
    /// Lane width where the log gives none (ground truth carries it): for the centre
    /// reconstructed from perception and the departure threshold, m.
    pub lane_width_m: f64,
    /// |deviation| from the lane centre beyond which the car has left its lane, m; unset: half
    /// of (lane width − the vehicle's width), the lane width from the log's ground truth when it
    /// has one, else `lane_width_m`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub departure_threshold_m: Option<f64>,
    /// Bin width of the uncertainty-vs-distance profiles, m.
    pub profile_bin_m: f64,
    /// Neural perception from the logged camera frames (`--model`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub neural: Option<crate::neural::NeuralConfig>,
    /// Resource limits against crafted inputs (docs/reliability.md); written only where they
    /// differ from the defaults.
    #[serde(skip_serializing_if = "is_default_limits")]
    pub limits: alc_core::Limits,
}

fn is_default_limits(l: &alc_core::Limits) -> bool {
    *l == alc_core::Limits::DEFAULT
}

impl Default for AnalyzeConfig {
    fn default() -> Self {
        AnalyzeConfig {
            topics: BTreeMap::new(),
            log_profile: alc_ingest::ProfileChoice::default(),
            detector: DetectorConfig::default(),
            mitigation: MitigationConfig::paper(),
            variants: Pipeline::variants().collect(),
            replay: ReplayConfig::default(),
            lane_width_m: alc_world::HIGHWAY_LANE_WIDTH_M,
            departure_threshold_m: None,
            profile_bin_m: 10.0,
            neural: None,
            limits: alc_core::Limits::DEFAULT,
        }
    }
}

impl AnalyzeConfig {
    /// The pipelines to replay, in registry order: OpenPilot, the paper's method, then the
    /// configured variants.
    pub fn pipelines(&self) -> Vec<(Pipeline, StackKind)> {
        Pipeline::ALL
            .into_iter()
            .filter(|p| matches!(p.role(), Role::Baseline | Role::Paper) || self.variants.contains(p))
            .map(|p| (p, p.stack(&self.mitigation)))
            .collect()
    }

    /// Which topics and layouts are read: the profile, then the explicit mappings (validated:
    /// every key is a stream; an unknown one is skipped here and refused by [`Self::validate`]).
    pub fn topic_map(&self) -> Result<alc_ingest::TopicMap, alc_ingest::IngestError> {
        let mut topics = alc_ingest::TopicMap::default();
        self.log_profile.apply(&mut topics)?;
        for (stream, topic) in &self.topics {
            if let Some(kind) = StreamKind::from_key(stream) {
                topics.set(kind, topic);
            }
        }
        Ok(topics)
    }

    /// Reads a configuration file's text: any subset of the settings (the rest keep their
    /// defaults); an unknown key is refused by name.
    pub fn from_toml(text: &str) -> Result<AnalyzeConfig, toml::de::Error> {
        toml::from_str(text)
    }

    /// The configuration as a TOML file that [`AnalyzeConfig::from_toml`] reads back to the
    /// same value.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Validates values a user may set (NaN fails every check).
    #[expect(clippy::neg_cmp_op_on_partial_ord, reason = "a NaN setting must fail the range checks")]
    pub fn validate(&self) -> Result<(), AnalyzeError> {
        let bad = |setting: &str, why: String| Err(AnalyzeError::Config { setting: setting.to_owned(), why });
        for stream in self.topics.keys() {
            if StreamKind::from_key(stream).is_none() {
                return bad(
                    "topics",
                    format!("unknown stream `{stream}` (known: {})", StreamKind::ALL.map(|k| k.key()).join(", ")),
                );
            }
        }
        if let Err((setting, why)) = self.mitigation.validate() {
            return bad(setting, why);
        }
        let d = &self.detector;
        if !(0.0..=1.0).contains(&d.enter_confidence) || !(0.0..=1.0).contains(&d.exit_confidence) {
            return bad(
                "detector",
                format!("confidences {} and {} must be in 0..1", d.enter_confidence, d.exit_confidence),
            );
        }
        if d.exit_confidence < d.enter_confidence {
            return bad(
                "detector.exit_confidence",
                format!("{} is below the enter confidence {}", d.exit_confidence, d.enter_confidence),
            );
        }
        if !(d.min_duration_s >= 0.0 && d.merge_gap_s >= 0.0) {
            return bad(
                "detector",
                format!("durations {} s and {} s must not be negative", d.min_duration_s, d.merge_gap_s),
            );
        }
        if let Some(p) = self.variants.iter().find(|p| !Pipeline::variants().any(|v| v == **p)) {
            return bad(
                "variants",
                format!(
                    "`{p}` is always replayed; variants are {}",
                    Pipeline::variants().map(Pipeline::name).collect::<Vec<_>>().join(", ")
                ),
            );
        }
        if !(self.lane_width_m > 0.0) {
            return bad("lane_width_m", format!("{} m must be positive", self.lane_width_m));
        }
        if let Some(t) = self.departure_threshold_m
            && !(t > 0.0)
        {
            return bad("departure_threshold_m", format!("{t} m must be positive"));
        }
        if let Err(why) = self.limits.validate() {
            return bad("limits", why);
        }
        if !(self.profile_bin_m > 0.0) {
            return bad("profile_bin_m", format!("{} m must be positive", self.profile_bin_m));
        }
        if !(self.replay.history_s > 0.0) {
            return bad("replay.history_s", format!("{} s must be positive", self.replay.history_s));
        }
        if let alc_control::MpcMode::Converge { max_iter, tol } = self.replay.mpc_mode
            && !(max_iter >= 1 && tol > 0.0)
        {
            return bad(
                "replay.mpc_mode",
                format!("converge mode needs max_iter ≥ 1 and tol > 0 (got {max_iter}, {tol})"),
            );
        }
        if let Some(n) = &self.neural {
            if !(0.0..1.0).contains(&n.mc.rate) {
                return bad("neural.mc.rate", format!("{} is not in [0, 1)", n.mc.rate));
            }
            if n.mc.samples == 1 || n.mc.samples > 1000 {
                return bad(
                    "neural.mc.samples",
                    format!("{} must be 0 (no model uncertainty) or 2..1000", n.mc.samples),
                );
            }
            if !(n.mismatch_threshold_m > 0.0) {
                return bad("neural.mismatch_threshold_m", format!("{} m must be positive", n.mismatch_threshold_m));
            }
            if let Some(h) = n.camera_height_m
                && !(0.2..=5.0).contains(&h)
            {
                return bad("neural.camera_height_m", format!("{h} m is not in 0.2..5 m"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neural::NeuralConfig;

    #[test]
    fn a_configuration_round_trips_through_toml() {
        let mut cfg = AnalyzeConfig::default();
        assert_eq!(AnalyzeConfig::from_toml(&cfg.to_toml().expect("writes")).expect("reads"), cfg);
        // Every kind of setting away from its default, components switched off included.
        cfg.topics.insert("perception".into(), "/lanes".into());
        cfg.detector.enter_sigma_m = Some(0.16);
        cfg.mitigation.bounds = None;
        cfg.mitigation.speed_adaptation = None;
        cfg.mitigation.source = alc_plan::FrameSourceMode::Cache { size: 5, reproject: false };
        cfg.variants = vec![Pipeline::from_name("hold-best").expect("registered")];
        cfg.replay.mpc_mode = alc_control::MpcMode::CONVERGE;
        cfg.departure_threshold_m = Some(0.5);
        cfg.neural = Some(NeuralConfig { camera_height_m: Some(1.4), ..NeuralConfig::new("m.onnx".into()) });
        cfg.neural.as_mut().expect("set").mc.seed = 7;
        let text = cfg.to_toml().expect("writes");
        assert_eq!(AnalyzeConfig::from_toml(&text).expect("reads"), cfg, "{text}");
        assert!(cfg.validate().is_ok());
    }

    #[test]
    fn a_partial_file_keeps_the_defaults_and_unknown_keys_are_refused_by_name() {
        let cfg = AnalyzeConfig::from_toml(
            "variants = []\n[detector]\nenter_confidence = 0.8\n[mitigation.speed_adaptation]\nv_min_mps = 20\n",
        )
        .expect("reads");
        assert_eq!(cfg.detector.enter_confidence, 0.8);
        assert_eq!(cfg.detector.exit_confidence, DetectorConfig::default().exit_confidence);
        assert_eq!(cfg.mitigation.speed_adaptation.expect("on").v_min_mps, 20.0);
        assert_eq!(
            cfg.mitigation.speed_adaptation.expect("on").alpha_max_mps2,
            alc_plan::SpeedAdaptation::default().alpha_max_mps2
        );
        assert!(cfg.variants.is_empty());
        for (text, name) in [
            ("[detector]\nenter_confidense = 0.8\n", "enter_confidense"),
            ("[mitigaton]\n", "mitigaton"),
            ("[replay]\nplant = \"dynamic-bicycle\"\nspeed = 3\n", "speed"),
            ("variants = [\"hold_best\"]\n", "hold_best"),
        ] {
            let err = AnalyzeConfig::from_toml(text).expect_err("refused").to_string();
            assert!(err.contains(name), "{text}: {err}");
        }
    }

    #[test]
    fn invalid_settings_name_the_setting() {
        let mut cfg = AnalyzeConfig::default();
        cfg.variants.push(Pipeline::OPENPILOT);
        assert!(matches!(cfg.validate(), Err(AnalyzeError::Config { setting, .. }) if setting == "variants"));
        let mut cfg = AnalyzeConfig::default();
        cfg.topics.insert("lanes".into(), "/x".into());
        assert!(matches!(cfg.validate(), Err(AnalyzeError::Config { setting, .. }) if setting == "topics"));
        let mut cfg = AnalyzeConfig::default();
        cfg.mitigation.conf_threshold = f64::NAN;
        assert!(cfg.validate().is_err());
    }
}
