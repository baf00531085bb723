//! The lane network's deterministic forward pass and its vector-Jacobian product with respect to
//! the input, computed from the committed weights in Rust — what a white-box attacker needs
//! (`alc_attack`). The weights are read from the ONNX file's initializers (a minimal,
//! bounds-checked protobuf reader: ModelProto.graph → GraphProto.initializer → TensorProto
//! name, dims, float data); the graph itself is the one `scripts/train_lane_model.py` exports:
//!
//! `o = W3ᵀ·(m2 ⊙ relu(W2ᵀ·(m1 ⊙ relu(W1ᵀ·x + b1)) + b2)) + b3` with the dropout masks `m1`,
//! `m2` (ones: the deterministic row; [`LaneNet::forward_masked`]: one Monte Carlo dropout
//! sample, masks from [`crate::dropout_masks`]), `mean = o[0..3K]`, `std = (softplus(o[3K..6K]) + floor)·std_scale`,
//! `prob = sigmoid(o[6K..6K+3])`, each `[3, K]` (left, right, path) or `[3]`.
//!
//! The forward pass agrees with ONNX Runtime's to float rounding (tests/it/neural.rs); the gradient
//! agrees with finite differences of the forward pass (unit test).

use crate::PerceiveError;
use std::path::Path;

/// The network's weights (row-major `[in, out]`, as the Gemm nodes take them).
#[derive(Clone)]
pub struct LaneNet {
    pub n_in: usize,
    pub h1: usize,
    pub h2: usize,
    /// Look-ahead points per line, and their distances (metadata `alc.lookahead_m`), m.
    pub k: usize,
    pub lookahead_m: Vec<f32>,
    w1: Vec<f32>,
    b1: Vec<f32>,
    w2: Vec<f32>,
    b2: Vec<f32>,
    w3: Vec<f32>,
    b3: Vec<f32>,
    floor: f32,
    std_scale: f32,
}

impl std::fmt::Debug for LaneNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LaneNet")
            .field("n_in", &self.n_in)
            .field("h1", &self.h1)
            .field("h2", &self.h2)
            .field("k", &self.k)
            .finish_non_exhaustive()
    }
}

/// One forward pass, with what the backward pass needs.
#[derive(Debug, Clone)]
pub struct NetPass {
    x: Vec<f32>,
    /// The dropout masks `m1`, `m2`; empty: ones.
    masks: [Vec<f32>; 2],
    a1: Vec<f32>,
    a2: Vec<f32>,
    o: Vec<f32>,
    /// `[3·K]`: left, right, path, each K look-ahead points.
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    /// Left, right, path.
    pub prob: [f32; 3],
}

/// The gradient of an objective with respect to the network's outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputGrad {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub prob: [f32; 3],
}

impl OutputGrad {
    pub fn zeros(k: usize) -> Self {
        OutputGrad { mean: vec![0.0; 3 * k], std: vec![0.0; 3 * k], prob: [0.0; 3] }
    }
}

fn softplus(r: f32) -> f32 {
    // ONNX Softplus: ln(1 + e^r), stable for large |r|.
    if r > 20.0 { r } else { r.exp().ln_1p() }
}

fn sigmoid(r: f32) -> f32 {
    1.0 / (1.0 + (-r).exp())
}

