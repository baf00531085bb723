//! Optimises the committed patch set (`fixtures/patches/`), or the named patches of it.
//!
//! `cargo run --release -p alc_attack --example optimise_patches -- [--out DIR] [NAME...]`
//! (`--list` prints the set). Deterministic: the same weights give the same PNGs and sidecars.

use alc_attack::patches::{committed_set, write_patch};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize()?;
    let mut out = root.join("fixtures/patches");
    let mut names = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a directory")?),
            "--list" => {
                for s in committed_set() {
                    println!("{}", s.name);
                }
                return Ok(());
            }
            _ => names.push(a),
        }
    }
    let set = committed_set();
    if let Some(n) = names.iter().find(|n| !set.iter().any(|s| &s.name == *n)) {
        return Err(format!("no patch `{n}` in the set (--list lists it)").into());
    }
    let model = root.join("fixtures/model/lane_mlp.onnx");
    let all = Instant::now();
    for spec in set.iter().filter(|s| names.is_empty() || names.contains(&s.name)) {
        let t = Instant::now();
        let cfg = spec.config(model.clone());
        let result = alc_attack::optimise(&cfg, |it| {
            eprintln!(
                "{} round {}: training drives max |offset| {:?} m, objective {:.3}, min confidence {:.3}, max σ near {:.3} m (σ_total for a σ_total-aware attacker, else σ_data)",
                spec.name,
                it.outer,
                it.drive_max_abs_offset_m.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
                it.objective,
                it.min_confidence,
                it.max_sigma_near_m
            );
        })?;
        let path = write_patch(&out, spec, &cfg, &result)?;
        println!(
            "{}: {:?} m on the training drives (departs {:?}), {:.1} s",
            path.display(),
            result.final_max_abs_offset_m.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
            result.final_departs,
            t.elapsed().as_secs_f64()
        );
    }
    println!("total {:.1} s", all.elapsed().as_secs_f64());
    Ok(())
}
