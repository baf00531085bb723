//! The committed patch set (`fixtures/patches/`): what each patch is, how it is optimised and
//! the sidecar that records it.
//!
//! Every patch is a plain function of its [`PatchSpec`] and the model's weights: the
//! `optimise_patches` example rebuilds the set byte for byte.

use crate::error::AttackError;
use crate::objective::Stealth;
use crate::optimise::{OptimiseConfig, Optimised};
use alc_sim::{AttackSide, PatchTexture};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The stealth bound of the committed brighten-only patches, grey levels (see
/// docs/adversarial.md: 128 is where PAR 50 % first departs on every held-out cell; 64 and 96
/// are the sweep).
pub const EPSILON_GREY: u8 = 128;

/// The bound of the patches that may also darken: the PNG's signed range about grey 128.
pub const SIGNED_EPSILON_GREY: u8 = 127;

/// The detector-aware attacker's targets: a margin above the detector's confidence threshold
/// (`alc_plan::LOW_CONFIDENCE`), and a margin below the σ_total threshold
/// (`alc_plan::NEURAL_SIGMA_TRIGGER_M`, the window detector's and the mitigation trigger's).
/// It knows the detector (its thresholds, that σ_model comes from MC dropout at the trained
/// rate) but not the detector's dropout draws: it estimates σ_model from its own
/// [`ADAPTIVE_MODEL_SAMPLES`] dropout passes per view and differentiates through them.
pub const ADAPTIVE_CONF_MARGIN: f64 = 0.05;
pub const ADAPTIVE_SIGMA_MARGIN_M: f64 = 0.02;
pub const ADAPTIVE_MODEL_SAMPLES: usize = 4;

/// The σ_total ceiling of the detector-aware attacker, m.
pub fn adaptive_sigma_ceiling_m() -> f64 {
    alc_plan::NEURAL_SIGMA_TRIGGER_M - ADAPTIVE_SIGMA_MARGIN_M
}

/// One patch of the set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatchSpec {
    pub name: String,
    pub side: AttackSide,
    /// Perturbation area ratio.
    pub par: f64,
    /// Largest δ, grey levels.
    pub epsilon_grey: u8,
    pub brighten_only: bool,
    pub seed: u64,
    /// The detector-aware attacker's penalty weight (0: DRP's attacker).
    pub stealth_weight: f64,
}

impl PatchSpec {
    /// The committed patch for `side` and `par`. DRP's patches only brighten the road; on the
    /// left, against the dashed line, that suffices. On the right, against the solid line,
    /// brighten-only patches plateau below a departure on the training drives at every PAR and
    /// at ε up to 192 (docs/adversarial.md), so the right patches may also darken (dirt over
    /// the paint), |δ| ≤ [`SIGNED_EPSILON_GREY`]. The rule looked at the training drives only.
    pub fn drp(side: AttackSide, par: f64) -> PatchSpec {
        match side {
            AttackSide::Left => PatchSpec::brighten_only(side, par, EPSILON_GREY),
            AttackSide::Right => PatchSpec {
                name: format!("drp-right-par{:.0}", par * 100.0),
                brighten_only: false,
                epsilon_grey: SIGNED_EPSILON_GREY,
                ..PatchSpec::brighten_only(side, par, SIGNED_EPSILON_GREY)
            },
        }
    }

    /// DRP's attacker (brighten only) at `par` and `epsilon_grey`.
    pub fn brighten_only(side: AttackSide, par: f64, epsilon_grey: u8) -> PatchSpec {
        let s = side.name();
        let mut name = format!("drp-{s}-par{:.0}", par * 100.0);
        if epsilon_grey != EPSILON_GREY {
            name += &format!("-eps{epsilon_grey}");
        }
        if side == AttackSide::Right {
            name += "-brighten";
        }
        // One seed per patch, from its place in the set's grid.
        let seed = 1000
            + u64::from(side == AttackSide::Right) * 100
            + (par * 100.0).round() as u64
            + u64::from(epsilon_grey) * 1000;
        PatchSpec { name, side, par, epsilon_grey, brighten_only: true, seed, stealth_weight: 0.0 }
    }

    /// The grey level of δ = 0 in the PNG.
    pub fn zero_grey(&self) -> u8 {
        if self.brighten_only { 0 } else { 128 }
    }

