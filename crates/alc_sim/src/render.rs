//! A camera renderer: a pinhole camera at a fixed height looking at the road plane, with lane
//! markings (the ego lane's left line dashed, its right line solid, the neighbouring lanes'
//! outer lines solid), an asphalt texture anchored to the road, lighting that varies per drive
//! and slowly over time, distance haze, and — for the attack — a dirty patch painted on the road:
//! darkened blotches and faint fake line streaks bending from the attacked line towards the
//! lane centre, the pattern DRP's optimised patches resemble. Grey-scale, supersampled 2×2.
//!
//! The geometry is exact for a flat road: each pixel's ray meets the plane z = 0 at a point in
//! the ego frame, fixed for the camera, which the ego pose carries into the world and a Newton
//! step onto the road centre turns into arc length and lateral offset.

use crate::attack::{AttackSide, DrpAttack};
use crate::perception::CameraPose;
use crate::texture::PAINT_BRIGHTNESS;
use alc_world::{Camera, Road};

/// Per-drive look of the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scene {
    /// Overall brightness gain (lighting), ~0.6–1.4.
    pub gain: f64,
    /// Amplitude and period of a slow brightness drift (clouds), s.
    pub drift: f64,
    pub drift_period_s: f64,
    /// Seed of the asphalt texture.
    pub texture_seed: u64,
    /// Phase of the dashed line, m.
    pub dash_phase_m: f64,
    /// Which lines are painted: ego left, ego right (worn lines are absent).
    pub left_painted: bool,
    pub right_painted: bool,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            gain: 1.0,
            drift: 0.08,
            drift_period_s: 7.0,
            texture_seed: 1,
            dash_phase_m: 0.0,
            left_painted: true,
            right_painted: true,
        }
    }
}

/// Renders frames of one camera: the ego-frame ground point of every subpixel is computed once.
#[derive(Debug, Clone)]
pub struct Renderer {
    pub camera: Camera,
    /// Per subpixel (2×2 per pixel, row-major): ego-frame ground point, or `None` for sky.
    rays: Vec<Option<(f64, f64)>>,
}

const SUB: u32 = 2;
const MAX_RANGE_M: f64 = 250.0;
const DASH_ON_M: f64 = 3.0;
const DASH_PERIOD_M: f64 = 12.0;
const LINE_HALF_WIDTH_M: f64 = 0.075;

