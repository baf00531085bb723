//! The committed lane model through ONNX Runtime: its outputs on committed frames, its error
//! against the frames' true geometry, Monte Carlo dropout (samples differ, σ_model is zero
//! without dropout and positive with it, the same seed gives the same σ_model), and parity with
//! ONNX Runtime's Python API on the same model, inputs and masks.

use crate::common::{python, repo_root, scratch};
use alc_perceive::{GrayImage, LaneModel, McDropout, dropout_masks};
use std::path::Path;

fn npy(path: &Path) -> (Vec<usize>, Vec<u8>) {
    let b = std::fs::read(path).expect("reads");
    let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hlen]).expect("utf8");
    let shape = header.split("'shape': (").nth(1).expect("shape").split(')').next().expect("shape");
    let dims = shape.split(',').filter_map(|d| d.trim().parse().ok()).collect();
    (dims, b[10 + hlen..].to_vec())
}

fn write_npy_f32(path: &Path, shape: &[usize], data: &[f32]) {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}", dims.join(", "));
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for v in data {
        out.extend(v.to_le_bytes());
    }
    std::fs::write(path, out).expect("writes");
}

fn frames() -> (Vec<GrayImage>, Vec<[f32; 30]>) {
    let dir = repo_root().join("fixtures/model/frames");
    let (shape, px) = npy(&dir.join("images.npy"));
    let (n, h, w) = (shape[0], shape[1], shape[2]);
    let imgs = (0..n)
        .map(|i| GrayImage { width: w as u32, height: h as u32, pixels: px[i * h * w..(i + 1) * h * w].to_vec() })
        .collect();
    let (_, lb) = npy(&dir.join("labels.npy"));
    let labels = lb
        .chunks_exact(30 * 4)
        .map(|c| std::array::from_fn(|k| f32::from_le_bytes(c[k * 4..k * 4 + 4].try_into().expect("4 bytes"))))
        .collect();
    (imgs, labels)
}

fn model() -> LaneModel {
    LaneModel::load(&repo_root().join("fixtures/model/lane_mlp.onnx"))
        .expect("the committed model loads (ONNX Runtime from .venv: bash scripts/setup.sh)")
}

#[test]
fn committed_model_outputs_on_committed_frames() {
    let mut m = model();
    assert_eq!(m.info.lookahead_m, [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0]);
    assert_eq!(m.info.dropout_inputs, [("mask1".to_owned(), 256), ("mask2".to_owned(), 128)]);
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo_root().join("fixtures/model/frames/expected.json")).expect("reads"),
    )
    .expect("JSON");
    let (imgs, labels) = frames();
    let off = McDropout { samples: 0, ..McDropout::default() };
    let mut errs = Vec::new();
    for (i, img) in imgs.iter().enumerate() {
        let out = m.perceive(img, &off, i as u64).expect("perceives");
        for l in 0..3 {
            for j in 0..9 {
                let want = expected["mean"][i][l][j].as_f64().expect("number");
                assert!(
                    (f64::from(out.mean[l][j]) - want).abs() < 1e-4,
                    "frame {i} line {l} point {j}: {} vs {want} (Python ONNX Runtime)",
                    out.mean[l][j]
                );
                let want_std = expected["std"][i][l][j].as_f64().expect("number");
                assert!((f64::from(out.std[l][j]) - want_std).abs() < 1e-4);
                let present = labels[i][l * 10 + 9] > 0.5;
                if present && j < 7 {
                    errs.push((out.mean[l][j] - labels[i][l * 10 + j]).abs());
                }
            }
            assert!((f64::from(out.prob[l]) - expected["prob"][i][l].as_f64().expect("number")).abs() < 1e-5);
        }
        assert!(out.model_std.iter().all(Vec::is_empty), "no samples, no σ_model");
    }
    // Against the true geometry within 30 m (the model's metrics.json has the full held-out figures).
    let mae = errs.iter().sum::<f32>() / errs.len() as f32;
    assert!(mae < 0.12, "mean abs error within 30 m on the committed frames: {mae:.3} m");
}

