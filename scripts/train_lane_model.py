"""Trains the lane-perception network of alc-forensics and exports it as ONNX.

    python scripts/train_lane_model.py DATA_DIR OUT_DIR [--seed 1] [--epochs 40]

DATA_DIR holds train/, val/ and test/ from the renderer
(`cargo run --release -p alc_sim --example lane_dataset -- DIR N SEED`, see
scripts/train-lane-model.sh, which runs everything). Pure numpy (CPU, deterministic for a
seed, a couple of minutes): a multilayer perceptron on the down-scaled road part of the frame,

    input  2400 = rows 20..80 of the 160x80 grey frame, 2x2 mean-pooled to 30x80, v/255 - 0.5
    hidden 256 ReLU -> dropout -> 128 ReLU -> dropout
    output per line (left, right, path): the mean lateral offset at 9 look-ahead distances
           (0 m, below the camera's view, included: OpenPilot's fit pins its constant term there),
           a per-point std (softplus + 0.02, trained with the Gaussian negative log-likelihood:
           the data uncertainty) and a line probability (sigmoid, binary cross-entropy).

Dropout (rate 0.2) is applied through explicit mask inputs `mask1` [B,256] and `mask2`
[B,128] that multiply the hidden activations: a mask of ones is inference without dropout; a
Bernoulli(1-p)/(1-p) mask per batch row is one Monte Carlo dropout sample, so T samples run as
one batch and any caller (Rust through ONNX Runtime, or Python) reproduces them exactly from
the same masks.

Writes OUT_DIR/lane_mlp.onnx (IR 8, opset 17), OUT_DIR/metrics.json (held-out error per
distance band, calibration of the predicted std) and OUT_DIR/lane_model.json (the
preprocessing contract the Rust side reads).
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

LOOKAHEAD_M = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0]
K = len(LOOKAHEAD_M)
LINES = ["left", "right", "path"]
CROP_TOP = 20
POOL = 2
H1, H2 = 256, 128
STD_FLOOR = 0.02
DROPOUT = 0.2


def preprocess(images: np.ndarray) -> np.ndarray:
    """uint8 [N,80,160] -> float32 [N,2400], the contract in lane_model.json."""
    x = images[:, CROP_TOP:, :].astype(np.float32)
    n, h, w = x.shape
    x = x.reshape(n, h // POOL, POOL, w // POOL, POOL).mean(axis=(2, 4))
    return (x / 255.0 - 0.5).reshape(n, -1).astype(np.float32)


def load(d: Path):
    return preprocess(np.load(d / "images.npy")), np.load(d / "labels.npy").astype(np.float32)


def softplus(r):
    return np.logaddexp(0.0, r)


def sigmoid(r):
    return 1.0 / (1.0 + np.exp(-r))


class Mlp:
    def __init__(self, n_in, rng):
        self.p = {
            "W1": (rng.standard_normal((n_in, H1)) * np.sqrt(2.0 / n_in)).astype(np.float32),
            "b1": np.zeros(H1, np.float32),
            "W2": (rng.standard_normal((H1, H2)) * np.sqrt(2.0 / H1)).astype(np.float32),
            "b2": np.zeros(H2, np.float32),
            "W3": (rng.standard_normal((H2, 3 * K * 2 + 3)) * np.sqrt(1.0 / H2)).astype(np.float32),
            "b3": np.zeros(3 * K * 2 + 3, np.float32),
        }
        # Start with std about 1 m and probs about 0.9.
        self.p["b3"][3 * K : 6 * K] = 0.45
        self.p["b3"][6 * K :] = 2.0
        self.std_scale = 1.0
        self.m = {k: np.zeros_like(v) for k, v in self.p.items()}
        self.v = {k: np.zeros_like(v) for k, v in self.p.items()}
        self.t = 0

    def forward(self, x, m1, m2):
        p = self.p
        a1 = x @ p["W1"] + p["b1"]
        r1 = np.maximum(a1, 0.0)
        d1 = r1 * m1
        a2 = d1 @ p["W2"] + p["b2"]
        r2 = np.maximum(a2, 0.0)
        d2 = r2 * m2
        o = d2 @ p["W3"] + p["b3"]
        return o, (x, a1, d1, m1, a2, d2, m2)

    def backward(self, do, cache):
        x, a1, d1, m1, a2, d2, m2 = cache
        p = self.p
        g = {"W3": d2.T @ do, "b3": do.sum(0)}
        dd2 = do @ p["W3"].T
        da2 = dd2 * m2 * (a2 > 0)
        g["W2"] = d1.T @ da2
        g["b2"] = da2.sum(0)
        dd1 = da2 @ p["W2"].T
        da1 = dd1 * m1 * (a1 > 0)
        g["W1"] = x.T @ da1
        g["b1"] = da1.sum(0)
        return g

    def adam(self, g, lr, wd=1e-5, b1=0.9, b2=0.999, eps=1e-8):
        self.t += 1
        for k in self.p:
            gk = g[k] + (wd * self.p[k] if k.startswith("W") else 0.0)
            self.m[k] = b1 * self.m[k] + (1 - b1) * gk
            self.v[k] = b2 * self.v[k] + (1 - b2) * gk * gk
            mh = self.m[k] / (1 - b1**self.t)
            vh = self.v[k] / (1 - b2**self.t)
            self.p[k] -= (lr * mh / (np.sqrt(vh) + eps)).astype(np.float32)


def split(o):
    mean = o[:, : 3 * K].reshape(-1, 3, K)
    raw = o[:, 3 * K : 6 * K].reshape(-1, 3, K)
    logit = o[:, 6 * K :]
    return mean, raw, logit


def targets(labels):
    lab = labels.reshape(-1, 3, K + 1)
    return lab[:, :, :K], lab[:, :, K]


def loss_and_grad(o, labels, mse_weight):
    mean, raw, logit = split(o)
    y, present = targets(labels)
    std = softplus(raw) + STD_FLOOR
    w = present[:, :, None] * np.ones((1, 1, K), np.float32)
    w[:, 2, :] = 1.0  # the path is always there
    n = max(w.sum(), 1.0)
    err = mean - y
    nll = 0.5 * (err / std) ** 2 + np.log(std)
    prob = sigmoid(logit)
    bce = -(present * np.log(prob + 1e-7) + (1 - present) * np.log(1 - prob + 1e-7))
    loss = (w * nll).sum() / n + mse_weight * (w * err**2).sum() / n + bce.mean()
    d_mean = w * (err / std**2 + 2 * mse_weight * err) / n
    d_std = w * (1.0 / std - err**2 / std**3) / n
    d_raw = d_std * sigmoid(raw)
    d_logit = (prob - present) / present.size
    do = np.concatenate([d_mean.reshape(len(o), -1), d_raw.reshape(len(o), -1), d_logit], axis=1).astype(np.float32)
    return loss, do


def masks(rng, n, rate):
    keep = 1.0 - rate
    return (rng.random((n, H1)) < keep).astype(np.float32) / keep, (rng.random((n, H2)) < keep).astype(np.float32) / keep


def predict(model, x, mc=0, rate=DROPOUT, rng=None):
    ones1, ones2 = np.ones((len(x), H1), np.float32), np.ones((len(x), H2), np.float32)
    o, _ = model.forward(x, ones1, ones2)
    mean, raw, logit = split(o)
    out = {"mean": mean, "std": (softplus(raw) + STD_FLOOR) * model.std_scale, "prob": sigmoid(logit)}
    if mc:
        means = []
        for _ in range(mc):
            m1, m2 = masks(rng, len(x), rate)
            oo, _ = model.forward(x, m1, m2)
            means.append(split(oo)[0])
        out["mc_std"] = np.std(np.stack(means), axis=0, ddof=1)
    return out


def evaluate(model, x, labels, rng):
    pred = predict(model, x, mc=20, rng=rng)
    y, present = targets(labels)
    err = np.abs(pred["mean"] - y)
    total = np.sqrt(pred["std"] ** 2 + pred["mc_std"] ** 2)
    mask = present[:, :, None] * np.ones((1, 1, K))
    mask[:, 2, :] = 1.0
    bands = []
    for j, d in enumerate(LOOKAHEAD_M):
        m = mask[:, :, j] > 0
        e = err[:, :, j][m]
        s = pred["std"][:, :, j][m]
        t = total[:, :, j][m]
        bands.append(
            {
                "distance_m": d,
                "mean_abs_error_m": float(e.mean()),
                "p95_abs_error_m": float(np.percentile(e, 95)),
                "mean_sigma_data_m": float(s.mean()),
                "mean_sigma_model_m": float(pred["mc_std"][:, :, j][m].mean()),
                "within_1_sigma_data": float((e <= s).mean()),
                "within_2_sigma_data": float((e <= 2 * s).mean()),
                "within_1_sigma_total": float((e <= t).mean()),
                "within_2_sigma_total": float((e <= 2 * t).mean()),
            }
        )
    m = mask > 0
    e_all, s_all = err[m], pred["std"][m]
    prob_acc = float(((pred["prob"][:, :2] > 0.5) == (present[:, :2] > 0.5)).mean())
    return {
        "samples": int(len(x)),
        "mean_abs_error_m": float(e_all.mean()),
        "within_1_sigma_data": float((e_all <= s_all).mean()),
        "within_2_sigma_data": float((e_all <= 2 * s_all).mean()),
        "line_presence_accuracy": prob_acc,
        "per_distance": bands,
    }


def export(model, path: Path):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    p = model.p
    inits = [numpy_helper.from_array(p[k], k) for k in ["W1", "b1", "W2", "b2", "W3", "b3"]]
    consts = {
        "s0": np.array([0], np.int64),
        "s_std": np.array([3 * K], np.int64),
        "s_prob": np.array([6 * K], np.int64),
        "s_end": np.array([6 * K + 3], np.int64),
        "ax1": np.array([1], np.int64),
        "shape": np.array([-1, 3, K], np.int64),
        "floor": np.array(STD_FLOOR, np.float32),
        "std_scale": np.array(model.std_scale, np.float32),
    }
    inits += [numpy_helper.from_array(v, k) for k, v in consts.items()]
    nodes = [
        helper.make_node("Gemm", ["image", "W1", "b1"], ["a1"]),
        helper.make_node("Relu", ["a1"], ["r1"]),
        helper.make_node("Mul", ["r1", "mask1"], ["d1"], name="dropout1"),
        helper.make_node("Gemm", ["d1", "W2", "b2"], ["a2"]),
        helper.make_node("Relu", ["a2"], ["r2"]),
        helper.make_node("Mul", ["r2", "mask2"], ["d2"], name="dropout2"),
        helper.make_node("Gemm", ["d2", "W3", "b3"], ["o"]),
        helper.make_node("Slice", ["o", "s0", "s_std", "ax1"], ["mean_flat"]),
        helper.make_node("Reshape", ["mean_flat", "shape"], ["mean"]),
        helper.make_node("Slice", ["o", "s_std", "s_prob", "ax1"], ["raw_flat"]),
        helper.make_node("Softplus", ["raw_flat"], ["sp"]),
        helper.make_node("Add", ["sp", "floor"], ["std_raw"]),
        helper.make_node("Mul", ["std_raw", "std_scale"], ["std_flat"]),
        helper.make_node("Reshape", ["std_flat", "shape"], ["std"]),
        helper.make_node("Slice", ["o", "s_prob", "s_end", "ax1"], ["logit"]),
        helper.make_node("Sigmoid", ["logit"], ["prob"]),
    ]
    n_in = p["W1"].shape[0]
    graph = helper.make_graph(
        nodes,
        "alc_lane_mlp",
        [
            helper.make_tensor_value_info("image", TensorProto.FLOAT, ["batch", n_in]),
            helper.make_tensor_value_info("mask1", TensorProto.FLOAT, ["batch", H1]),
            helper.make_tensor_value_info("mask2", TensorProto.FLOAT, ["batch", H2]),
        ],
        [
            helper.make_tensor_value_info("mean", TensorProto.FLOAT, ["batch", 3, K]),
            helper.make_tensor_value_info("std", TensorProto.FLOAT, ["batch", 3, K]),
            helper.make_tensor_value_info("prob", TensorProto.FLOAT, ["batch", 3]),
        ],
        inits,
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="alc-forensics scripts/train_lane_model.py")
    m.ir_version = 8
    meta = {
        "alc.lookahead_m": ",".join(str(d) for d in LOOKAHEAD_M),
        "alc.lines": ",".join(LINES),
        "alc.dropout_inputs": "mask1,mask2",
        "alc.dropout_rate_trained": str(DROPOUT),
        "alc.input": f"grey 160x80, rows {CROP_TOP}..80, {POOL}x{POOL} mean pool, v/255-0.5",
    }
    for k, v in meta.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(m)
    onnx.save(m, str(path))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=40)
    args = ap.parse_args()
    data, out = Path(args.data), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    xtr, ytr = load(data / "train")
    xva, yva = load(data / "val")
    xte, yte = load(data / "test")
    model = Mlp(xtr.shape[1], rng)
    started = time.time()
    batch = 256
    history = []
    best = (np.inf, None)
    for epoch in range(args.epochs):
        order = rng.permutation(len(xtr))
        lr = 1e-3 if epoch < args.epochs * 0.6 else 3e-4 if epoch < args.epochs * 0.85 else 1e-4
        # A little squared error early keeps the means moving while the stds are large.
        mse_weight = 0.5 if epoch < 5 else 0.0
        total = 0.0
        for i in range(0, len(order), batch):
            idx = order[i : i + batch]
            m1, m2 = masks(rng, len(idx), DROPOUT)
            o, cache = model.forward(xtr[idx], m1, m2)
            loss, do = loss_and_grad(o, ytr[idx], mse_weight)
            g = model.backward(do, cache)
            norm = np.sqrt(sum(float((v * v).sum()) for v in g.values()))
            if norm > 5.0:
                g = {k: v * (5.0 / norm) for k, v in g.items()}
            model.adam(g, lr)
            total += loss * len(idx)
        o, _ = model.forward(xva, np.ones((len(xva), H1), np.float32), np.ones((len(xva), H2), np.float32))
        val, _ = loss_and_grad(o, yva, 0.0)
        history.append({"epoch": epoch, "train_loss": float(total / len(xtr)), "val_nll": float(val)})
        print(f"epoch {epoch:3d}  train {total / len(xtr):8.4f}  val {val:8.4f}", flush=True)
        if val < best[0]:
            best = (val, {k: v.copy() for k, v in model.p.items()})
    model.p = best[1]
    # Calibrate the std: trained under dropout, the network overstates the error of its
    # dropout-free prediction. One scale, fitted on the validation set, makes the normalised
    # errors unit-variance there (the test set then checks it).
    pv = predict(model, xva)
    yv, pres = targets(yva)
    mv = pres[:, :, None] * np.ones((1, 1, K))
    mv[:, 2, :] = 1.0
    z = ((pv["mean"] - yv) / pv["std"])[mv > 0]
    model.std_scale = float(np.sqrt(np.mean(z**2)))
    print(f"std scale from the validation set: {model.std_scale:.4f}", flush=True)
    seconds = time.time() - started
    metrics = {
        "seed": args.seed,
        "epochs": args.epochs,
        "train_samples": int(len(xtr)),
        "val_samples": int(len(xva)),
        "training_seconds": round(seconds, 1),
        "best_val_nll": float(best[0]),
        "dropout_rate": DROPOUT,
        "std_scale": model.std_scale,
        "mc_samples": 20,
        "sigma_model_variance": "sample variance of the T predicted means (divides by T-1)",
        "test": evaluate(model, xte, yte, np.random.default_rng(args.seed + 1)),
        "history": history,
    }
    export(model, out / "lane_mlp.onnx")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    contract = {
        "model": "lane_mlp.onnx",
        "camera": {"width_px": 160, "height_px": 80},
        "crop_top_rows": CROP_TOP,
        "pool": POOL,
        "normalise": "v/255 - 0.5",
        "lookahead_m": LOOKAHEAD_M,
        "lines": LINES,
        "dropout_inputs": {"mask1": H1, "mask2": H2},
        "dropout_rate_trained": DROPOUT,
        "std_floor_m": STD_FLOOR,
        "std_scale": model.std_scale,
    }
    (out / "lane_model.json").write_text(json.dumps(contract, indent=2) + "\n")
    print(json.dumps(metrics["test"], indent=2))


if __name__ == "__main__":
    main()
