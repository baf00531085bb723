//! The texture gradient end to end, through the renderer and the network, against finite
//! differences; and the optimiser's determinism for a seed.

use alc_attack::{Attacker, OptimiseConfig, Stealth, optimise, view_objective};
use alc_perceive::LaneNet;
use alc_sim::render::{FrameParts, Renderer, Scene};
use alc_sim::{AttackSide, CameraPose, DrpAttack, PatchTexture, SimConfig};
use alc_world::{Camera, Road};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/model/lane_mlp.onnx")
}

/// A patch 12 m ahead with a mid-grey perturbation (away from the paint and black limits).
fn view() -> (FrameParts, Vec<f32>) {
    let road = Road::straight(500.0, 3.6);
    let r = Renderer::new(Camera::default());
    let cam = CameraPose { x_m: 100.0, y_m: 0.1, yaw_rad: 0.002, s_m: 100.0, lateral_m: 0.1 };
    let mut t = PatchTexture::blank(5.7, 38.0, 0.1);
    for (i, d) in t.delta.iter_mut().enumerate() {
        *d = 0.05 + ((i * 37 % 101) as f32 / 101.0) * 0.25;
    }
    let delta = t.delta.clone();
    let attack = DrpAttack { texture: Some(Arc::new(t)), ..DrpAttack::new(AttackSide::Left, 112.0, 38.0, 1.0) };
    (r.render_parts(&road, &cam, &Scene { gain: 1.05, ..Scene::default() }, &attack, 0.3), delta)
}

/// Keys the dropout masks of the σ_total-aware penalty (the same masks on every evaluation).
const KEY: u64 = 17;

/// The objective with the frame before the 8-bit rounding: differentiable, so finite
/// differences apply.
fn continuous(net: &LaneNet, parts: &FrameParts, delta: &[f32], stealth: &Stealth) -> f64 {
    let x = alc_perceive::preprocess_brightness(parts.width, parts.height, &parts.brightness(delta));
    view_objective(net, &x, 3.6, 1.0, stealth, KEY).expect("fits").0.value
}

/// Its analytic gradient by the optimiser's chain (network VJP, preprocessing transpose,
/// renderer transpose) on the unrounded frame.
fn continuous_gradient(net: &LaneNet, parts: &FrameParts, delta: &[f32], stealth: &Stealth) -> Vec<f64> {
    let x = alc_perceive::preprocess_brightness(parts.width, parts.height, &parts.brightness(delta));
    let (_, dx) = view_objective(net, &x, 3.6, 1.0, stealth, KEY).expect("fits");
    let d_pixel = alc_perceive::preprocess_backward(&dx, parts.width, parts.height);
    let mut g = vec![0.0; delta.len()];
    parts.texture_gradient(delta, &d_pixel, &mut g);
    g
}

