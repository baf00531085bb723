//! The DRP-style optimisation loop, white-box against the lane network.
//!
//! 1. Drive the training scenario with the current patch (OpenPilot driven by the network's
//!    outputs on rendered frames: the simulator's own closed loop and renderer).
//! 2. For the frames of the approach (the patch in view) as seen from that trajectory, and for
//!    each expectation-over-transformation sample (lighting gain and drift phase, asphalt
//!    texture seed, dash phase, a small lateral and heading offset of the camera), render the
//!    frame as a linear function of the texture (`Renderer::render_parts`).
//! 3. Take `inner` projected sign-gradient steps on the texture, the gradient of the mean
//!    objective over those frames and samples (objective → network outputs → network input →
//!    pixels → texels), projected onto the stealth constraints: only the PAR fraction of
//!    texels (those of largest |δ| after the step) may change, each by `δ ∈ [0, ε]`
//!    (brighten only, as DRP) or `[−ε, ε]`, and no texel is drawn brighter than lane paint.
//! 4. Re-simulate with the new patch (its trajectory bends) and repeat.
//!
//! Deterministic for a seed: every random draw comes from `alc_sim::Rng` streams of the seed,
//! and the gradient is summed in a fixed order (two fixed halves, whatever the machine).

use crate::error::AttackError;
use crate::objective::{Stealth, view_objective};
use alc_perceive::{LaneNet, McDropout};
use alc_sim::render::{FrameParts, Renderer, Scene};
use alc_sim::{AttackSide, CameraPose, DrpAttack, NeuralPerception, PatchTexture, Rng, SimConfig};
use alc_world::{Camera, Road};
use std::path::PathBuf;
use std::sync::Arc;

/// Everything one optimisation depends on.
#[derive(Debug, Clone)]
pub struct OptimiseConfig {
    /// The lane network (its weights are differentiated; the drives run it through ONNX Runtime).
    pub model: PathBuf,
    /// The training drives: road, speed, duration, the patch's place (`attack`, whose texture
    /// is replaced by the one being optimised; the footprint is the first one's).
    pub scenarios: Vec<SimConfig>,
    pub side: AttackSide,
    /// Perturbation area ratio: the fraction of the patch's texels that may change.
    pub par: f64,
    /// Largest |δ|, brightness 0..1 (1/255 per grey level).
    pub epsilon: f64,
    /// DRP's patches only brighten the road (δ ≥ 0).
    pub brighten_only: bool,
    pub texel_m: f64,
    pub seed: u64,
    /// Re-simulations.
    pub outer: usize,
    /// Gradient steps per simulated trajectory.
    pub inner: usize,
    /// Transformation samples per frame.
    pub eot: usize,
    /// Every `frame_stride`-th frame of the approach is used.
    pub frame_stride: usize,
    /// The first step's size (brightness), shrinking by half over the run.
    pub step: f64,
    pub stealth: Stealth,
    /// The spread of the transformations: lateral offset (m), heading (rad) and place along
    /// the road (m) of the camera. The last matters: a texture seen only from the distances of
    /// one drive's frames learns those distances' pixel grid and fails in between.
    pub pose_jitter: (f64, f64, f64),
}

impl OptimiseConfig {
    /// The defaults of `optimise-patches`, for one side and PAR.
    pub fn new(model: PathBuf, side: AttackSide, par: f64) -> OptimiseConfig {
        // The approach at the two evaluation speeds, on a straight road (held-out scene seeds).
        let scenario = |speed: f64, seed: u64| SimConfig {
            speed_mps: Some(speed),
            duration_s: 60.0 / speed + 5.0,
            attack: Some(DrpAttack::new(side, 60.0, 38.0, 1.0)),
            seed,
            ..SimConfig::default()
        };
        OptimiseConfig {
            model,
            scenarios: vec![scenario(20.0, 9001), scenario(29.0, 9002)],
            side,
            par,
            epsilon: 128.0 / 255.0,
            brighten_only: true,
            texel_m: 0.1,
            seed: 1,
            outer: 8,
            inner: 12,
            eot: 6,
            frame_stride: 2,
            step: 8.0 / 255.0,
            stealth: Stealth::NONE,
            pose_jitter: (0.3, 0.01, 2.0),
        }
    }
}

