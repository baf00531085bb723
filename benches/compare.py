#!/usr/bin/env python3
"""Side-by-side benchmark: `alc-forensics analyze` against the numpy reference pipeline.

One run measures everything on the same machine (so the ratios are the figures to quote):
whole-process wall time and peak RSS, medians of --repeat runs, of

  - the reference (benches/reference_pipeline.py), all outputs and analysis only;
  - `analyze` with OpenPilot + the paper's replay, all outputs and outputs off, 1 and N threads;
  - `analyze` with all nine replays, outputs off, 1 and N threads;
  - `analyze --model` (image re-perception, T = 20) of a 20 s rendered drive, all nine and two
    replays, all outputs, 1 and N threads (frames/s end to end);

on a 60 s, 20 Hz attacked drive it generates with `alc-forensics simulate` (not committed).

    python3 benches/compare.py [--bin target/release/alc-forensics] [--repeat 3] [--json OUT]
"""
import argparse
import json
import os
import statistics
import sys
import tempfile

from child import ROOT, default_bin, run


def median_of(cmd, repeat):
    runs = [run(cmd) for _ in range(repeat)]
    return statistics.median(w for w, _ in runs), max(m for _, m in runs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default=default_bin())
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="alc-bench-")
    log = os.path.join(tmp, "drive-60s.mcap")
    run([args.bin, "simulate", "--duration-s", "60", "--attack", "drp", "--patch-start-m", "800", "--seed", "7", "-o", log])
    out = os.path.join(tmp, "out")
    off = ["--no-plots", "--no-html", "--no-parquet", "--no-annotated-mcap"]
    rows = {}
    ref = [sys.executable, os.path.join(ROOT, "benches", "reference_pipeline.py"), log, "-o", os.path.join(tmp, "ref")]
    rows["reference, all outputs"] = median_of(ref, args.repeat)
    rows["reference, analysis only"] = median_of(ref + ["--no-outputs"], args.repeat)
    for n in sorted({1, args.threads}):
        base = [args.bin, "analyze", log, "-o", out, "--quiet", "--threads", str(n)]
        rows[f"ours, 2 replays, all outputs, {n} thr"] = median_of(base + ["--variants", "none"], args.repeat)
        rows[f"ours, 2 replays, outputs off, {n} thr"] = median_of(base + ["--variants", "none"] + off, args.repeat)
        rows[f"ours, 9 replays, outputs off, {n} thr"] = median_of(base + ["--variants", "all"] + off, args.repeat)
    # analyze --model: a 20 s rendered drive (400 frames), image re-perception, all pipelines.
    model = os.path.join(ROOT, "fixtures", "model", "lane_mlp.onnx")
    neural = os.path.join(tmp, "neural-20s.mcap")
    run([args.bin, "simulate", "--duration-s", "20", "--camera", "--perception", "neural", "--model", model, "--attack", "drp", "--patch-start-m", "250", "--seed", "7", "-o", neural])
    for n in sorted({1, args.threads}):
        base = [args.bin, "analyze", neural, "--model", model, "-o", out, "--quiet", "--threads", str(n)]
        rows[f"ours, --model, 9 replays, all outputs, {n} thr"] = median_of(base, args.repeat)
        rows[f"ours, --model, 2 replays, all outputs, {n} thr"] = median_of(base + ["--variants", "none"], args.repeat)
    width = max(map(len, rows))
    print(f"{'run':{width}}  wall (median of {args.repeat})  peak RSS")
    for k, (w, m) in rows.items():
        print(f"{k:{width}}  {w:8.3f} s              {m:6.1f} MB")
    n = args.threads
    ref_all, ref_core = rows["reference, all outputs"][0], rows["reference, analysis only"][0]
    ratios = {
        f"reference / ours, all outputs, {n} thr": ref_all / rows[f"ours, 2 replays, all outputs, {n} thr"][0],
        "reference / ours, all outputs, 1 thr": ref_all / rows["ours, 2 replays, all outputs, 1 thr"][0],
        f"reference / ours, analysis only, {n} thr": ref_core / rows[f"ours, 2 replays, outputs off, {n} thr"][0],
        f"9 replays / 2 replays, outputs off, {n} thr": rows[f"ours, 9 replays, outputs off, {n} thr"][0] / rows[f"ours, 2 replays, outputs off, {n} thr"][0],
        "9 replays / 2 replays, outputs off, 1 thr": rows["ours, 9 replays, outputs off, 1 thr"][0] / rows["ours, 2 replays, outputs off, 1 thr"][0],
    }
    for k in (f"ours, --model, 9 replays, all outputs, {n} thr", "ours, --model, 9 replays, all outputs, 1 thr", f"ours, --model, 2 replays, all outputs, {n} thr"):
        ratios[f"{k}: frames/s"] = 400.0 / rows[k][0]
    if n > 1:
        ratios[f"speed-up {n} thr vs 1, 2 replays, all outputs"] = rows["ours, 2 replays, all outputs, 1 thr"][0] / rows[f"ours, 2 replays, all outputs, {n} thr"][0]
        ratios[f"speed-up {n} thr vs 1, 9 replays"] = rows["ours, 9 replays, outputs off, 1 thr"][0] / rows[f"ours, 9 replays, outputs off, {n} thr"][0]
    for k, v in ratios.items():
        print(f"{k}: {v:.0f}" if k.endswith("frames/s") else f"{k}: {v:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": {k: {"wall_s": w, "peak_rss_mb": m} for k, (w, m) in rows.items()}, "ratios": ratios, "cpu": os.cpu_count()}, f, indent=2)


if __name__ == "__main__":
    main()
