#!/usr/bin/env python3
"""Writes logs that are valid containers with bad content, for the bad-input tests.

Usage: bad_inputs.py OUTDIR

- unknown-encoding.mcap: a `protobuf` channel next to a valid JSON one.
- schema-mismatch.mcap: cdr channels whose ros2msg schema does not describe their bytes, one
  of a catalogue type (the built-in definition can recover it) and one of an unknown type.
- bad-values.mcap: JSON perception with a NaN token (not JSON), absurd offsets, and a vehicle
  state with an absurd speed.
"""

import json
import sys
from pathlib import Path

from mcap.writer import CompressionType, Writer
from mcap_ros2.writer import Writer as Ros2Writer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from generate import JSON_DIR, T0, ros2msg_definition  # noqa: E402


def header(ns):
    return {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": "camera"}


def perception(ns, y0=1.8, prob=0.9):
    line = lambda off: {"y": [off] * 4, "std": [0.1] * 4, "prob": prob, "model_std": []}  # noqa: E731
    return {"header": header(ns), "frame_id": 1, "x": [0.0, 1.0, 2.0, 3.0], "left": line(y0), "right": line(-1.8), "path": line(0.0)}


def unknown_encoding(path):
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start()
        pb = w.register_schema(name="acme.Lanes", encoding="protobuf", data=b"\x0a\x00")
        cp = w.register_channel(topic="/acme/lanes", message_encoding="protobuf", schema_id=pb)
        js = w.register_schema(name="alc_msgs/msg/LanePerception", encoding="jsonschema",
                               data=(JSON_DIR / "alc_msgs/msg/LanePerception.json").read_bytes())
        cj = w.register_channel(topic="/alc/perception", message_encoding="json", schema_id=js)
        for k in range(5):
            t = T0 + k * 50_000_000
            w.add_message(cp, log_time=t, publish_time=t, data=b"\x08\x01")
            w.add_message(cj, log_time=t, publish_time=t, data=json.dumps(perception(t)).encode())
        w.finish()


def schema_mismatch(path):
    with open(path, "wb") as f:
        w = Ros2Writer(f, compression=CompressionType.NONE, enable_crcs=False)
        gt_text = ros2msg_definition("alc_msgs/msg/GroundTruth")
        # VehicleState bytes under a schema that claims VehicleState but describes GroundTruth:
        # serialised with the real definition, registered with the wrong text.
        vs_real = w.register_msgdef("alc_msgs/msg/VehicleState", ros2msg_definition("alc_msgs/msg/VehicleState"))
        thing = w.register_msgdef("acme_msgs/msg/Thing", "float64 a\nfloat64 b\nfloat64 c\nfloat64 d\nfloat64 e\n")
        for k in range(3):
            t = T0 + k * 50_000_000
            msg = {"header": header(t), "speed_mps": 20.0, "accel_mps2": 0.0, "yaw_rate_rps": 0.0,
                   "steering_wheel_angle_rad": 0.0, "alc_engaged": True}
            w.write_message("/alc/vehicle_state", vs_real, msg, log_time=t)
            w.write_message("/acme/thing", thing, {"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0, "e": 5.0}, log_time=t)
        w.finish()
    # Swap the schema texts in place (same length, no CRCs to fix): the bytes stay VehicleState
    # and Thing, the schemas now describe GroundTruth and a two-field Thing.
    data = Path(path).read_bytes()
    real_vs = ros2msg_definition("alc_msgs/msg/VehicleState").encode()
    wrong_vs = gt_text.encode().ljust(len(real_vs), b"\n")[: len(real_vs)]
    real_thing = b"float64 a\nfloat64 b\nfloat64 c\nfloat64 d\nfloat64 e\n"
    wrong_thing = b"float64 a\nfloat64 b\n" + b"\n" * (len(real_thing) - len(b"float64 a\nfloat64 b\n"))
    assert data.count(real_vs) >= 1 and data.count(real_thing) >= 1
    data = data.replace(real_vs, wrong_vs).replace(real_thing, wrong_thing)
    Path(path).write_bytes(data)


def bad_values(path):
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE, enable_crcs=True)
        w.start()
        sp = w.register_schema(name="alc_msgs/msg/LanePerception", encoding="jsonschema", data=b"{}")
        cp = w.register_channel(topic="/alc/perception", message_encoding="json", schema_id=sp)
        sv = w.register_schema(name="alc_msgs/msg/VehicleState", encoding="jsonschema", data=b"{}")
        cv = w.register_channel(topic="/alc/vehicle_state", message_encoding="json", schema_id=sv)
        t = T0
        w.add_message(cp, log_time=t, publish_time=t, data=json.dumps(perception(t)).encode())
        w.add_message(cp, log_time=t + 1, publish_time=t, data=json.dumps(perception(t, y0=float("nan"))).encode())
        w.add_message(cp, log_time=t + 2, publish_time=t, data=json.dumps(perception(t, y0=5.0e7)).encode())
        w.add_message(cp, log_time=t + 3, publish_time=t, data=json.dumps(perception(t, prob=3.0)).encode())
        vs = {"header": header(t), "speed_mps": 1.0e9, "accel_mps2": 0.0, "yaw_rate_rps": 0.0,
              "steering_wheel_angle_rad": 0.0, "alc_engaged": True}
        w.add_message(cv, log_time=t + 4, publish_time=t, data=json.dumps(vs).encode())
        w.finish()


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    unknown_encoding(out / "unknown-encoding.mcap")
    schema_mismatch(out / "schema-mismatch.mcap")
    bad_values(out / "bad-values.mcap")


if __name__ == "__main__":
    main()
