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
        Scene { gain: 1.0, drift: 0.08, drift_period_s: 7.0, texture_seed: 1, dash_phase_m: 0.0, left_painted: true, right_painted: true }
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
    pub fn render(&self, road: &Road, cam: &CameraPose, scene: &Scene, attack: Option<&DrpAttack>, t_s: f64) -> Vec<u8> {
        let (w, h) = (self.camera.width_px as usize, self.camera.height_px as usize);
        let wsub = w * SUB as usize;
        let (sin, cos) = cam.yaw_rad.sin_cos();
        let light = scene.gain * (1.0 + scene.drift * (std::f64::consts::TAU * t_s / scene.drift_period_s).sin());
        let half = road.lane_width_m / 2.0;
        let mut acc = vec![0.0f64; w * h];
        for (k, ray) in self.rays.iter().enumerate() {
            let (row, col) = (k / wsub, k % wsub);
            let value = match ray {
                None => {
                    // Sky: brighter towards the top.
                    let vf = row as f64 / (h as f64 * f64::from(SUB));
                    (0.78 - 0.25 * vf) * light
                }
                Some((xe, ye)) => {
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
                    let dist = xe.hypot(*ye);
                    let g = shade(road, s, lat, half, scene, attack) * light;
                    // Haze: towards the sky's brightness with distance.
                    let haze = (-dist / 180.0).exp();
                    g * haze + 0.62 * light * (1.0 - haze)
                }
            };
            acc[(row / SUB as usize) * w + col / SUB as usize] += value;
        }
        let n = f64::from(SUB * SUB);
        acc.iter().map(|&v| (v / n * 255.0).round().clamp(0.0, 255.0) as u8).collect()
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
    let lines = [(half, scene.left_painted && dashed_on), (-half, scene.right_painted), (3.0 * half, true), (-3.0 * half, true)];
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