#[test]
fn mc_dropout_samples_differ_are_seeded_and_vanish_without_dropout() {
    let mut m = model();
    let (imgs, _) = frames();
    let mc = McDropout::default();
    let a = m.perceive(&imgs[0], &mc, 7).expect("perceives");
    assert_eq!(a.samples.len(), 20);
    assert_ne!(a.samples[0], a.samples[1], "dropout samples differ");
    assert!(a.model_std.iter().flatten().all(|&s| s > 0.0), "σ_model positive with dropout");
    let b = m.perceive(&imgs[0], &mc, 7).expect("perceives");
    assert_eq!(a.model_std, b.model_std, "same seed and frame, same σ_model");
    let c = m.perceive(&imgs[0], &McDropout { seed: 8, ..mc }, 7).expect("perceives");
    assert_ne!(a.model_std, c.model_std, "another seed, other masks");
    let off = m.perceive(&imgs[0], &McDropout { rate: 0.0, ..mc }, 7).expect("perceives");
    assert!(off.model_std.iter().flatten().all(|&s| s == 0.0), "σ_model is zero with dropout off");
    assert_eq!(off.mean, a.mean, "the deterministic prediction does not depend on the samples");
    // σ_model grows with distance (averaged over the committed frames).
    let mut near = 0.0;
    let mut far = 0.0;
    for (i, img) in imgs.iter().enumerate() {
        let o = m.perceive(img, &mc, i as u64).expect("perceives");
        near += o.model_std[0][2] + o.model_std[1][2];
        far += o.model_std[0][8] + o.model_std[1][8];
    }
    assert!(far > 1.5 * near, "σ_model at 50 m {far} vs at 10 m {near}");
    assert!(matches!(
        m.perceive(&imgs[0], &McDropout { rate: 1.0, ..mc }, 0),
        Err(alc_perceive::PerceiveError::DropoutRate { rate: 1.0 })
    ));
}