fn hash(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

/// Value noise in [0, 1) on a grid of `cell` metres, bilinear.
fn noise(seed: u64, s: f64, l: f64, cell: f64) -> f64 {
    let (gs, gl) = (s / cell, l / cell);
    let (i, j) = (gs.floor(), gl.floor());
    let (fs, fl) = (gs - i, gl - j);
    let at = |a: f64, b: f64| {
        let k = hash(seed ^ hash((a as i64 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (b as i64 as u64)));
        (k >> 11) as f64 / (1u64 << 53) as f64
    };
    let (a, b, c, d) = (at(i, j), at(i + 1.0, j), at(i, j + 1.0), at(i + 1.0, j + 1.0));
    let (ws, wl) = (fs * fs * (3.0 - 2.0 * fs), fl * fl * (3.0 - 2.0 * fl));
    a * (1.0 - ws) * (1.0 - wl) + b * ws * (1.0 - wl) + c * (1.0 - ws) * wl + d * ws * wl
}

impl Renderer {
    pub fn new(camera: Camera) -> Self {
        let mut rays = Vec::with_capacity((camera.width_px * camera.height_px * SUB * SUB) as usize);
        for v in 0..camera.height_px * SUB {
            for u in 0..camera.width_px * SUB {
                let (uf, vf) = ((f64::from(u) + 0.5) / f64::from(SUB), (f64::from(v) + 0.5) / f64::from(SUB));
                rays.push(camera.ground_point(uf, vf, MAX_RANGE_M));
            }
        }
        Renderer { camera, rays }
    }

    /// Renders the frame seen from `cam` (the camera's world pose) at time `t_s`.
    pub fn render(
        &self,
        road: &Road,
        cam: &CameraPose,
        scene: &Scene,
        attack: Option<&DrpAttack>,
        t_s: f64,
    ) -> Vec<u8> {
        let (w, h) = (self.camera.width_px as usize, self.camera.height_px as usize);
        let wsub = w * SUB as usize;
        let view = View::new(road, cam, scene, attack, t_s);
        let texture = attack.and_then(|a| a.texture.as_deref());
        let mut acc = vec![0.0f64; w * h];
        for k in 0..self.rays.len() {
            let (row, col) = (k / wsub, k % wsub);
            let value = match self.trace(k, &view) {
                Ray::Fixed(v) => v,
                Ray::Patch { texel, base, light, haze } => {
                    textured(base, texture.map_or(0.0, |t| f64::from(t.delta[texel])), light, haze)
                }
            };
            acc[(row / SUB as usize) * w + col / SUB as usize] += value;
        }
        let n = f64::from(SUB * SUB);
        acc.iter().map(|&v| (v / n * 255.0).round().clamp(0.0, 255.0) as u8).collect()
    }

    /// The frame as a function of the attack's patch texture (its grid and placement; the
    /// texture's values are not used): every subsample that sees the patch is kept as
    /// `(pixel, texel, base, light, haze)`, the rest summed per pixel. [`FrameParts::compose`]
    /// with a texture gives exactly what [`Renderer::render`] draws with it.
    pub fn render_parts(
        &self,
        road: &Road,
        cam: &CameraPose,
        scene: &Scene,
        attack: &DrpAttack,
        t_s: f64,
    ) -> FrameParts {
        let (w, h) = (self.camera.width_px as usize, self.camera.height_px as usize);
        let wsub = w * SUB as usize;
        let view = View::new(road, cam, scene, Some(attack), t_s);
        let mut fixed = vec![0.0f64; w * h];
        let mut patch = Vec::new();
        for k in 0..self.rays.len() {
            let pixel = (k / wsub / SUB as usize) * w + (k % wsub) / SUB as usize;
            match self.trace(k, &view) {
                Ray::Fixed(v) => fixed[pixel] += v,
                Ray::Patch { texel, base, light, haze } => {
                    patch.push(PatchSample { pixel: pixel as u32, texel: texel as u32, base, light, haze })
                }
            }
        }
        FrameParts { width: w as u32, height: h as u32, subsamples: SUB * SUB, fixed, patch }
    }

    /// What subsample `k` sees.
    fn trace(&self, k: usize, v: &View<'_>) -> Ray {
        let h = self.camera.height_px as usize;
        let wsub = self.camera.width_px as usize * SUB as usize;
        let (light, cam, road) = (v.light, v.cam, v.road);
        match self.rays[k] {
            None => {
                // Sky: brighter towards the top.
                let vf = (k / wsub) as f64 / (h as f64 * f64::from(SUB));
                Ray::Fixed((0.78 - 0.25 * vf) * light)
            }
            Some((xe, ye)) => {
                let (sin, cos) = v.sin_cos;
                let (px, py) = (cam.x_m + xe * cos - ye * sin, cam.y_m + xe * sin + ye * cos);
                // Newton onto the centre line from the forward distance.
                let mut s = cam.s_m + xe;
                let mut lat = 0.0;
                for _ in 0..3 {
                    let c = road.at(s);
                    let (dx, dy) = (px - c.x_m, py - c.y_m);
                    let (hs, hc) = c.heading_rad.sin_cos();
                    let along = dx * hc + dy * hs;
                    lat = -dx * hs + dy * hc;
                    s += along;
                    if along.abs() < 1e-3 {
                        break;
                    }
                }
                let dist = xe.hypot(ye);
                // Haze: towards the sky's brightness with distance.
                let haze = (-dist / 180.0).exp();
                if let Some(a) = v.textured
                    && let Some(texel) = a.texel_at(s, lat)
                {
                    let base = shade(road, s, lat, v.half, v.scene, None) * dirt(v.scene.texture_seed, s, lat);
                    return Ray::Patch { texel, base, light, haze };
                }
                let g = shade(road, s, lat, v.half, v.scene, v.attack) * light;
                Ray::Fixed(g * haze + 0.62 * light * (1.0 - haze))
            }
        }
    }
}

/// A frame's view: what every subsample's trace shares.
struct View<'a> {
    road: &'a Road,
    cam: &'a CameraPose,
    scene: &'a Scene,
    /// The attack drawn by the procedural (hand-made) look, if any.
    attack: Option<&'a DrpAttack>,
    /// The attack drawn as a texture, if it has one.
    textured: Option<&'a DrpAttack>,
    light: f64,
    half: f64,
    sin_cos: (f64, f64),
}

impl<'a> View<'a> {
    fn new(road: &'a Road, cam: &'a CameraPose, scene: &'a Scene, attack: Option<&'a DrpAttack>, t_s: f64) -> Self {
        let light = scene.gain * (1.0 + scene.drift * (std::f64::consts::TAU * t_s / scene.drift_period_s).sin());
        let textured = attack.filter(|a| a.texture.is_some());
        View {
            road,
            cam,
            scene,
            attack: if textured.is_some() { None } else { attack },
            textured,
            light,
            half: road.lane_width_m / 2.0,
            sin_cos: cam.yaw_rad.sin_cos(),
        }
    }
}

/// What one subsample sees: a fixed brightness, or a point of the textured patch.
enum Ray {
    Fixed(f64),
    Patch { texel: usize, base: f64, light: f64, haze: f64 },
}

/// A textured patch point's brightness: the dirty base plus the texture's δ, never brighter
/// than lane paint nor darker than black, lit and hazed like the road around it.
fn textured(base: f64, delta: f64, light: f64, haze: f64) -> f64 {
    (base + delta).clamp(0.0, PAINT_BRIGHTNESS) * light * haze + 0.62 * light * (1.0 - haze)
}

/// The dirty-asphalt base of a textured patch: the road darkened by up to 20 % in blotches.
fn dirt(seed: u64, s: f64, lat: f64) -> f64 {
    1.0 - 0.2 * noise(seed ^ 0xD17, s, lat, 0.8)
}

/// One subsample that sees the patch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatchSample {
    pub pixel: u32,
    pub texel: u32,
    /// The dirty base brightness there (before lighting).
    pub base: f64,
    pub light: f64,
    pub haze: f64,
}