impl LaneNet {
    /// Reads the weights of a lane model exported by `scripts/train_lane_model.py`.
    pub fn from_onnx(path: &Path) -> Result<LaneNet, PerceiveError> {
        let bytes = std::fs::read(path).map_err(|source| PerceiveError::ModelRead { path: path.to_owned(), source })?;
        let bad = |why: String| PerceiveError::ModelContract { path: path.to_owned(), why };
        let (tensors, meta) = onnx::read(&bytes).map_err(|why| bad(format!("cannot read its initializers: {why}")))?;
        let lookahead_m: Vec<f32> = meta
            .iter()
            .find(|(k, _)| k == "alc.lookahead_m")
            .ok_or_else(|| bad("no `alc.lookahead_m` metadata".into()))?
            .1
            .split(',')
            .map(|v| v.trim().parse::<f32>().map_err(|_| bad(format!("bad look-ahead distance `{v}`"))))
            .collect::<Result<_, _>>()?;
        let get =
            |name: &str| tensors.iter().find(|t| t.name == name).ok_or_else(|| bad(format!("no `{name}` initializer")));
        let (w1, b1, w2, b2, w3, b3) = (get("W1")?, get("b1")?, get("W2")?, get("b2")?, get("W3")?, get("b3")?);
        let dims2 = |t: &onnx::Tensor| -> Result<(usize, usize), PerceiveError> {
            match t.dims[..] {
                [a, b] if a > 0 && b > 0 && (a * b) as usize == t.data.len() => Ok((a as usize, b as usize)),
                _ => Err(bad(format!("`{}` has dims {:?} and {} values", t.name, t.dims, t.data.len()))),
            }
        };
        let ((n_in, h1), (h1b, h2), (h2b, n_out)) = (dims2(w1)?, dims2(w2)?, dims2(w3)?);
        if h1 != h1b
            || h2 != h2b
            || b1.data.len() != h1
            || b2.data.len() != h2
            || b3.data.len() != n_out
            || n_out < 3
            || (n_out - 3) % 6 != 0
        {
            return Err(bad(format!("layer shapes do not chain: {n_in}×{h1}, {h1b}×{h2}, {h2b}×{n_out}")));
        }
        if lookahead_m.len() * 6 + 3 != n_out {
            return Err(bad(format!("{} look-ahead distances for {n_out} outputs", lookahead_m.len())));
        }
        let scalar = |name: &str| -> Result<f32, PerceiveError> {
            get(name)?.data.first().copied().ok_or_else(|| bad(format!("`{name}` is empty")))
        };
        Ok(LaneNet {
            n_in,
            h1,
            h2,
            k: (n_out - 3) / 6,
            lookahead_m,
            w1: w1.data.clone(),
            b1: b1.data.clone(),
            w2: w2.data.clone(),
            b2: b2.data.clone(),
            w3: w3.data.clone(),
            b3: b3.data.clone(),
            floor: scalar("floor")?,
            std_scale: scalar("std_scale")?,
        })
    }

    fn affine(x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let n_out = b.len();
        let mut acc = b.to_vec();
        for (i, &xi) in x.iter().enumerate() {
            if xi == 0.0 {
                continue;
            }
            let row = &w[i * n_out..(i + 1) * n_out];
            for (a, &wij) in acc.iter_mut().zip(row) {
                *a += xi * wij;
            }
        }
        acc
    }

    /// The deterministic prediction (dropout masks of ones) for a preprocessed frame.
    pub fn forward(&self, x: &[f32]) -> NetPass {
        self.pass(x, [Vec::new(), Vec::new()])
    }

    /// The widths of the dropout masks `m1`, `m2` (the hidden layers).
    pub fn dropout_widths(&self) -> [usize; 2] {
        [self.h1, self.h2]
    }

    /// One Monte Carlo dropout sample: the forward pass with masks `m1`, `m2` (each
    /// `keep/(1−p)` or 0 per hidden unit, as ONNX Runtime's `mask1`, `mask2` inputs take them).
    /// `None` when a mask's width is not its layer's.
    pub fn forward_masked(&self, x: &[f32], masks: [Vec<f32>; 2]) -> Option<NetPass> {
        (masks[0].len() == self.h1 && masks[1].len() == self.h2).then(|| self.pass(x, masks))
    }