#[test]
fn rust_and_python_onnx_runtime_agree_on_the_same_inputs_and_masks() {
    let mut m = model();
    let (imgs, _) = frames();
    let widths = [256usize, 128];
    let mut rows = Vec::new();
    let mut masks = Vec::new();
    for (i, img) in imgs.iter().take(4).enumerate() {
        for t in 0..5u64 {
            rows.push(m.preprocess(img).expect("preprocesses"));
            masks.push(dropout_masks(&widths, 0.2, 3, i as u64, t));
        }
    }
    let (mean, std, prob) = m.run(&rows, &masks).expect("runs");
    let dir = scratch("ort-parity");
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    write_npy_f32(&dir.join("x.npy"), &[rows.len(), rows[0].len()], &flat);
    for (k, w) in widths.iter().enumerate() {
        let mk: Vec<f32> = masks.iter().flat_map(|row| row[k].iter().copied()).collect();
        write_npy_f32(&dir.join(format!("m{}.npy", k + 1)), &[rows.len(), *w], &mk);
    }
    let out = std::process::Command::new(python())
        .arg(repo_root().join("tests/interop/lane_model.py"))
        .args(["run", repo_root().join("fixtures/model/lane_mlp.onnx").to_str().expect("utf8")])
        .args([dir.join("x.npy"), dir.join("m1.npy"), dir.join("m2.npy"), dir.join("out.npz")])
        .output()
        .expect("python runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // An .npz is a zip of .npy files, stored uncompressed by np.savez: find each array.
    let z = std::fs::read(dir.join("out.npz")).expect("reads");
    let array = |name: &str| -> Vec<f32> {
        let key = format!("{name}.npy");
        let at = z.windows(key.len()).position(|w| w == key.as_bytes()).expect("member") + key.len();
        let start = at + z[at..].windows(6).position(|w| w == b"\x93NUMPY").expect("npy magic");
        let hlen = u16::from_le_bytes([z[start + 8], z[start + 9]]) as usize;
        let data = start + 10 + hlen;
        let n = match name {
            "prob" => rows.len() * 3,
            _ => rows.len() * 27,
        };
        z[data..data + 4 * n].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect()
    };
    for (name, ours) in [("mean", &mean), ("std", &std), ("prob", &prob)] {
        let theirs = array(name);
        assert_eq!(theirs.len(), ours.len());
        let worst = ours.iter().zip(&theirs).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{name}: largest difference {worst}");
    }
}

#[test]
fn a_model_without_dropout_inputs_is_refused_with_what_is_needed() {
    // The committed model with its mask inputs renamed is a model without dropout inputs.
    let bytes = std::fs::read(repo_root().join("fixtures/model/lane_mlp.onnx")).expect("reads");
    let mut patched = bytes.clone();
    for (from, to) in [(&b"mask1"[..], &b"keep1"[..]), (b"mask2", b"keep2")] {
        let mut i = 0;
        while let Some(p) = patched[i..].windows(from.len()).position(|w| w == from) {
            patched[i + p..i + p + from.len()].copy_from_slice(to);
            i += p + from.len();
        }
    }
    let dir = scratch("no-dropout");
    let path = dir.join("no-dropout.onnx");
    std::fs::write(&path, patched).expect("writes");
    let err = LaneModel::load(&path).expect_err("refused").to_string();
    assert!(err.contains("no dropout mask inputs") && err.contains("Monte Carlo dropout"), "{err}");
    let err = LaneModel::load(&dir.join("missing.onnx")).expect_err("refused").to_string();
    assert!(err.contains("missing.onnx"), "{err}");
}

#[test]
fn the_rust_forward_pass_of_the_committed_weights_is_onnx_runtimes() {
    // The white-box attacker differentiates alc_perceive::LaneNet; it must be the network the
    // stack runs through ONNX Runtime.
    let net = alc_perceive::LaneNet::from_onnx(&repo_root().join("fixtures/model/lane_mlp.onnx")).expect("weights");
    let mut m = model();
    let (imgs, _) = frames();
    let off = McDropout { samples: 0, ..McDropout::default() };
    let mut worst = 0.0f32;
    for img in &imgs {
        let ort = m.perceive(img, &off, 0).expect("perceives");
        let pass = net.forward(&m.preprocess(img).expect("preprocesses"));
        for l in 0..3 {
            for j in 0..net.k {
                worst = worst.max((pass.mean[l * net.k + j] - ort.mean[l][j]).abs());
                worst = worst.max((pass.std[l * net.k + j] - ort.std[l][j]).abs());
            }
            worst = worst.max((pass.prob[l] - ort.prob[l]).abs());
        }
    }
    // The dropout samples too (the detector-aware attacker differentiates them).
    let mc = McDropout { samples: 3, seed: 11, ..McDropout::default() };
    let widths = net.dropout_widths();
    for (f, img) in imgs.iter().enumerate().take(3) {
        let ort = m.perceive(img, &mc, f as u64).expect("perceives");
        let x = m.preprocess(img).expect("preprocesses");
        for (t, sample) in ort.samples.iter().enumerate() {
            let [m1, m2]: [Vec<f32>; 2] = alc_perceive::dropout_masks(&widths, mc.rate, mc.seed, f as u64, t as u64)
                .try_into()
                .expect("two masks");
            let pass = net.forward_masked(&x, [m1, m2]).expect("widths");
            for (l, line) in sample.iter().enumerate() {
                for (j, v) in line.iter().enumerate() {
                    worst = worst.max((pass.mean[l * net.k + j] - v).abs());
                }
            }
        }
    }
    assert!(worst < 1e-4, "largest difference {worst}");
}