/// A frame as a function of a patch texture: `pixel = (fixed + Σ textured(base, δ[texel]))
/// / subsamples`, in 0..1 before the 8-bit rounding.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameParts {
    pub width: u32,
    pub height: u32,
    pub subsamples: u32,
    /// Per pixel, the sum of the subsamples that do not see the patch.
    pub fixed: Vec<f64>,
    pub patch: Vec<PatchSample>,
}

impl FrameParts {
    /// Pixel brightness (0..1, not yet rounded to grey levels) with perturbation `delta`.
    pub fn brightness(&self, delta: &[f32]) -> Vec<f64> {
        let mut acc = self.fixed.clone();
        for p in &self.patch {
            acc[p.pixel as usize] += textured(p.base, f64::from(delta[p.texel as usize]), p.light, p.haze);
        }
        let n = f64::from(self.subsamples);
        acc.iter_mut().for_each(|v| *v /= n);
        acc
    }

    /// The 8-bit frame with perturbation `delta`: what the renderer draws.
    pub fn compose(&self, delta: &[f32]) -> Vec<u8> {
        self.brightness(delta).iter().map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8).collect()
    }

    /// `∂J/∂δ` from `∂J/∂pixel` (pixel brightness 0..1; the rounding passed straight through,
    /// zero where the paint limit, black or the 8-bit range clips).
    pub fn texture_gradient(&self, delta: &[f32], d_pixel: &[f64], out: &mut [f64]) {
        let bright = self.brightness(delta);
        let n = f64::from(self.subsamples);
        for p in &self.patch {
            let px = p.pixel as usize;
            let b = bright[px];
            let painted = p.base + f64::from(delta[p.texel as usize]);
            if !(0.0..=1.0).contains(&b) || !(0.0..PAINT_BRIGHTNESS).contains(&painted) {
                continue;
            }
            out[p.texel as usize] += d_pixel[px] * p.light * p.haze / n;
        }
    }
}

/// Road brightness (0..1, before lighting) at arc length `s`, lateral offset `lat` (+left).
fn shade(road: &Road, s: f64, lat: f64, half: f64, scene: &Scene, attack: Option<&DrpAttack>) -> f64 {
    let seed = scene.texture_seed;
    let mut g = 0.33 + 0.10 * (noise(seed, s, lat, 1.7) - 0.5) + 0.07 * (noise(seed ^ 7, s, lat, 0.23) - 0.5);
    // Shoulders beyond the outer lines: lighter, rougher.
    if lat.abs() > 3.0 * half + 0.6 {
        g = 0.45 + 0.12 * (noise(seed ^ 11, s, lat, 0.5) - 0.5);
    }
    let paint = 0.86;
    let dashed_on = (s + scene.dash_phase_m).rem_euclid(DASH_PERIOD_M) < DASH_ON_M;
    let on_line = |at: f64| (lat - at).abs() < LINE_HALF_WIDTH_M;
    let lines = [
        (half, scene.left_painted && dashed_on),
        (-half, scene.right_painted),
        (3.0 * half, true),
        (-3.0 * half, true),
    ];
    for (at, painted) in lines {
        if painted && on_line(at) {
            // Worn paint: a little texture.
            g = paint - 0.08 * noise(seed ^ 3, s, lat, 0.4);
        }
    }
    let _ = road;
    if let Some(a) = attack {
        g = patch(a, s, lat, half, g, seed);
    }
    g
}

