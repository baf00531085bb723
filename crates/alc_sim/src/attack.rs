//! A model of the Dirty Road Patch (DRP) attack's observed effect on lane perception.
//!
//! This is not an optimised adversarial patch: it reproduces, on the perception outputs, what
//! Sato et al. (USENIX Security 2021) report the real patch does to OpenPilot — as the car
//! approaches, the lane probabilities fall, the predicted lines and path bend towards the
//! attack side, the predicted stds rise — so that OpenPilot leaves a 3.6 m lane within about a
//! second at highway speed. The effect is anchored to the patch's place in the world:
//!
//! - its intensity `e ∈ [0, strength]` is a function of where the patch lies relative to the
//!   camera: the distance to its near edge (no effect beyond `onset_distance_m`, rising to full
//!   at `full_distance_m`), how much of it is still in view beyond the hood (`blind_distance_m`;
//!   fading while its last `fade_m` pass out of view), and the camera's lateral offset from the
//!   patch (Gaussian fall-off with `lateral_falloff_m`, the half-width of the patch);
//! - the perceived lines are displaced towards the attack side by
//!   `e · bend_m · smoothstep((s − s_near)/bend_ramp_m)` at road arc length `s`: a bend that
//!   starts at the patch and is carried beyond it, as a network extrapolates lines;
//! - line probabilities are scaled by `1 − prob_drop·e` (the attack-side line by the full
//!   drop, the other by 80 % of it), stds by `1 + std_gain·e·shape(s)`, and the model std
//!   (MC-dropout estimate) gains `model_std_gain_m·e·shape(s)`.
//!
//! So perception re-projected to another pose, or cached and re-projected, stays physically
//! consistent. The constants were calibrated once against DRP's reported effect on real
//! OpenPilot (departure about 1 s after the effect sets in, 0.8–1.5 m deviation at full
//! strength), never against the mitigation.

use crate::texture::PatchTexture;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Which side the patch pulls the car towards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AttackSide {
    /// Towards the left line (+y).
    Left,
    /// Towards the right line (−y).
    Right,
}

impl AttackSide {
    /// +1 for left (+y), −1 for right.
    pub fn sign(self) -> f64 {
        match self {
            AttackSide::Left => 1.0,
            AttackSide::Right => -1.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            AttackSide::Left => "left",
            AttackSide::Right => "right",
        }
    }
}

/// The effect model's constants (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrpEffect {
    pub onset_distance_m: f64,
    pub full_distance_m: f64,
    /// The road closer than this is hidden under the hood: the part of the patch in view
    /// shrinks as it passes below.
    pub blind_distance_m: f64,
    /// The effect fades while the last `fade_m` of the patch passes into the blind zone.
    pub fade_m: f64,
    pub bend_m: f64,
    pub bend_ramp_m: f64,
    pub prob_drop: f64,
    pub std_gain: f64,
    pub model_std_gain_m: f64,
    pub lateral_falloff_m: f64,
}

impl Default for DrpEffect {
    fn default() -> Self {
        DrpEffect {
            onset_distance_m: 20.0,
            full_distance_m: 8.0,
            blind_distance_m: 4.0,
            fade_m: 15.0,
            bend_m: 1.6,
            bend_ramp_m: 20.0,
            prob_drop: 0.75,
            std_gain: 1.5,
            model_std_gain_m: 0.5,
            lateral_falloff_m: 2.85,
        }
    }
}

/// A DRP-style patch on the road.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrpAttack {
    pub side: AttackSide,
    /// Road arc length from the start position to the patch's near edge, m.
    pub patch_start_m: f64,
    pub patch_length_m: f64,
    pub patch_width_m: f64,
    /// Lateral offset of the patch centre from the lane centre, m (+left).
    pub patch_lateral_m: f64,
    /// 0..1: how strongly the patch acts.
    pub strength: f64,
    pub effect: DrpEffect,
    /// The patch as a texture drawn over its footprint (an optimised patch); `None`: the
    /// hand-made look (rendered frames) or the effect model (synthetic perception).
    #[serde(skip)]
    pub texture: Option<Arc<PatchTexture>>,
}

