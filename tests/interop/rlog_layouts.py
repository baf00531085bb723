#!/usr/bin/env python3
"""Writes a drive as OpenPilot's own log files, with the cereal schema and pycapnp (the C++
Cap'n Proto library), for tests/it/rlog.rs.

Usage: rlog_layouts.py CEREAL.mcap SCHEMA_DIR OUTDIR

CEREAL.mcap is a drive in `cereal_to_mcap.py`'s layout (tests/interop/openpilot_layouts.py
writes one): each of its events becomes one cereal `Event`, in log-time order, after an
`initData` naming OpenPilot 0.9.4. Fields are spelt as the June 2024 schema spells them (the
lateral plan as `lateralPlanDEPRECATED`, its `laneWidth`, `lProb`, `rProb` as `…DEPRECATED`); byte fields are decoded from
base64. Writes:
- `rlog` (uncompressed), `rlog.bz2`, `rlog.zst`: the same events;
- `route/2024-05-01--10-00-00--{0,1,2}/rlog.zst`: the same events split by log time into three
  segments (each opens with its own `initData`, as a real route's segments do);
- `cereal.mcap`: the rlog read back with pycapnp and written as `cereal_to_mcap.py` writes a
  route — `to_dict()` of each event as JSON (`logMonoTime` a string, bytes base64), one channel
  per event, topic = schema name = the event — so that it holds exactly the rlog's values;
- `truncated.rlog`: `rlog` cut inside its last third.
"""

import base64
import bz2
import json
import sys
from pathlib import Path

import capnp
import zstandard
from mcap.reader import make_reader
from mcap.writer import Writer

# The June 2024 schema keeps OpenPilot 0.8–0.9.4's lateralPlan event as `lateralPlanDEPRECATED`.
EVENT_NAMES = {"lateralPlan": "lateralPlanDEPRECATED"}
RENAMES = {"lateralPlan": {"laneWidth": "laneWidthDEPRECATED", "lProb": "lProbDEPRECATED", "rProb": "rProbDEPRECATED"}}
BYTES = {"roadCameraState": ["image"], "thumbnail": ["thumbnail"]}
VERSION = "0.9.4"
BOOT_WALL_NS = 1_714_557_600_000_000_000  # 2024-05-01 10:00:00 UTC


def read_events(path):
    with open(path, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            d = json.loads(msg.data)
            event = channel.topic
            body = d[event]
            for old, new in RENAMES.get(event, {}).items():
                if old in body:
                    body[new] = body.pop(old)
            for key in BYTES.get(event, []):
                if key in body:
                    body[key] = base64.b64decode(body[key])
            if "modelMonoTime" in body:
                body["modelMonoTime"] = int(body["modelMonoTime"])
            yield int(d["logMonoTime"]), EVENT_NAMES.get(event, event), body


def init_data(log, t, segment):
    return log.Event.new_message(
        logMonoTime=t,
        valid=True,
        initData={"version": VERSION, "gitBranch": "release3", "deviceType": "tici", "dongleId": "0123456789abcdef", "wallTimeNanos": BOOT_WALL_NS + t, "kernelVersion": f"segment {segment}"},
    )


def event(log, t, name, body):
    return log.Event.new_message(**{"logMonoTime": t, "valid": True, name: body})


def to_json(v):
    if isinstance(v, bytes):
        return base64.b64encode(v).decode()
    if isinstance(v, dict):
        return {k: to_json(x) for k, x in v.items()}
    if isinstance(v, list):
        return [to_json(x) for x in v]
    return v


def write_cereal_mcap(log, raw, path):
    """cereal_to_mcap.py's layout of an rlog: each event's to_dict() as JSON."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="rlog_layouts.py (tests, cereal_to_mcap layout)")
        channels = {}
        for ev in log.Event.read_multiple_bytes(raw):
            name = ev.which()
            d = to_json(ev.to_dict())
            t = d["logMonoTime"]
            d["logMonoTime"] = str(t)
            if name not in channels:
                schema = {"type": "object", "title": name}
                sid = w.register_schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
                channels[name] = w.register_channel(topic=name, message_encoding="json", schema_id=sid)
            w.add_message(channels[name], log_time=t, data=json.dumps(d).encode(), publish_time=t)
        w.finish()


def main():
    src, schema_dir, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    out.mkdir(parents=True, exist_ok=True)
    capnp.remove_import_hook()
    log = capnp.load(str(schema_dir / "log.capnp"), imports=[str(schema_dir)])
    evs = list(read_events(src))
    t0, t1 = evs[0][0], evs[-1][0]
    start = t0 - 1_000_000
    raw = init_data(log, start, 0).to_bytes() + b"".join(event(log, t, n, b).to_bytes() for t, n, b in evs)
    (out / "rlog").write_bytes(raw)
    (out / "rlog.bz2").write_bytes(bz2.compress(raw, 9))
    (out / "rlog.zst").write_bytes(zstandard.ZstdCompressor(level=3).compress(raw))
    cut = [t0 + (t1 - t0) * k // 3 for k in (1, 2)]
    for seg in range(3):
        lo = start if seg == 0 else cut[seg - 1]
        hi = cut[seg] if seg < 2 else t1 + 1
        part = [e for e in evs if lo <= e[0] < hi]
        data = init_data(log, start if seg == 0 else lo, seg).to_bytes() + b"".join(event(log, t, n, b).to_bytes() for t, n, b in part)
        d = out / "route" / f"2024-05-01--10-00-00--{seg}"
        d.mkdir(parents=True, exist_ok=True)
        (d / "rlog.zst").write_bytes(zstandard.ZstdCompressor(level=3).compress(data))
    write_cereal_mcap(log, raw, out / "cereal.mcap")
    (out / "truncated.rlog").write_bytes(raw[: len(raw) * 3 // 4 + 5])


if __name__ == "__main__":
    main()
