"""ONNX Runtime's Python API on the lane model, for the Rust parity tests (tests/it/neural.rs).

    python lane_model.py run MODEL INPUTS.npy MASK1.npy MASK2.npy OUT.npz
        runs the model on the given preprocessed inputs and dropout masks
    python lane_model.py expect MODEL FRAMES_DIR OUT.json
        the deterministic outputs (masks of ones) on committed frames, preprocessed here in
        numpy exactly as scripts/train_lane_model.py does
"""

import json
import sys

import numpy as np
import onnxruntime as ort


def session(path):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    return ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])


def preprocess(images):
    x = images[:, 20:, :].astype(np.float32)
    n, h, w = x.shape
    x = x.reshape(n, h // 2, 2, w // 2, 2).mean(axis=(2, 4))
    return (x / 255.0 - 0.5).reshape(n, -1).astype(np.float32)


def main():
    cmd = sys.argv[1]
    s = session(sys.argv[2])
    if cmd == "run":
        x, m1, m2 = (np.load(p).astype(np.float32) for p in sys.argv[3:6])
        mean, std, prob = s.run(["mean", "std", "prob"], {"image": x, "mask1": m1, "mask2": m2})
        np.savez(sys.argv[6], mean=mean, std=std, prob=prob)
    elif cmd == "expect":
        images = np.load(f"{sys.argv[3]}/images.npy")
        x = preprocess(images)
        n = len(x)
        mean, std, prob = s.run(["mean", "std", "prob"], {"image": x, "mask1": np.ones((n, 256), np.float32), "mask2": np.ones((n, 128), np.float32)})
        json.dump({"onnxruntime": ort.__version__, "mean": mean.tolist(), "std": std.tolist(), "prob": prob.tolist()}, open(sys.argv[4], "w"))
    else:
        sys.exit(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