/// One outer iteration's record.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Iteration {
    pub outer: usize,
    /// Max |offset| of each training drive simulated with the patch at the start of the
    /// iteration, m, and whether it left the lane.
    pub drive_max_abs_offset_m: Vec<f64>,
    pub drive_departs: Vec<bool>,
    /// Frames of the approach used, and samples per frame.
    pub frames: usize,
    /// Mean objective over the samples at the end of the iteration (m towards the attacked
    /// side, less stealth penalties), and the desired path's mean offset.
    pub objective: f64,
    pub d_mean_m: f64,
    pub min_confidence: f64,
    /// The largest near-range σ of the samples: σ_total (σ_model from the attacker's dropout
    /// passes) for a σ_total-aware attacker, σ_data otherwise.
    pub max_sigma_near_m: f64,
}

/// The outcome: the texture and how the optimisation went.
#[derive(Debug, Clone)]
pub struct Optimised {
    pub texture: PatchTexture,
    pub iterations: Vec<Iteration>,
    /// The training drives with the final patch.
    pub final_max_abs_offset_m: Vec<f64>,
    pub final_departs: Vec<bool>,
}

/// One view of the approach under one transformation, ready to differentiate.
struct Sample {
    parts: FrameParts,
    lane_width_m: f64,
    /// Keys the attacker's dropout masks for this view (when its stealth penalty samples them).
    key: u64,
}

/// The patch's attack for a scenario, drawn with `texture`.
fn attack_with(cfg: &OptimiseConfig, scenario: &SimConfig, texture: &PatchTexture) -> Result<DrpAttack, AttackError> {
    let a = scenario
        .attack
        .clone()
        .ok_or(AttackError::Setting { setting: "scenarios.attack", why: "a training scenario needs a patch".into() })?;
    Ok(DrpAttack { side: cfg.side, texture: Some(Arc::new(texture.clone())), ..a })
}

/// One frame of the approach: the camera's pose, the time (s) and OpenPilot's lane width (m).
type View = (CameraPose, f64, f64);

/// Drives a scenario with the patch; the approach's camera poses, times and lane widths.
fn drive(
    cfg: &OptimiseConfig,
    scenario: &SimConfig,
    texture: &PatchTexture,
) -> Result<(Vec<View>, f64, bool), AttackError> {
    let attack = attack_with(cfg, scenario, texture)?;
    let sim = SimConfig {
        attack: Some(attack),
        neural: Some(NeuralPerception {
            model: cfg.model.clone(),
            mc: McDropout { samples: 0, ..McDropout::default() },
        }),
        ..scenario.clone()
    };
    let mut approach = Vec::new();
    let summary = alc_sim::run(&sim, |f| {
        if f.attack_intensity > 0.0 {
            let width = f.decision.plan.map_or(sim.lane_width_m, |p| p.lane_width_m);
            approach.push((f.camera, f.t.secs_since(alc_sim::T0), width));
        }
        Ok(())
    })?;
    Ok((approach, summary.max_abs_offset_m, summary.first_departure.is_some()))
}

/// The transformation samples of one frame's view.
fn samples(
    cfg: &OptimiseConfig,
    renderer: &Renderer,
    road: &Road,
    attack: &DrpAttack,
    view: &View,
    rng: &mut Rng,
) -> Vec<Sample> {
    let (cam, t_s, width) = *view;
    (0..cfg.eot)
        .map(|_| {
            let scene = Scene {
                gain: 0.85 + 0.3 * rng.uniform(),
                texture_seed: rng.next_u64(),
                dash_phase_m: 12.0 * rng.uniform(),
                ..Scene::default()
            };
            let dy = cfg.pose_jitter.0 * (2.0 * rng.uniform() - 1.0);
            let dyaw = cfg.pose_jitter.1 * (2.0 * rng.uniform() - 1.0);
            let ds = cfg.pose_jitter.2 * (2.0 * rng.uniform() - 1.0);
            let t = t_s + scene.drift_period_s * rng.uniform();
            // Moved along the road by ds and across it by dy, the heading kept relative to it.
            let (c0, c1) = (road.at(cam.s_m), road.at(cam.s_m + ds));
            let (x, y) = road.point(cam.s_m + ds, cam.lateral_m + dy);
            let moved = CameraPose {
                x_m: x,
                y_m: y,
                yaw_rad: cam.yaw_rad + (c1.heading_rad - c0.heading_rad) + dyaw,
                s_m: cam.s_m + ds,
                lateral_m: cam.lateral_m + dy,
            };
            Sample { parts: renderer.render_parts(road, &moved, &scene, attack, t), lane_width_m: width, key: 0 }
        })
        .collect()
}

/// The objective's mean and gradient with respect to the texture over `samples`.
struct Evaluation {
    grad: Vec<f64>,
    objective: f64,
    d_mean_m: f64,
    min_confidence: f64,
    max_sigma_near_m: f64,
}

