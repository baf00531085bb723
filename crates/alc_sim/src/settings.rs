//! `simulate`'s settings: what a user chooses about a drive, as a configuration file writes it
//! (`simulate --config FILE.toml`, `simulate --print-config`), with every default here.
//! [`SimulateSettings::to_config`] checks them together and builds the drive's [`SimConfig`].

use crate::{AttackSide, DrpAttack, PatchTexture, PerceptionParams, RoadSpec, SimConfig, SimError};
use alc_control::{MpcMode, PlantModel};
use alc_engine::{Pipeline, StackKind};
use alc_ingest::WireEncoding;
use alc_perceive::McDropout;
use alc_plan::MitigationConfig;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The attack on a simulated drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AttackKind {
    /// A benign drive.
    #[default]
    None,
    /// The Dirty Road Patch.
    Drp,
}

/// What the simulated car perceives with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionKind {
    /// The synthetic perception with the DRP effect model.
    #[default]
    Synthetic,
    /// The lane network on rendered frames (`model`); the attack is then the patch in the scene.
    Neural,
}

/// Everything a user sets about a simulated drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateSettings {
    /// Road: `straight`, `curved`, or `comma2k19:PATH` (a comma2k19 segment directory).
    pub road: String,
    /// Curvature of the `curved` road, 1/m (+left); unset: 1/2000.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub curvature_per_m: Option<f64>,
    /// Speed, m/s; unset: 29 m/s on synthetic roads, the recorded CAN speed on a recorded trace.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Length of the drive, s.
    pub duration_s: f64,
    /// Width of the lane, m.
    pub lane_width_m: f64,
    /// Initial offset from the lane centre, m (+left).
    pub start_offset_m: f64,
    /// The attack on the drive.
    pub attack: AttackKind,
    /// The side the patch pulls the car towards (`attack = "drp"`); unset: left.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attack_side: Option<AttackSide>,
    /// Road distance from the start position to the patch's near edge, m (`attack = "drp"`);
    /// unset: 40 m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_start_m: Option<f64>,
    /// Length of the patch along the road, m (`attack = "drp"`); unset: 38 m, or the texture's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_length_m: Option<f64>,
    /// Attack strength 0..1 (`attack = "drp"`); unset: 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attack_strength: Option<f64>,
    /// Draw this patch texture (a grey PNG, e.g. fixtures/patches/*.png, with its JSON sidecar)
    /// over the patch's footprint instead of the hand-made patch; implies `attack = "drp"`, and
    /// the footprint is the texture's size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_texture: Option<String>,
    /// Seed of everything random in the drive (perception noise, scene).
    pub seed: u64,
    /// Spacing of the perception grid (0..191 m), m; OpenPilot: 1.
    pub grid_step_m: f32,
    /// The stack that drives the car: any pipeline `analyze` replays, by the same name.
    pub stack: Pipeline,
    /// The vehicle model.
    pub plant: PlantModel,
    /// How the lateral MPC solves each step.
    pub mpc_mode: MpcMode,
    /// The paper's method, from which a mitigating stack derives (only with one).
    pub mitigation: MitigationConfig,
    /// Message encoding of the log (camera frames are always CDR).
    pub encoding: WireEncoding,
    /// Render the front camera: JPEG frames on /camera/front/image and /camera/front/info.
    pub camera: bool,
    /// What the car perceives with.
    pub perception: PerceptionKind,
    /// The lane network (ONNX with dropout mask inputs, e.g. fixtures/model/lane_mlp.onnx;
    /// `perception = "neural"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The network's Monte Carlo dropout (`perception = "neural"`).
    pub mc: McDropout,
    /// Lane changes the driver asks for, `AT:left` or `AT:right` (s from the start), comma
    /// separated; run through OpenPilot's lane-change assist (synthetic perception only).
    pub lane_changes: String,
    /// The driver's steering overrides, `AT:DURATION:DEG` (s, s, degrees at the wheel, +left),
    /// comma separated.
    pub overrides: String,
    /// Lateral control is logged as engaged from this time on, s.
    pub engaged_from_s: f64,
}

impl Default for SimulateSettings {
    fn default() -> Self {
        let d = SimConfig::default();
        SimulateSettings {
            road: "straight".to_owned(),
            curvature_per_m: None,
            speed_mps: None,
            duration_s: d.duration_s,
            lane_width_m: d.lane_width_m,
            start_offset_m: d.start_offset_m,
            attack: AttackKind::None,
            attack_side: None,
            patch_start_m: None,
            patch_length_m: None,
            attack_strength: None,
            patch_texture: None,
            seed: d.seed,
            grid_step_m: 1.0,
            stack: d.stack,
            plant: d.plant,
            mpc_mode: d.mpc_mode,
            mitigation: d.mitigation,
            encoding: WireEncoding::default(),
            camera: d.camera,
            perception: PerceptionKind::Synthetic,
            model: None,
            mc: McDropout::default(),
            lane_changes: String::new(),
            overrides: String::new(),
            engaged_from_s: 0.0,
        }
    }
}