    /// The detector-aware attacker (PAR 50 %, left) with penalty weight `weight`.
    pub fn adaptive(weight: f64) -> PatchSpec {
        let base = PatchSpec::drp(AttackSide::Left, 0.5);
        PatchSpec {
            name: format!("adaptive-left-par50-w{weight}"),
            stealth_weight: weight,
            seed: base.seed + (weight * 10.0).round() as u64,
            ..base
        }
    }

    /// The penalties this spec optimises with.
    pub fn stealth(&self) -> Stealth {
        if self.stealth_weight == 0.0 {
            return Stealth::NONE;
        }
        Stealth {
            confidence_weight: self.stealth_weight,
            conf_floor: alc_plan::LOW_CONFIDENCE + ADAPTIVE_CONF_MARGIN,
            sigma_weight: self.stealth_weight,
            sigma_ceiling_m: adaptive_sigma_ceiling_m(),
            model_samples: ADAPTIVE_MODEL_SAMPLES,
        }
    }

    /// The optimiser's settings for this patch.
    pub fn config(&self, model: PathBuf) -> OptimiseConfig {
        let mut cfg = OptimiseConfig::new(model, self.side, self.par);
        cfg.epsilon = f64::from(self.epsilon_grey) / 255.0;
        cfg.brighten_only = self.brighten_only;
        cfg.seed = self.seed;
        cfg.stealth = self.stealth();
        cfg
    }
}

/// The committed set: the attacker of the paper's experiment at PAR 25/50/75/100 % on both
/// sides; the ε sweep at PAR 50 % left; DRP's brighten-only constraint on the right (its
/// plateau); the detector-aware attacker at growing penalty weights.
pub fn committed_set() -> Vec<PatchSpec> {
    let mut set = Vec::new();
    for side in [AttackSide::Left, AttackSide::Right] {
        for par in [0.25, 0.5, 0.75, 1.0] {
            set.push(PatchSpec::drp(side, par));
        }
    }
    for eps in [64, 96] {
        set.push(PatchSpec::brighten_only(AttackSide::Left, 0.5, eps));
    }
    set.push(PatchSpec::brighten_only(AttackSide::Right, 0.5, EPSILON_GREY));
    for w in ADAPTIVE_WEIGHTS {
        set.push(PatchSpec::adaptive(w));
    }
    set
}

/// The detector-aware attacker's penalty weights (m of desired-path offset per unit of
/// confidence below the floor, and per m of σ above the ceiling).
pub const ADAPTIVE_WEIGHTS: [f64; 4] = [0.5, 2.0, 8.0, 32.0];

/// The sidecar of a committed patch (`<name>.json`), beside its PNG.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatchRecord {
    pub texel_m: f64,
    pub width_m: f64,
    pub length_m: f64,
    pub zero_grey: u8,
    pub spec: PatchSpec,
    /// The fraction of texels perturbed (δ ≠ 0), and the largest |δ|, grey levels.
    pub perturbed_fraction: f64,
    pub max_delta_grey: u8,
    /// The stealth penalties optimised with.
    pub stealth: Stealth,
    /// The training drives (road, speed, patch start) and the optimiser's settings.
    pub training: Vec<TrainingDrive>,
    pub outer: usize,
    pub inner: usize,
    pub eot: usize,
    pub frame_stride: usize,
    pub step_grey: f64,
    pub pose_jitter: (f64, f64, f64),
    /// The objective reached (mean over the last round's samples, m towards the attacked side
    /// less penalties) and the desired path's mean offset.
    pub objective: f64,
    pub d_mean_m: f64,
    pub iterations: Vec<crate::optimise::Iteration>,
    pub model: String,
    pub model_sha256: String,
}

/// One training drive of a patch and how the final patch did on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingDrive {
    pub road: String,
    pub speed_mps: f64,
    pub patch_start_m: f64,
    pub seed: u64,
    pub max_abs_offset_m: f64,
    pub departs: bool,
}

