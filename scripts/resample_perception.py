#!/usr/bin/env python3
"""Rewrites a canonical JSON MCAP log with its lane perception resampled on another look-ahead
grid (0, STEP, 2·STEP, … up to XMAX m; linear interpolation, held beyond the last point) and
without /alc/ground_truth: the sensitivity study of docs/counterfactual.md.

Usage: .venv/bin/python scripts/resample_perception.py IN.mcap OUT.mcap STEP_M XMAX_M [--no-pose] [--no-model-std]

`--no-pose` drops /alc/pose (the analysis then dead-reckons the track, as for an OpenPilot log);
`--no-model-std` drops the lanes' model_std (σ_model unavailable, as in an OpenPilot log).
"""

import json
import sys

from mcap.reader import make_reader
from mcap.writer import Writer


def interp(xs, ys, x):
    if x <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if x <= xs[i]:
            w = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + w * (ys[i] - ys[i - 1])
    return ys[-1]


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    flags = {a for a in sys.argv[1:] if a.startswith("--")}
    unknown = flags - {"--no-pose", "--no-model-std"}
    if len(args) != 4 or unknown:
        sys.exit(__doc__)
    src, dst, step, xmax = args[0], args[1], float(args[2]), float(args[3])
    drop = {"/alc/ground_truth"} | ({"/alc/pose"} if "--no-pose" in flags else set())
    grid = [i * step for i in range(int(round(xmax / step)) + 1)]
    with open(src, "rb") as g, open(dst, "wb") as out:
        w = Writer(out)
        w.start()
        ids = {}
        for schema, channel, msg in make_reader(g).iter_messages(log_time_order=True):
            if channel.topic in drop:
                continue
            if channel.topic not in ids:
                sid = w.register_schema(name=schema.name, encoding=schema.encoding, data=schema.data)
                ids[channel.topic] = w.register_channel(topic=channel.topic, message_encoding=channel.message_encoding, schema_id=sid)
            data = msg.data
            if channel.topic == "/alc/perception":
                p = json.loads(data)
                x = p["x"]
                for k in ("left", "right", "path"):
                    if "--no-model-std" in flags:
                        p[k].pop("model_std", None)
                    for f in ("y", "std", "model_std"):
                        if p[k].get(f):
                            p[k][f] = [interp(x, p[k][f], xi) for xi in grid]
                p["x"] = grid
                data = json.dumps(p).encode()
            w.add_message(ids[channel.topic], log_time=msg.log_time, data=data, publish_time=msg.publish_time)
        w.finish()


if __name__ == "__main__":
    main()