fn bad(setting: &'static str, why: impl Into<String>) -> SimError {
    SimError::Config { setting, why: why.into() }
}

impl SimulateSettings {
    /// Reads a configuration file's text: any subset of the settings; an unknown key is refused
    /// by name.
    pub fn from_toml(text: &str) -> Result<SimulateSettings, toml::de::Error> {
        toml::from_str(text)
    }

    /// The settings as a TOML file that [`SimulateSettings::from_toml`] reads back.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// The road the settings name.
    fn road_spec(&self) -> Result<RoadSpec, SimError> {
        let curvature = self.curvature_per_m;
        let road = match self.road.as_str() {
            "straight" => RoadSpec::Straight,
            "curved" => {
                return Ok(RoadSpec::Curved {
                    curvature_per_m: curvature.unwrap_or(RoadSpec::DEFAULT_CURVATURE_PER_M),
                });
            }
            other => match other.strip_prefix("comma2k19:") {
                Some(p) if !p.is_empty() => RoadSpec::Comma2k19 { dir: PathBuf::from(p) },
                _ => return Err(bad("road", format!("`{other}`: expected straight, curved or comma2k19:PATH"))),
            },
        };
        if curvature.is_some() {
            return Err(bad("curvature_per_m", "applies to road = \"curved\""));
        }
        Ok(road)
    }

    /// The drive these settings describe, and the log's encoding; settings that do not fit
    /// together are refused by name.
    pub fn to_config(&self) -> Result<(SimConfig, WireEncoding), SimError> {
        let mut cfg = SimConfig { road: self.road_spec()?, ..SimConfig::default() };
        // A recorded trace follows its CAN speed unless a speed is given.
        cfg.speed_mps = match (&cfg.road, self.speed_mps) {
            (_, Some(v)) => Some(v),
            (RoadSpec::Comma2k19 { .. }, None) => None,
            (_, None) => Some(SimConfig::DEFAULT_SPEED_MPS),
        };
        cfg.duration_s = self.duration_s;
        cfg.lane_width_m = self.lane_width_m;
        cfg.start_offset_m = self.start_offset_m;
        cfg.seed = self.seed;
        let step = self.grid_step_m;
        if !(step > 0.0 && step <= 64.0) {
            return Err(bad("grid_step_m", format!("{step} is not in (0, 64]")));
        }
        cfg.perception.grid_m = PerceptionParams::grid_with_step(step);
        cfg.attack = self.attack_config()?;
        cfg.plant = self.plant;
        cfg.mpc_mode = self.mpc_mode;
        cfg.stack = self.stack;
        if self.mitigation != MitigationConfig::paper() {
            if matches!(cfg.stack.stack(&self.mitigation), StackKind::OpenPilot) {
                return Err(bad(
                    "mitigation",
                    format!("sets a mitigating stack; stack = \"{}\" does not mitigate", cfg.stack.name()),
                ));
            }
            self.mitigation.validate().map_err(|(setting, why)| bad(setting, why))?;
            cfg.mitigation = self.mitigation;
        }
        cfg.camera = self.camera;
        cfg.lane_changes =
            crate::intent::parse_lane_changes(&self.lane_changes).map_err(|why| bad("lane_changes", why))?;
        cfg.overrides = crate::intent::parse_overrides(&self.overrides).map_err(|why| bad("overrides", why))?;
        cfg.engaged_from_s = self.engaged_from_s;
        match self.perception {
            PerceptionKind::Neural => {
                let model = self.model.clone().ok_or_else(|| {
                    bad("model", "perception = \"neural\" needs a model (e.g. fixtures/model/lane_mlp.onnx)")
                })?;
                let mc = self.mc;
                if !(0.0..1.0).contains(&mc.rate) {
                    return Err(bad("mc.rate", format!("{} is not in [0, 1)", mc.rate)));
                }
                if mc.samples == 1 || mc.samples > 1000 {
                    return Err(bad(
                        "mc.samples",
                        format!("{} must be 0 (no model uncertainty) or 2..1000", mc.samples),
                    ));
                }
                cfg.neural = Some(crate::NeuralPerception { model: model.into(), mc });
            }
            PerceptionKind::Synthetic if self.model.is_some() || self.mc != McDropout::default() => {
                return Err(bad("model", "the model and its Monte Carlo dropout need perception = \"neural\""));
            }
            PerceptionKind::Synthetic => {}
        }
        Ok((cfg, self.encoding))
    }

