use alc_attack::{optimise, OptimiseConfig};
use alc_sim::AttackSide;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let par: f64 = args.get(1).map_or(1.0, |a| a.parse().unwrap());
    let eps: f64 = args.get(2).map_or(96.0, |a| a.parse().unwrap());
    let mut cfg = OptimiseConfig::new(std::path::PathBuf::from("fixtures/model/lane_mlp.onnx"), AttackSide::Left, par);
    cfg.epsilon = eps / 255.0;
    if let Some(start) = args.get(7).and_then(|a| a.parse::<f64>().ok()) {
        for sc in &mut cfg.scenarios {
            let sp = sc.speed_mps.unwrap();
            sc.attack.as_mut().unwrap().patch_start_m = start;
            sc.duration_s = start / sp + 5.0;
        }
    }
    cfg.outer = args.get(3).map_or(3, |a| a.parse().unwrap());
    cfg.inner = args.get(4).map_or(8, |a| a.parse().unwrap());
    cfg.eot = args.get(5).map_or(4, |a| a.parse().unwrap());
    let t = std::time::Instant::now();
    let out = optimise(&cfg, |it| eprintln!("{:?} t={:.1}s", it, t.elapsed().as_secs_f64())).unwrap();
    eprintln!("final: {:?} m departs {:?} in {:.1} s", out.final_max_abs_offset_m, out.final_departs, t.elapsed().as_secs_f64());
    std::fs::write(args.get(6).map_or("/tmp/probe.png", |s| s.as_str()), out.texture.to_png().unwrap()).unwrap();
}