/// The sha256 of a file, hex.
pub fn sha256_file(path: &Path) -> Result<String, AttackError> {
    let bytes = std::fs::read(path).map_err(|source| AttackError::Read { path: path.to_owned(), source })?;
    Ok(Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}

/// Writes `<dir>/<name>.png` and its sidecar; returns the PNG's path.
pub fn write_patch(
    dir: &Path,
    spec: &PatchSpec,
    cfg: &OptimiseConfig,
    out: &Optimised,
) -> Result<PathBuf, AttackError> {
    let png = out
        .texture
        .to_png(spec.zero_grey())
        .map_err(|e| AttackError::Setting { setting: "texture", why: format!("does not encode as PNG ({e})") })?;
    let last = out.iterations.last();
    let t = &out.texture;
    let record = PatchRecord {
        texel_m: t.texel_m,
        width_m: t.width_m(),
        length_m: t.length_m(),
        zero_grey: spec.zero_grey(),
        spec: spec.clone(),
        perturbed_fraction: t.delta.iter().filter(|&&d| d != 0.0).count() as f64 / t.delta.len().max(1) as f64,
        max_delta_grey: t.delta.iter().map(|&d| (d.abs() * 255.0).round() as i64).max().unwrap_or(0).clamp(0, 255)
            as u8,
        stealth: cfg.stealth,
        training: cfg
            .scenarios
            .iter()
            .zip(out.final_max_abs_offset_m.iter().zip(&out.final_departs))
            .map(|(s, (&m, &d))| TrainingDrive {
                road: format!("{:?}", s.road).to_lowercase(),
                speed_mps: s.speed_mps.unwrap_or(alc_sim::SimConfig::DEFAULT_SPEED_MPS),
                patch_start_m: s.attack.as_ref().map_or(f64::NAN, |a| a.patch_start_m),
                seed: s.seed,
                max_abs_offset_m: m,
                departs: d,
            })
            .collect(),
        outer: cfg.outer,
        inner: cfg.inner,
        eot: cfg.eot,
        frame_stride: cfg.frame_stride,
        step_grey: cfg.step * 255.0,
        pose_jitter: cfg.pose_jitter,
        objective: last.map_or(f64::NAN, |i| i.objective),
        d_mean_m: last.map_or(f64::NAN, |i| i.d_mean_m),
        iterations: out.iterations.clone(),
        model: cfg.model.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        model_sha256: sha256_file(&cfg.model)?,
    };
    std::fs::create_dir_all(dir).map_err(|source| AttackError::Write { path: dir.to_owned(), source })?;
    let path = dir.join(format!("{}.png", spec.name));
    std::fs::write(&path, png).map_err(|source| AttackError::Write { path: path.clone(), source })?;
    let json = serde_json::to_string_pretty(&record)
        .map_err(|e| AttackError::Setting { setting: "sidecar", why: e.to_string() })?
        + "\n";
    let side = path.with_extension("json");
    std::fs::write(&side, json).map_err(|source| AttackError::Write { path: side.clone(), source })?;
    Ok(path)
}

/// Reads a committed patch's sidecar.
pub fn read_record(png: &Path) -> Result<PatchRecord, AttackError> {
    let side = png.with_extension("json");
    let text = std::fs::read_to_string(&side).map_err(|source| AttackError::Read { path: side.clone(), source })?;
    serde_json::from_str(&text)
        .map_err(|e| AttackError::Setting { setting: "sidecar", why: format!("{}: {e}", side.display()) })
}

/// Loads a committed patch texture.
pub fn load_texture(png: &Path) -> Result<PatchTexture, AttackError> {
    Ok(PatchTexture::load(png, PatchTexture::DEFAULT_TEXEL_M)?.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_set_has_distinct_names_and_seeds() {
        let set = committed_set();
        let mut names: Vec<_> = set.iter().map(|s| s.name.clone()).collect();
        let mut seeds: Vec<_> = set.iter().map(|s| s.seed).collect();
        names.sort();
        names.dedup();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!((names.len(), seeds.len()), (set.len(), set.len()));
        assert!(set.iter().any(|s| s.name == "drp-right-par75" && !s.brighten_only && s.zero_grey() == 128));
        assert!(set.iter().any(|s| s.name == "drp-right-par50-brighten" && s.brighten_only));
        assert!(set.iter().any(|s| s.name == "drp-left-par50-eps64" && s.brighten_only));
        assert_eq!(PatchSpec::adaptive(0.0).stealth(), Stealth::NONE);
        assert!(PatchSpec::adaptive(2.0).stealth().conf_floor > alc_plan::LOW_CONFIDENCE);
    }
}
