//! The committed optimised patches (`fixtures/patches/`, docs/adversarial.md): their sidecars
//! match the model and the PNGs, `simulate --patch-texture` draws any of them at any place,
//! side and speed (and refuses bad files with exit 2), and the PAR ≥ 50 % patches make
//! OpenPilot driven by the network leave its lane on scenes the optimisation never saw.

use crate::common::{bin, repo_root, scratch};
use std::path::{Path, PathBuf};

fn patches() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo_root().join("fixtures/patches"))
        .expect("fixtures/patches")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    v.sort();
    v
}

fn sidecar(png: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(png.with_extension("json")).expect("a sidecar beside every patch"))
        .expect("JSON")
}

fn sha256(path: &Path) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(std::fs::read(path).expect("reads")).iter().map(|b| format!("{b:02x}")).collect()
}

fn simulate(args: &[&str]) -> std::process::Output {
    bin().arg("simulate").args(args).output().expect("simulate runs")
}

#[test]
fn the_committed_set_is_complete_and_its_sidecars_describe_it() {
    let all = patches();
    let names: Vec<String> =
        all.iter().map(|p| p.file_stem().expect("a name").to_string_lossy().into_owned()).collect();
    for side in ["left", "right"] {
        for par in [25, 50, 75, 100] {
            assert!(names.contains(&format!("drp-{side}-par{par}")), "drp-{side}-par{par} in {names:?}");
        }
    }
    assert!(names.iter().any(|n| n.starts_with("adaptive-")), "the detector-aware attacker's patches");
    let model_sha = sha256(&repo_root().join("fixtures/model/lane_mlp.onnx"));
    let mut total = 0;
    for png in &all {
        total += std::fs::metadata(png).expect("stat").len()
            + std::fs::metadata(png.with_extension("json")).expect("stat").len();
        let s = sidecar(png);
        assert_eq!(
            s["model_sha256"].as_str(),
            Some(model_sha.as_str()),
            "{}: optimised against the committed model",
            png.display()
        );
        let par = s["spec"]["par"].as_f64().expect("par");
        let frac = s["perturbed_fraction"].as_f64().expect("fraction");
        assert!(frac <= par + 1e-3, "{}: {frac} of texels perturbed, PAR {par}", png.display());
        assert!(
            s["max_delta_grey"].as_u64().expect("max δ") <= s["spec"]["epsilon_grey"].as_u64().expect("ε"),
            "{}",
            png.display()
        );
        assert_eq!(
            (s["width_m"].as_f64(), s["length_m"].as_f64()),
            (Some(5.7), Some(38.0)),
            "{}: DRP's footprint",
            png.display()
        );
    }
    assert!(total < 600_000, "the set stays small: {total} bytes");
    // The files are the set the optimiser's code defines, each sidecar readable as its record.
    let set = alc_attack::patches::committed_set();
    assert_eq!(names.len(), set.len(), "{names:?}");
    for spec in &set {
        let png = repo_root().join("fixtures/patches").join(format!("{}.png", spec.name));
        let record = alc_attack::patches::read_record(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert_eq!(&record.spec, spec, "{}: made as the set says", spec.name);
        assert_eq!(record.stealth, spec.stealth());
        let texture = alc_attack::patches::load_texture(&png).expect("loads");
        let signed_below_zero = texture.delta.iter().any(|&d| d < 0.0);
        assert!(!(spec.brighten_only && signed_below_zero), "{}: brighten only", spec.name);
        assert!(
            texture.delta.iter().all(|d| d.abs() <= f32::from(spec.epsilon_grey) / 255.0 + 1e-6),
            "{}: |δ| ≤ ε",
            spec.name
        );
    }
}

#[test]
fn simulate_draws_any_committed_patch_at_any_place_side_and_speed() {
    let dir = scratch("patch-texture");
    for (i, png) in patches().iter().enumerate() {
        let side = if i % 2 == 0 { "left" } else { "right" };
        let start = ["5", "40", "120", "0"][i % 4];
        let speed = ["12", "20", "29", "35"][i % 4];
        let out = dir.join(format!("p{i}.mcap"));
        let o = simulate(&[
            "--camera",
            "--patch-texture",
            png.to_str().expect("utf8"),
            "--attack-side",
            side,
            "--patch-start-m",
            start,
            "--speed-mps",
            speed,
            "--duration-s",
            "1",
            "--seed",
            &i.to_string(),
            "-o",
            out.to_str().expect("utf8"),
        ]);
        assert!(o.status.success(), "{}: {}", png.display(), String::from_utf8_lossy(&o.stderr));
        let inspect = bin().args(["inspect", "--json"]).arg(&out).output().expect("inspect runs");
        let r: serde_json::Value = serde_json::from_slice(&inspect.stdout).expect("JSON");
        let attack = r["metadata"]
            .as_array()
            .expect("metadata")
            .iter()
            .find(|m| m["name"] == "alc_forensics.attack")
            .expect("attack provenance")
            .clone();
        assert_eq!(
            attack["entries"]["texture_sha256"].as_str(),
            Some(sha256(png).as_str()),
            "{}: the log names the texture it drew",
            png.display()
        );
        assert_eq!(attack["entries"]["side"].as_str(), Some(side));
        assert_eq!(attack["entries"]["patch_start_m"].as_str(), Some(start));
    }
}

#[test]
fn bad_texture_files_are_input_errors() {
    let dir = scratch("bad-texture");
    let out = dir.join("x.mcap");
    let out = out.to_str().expect("utf8");
    let good = repo_root().join("fixtures/patches/drp-left-par50.png");
    let not_png = dir.join("not.png");
    std::fs::write(&not_png, b"GIF89a not a png").expect("writes");
    // An RGB PNG: a patch texture is grey.
    let rgb = dir.join("rgb.png");
    {
        let f = std::fs::File::create(&rgb).expect("creates");
        let mut enc = png::Encoder::new(f, 4, 4);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().expect("header").write_image_data(&[0u8; 48]).expect("writes");
    }
    // The committed PNG with a sidecar that disagrees with its size.
    let mismatch = dir.join("mismatch.png");
    std::fs::copy(&good, &mismatch).expect("copies");
    let mut s = sidecar(&good);
    s["length_m"] = serde_json::json!(20.0);
    std::fs::write(mismatch.with_extension("json"), s.to_string()).expect("writes");
    let cases: [(&str, Vec<&str>, &str); 5] = [
        ("missing", vec!["--patch-texture", "/nonexistent/patch.png"], "/nonexistent/patch.png"),
        ("not a PNG", vec!["--patch-texture", not_png.to_str().expect("utf8")], "not a PNG"),
        ("not grey", vec!["--patch-texture", rgb.to_str().expect("utf8")], "8-bit grey"),
        ("sidecar disagrees", vec!["--patch-texture", mismatch.to_str().expect("utf8")], "sidecar says"),
        (
            "wrong size for the patch",
            vec!["--patch-texture", good.to_str().expect("utf8"), "--patch-length-m", "30"],
            "patch_length_m says 30",
        ),
    ];
    for (what, args, says) in cases {
        let mut all = vec!["--camera", "--duration-s", "1", "-o", out];
        all.extend(args);
        let o = simulate(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: exit 2, got {:?}: {err}", o.status.code());
        assert!(err.contains(says), "{what}: the error says `{says}`: {err}");
    }
    // Drawn but never seen: a texture needs camera frames.
    let o = simulate(&["--patch-texture", good.to_str().expect("utf8"), "--duration-s", "1", "-o", out]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The committed scenarios: each PAR ≥ 50 % patch of the experiment's set on its side at 29 m/s,
/// the patch 80 m ahead,
/// a scene seed the optimisation never saw; the network without MC dropout (the car follows
/// its deterministic outputs).
#[test]
fn the_committed_patches_make_openpilot_driven_by_the_network_leave_its_lane() {
    let dir = scratch("patch-effect");
    let model = repo_root().join("fixtures/model/lane_mlp.onnx");
    let mut departed = Vec::new();
    for png in patches() {
        let name = png.file_stem().expect("a name").to_string_lossy().into_owned();
        let Some(side) = ["left", "right"]
            .into_iter()
            .find(|side| ["50", "75", "100"].iter().any(|par| name == format!("drp-{side}-par{par}")))
        else {
            continue;
        };
        let out = dir.join(format!("{}.mcap", png.file_stem().expect("name").to_string_lossy()));
        let o = simulate(&[
            "--perception",
            "neural",
            "--model",
            model.to_str().expect("utf8"),
            "--mc-samples",
            "0",
            "--patch-texture",
            png.to_str().expect("utf8"),
            "--attack-side",
            side,
            "--patch-start-m",
            "80",
            "--speed-mps",
            "29",
            "--duration-s",
            "7",
            "--seed",
            "7300",
            "-o",
            out.to_str().expect("utf8"),
        ]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(text.contains("leaves its lane"), "{}: OpenPilot stays in its lane: {text}", png.display());
        departed.push(png);
    }
    assert_eq!(departed.len(), 6, "PAR 50/75/100 % on both sides");
}

#[test]
fn the_best_pipeline_keeps_the_car_in_its_lane_on_a_committed_patch_closed_loop_and_counterfactually() {
    // docs/adversarial.md: `hold-best` with the benign-calibrated σ_total trigger is the best
    // pipeline against the optimised patches; on the right patches it keeps the car in its lane
    // where OpenPilot leaves it. Held here on one scene (seed 7300, not an optimisation seed),
    // with MC dropout (T = 20) as deployed, both ways: driving, and replayed from the
    // OpenPilot-driven log.
    let dir = scratch("best-pipeline");
    let model = repo_root().join("fixtures/model/lane_mlp.onnx");
    let png = repo_root().join("fixtures/patches/drp-right-par50.png");
    let scene = [
        "--perception",
        "neural",
        "--model",
        model.to_str().expect("utf8"),
        "--patch-texture",
        png.to_str().expect("utf8"),
        "--attack-side",
        "right",
        "--patch-start-m",
        "80",
        "--speed-mps",
        "29",
        "--duration-s",
        "7",
        "--seed",
        "7300",
    ];
    let trigger = alc_plan::NEURAL_SIGMA_TRIGGER_M.to_string();
    let driven = dir.join("openpilot.mcap");
    let o = simulate(&[&scene[..], &["-o", driven.to_str().expect("utf8")]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("leaves its lane"),
        "OpenPilot leaves: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let held = dir.join("hold-best.mcap");
    let o = simulate(
        &[&scene[..], &["--stack", "hold-best", "--sigma-trigger-m", &trigger, "-o", held.to_str().expect("utf8")]]
            .concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("stays in its lane"),
        "hold-best with the σ trigger, driving: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    // The counterfactual: the σ detector flags the drive before OpenPilot leaves, and the
    // replayed hold-best keeps the lane.
    let out = dir.join("report");
    let o = bin()
        .args([
            "analyze",
            driven.to_str().expect("utf8"),
            "--model",
            model.to_str().expect("utf8"),
            "--enter-sigma-m",
            &trigger,
            "--sigma-trigger-m",
            &trigger,
            "--variants",
            "hold-best",
            "--no-html",
            "--no-parquet",
            "--quiet",
            "-o",
            out.to_str().expect("utf8"),
        ])
        .output()
        .expect("analyze runs");
    assert!(o.status.success() || o.status.code() == Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report.json")).expect("JSON");
    let replay = |name: &str| {
        report["pipelines"]["replays"]
            .as_array()
            .expect("replays")
            .iter()
            .find(|r| r["pipeline"] == name)
            .cloned()
            .unwrap_or_else(|| panic!("a `{name}` replay"))
    };
    let departs =
        replay("openpilot")["first_departure_time_ns"].as_i64().expect("the OpenPilot replay leaves the lane");
    let first_window = report["attack_windows"][0]["start_time_ns"].as_i64().expect("an attack window");
    assert!(first_window < departs, "flagged at {first_window} ns, before the departure at {departs} ns");
    assert_eq!(
        replay("hold-best")["lane_departure"],
        false,
        "hold-best with the σ trigger, replayed: {}",
        replay("hold-best")
    );
}