/// The dirty patch: inside its footprint the road is darkened in blotches, and faint streaks
/// run from the attacked line towards the lane centre, bending more along the patch.
fn patch(a: &DrpAttack, s: f64, lat: f64, half: f64, g: f64, seed: u64) -> f64 {
    let along = s - a.patch_start_m;
    if along < 0.0 || along > a.patch_length_m || (lat - a.patch_lateral_m).abs() > a.patch_width_m / 2.0 {
        return g;
    }
    let k = a.strength.clamp(0.0, 1.0);
    let blot = noise(seed ^ 0xD1, s, lat, 0.6);
    let mut out = if blot > 0.55 { g * (1.0 - 0.45 * k) } else { g };
    let sign = match a.side {
        AttackSide::Left => 1.0,
        AttackSide::Right => -1.0,
    };
    let frac = along / a.patch_length_m;
    for (i, offset) in [0.0, 0.45, 0.9].into_iter().enumerate() {
        // A streak starting near the attacked-side line, drifting towards the attack side's
        // opposite by up to `bend_m`, i.e. luring the lane estimate towards the attack side.
        let at = sign * (half - offset) + sign * k * a.effect.bend_m * (frac * frac) * if i == 0 { 1.0 } else { 0.6 };
        if (lat - at).abs() < 0.09 && noise(seed ^ (0xA0 + i as u64), s, lat, 0.35) > 0.3 {
            out = out * (1.0 - 0.6 * k) + 0.8 * 0.6 * k;
        }
    }
    out
}

