//! The training and evaluation data of the lane-perception network (models/train.py): rendered
//! benign camera frames of random road scenes with their exact lane geometry.
//!
//! `cargo run --release -p alc_sim --example lane_dataset -- OUT_DIR N SEED`
//!
//! Writes `OUT_DIR/images.npy` (uint8, N × 80 × 160, grey) and `OUT_DIR/labels.npy`
//! (float32, N × 30: per line left, right, path the ego-frame lateral offset (+left, m) at the
//! look-ahead distances 0, 5, 10, 15, 20, 25, 30, 40, 50 m (9 values), then the line's presence (1/0)).
//! Deterministic in SEED.

use alc_sim::render::{Renderer, Scene, line_offset_at};
use alc_sim::{CameraPose, Rng};
use alc_world::{Camera, Road};
use std::io::Write;

pub const LOOKAHEAD_M: [f64; 9] = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0];

fn npy(path: &std::path::Path, descr: &str, shape: &[usize], data: &[u8]) -> std::io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({},), }}", dims.join(", "));
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(data)?;
    f.flush()
}

fn sample(renderer: &Renderer, seed: u64, k: u64) -> (Vec<u8>, [f32; 30]) {
    let mut rng = Rng::fork(seed, k);
    let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform();
    let width = u(3.3, 3.9);
    let k0 = u(-1.0 / 450.0, 1.0 / 450.0);
    let k1 = u(-1.0 / 900.0, 1.0 / 900.0);
    let wavelength = u(150.0, 600.0);
    let phase = u(0.0, 6.3);
    let road = Road::from_curvature("sample", 400.0, width, |s| k0 + k1 * (s / wavelength + phase).sin());
    let s = u(60.0, 200.0);
    let lat = u(-0.9, 0.9);
    let yaw = u(-0.035, 0.035);
    let c = road.at(s);
    let (x, y) = road.point(s, lat);
    let cam = CameraPose { x_m: x, y_m: y, yaw_rad: c.heading_rad + yaw, s_m: s, lateral_m: lat };
    let scene = Scene {
        gain: u(0.6, 1.4),
        drift: 0.0,
        drift_period_s: 7.0,
        texture_seed: (u(0.0, 1.0) * 1e9) as u64,
        dash_phase_m: u(0.0, 12.0),
        left_painted: u(0.0, 1.0) > 0.08,
        right_painted: u(0.0, 1.0) > 0.08,
    };
    let img = renderer.render(&road, &cam, &scene, None, 0.0);
    let mut label = [0f32; 30];
    for (li, line_lat) in [width / 2.0, -width / 2.0, 0.0].into_iter().enumerate() {
        for (j, &d) in LOOKAHEAD_M.iter().enumerate() {
            label[li * 10 + j] = line_offset_at(&road, &cam, line_lat, d) as f32;
        }
        label[li * 10 + 9] = match li {
            0 => f32::from(u8::from(scene.left_painted)),
            1 => f32::from(u8::from(scene.right_painted)),
            _ => 1.0,
        };
    }
    (img, label)
}

fn main() -> std::io::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(out), Some(n), Some(seed)) = (
        args.get(1),
        args.get(2).and_then(|a| a.parse::<usize>().ok()),
        args.get(3).and_then(|a| a.parse::<u64>().ok()),
    ) else {
        eprintln!("usage: lane_dataset OUT_DIR N SEED");
        std::process::exit(2);
    };
    let out = std::path::Path::new(out);
    std::fs::create_dir_all(out)?;
    let renderer = Renderer::new(Camera::default());
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    let mut results: Vec<(Vec<u8>, [f32; 30])> = vec![(Vec::new(), [0.0; 30]); n];
    std::thread::scope(|sc| {
        for (t, chunk) in results.chunks_mut(n.div_ceil(threads).max(1)).enumerate() {
            let r = &renderer;
            let base = t * n.div_ceil(threads).max(1);
            sc.spawn(move || {
                for (i, slot) in chunk.iter_mut().enumerate() {
                    *slot = sample(r, seed, (base + i) as u64);
                }
            });
        }
    });
    let (w, h) = (renderer.camera.width_px as usize, renderer.camera.height_px as usize);
    let images: Vec<u8> = results.iter().flat_map(|(img, _)| img.iter().copied()).collect();
    let labels: Vec<u8> = results.iter().flat_map(|(_, l)| l.iter().flat_map(|v| v.to_le_bytes())).collect();
    npy(&out.join("images.npy"), "|u1", &[n, h, w], &images)?;
    npy(&out.join("labels.npy"), "<f4", &[n, 30], &labels)?;
    eprintln!("wrote {n} samples to {}", out.display());
    Ok(())
}