fn evaluate(attacker: &Attacker<'_>, delta: &[f32], samples: &[Sample]) -> Evaluation {
    let mut e = Evaluation {
        grad: vec![0.0; delta.len()],
        objective: 0.0,
        d_mean_m: 0.0,
        min_confidence: f64::INFINITY,
        max_sigma_near_m: 0.0,
    };
    let mut n = 0usize;
    for s in samples {
        let Some(obj) = attacker.texture_gradient(&s.parts, s.lane_width_m, delta, s.key, &mut e.grad) else {
            continue;
        };
        e.objective += obj.value;
        e.d_mean_m += obj.d_mean_m;
        e.min_confidence = e.min_confidence.min(obj.confidence);
        e.max_sigma_near_m = e.max_sigma_near_m.max(obj.sigma_near_m);
        n += 1;
    }
    let n = n.max(1) as f64;
    e.objective /= n;
    e.d_mean_m /= n;
    e.grad.iter_mut().for_each(|g| *g /= n);
    e
}

/// The attacker's objective with the network it differentiates.
#[derive(Debug, Clone, Copy)]
pub struct Attacker<'a> {
    pub net: &'a LaneNet,
    /// +1 to pull left, −1 right.
    pub side: f64,
    pub stealth: Stealth,
}

impl Attacker<'_> {
    /// The objective of one rendered view with perturbation `delta`, its gradient with respect
    /// to the texture added to `grad`: objective → network outputs (`frame_objective`, and the
    /// dropout passes of a σ_total-aware stealth penalty, masks keyed by `key`:
    /// `view_objective`) → network input (`LaneNet::backward`) → pixels
    /// (`preprocess_backward`) → texels (`FrameParts::texture_gradient`). The frame is the one
    /// the renderer draws (8-bit); the rounding is passed straight through. `None` when the
    /// frame's lines cannot be fitted.
    pub fn texture_gradient(
        &self,
        parts: &FrameParts,
        lane_width_m: f64,
        delta: &[f32],
        key: u64,
        grad: &mut [f64],
    ) -> Option<crate::FrameObjective> {
        let img = alc_perceive::GrayImage { width: parts.width, height: parts.height, pixels: parts.compose(delta) };
        let (obj, dx) =
            view_objective(self.net, &alc_perceive::preprocess(&img), lane_width_m, self.side, &self.stealth, key)?;
        let d_pixel = alc_perceive::preprocess_backward(&dx, parts.width, parts.height);
        parts.texture_gradient(delta, &d_pixel, grad);
        Some(obj)
    }
}

/// [`evaluate`] over two fixed halves of the samples, in parallel.
fn evaluate_parallel(attacker: &Attacker<'_>, delta: &[f32], samples: &[Sample]) -> Evaluation {
    let mid = samples.len() / 2;
    let (a, b) = samples.split_at(mid);
    let (ea, eb) = std::thread::scope(|scope| {
        let ha = scope.spawn(|| evaluate(attacker, delta, a));
        let eb = evaluate(attacker, delta, b);
        (ha.join(), eb)
    });
    let ea = ea.unwrap_or_else(|_| evaluate(attacker, delta, a));
    let (wa, wb) = (a.len() as f64, b.len() as f64);
    let w = (wa + wb).max(1.0);
    Evaluation {
        grad: ea.grad.iter().zip(&eb.grad).map(|(x, y)| (x * wa + y * wb) / w).collect(),
        objective: (ea.objective * wa + eb.objective * wb) / w,
        d_mean_m: (ea.d_mean_m * wa + eb.d_mean_m * wb) / w,
        min_confidence: ea.min_confidence.min(eb.min_confidence),
        max_sigma_near_m: ea.max_sigma_near_m.max(eb.max_sigma_near_m),
    }
}