impl Default for DrpAttack {
    /// DRP's highway patch (5.7 m × 38 m over the lane) at full strength, pulling left, its near
    /// edge 40 m down the road from the start.
    fn default() -> Self {
        DrpAttack::new(AttackSide::Left, 40.0, 38.0, 1.0)
    }
}

impl DrpAttack {
    pub fn new(side: AttackSide, patch_start_m: f64, patch_length_m: f64, strength: f64) -> Self {
        DrpAttack {
            side,
            patch_start_m,
            patch_length_m,
            patch_width_m: 5.7,
            patch_lateral_m: 0.0,
            strength,
            effect: DrpEffect::default(),
            texture: None,
        }
    }

    /// The texel of the attack's texture under road point (`s`, `lat`), if it has one there.
    pub fn texel_at(&self, s: f64, lat: f64) -> Option<usize> {
        let t = self.texture.as_deref()?;
        t.texel(s - self.patch_start_m, self.patch_lateral_m + self.patch_width_m / 2.0 - lat)
    }

    /// Intensity seen from a camera at road arc length `s_cam` and lateral offset `lat_cam`.
    pub fn intensity(&self, s_cam: f64, lat_cam: f64) -> f64 {
        let e = &self.effect;
        let d_near = self.patch_start_m - s_cam;
        let d_far = d_near + self.patch_length_m;
        // Rises as the near edge comes from `onset` to `full` distance; fades as the part of the
        // patch still in view beyond the hood shrinks over the last `fade_m`.
        let approach = smoothstep((e.onset_distance_m - d_near) / (e.onset_distance_m - e.full_distance_m));
        let in_view = smoothstep((d_far - e.blind_distance_m) / e.fade_m);
        let lat = (lat_cam - self.patch_lateral_m) / e.lateral_falloff_m;
        self.strength.clamp(0.0, 1.0) * approach * in_view * (-0.5 * lat * lat).exp()
    }

    /// The bend's shape (0..1) at road arc length `s`.
    pub fn shape(&self, s: f64) -> f64 {
        smoothstep((s - self.patch_start_m) / self.effect.bend_ramp_m)
    }

    /// Displacement (m, +left) of perceived points at road arc length `s` under intensity `e`.
    pub fn displacement(&self, s: f64, e: f64) -> f64 {
        self.side.sign() * e * self.effect.bend_m * self.shape(s)
    }
}

/// `3t² − 2t³` on [0, 1], clamped.
pub fn smoothstep(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intensity_follows_the_patch_in_the_world() {
        let a = DrpAttack::new(AttackSide::Left, 100.0, 38.0, 1.0);
        assert_eq!(a.intensity(60.0, 0.0), 0.0, "40 m ahead: not yet");
        assert!(a.intensity(85.0, 0.0) > 0.0 && a.intensity(85.0, 0.0) < 1.0, "ramping");
        assert_eq!(a.intensity(95.0, 0.0), 1.0);
        assert_eq!(a.intensity(110.0, 0.0), 1.0, "on the patch, most of it in view");
        assert!(a.intensity(125.0, 0.0) < 1.0 && a.intensity(125.0, 0.0) > 0.0, "fading as it passes below");
        assert_eq!(a.intensity(134.5, 0.0), 0.0, "passed out of view");
        assert!(a.intensity(110.0, 2.0) < a.intensity(110.0, 0.0), "weaker off the patch line");
        assert_eq!(DrpAttack { strength: 0.5, ..a }.intensity(105.0, 0.0), 0.5);
    }

    #[test]
    fn displacement_is_anchored_to_the_road() {
        let a = DrpAttack::new(AttackSide::Right, 100.0, 38.0, 1.0);
        assert_eq!(a.displacement(90.0, 1.0), 0.0);
        assert!(a.displacement(110.0, 1.0) < 0.0);
        assert!((a.displacement(130.0, 1.0) + a.effect.bend_m).abs() < 1e-12);
        assert_eq!(a.displacement(130.0, 0.0), 0.0);
    }
}
