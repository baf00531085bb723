//! Renders one camera frame to a JPEG file, for looking at: `cargo run -p alc_sim --example
//! render_frame -- OUT.jpg|OUT.pgm [S_M] [LATERAL_M] [PATCH_START_M]`.
use alc_sim::render::{Renderer, Scene, encode_jpeg};
use alc_sim::{AttackSide, CameraPose, DrpAttack};
use alc_world::{Camera, Road};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).ok_or("usage: render_frame OUT.jpg|OUT.pgm [S_M] [LATERAL_M] [PATCH_START_M]")?;
    let num = |i: usize, d: f64| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(d);
    let (s, lat) = (num(2, 100.0), num(3, 0.0));
    let road = Road::from_curvature("demo", 800.0, 3.6, |s| if s > 150.0 { 1.0 / 700.0 } else { 0.0 });
    let c = road.at(s);
    let (x, y) = road.point(s, lat);
    let cam = CameraPose { x_m: x, y_m: y, yaw_rad: c.heading_rad, s_m: s, lateral_m: lat };
    let attack = args.get(4).and_then(|a| a.parse().ok()).map(|p| DrpAttack::new(AttackSide::Left, p, 38.0, 1.0));
    let r = Renderer::new(Camera::default());
    let img = r.render(&road, &cam, &Scene::default(), attack.as_ref(), 0.0);
    if out.ends_with(".pgm") {
        let mut pgm = format!("P5\n{} {}\n255\n", r.camera.width_px, r.camera.height_px).into_bytes();
        pgm.extend_from_slice(&img);
        return Ok(std::fs::write(out, pgm)?);
    }
    let jpeg = encode_jpeg(&img, r.camera.width_px, r.camera.height_px)?;
    Ok(std::fs::write(out, jpeg)?)
}