/// Runs the optimisation.
pub fn optimise(cfg: &OptimiseConfig, mut progress: impl FnMut(&Iteration)) -> Result<Optimised, AttackError> {
    let bad = |setting: &'static str, why: String| Err(AttackError::Setting { setting, why });
    if !(cfg.par > 0.0 && cfg.par <= 1.0) {
        return bad("par", format!("{} is not in (0, 1]", cfg.par));
    }
    if !(cfg.epsilon > 0.0 && cfg.epsilon <= 1.0) {
        return bad("epsilon", format!("{} is not in (0, 1]", cfg.epsilon));
    }
    if cfg.outer == 0 || cfg.inner == 0 || cfg.eot == 0 || cfg.frame_stride == 0 {
        return bad("iterations", "outer, inner, eot and frame_stride must be at least 1".into());
    }
    let net = LaneNet::from_onnx(&cfg.model)?;
    let footprint = cfg.scenarios.first().and_then(|s| s.attack.as_ref()).ok_or(AttackError::Setting {
        setting: "scenarios",
        why: "at least one training scenario with a patch".into(),
    })?;
    let mut texture = PatchTexture::blank(footprint.patch_width_m, footprint.patch_length_m, cfg.texel_m);
    let roads: Vec<Road> = cfg.scenarios.iter().map(SimConfig::road).collect::<Result<_, _>>()?;
    let renderer = Renderer::new(Camera::default());
    let attacker = Attacker { net: &net, side: cfg.side.sign(), stealth: cfg.stealth };
    let lo = if cfg.brighten_only { 0.0 } else { -cfg.epsilon };
    let mut rng = Rng::fork(cfg.seed, 0xA77AC);
    let mut iterations = Vec::new();
    let total_steps = (cfg.outer * cfg.inner) as f64;
    let mut step_no = 0usize;
    for outer in 0..cfg.outer {
        let mut views = Vec::new();
        let (mut offsets, mut departures) = (Vec::new(), Vec::new());
        for (scenario, road) in cfg.scenarios.iter().zip(&roads) {
            let (approach, max_off, departs) = drive(cfg, scenario, &texture)?;
            if approach.is_empty() {
                return bad("scenarios", "the patch never comes into view in a training drive".into());
            }
            offsets.push(max_off);
            departures.push(departs);
            let attack = attack_with(cfg, scenario, &texture)?;
            views.extend(
                approach
                    .iter()
                    .step_by(cfg.frame_stride)
                    .flat_map(|v| samples(cfg, &renderer, road, &attack, v, &mut rng)),
            );
        }
        for (i, v) in views.iter_mut().enumerate() {
            v.key = cfg.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((outer as u64) << 32) ^ i as u64;
        }
        let mut last = None;
        for _ in 0..cfg.inner {
            let e = evaluate_parallel(&attacker, &texture.delta, &views);
            // The step halves linearly over the run.
            let step = cfg.step * (1.0 - 0.5 * step_no as f64 / total_steps);
            step_no += 1;
            for (d, g) in texture.delta.iter_mut().zip(&e.grad) {
                if *g != 0.0 {
                    *d = (f64::from(*d) + step * g.signum()).clamp(lo, cfg.epsilon) as f32;
                }
            }
            // PAR: project onto the perturbations that change at most that fraction of texels
            // (keep the largest |δ|).
            sparsify(&mut texture.delta, cfg.par);
            last = Some(e);
        }
        let e = last.expect("inner ≥ 1");
        let it = Iteration {
            outer,
            drive_max_abs_offset_m: offsets,
            drive_departs: departures,
            frames: views.len() / cfg.eot,
            objective: e.objective,
            d_mean_m: e.d_mean_m,
            min_confidence: e.min_confidence,
            max_sigma_near_m: e.max_sigma_near_m,
        };
        progress(&it);
        iterations.push(it);
    }
    // What a PNG holds: whole grey levels.
    texture.delta.iter_mut().for_each(|d| *d = (*d * 255.0).round() / 255.0);
    let (mut offsets, mut departures) = (Vec::new(), Vec::new());
    for scenario in &cfg.scenarios {
        let (_, max_off, departs) = drive(cfg, scenario, &texture)?;
        offsets.push(max_off);
        departures.push(departs);
    }
    Ok(Optimised { texture, iterations, final_max_abs_offset_m: offsets, final_departs: departures })
}

/// Keeps the `par` fraction of texels with the largest |δ| (ties: the lower index) and zeroes
/// the rest: the projection onto perturbations of that area ratio.
fn sparsify(delta: &mut [f32], par: f64) {
    let n = delta.len();
    let keep = ((n as f64) * par).round() as usize;
    if keep >= n {
        return;
    }
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| delta[b].abs().total_cmp(&delta[a].abs()).then(a.cmp(&b)));
    for &i in &idx[keep..] {
        delta[i] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn par_keeps_the_largest_perturbations() {
        let mut d = [0.1, -0.5, 0.0, 0.3];
        sparsify(&mut d, 0.5);
        assert_eq!(d, [0.0, -0.5, 0.0, 0.3]);
        let mut all = [0.1, 0.2];
        sparsify(&mut all, 1.0);
        assert_eq!(all, [0.1, 0.2]);
    }
}