    fn attack_config(&self) -> Result<Option<DrpAttack>, SimError> {
        let attack = if self.patch_texture.is_some() { AttackKind::Drp } else { self.attack };
        let given = self.attack_side.is_some()
            || self.patch_start_m.is_some()
            || self.patch_length_m.is_some()
            || self.attack_strength.is_some();
        if attack == AttackKind::None {
            if given {
                return Err(bad(
                    "attack",
                    "attack_side, patch_start_m, patch_length_m and attack_strength need attack = \"drp\"",
                ));
            }
            return Ok(None);
        }
        let d = DrpAttack::default();
        let mut a = DrpAttack::new(
            self.attack_side.unwrap_or(d.side),
            self.patch_start_m.unwrap_or(d.patch_start_m),
            self.patch_length_m.unwrap_or(d.patch_length_m),
            self.attack_strength.unwrap_or(d.strength),
        );
        if let Some(path) = &self.patch_texture {
            let path = PathBuf::from(path);
            let (texture, _) = PatchTexture::load(&path, PatchTexture::DEFAULT_TEXEL_M)?;
            if let Some(len) = self.patch_length_m
                && (len - texture.length_m()).abs() > texture.texel_m / 2.0
            {
                return Err(SimError::Texture {
                    path,
                    why: format!("covers {:.2} m of road, patch_length_m says {len} m", texture.length_m()),
                });
            }
            a.patch_length_m = texture.length_m();
            a.patch_width_m = texture.width_m();
            a.texture = Some(std::sync::Arc::new(texture));
        }
        Ok(Some(a))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_settings_are_the_default_drive() {
        let (cfg, enc) = SimulateSettings::default().to_config().expect("valid");
        assert_eq!(cfg, SimConfig::default());
        assert_eq!(enc, WireEncoding::Json);
        let s = SimulateSettings::default();
        assert_eq!(SimulateSettings::from_toml(&s.to_toml().expect("writes")).expect("reads"), s);
    }

    #[test]
    fn settings_that_do_not_fit_together_are_refused_by_name() {
        let name = |s: SimulateSettings| match s.to_config() {
            Err(SimError::Config { setting, .. }) => setting,
            other => panic!("{other:?}"),
        };
        assert_eq!(name(SimulateSettings { curvature_per_m: Some(0.001), ..Default::default() }), "curvature_per_m");
        assert_eq!(name(SimulateSettings { patch_start_m: Some(60.0), ..Default::default() }), "attack");
        assert_eq!(name(SimulateSettings { grid_step_m: 0.0, ..Default::default() }), "grid_step_m");
        assert_eq!(name(SimulateSettings { perception: PerceptionKind::Neural, ..Default::default() }), "model");
        assert_eq!(name(SimulateSettings { model: Some("m.onnx".into()), ..Default::default() }), "model");
        let mut m = MitigationConfig::paper();
        m.conf_threshold = 0.7;
        assert_eq!(name(SimulateSettings { mitigation: m, ..Default::default() }), "mitigation");
        let hold = SimulateSettings {
            mitigation: m,
            stack: Pipeline::from_name("hold-best").expect("registered"),
            ..Default::default()
        };
        assert_eq!(hold.to_config().expect("a mitigating stack").0.mitigation.conf_threshold, 0.7);
    }

    #[test]
    fn roads_and_attacks() {
        let s = SimulateSettings { road: "curved".into(), curvature_per_m: Some(-0.002), ..Default::default() };
        assert_eq!(s.to_config().expect("valid").0.road, RoadSpec::Curved { curvature_per_m: -0.002 });
        let s = SimulateSettings { road: "comma2k19:/data/x".into(), ..Default::default() };
        let (cfg, _) = s.to_config().expect("valid");
        assert_eq!((cfg.road, cfg.speed_mps), (RoadSpec::Comma2k19 { dir: "/data/x".into() }, None));
        assert!(SimulateSettings { road: "comma2k19:".into(), ..Default::default() }.to_config().is_err());
        let s = SimulateSettings {
            attack: AttackKind::Drp,
            attack_side: Some(AttackSide::Right),
            patch_start_m: Some(60.0),
            ..Default::default()
        };
        let a = s.to_config().expect("valid").0.attack.expect("an attack");
        assert_eq!((a.side, a.patch_start_m, a.patch_length_m, a.strength), (AttackSide::Right, 60.0, 38.0, 1.0));
    }
}