    fn pass(&self, x: &[f32], masks: [Vec<f32>; 2]) -> NetPass {
        let k = self.k;
        let apply = |v: f32, i: usize, m: &[f32]| if m.is_empty() { v.max(0.0) } else { v.max(0.0) * m[i] };
        let a1 = Self::affine(x, &self.w1, &self.b1);
        let r1: Vec<f32> = a1.iter().enumerate().map(|(i, &v)| apply(v, i, &masks[0])).collect();
        let a2 = Self::affine(&r1, &self.w2, &self.b2);
        let r2: Vec<f32> = a2.iter().enumerate().map(|(i, &v)| apply(v, i, &masks[1])).collect();
        let o = Self::affine(&r2, &self.w3, &self.b3);
        let mean = o[..3 * k].to_vec();
        let std = o[3 * k..6 * k].iter().map(|&r| (softplus(r) + self.floor) * self.std_scale).collect();
        let prob = [sigmoid(o[6 * k]), sigmoid(o[6 * k + 1]), sigmoid(o[6 * k + 2])];
        NetPass { x: x.to_vec(), masks, a1, a2, o, mean, std, prob }
    }

    /// `∂J/∂x` for an objective J whose gradient with respect to the outputs is `g` (the
    /// vector-Jacobian product of the forward pass `pass`), accumulated in f64.
    pub fn backward(&self, pass: &NetPass, g: &OutputGrad) -> Vec<f64> {
        let k = self.k;
        let n_out = self.b3.len();
        let mut d_o = vec![0.0f64; n_out];
        for i in 0..3 * k {
            d_o[i] = f64::from(g.mean[i]);
            // d std / d raw = std_scale · sigmoid(raw)
            d_o[3 * k + i] = f64::from(g.std[i]) * f64::from(self.std_scale) * f64::from(sigmoid(pass.o[3 * k + i]));
        }
        for l in 0..3 {
            let p = f64::from(pass.prob[l]);
            d_o[6 * k + l] = f64::from(g.prob[l]) * p * (1.0 - p);
        }
        // Through `w`, then (for a hidden layer) its mask and relu.
        let back = |d_out: &[f64], w: &[f32], n_in: usize, gate: Option<(&[f32], &[f32])>| -> Vec<f64> {
            let n = d_out.len();
            (0..n_in)
                .map(|i| {
                    let scale = match gate {
                        Some((a, _)) if a[i] <= 0.0 => return 0.0,
                        Some((_, m)) if !m.is_empty() => f64::from(m[i]),
                        _ => 1.0,
                    };
                    if scale == 0.0 {
                        return 0.0;
                    }
                    let row = &w[i * n..(i + 1) * n];
                    scale * row.iter().zip(d_out).map(|(&wij, &d)| f64::from(wij) * d).sum::<f64>()
                })
                .collect()
        };
        let d_a2 = back(&d_o, &self.w3, self.h2, Some((&pass.a2, &pass.masks[1])));
        let d_a1 = back(&d_a2, &self.w2, self.h1, Some((&pass.a1, &pass.masks[0])));
        let _ = &pass.x;
        back(&d_a1, &self.w1, self.n_in, None)
    }
}

/// A minimal reader of the parts of an ONNX file the weights are in.
mod onnx {
    /// A float tensor initializer.
    pub struct Tensor {
        pub name: String,
        pub dims: Vec<i64>,
        pub data: Vec<f32>,
    }