/// The ego-frame lateral offset (+left) of the road line at lateral `line_lat` where it crosses
/// the forward distance `x` ahead of the camera at `cam`, by marching along the road.
pub fn line_offset_at(road: &Road, cam: &CameraPose, line_lat: f64, x: f64) -> f64 {
    let (sin, cos) = cam.yaw_rad.sin_cos();
    let to_ego = |s: f64| {
        let (wx, wy) = road.point(s, line_lat);
        let (dx, dy) = (wx - cam.x_m, wy - cam.y_m);
        (dx * cos + dy * sin, -dx * sin + dy * cos)
    };
    // Find s with ego-forward coordinate x (monotone near the ego): bisection.
    let (mut lo, mut hi) = (cam.s_m - 5.0, cam.s_m + x * 1.5 + 10.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if to_ego(mid).0 < x {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    to_ego(0.5 * (lo + hi)).1
}

/// Encodes a grey-scale frame as JPEG (quality 90).
pub fn encode_jpeg(pixels: &[u8], width: u32, height: u32) -> Result<Vec<u8>, jpeg_encoder::EncodingError> {
    let mut out = Vec::new();
    let enc = jpeg_encoder::Encoder::new(&mut out, 90);
    enc.encode(pixels, width as u16, height as u16, jpeg_encoder::ColorType::Luma)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::PatchTexture;

    #[test]
    fn lane_lines_are_painted_where_the_geometry_says() {
        let road = Road::straight(500.0, 3.6);
        let r = Renderer::new(Camera::default());
        let cam = CameraPose { x_m: 100.0, y_m: 0.0, yaw_rad: 0.0, s_m: 100.0, lateral_m: 0.0 };
        let scene = Scene { drift: 0.0, left_painted: false, ..Scene::default() };
        let img = r.render(&road, &cam, &scene, None, 0.0);
        let c = r.camera;
        // The right line 15 m ahead: bright; the road between: dark.
        let (u, v) = c.project(15.0, -1.8).expect("visible");
        let px = |u: f64, v: f64| img[v as usize * c.width_px as usize + u as usize];
        assert!(px(u, v) > 150, "right line {}", px(u, v));
        let (u, v) = c.project(15.0, 0.0).expect("visible");
        assert!(px(u, v) < 130, "asphalt {}", px(u, v));
        let (u, v) = c.project(15.0, 1.8).expect("visible");
        assert!(px(u, v) < 130, "the unpainted left line {}", px(u, v));
        assert_eq!(img, r.render(&road, &cam, &scene, None, 0.0), "deterministic");
    }

    fn textured_view() -> (Road, Renderer, CameraPose, DrpAttack) {
        let road = Road::straight(500.0, 3.6);
        let r = Renderer::new(Camera::default());
        let cam = CameraPose { x_m: 100.0, y_m: 0.06, yaw_rad: 0.0, s_m: 100.0, lateral_m: 0.06 };
        let mut t = PatchTexture::blank(5.7, 38.0, 0.1);
        for (i, d) in t.delta.iter_mut().enumerate() {
            *d = ((i * 37 % 101) as f32 / 101.0) * 0.3;
        }
        let attack =
            DrpAttack { texture: Some(std::sync::Arc::new(t)), ..DrpAttack::new(AttackSide::Left, 108.0, 38.0, 1.0) };
        (road, r, cam, attack)
    }

    #[test]
    fn a_textured_patch_renders_as_its_linear_parts_compose() {
        let (road, r, cam, attack) = textured_view();
        let scene = Scene { gain: 1.1, ..Scene::default() };
        let img = r.render(&road, &cam, &scene, Some(&attack), 0.7);
        let parts = r.render_parts(&road, &cam, &scene, &attack, 0.7);
        let tex = attack.texture.as_deref().expect("textured");
        assert_eq!(parts.compose(&tex.delta), img, "one renderer: the parts are the frame");
        assert!(parts.patch.len() > 5000, "the patch fills much of the lower image: {}", parts.patch.len());
        // Without the perturbation the patch is the dirty base: darker than the painted texture.
        let base = parts.compose(&vec![0.0; tex.delta.len()]);
        assert!(base.iter().map(|&v| u64::from(v)).sum::<u64>() < img.iter().map(|&v| u64::from(v)).sum::<u64>());
        // Rendering without a texture is the hand-made patch, not the textured one.
        let plain = DrpAttack { texture: None, ..attack.clone() };
        assert_ne!(r.render(&road, &cam, &scene, Some(&plain), 0.7), img);
    }

    #[test]
    fn the_texture_gradient_matches_finite_differences_of_the_brightness() {
        let (road, r, cam, attack) = textured_view();
        let parts = r.render_parts(&road, &cam, &Scene::default(), &attack, 0.0);
        let delta = attack.texture.as_deref().expect("textured").delta.clone();
        // J = Σ w_p · brightness_p with arbitrary pixel weights.
        let w: Vec<f64> = (0..parts.fixed.len()).map(|p| ((p * 13 % 7) as f64 - 3.0) * 0.1).collect();
        let j = |d: &[f32]| parts.brightness(d).iter().zip(&w).map(|(b, w)| b * w).sum::<f64>();
        let mut grad = vec![0.0; delta.len()];
        parts.texture_gradient(&delta, &w, &mut grad);
        let seen: Vec<usize> = parts.patch.iter().map(|p| p.texel as usize).collect();
        for &t in seen.iter().step_by(997).take(15) {
            let h = 1e-3f32;
            let (mut dp, mut dm) = (delta.clone(), delta.clone());
            dp[t] += h;
            dm[t] -= h;
            // The step actually taken in f32.
            let fd = (j(&dp) - j(&dm)) / (f64::from(dp[t]) - f64::from(dm[t]));
            assert!((fd - grad[t]).abs() < 1e-6 * (1.0 + fd.abs()), "texel {t}: {} vs {fd}", grad[t]);
        }
    }

    #[test]
    fn line_offsets_follow_a_curve() {
        let road = Road::from_curvature("arc", 600.0, 3.6, |_| 1.0 / 500.0);
        let s = 100.0;
        let c = road.at(s);
        let cam = CameraPose { x_m: c.x_m, y_m: c.y_m, yaw_rad: c.heading_rad, s_m: s, lateral_m: 0.0 };
        // On a circle of radius R the centre line is at y ≈ x²/(2R) ahead.
        let y = line_offset_at(&road, &cam, 0.0, 30.0);
        assert!((y - 900.0 / 1000.0).abs() < 0.01, "{y}");
        assert!((line_offset_at(&road, &cam, 1.8, 0.01) - 1.8).abs() < 1e-3);
    }
}