#[test]
fn the_texture_gradient_through_renderer_and_network_matches_finite_differences() {
    let net = LaneNet::from_onnx(&model()).expect("the committed model");
    let (parts, delta) = view();
    // The DRP objective; with penalties on confidence and σ_data; with penalties on confidence
    // and σ_total, σ_model from 4 dropout passes differentiated through each.
    let penalties =
        Stealth { confidence_weight: 3.0, conf_floor: 1.0, sigma_weight: 3.0, sigma_ceiling_m: 0.0, model_samples: 0 };
    for stealth in [Stealth::NONE, penalties, Stealth { model_samples: 4, ..penalties }] {
        let (obj, _) = {
            let x = alc_perceive::preprocess_brightness(parts.width, parts.height, &parts.brightness(&delta));
            view_objective(&net, &x, 3.6, 1.0, &stealth, KEY).expect("fits")
        };
        eprintln!("stealth {stealth:?}: objective {:.4}, σ near {:.4} m", obj.value, obj.sigma_near_m);
        let g = continuous_gradient(&net, &parts, &delta, &stealth);
        let seen = g.iter().filter(|v| **v != 0.0).count();
        assert!(seen > 1000, "the view sees the patch: {seen} texels with a gradient");
        // Directional derivatives along the gradient's sign pattern and along a fixed
        // pseudo-random direction (every seen texel moves: a signal well above f32 noise).
        let signs: Vec<f32> = g.iter().map(|v| v.signum() as f32).collect();
        let random: Vec<f32> = (0..delta.len()).map(|i| if (i * 7919 % 13) < 6 { 1.0 } else { -1.0 }).collect();
        for dir in [signs, random] {
            let h = 2e-3f32;
            let plus: Vec<f32> = delta.iter().zip(&dir).map(|(d, v)| d + h * v).collect();
            let minus: Vec<f32> = delta.iter().zip(&dir).map(|(d, v)| d - h * v).collect();
            let fd = (continuous(&net, &parts, &plus, &stealth) - continuous(&net, &parts, &minus, &stealth))
                / (2.0 * f64::from(h));
            let analytic: f64 = g.iter().zip(&dir).map(|(g, v)| g * f64::from(*v)).sum();
            // Tolerance: 3 % of the derivative (ReLU kinks crossed by the step), plus f32 noise.
            eprintln!(
                "directional derivative: analytic {analytic:.6}, finite difference {fd:.6}, relative error {:.2e}",
                (fd - analytic).abs() / analytic.abs()
            );
            assert!(
                (fd - analytic).abs() <= 0.03 * analytic.abs() + 2e-4,
                "directional derivative: analytic {analytic} vs finite difference {fd}"
            );
        }
        // Single texels with the largest gradients.
        let mut idx: Vec<usize> = (0..g.len()).collect();
        idx.sort_by(|&a, &b| g[b].abs().total_cmp(&g[a].abs()));
        for &t in idx.iter().take(5) {
            let h = 2e-2f32;
            let (mut p, mut m) = (delta.clone(), delta.clone());
            p[t] += h;
            m[t] -= h;
            let fd = (continuous(&net, &parts, &p, &stealth) - continuous(&net, &parts, &m, &stealth))
                / (2.0 * f64::from(h));
            eprintln!("texel {t}: analytic {:.3e}, finite difference {fd:.3e}", g[t]);
            assert!(
                (fd - g[t]).abs() <= 0.1 * g[t].abs() + 2e-5,
                "texel {t}: analytic {} vs finite difference {fd}",
                g[t]
            );
        }
        // What the optimiser uses: the same chain on the 8-bit frame the renderer draws, the
        // rounding passed straight through: the same direction.
        let attacker = Attacker { net: &net, side: 1.0, stealth };
        let mut drawn = vec![0.0; delta.len()];
        attacker.texture_gradient(&parts, 3.6, &delta, KEY, &mut drawn).expect("fits");
        let dot: f64 = drawn.iter().zip(&g).map(|(a, b)| a * b).sum();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let cosine = dot / (norm(&drawn) * norm(&g));
        eprintln!("8-bit frame vs unrounded gradient: cosine {cosine:.4}");
        assert!(cosine > 0.95, "the 8-bit frame's gradient points the same way: cosine {cosine}");
    }
}

#[test]
fn the_optimiser_is_deterministic_for_a_seed_and_respects_the_stealth_bounds() {
    // A small run: one short training drive, two rounds.
    let mut cfg = OptimiseConfig::new(model(), AttackSide::Right, 0.25);
    cfg.scenarios = vec![SimConfig {
        speed_mps: Some(29.0),
        duration_s: 2.5,
        attack: Some(DrpAttack::new(AttackSide::Right, 30.0, 38.0, 1.0)),
        seed: 4,
        ..SimConfig::default()
    }];
    cfg.outer = 2;
    cfg.inner = 2;
    cfg.eot = 2;
    cfg.frame_stride = 8;
    cfg.epsilon = 64.0 / 255.0;
    let a = optimise(&cfg, |_| {}).expect("optimises");
    let b = optimise(&cfg, |_| {}).expect("optimises");
    assert_eq!(a.texture.delta, b.texture.delta, "same seed, same texture");
    assert_eq!(a.iterations, b.iterations);
    assert_eq!(a.texture.to_png(0).expect("encodes"), b.texture.to_png(0).expect("encodes"));
    let changed = a.texture.delta.iter().filter(|&&d| d != 0.0).count();
    assert!(changed > 0, "the patch changed");
    assert!(
        changed as f64 <= 0.25 * a.texture.delta.len() as f64 + 0.5,
        "PAR 25 %: {changed} of {} texels",
        a.texture.delta.len()
    );
    assert!(a.texture.delta.iter().all(|&d| (0.0..=64.0 / 255.0 + 1e-6).contains(&d)), "brighten only, |δ| ≤ ε");
    assert!(
        a.texture.delta.iter().all(|&d| ((d * 255.0).round() - d * 255.0).abs() < 1e-3),
        "whole grey levels, as the PNG holds"
    );
    let other = optimise(&OptimiseConfig { seed: cfg.seed + 1, ..cfg.clone() }, |_| {}).expect("optimises");
    assert_ne!(other.texture.delta, a.texture.delta, "the seed matters");
    // Bad settings are errors, not panics.
    assert!(optimise(&OptimiseConfig { par: 0.0, ..cfg.clone() }, |_| {}).is_err());
    assert!(optimise(&OptimiseConfig { epsilon: 2.0, ..cfg.clone() }, |_| {}).is_err());
    assert!(optimise(&OptimiseConfig { scenarios: vec![], ..cfg }, |_| {}).is_err());
}