    /// A field: number, wire type, varint value, bytes.
    type Field<'a> = (u64, u8, u64, &'a [u8]);
    /// The model's metadata (key, value).
    pub type Metadata = Vec<(String, String)>;

    struct Reader<'a> {
        b: &'a [u8],
        pos: usize,
    }

    impl<'a> Reader<'a> {
        fn varint(&mut self) -> Result<u64, String> {
            let mut v = 0u64;
            for shift in (0..64).step_by(7) {
                let byte = *self.b.get(self.pos).ok_or("varint runs past the end")?;
                self.pos += 1;
                v |= u64::from(byte & 0x7f) << shift;
                if byte & 0x80 == 0 {
                    return Ok(v);
                }
            }
            Err("varint longer than 10 bytes".into())
        }

        fn bytes(&mut self, n: usize) -> Result<&'a [u8], String> {
            let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len()).ok_or("field runs past the end")?;
            let s = &self.b[self.pos..end];
            self.pos = end;
            Ok(s)
        }

        /// The next field: number, wire type and, for length-delimited fields, the bytes.
        fn field(&mut self) -> Result<Option<Field<'a>>, String> {
            if self.pos >= self.b.len() {
                return Ok(None);
            }
            let key = self.varint()?;
            let (num, wire) = (key >> 3, (key & 7) as u8);
            match wire {
                0 => Ok(Some((num, wire, self.varint()?, &[]))),
                1 => Ok(Some((num, wire, 0, self.bytes(8)?))),
                2 => {
                    let n = usize::try_from(self.varint()?).map_err(|_| "length does not fit")?;
                    Ok(Some((num, wire, 0, self.bytes(n)?)))
                }
                5 => Ok(Some((num, wire, 0, self.bytes(4)?))),
                w => Err(format!("unsupported wire type {w}")),
            }
        }
    }

    fn fields<'a>(b: &'a [u8], mut f: impl FnMut(u64, u8, u64, &'a [u8]) -> Result<(), String>) -> Result<(), String> {
        let mut r = Reader { b, pos: 0 };
        while let Some((num, wire, v, data)) = r.field()? {
            f(num, wire, v, data)?;
        }
        Ok(())
    }

    fn tensor(b: &[u8]) -> Result<Option<Tensor>, String> {
        let (mut name, mut dims, mut data_type, mut raw, mut floats) =
            (String::new(), Vec::new(), 0u64, None, Vec::new());
        fields(b, |num, wire, v, data| {
            match (num, wire) {
                (1, 0) => dims.push(v as i64),
                (1, 2) => {
                    let mut r = Reader { b: data, pos: 0 };
                    while r.pos < data.len() {
                        dims.push(r.varint()? as i64);
                    }
                }
                (2, 0) => data_type = v,
                (4, 2) => floats.extend(data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))),
                (4, 5) => floats.push(f32::from_le_bytes([data[0], data[1], data[2], data[3]])),
                (8, 2) => name = String::from_utf8_lossy(data).into_owned(),
                (9, 2) => raw = Some(data),
                _ => {}
            }
            Ok(())
        })?;
        // Only float tensors carry weights (the int64 ones are slice bounds and shapes).
        if data_type != 1 {
            return Ok(None);
        }
        let data = match raw {
            Some(r) if r.len() % 4 == 0 => {
                r.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
            }
            Some(r) => return Err(format!("`{name}` has {} raw bytes, not a multiple of 4", r.len())),
            None => floats,
        };
        Ok(Some(Tensor { name, dims, data }))
    }

    /// The float initializers of the model's graph, and its metadata properties.
    pub fn read(model: &[u8]) -> Result<(Vec<Tensor>, Metadata), String> {
        let mut graph = None;
        let mut meta = Vec::new();
        fields(model, |num, wire, _, data| {
            match (num, wire) {
                (7, 2) => graph = Some(data.to_vec()),
                (14, 2) => {
                    let (mut k, mut v) = (String::new(), String::new());
                    fields(data, |n, w, _, d| {
                        match (n, w) {
                            (1, 2) => k = String::from_utf8_lossy(d).into_owned(),
                            (2, 2) => v = String::from_utf8_lossy(d).into_owned(),
                            _ => {}
                        }
                        Ok(())
                    })?;
                    meta.push((k, v));
                }
                _ => {}
            }
            Ok(())
        })?;
        let graph = graph.ok_or("no graph")?;
        let mut out = Vec::new();
        fields(&graph, |num, wire, _, data| {
            if (num, wire) == (5, 2)
                && let Some(t) = tensor(data)?
            {
                out.push(t);
            }
            Ok(())
        })?;
        Ok((out, meta))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> LaneNet {
        LaneNet::from_onnx(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/model/lane_mlp.onnx"))
            .expect("the committed model")
    }

    #[test]
    fn the_committed_weights_read_with_the_documented_shapes() {
        let net = model();
        assert_eq!((net.n_in, net.h1, net.h2, net.k), (2400, 256, 128, 9));
        assert_eq!(net.lookahead_m, [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0]);
        let pass = net.forward(&vec![0.0; net.n_in]);
        assert!(pass.std.iter().all(|&s| s > 0.0) && pass.prob.iter().all(|&p| (0.0..=1.0).contains(&p)));
        assert!(LaneNet::from_onnx(Path::new("/nonexistent.onnx")).is_err());
    }

    #[test]
    fn brightness_preprocessing_is_the_8_bit_preprocessing_before_rounding() {
        let (w, h) = (crate::FRAME_WIDTH_PX, crate::FRAME_HEIGHT_PX);
        let pixels: Vec<u8> = (0..w * h).map(|i| ((i * 37 + i / w * 11) % 256) as u8).collect();
        let img = crate::GrayImage { width: w, height: h, pixels: pixels.clone() };
        let bright: Vec<f64> = pixels.iter().map(|&p| f64::from(p) / 255.0).collect();
        let (a, b) = (crate::preprocess(&img), crate::preprocess_brightness(w, h, &bright));
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6));
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let net = model();
        // A smooth input (a frame-like ramp with a bright stripe), and an objective that mixes
        // every kind of output.
        let x: Vec<f32> = (0..net.n_in)
            .map(|i| ((i % 80) as f32 / 80.0 - 0.5) * 0.6 + if (i % 80) / 8 == 3 { 0.3 } else { 0.0 })
            .collect();
        let weights = |k: usize| -> OutputGrad {
            let mut g = OutputGrad::zeros(k);
            for (i, v) in g.mean.iter_mut().enumerate() {
                *v = ((i * 7 % 5) as f32 - 2.0) * 0.3;
            }
            for (i, v) in g.std.iter_mut().enumerate() {
                *v = ((i * 3 % 4) as f32 - 1.5) * 0.2;
            }
            g.prob = [0.7, -0.4, 0.2];
            g
        };
        let g = weights(net.k);
        // The deterministic pass and one dropout sample (masks as the stack draws them).
        let [m1, m2] = net.dropout_widths();
        let masks = crate::dropout_masks(&[m1, m2], 0.2, 3, 5, 0);
        assert!(net.forward_masked(&x, [vec![1.0; m1 + 1], masks[1].clone()]).is_none(), "a mask of the wrong width");
        let run = |x: &[f32], dropout: bool| {
            if dropout {
                net.forward_masked(x, [masks[0].clone(), masks[1].clone()]).expect("widths")
            } else {
                net.forward(x)
            }
        };
        for dropout in [false, true] {
            let objective = |x: &[f32]| -> f64 {
                let p = run(x, dropout);
                let dot =
                    |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(&u, &v)| f64::from(u) * f64::from(v)).sum::<f64>();
                dot(&p.mean, &g.mean) + dot(&p.std, &g.std) + dot(&p.prob, &g.prob)
            };
            let pass = run(&x, dropout);
            let grad = net.backward(&pass, &g);
            let mut checked = 0;
            for i in (0..net.n_in).step_by(97) {
                let h = 1e-2f32;
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let fd = (objective(&xp) - objective(&xm)) / (2.0 * f64::from(h));
                // f32 forward passes: an absolute tolerance at the scale of the objective's rounding.
                assert!(
                    (fd - grad[i]).abs() <= 2e-3 + 0.02 * grad[i].abs(),
                    "dropout {dropout}, input {i}: analytic {} vs finite difference {fd}",
                    grad[i]
                );
                checked += 1;
            }
            assert!(checked >= 20);
            assert!(grad.iter().any(|g| g.abs() > 1e-3), "the objective depends on the input");
        }
        // A dropout sample is not the deterministic pass.
        assert_ne!(run(&x, true).mean, run(&x, false).mean);
    }
}
