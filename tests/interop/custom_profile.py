#!/usr/bin/env python3
"""Writes a drive as a (made-up) stack `lane_stack` logs it, with the third-party `rosbags` writer:
its lane perception and vehicle state in its own ROS 2 messages (fixtures/profiles/msg/*.msg,
lateral offsets and steering positive to the RIGHT), the other streams canonical. For the profile
file fixtures/profiles/lane_stack.toml.

Usage: custom_profile.py SOURCE.mcap OUTDIR

SOURCE is a canonical JSON MCAP (a simulated drive). OUTDIR gets four ROS 2 bags of the same
drive: `with-defs-db3`, `with-defs-mcap` (the writer stores every message definition, as rosbag2
does since Iron) and `no-defs-db3`, `no-defs-mcap` (definitions left empty, as older recorders
left them: the profile's `.msg` files supply them).
"""

import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from rosbags.rosbag2 import StoragePlugin, Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

ROOT = Path(__file__).resolve().parents[2]
PROFILE_MSG = ROOT / "fixtures" / "profiles" / "msg"
CANONICAL_MSG = ROOT / "schemas" / "ros2"
CANONICAL = {
    "/alc/pose": "geometry_msgs/msg/PoseStamped",
    "/alc/control": "alc_msgs/msg/LateralControl",
    "/alc/plan": "alc_msgs/msg/LanePlan",
    "/alc/ground_truth": "alc_msgs/msg/GroundTruth",
}
OWN = {"/lane_stack/lanes": "lane_stack_msgs/msg/Lanes", "/lane_stack/car": "lane_stack_msgs/msg/Car"}


def typestore():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name in ["LaneLine", "LanePerception", "VehicleState", "LateralControl", "LanePlan", "GroundTruth"]:
        types.update(get_types_from_msg((CANONICAL_MSG / "alc_msgs" / "msg" / f"{name}.msg").read_text(), f"alc_msgs/msg/{name}"))
    for name in ["Line", "Lanes", "Car"]:
        types.update(get_types_from_msg((PROFILE_MSG / f"{name}.msg").read_text(), f"lane_stack_msgs/msg/{name}"))
    ts.register(types)
    return ts


def header(ts, h):
    t = ts.types["builtin_interfaces/msg/Time"](sec=h["stamp"]["sec"], nanosec=h["stamp"]["nanosec"])
    return ts.types["std_msgs/msg/Header"](stamp=t, frame_id=h.get("frame_id", ""))


def f32s(v, sign=1.0):
    return np.array([sign * x for x in v], dtype=np.float32)


def line(ts, l):
    return ts.types["lane_stack_msgs/msg/Line"](
        offsets=f32s(l["y"], -1.0), sigma=f32s(l["std"]), confidence=np.float32(l["prob"]),
        mc_sigma=f32s(l.get("model_std", [])))


def own(ts, topic, v):
    if topic == "/alc/perception":
        return "/lane_stack/lanes", ts.types["lane_stack_msgs/msg/Lanes"](
            header=header(ts, v["header"]), seq=v["frame_id"], xs=f32s(v["x"]),
            left=line(ts, v["left"]), right=line(ts, v["right"]), centre=line(ts, v["path"]))
    return "/lane_stack/car", ts.types["lane_stack_msgs/msg/Car"](
        header=header(ts, v["header"]), speed=v["speed_mps"], accel=v["accel_mps2"], yaw_rate=v["yaw_rate_rps"],
        steer_right=-v["steering_wheel_angle_rad"], lateral_active=v["alc_engaged"])


def canonical(ts, type_name, v):
    """A canonical message object from its JSON field tree."""
    cls = ts.types[type_name]
    _, fields = ts.fielddefs[type_name]
    kwargs = {}
    for name, (kind, detail) in fields:
        x = v[name]
        kind = int(kind)
        if kind == 1:
            kwargs[name] = x
        elif kind == 2:
            if detail == "builtin_interfaces/msg/Time":
                kwargs[name] = ts.types[detail](sec=x["sec"], nanosec=x["nanosec"])
            else:
                kwargs[name] = canonical(ts, detail, x)
        else:
            (ek, ed), _n = detail
            kwargs[name] = np.array(x, dtype=np.float64 if ed[0] == "float64" else np.float32)
    return cls(**kwargs)


def main():
    src, out = Path(sys.argv[1]), Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    ts = typestore()
    messages = []
    with open(src, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            v = json.loads(message.data)
            if channel.topic in ("/alc/perception", "/alc/vehicle_state"):
                topic, msg = own(ts, channel.topic, v)
                messages.append((topic, OWN[topic], message.log_time, msg))
            elif channel.topic in CANONICAL:
                messages.append((channel.topic, CANONICAL[channel.topic], message.log_time, canonical(ts, CANONICAL[channel.topic], v)))
    topics = {**OWN, **CANONICAL}
    for defs in ("with-defs", "no-defs"):
        for storage, suffix in ((StoragePlugin.SQLITE3, "db3"), (StoragePlugin.MCAP, "mcap")):
            with Ros2Writer(out / f"{defs}-{suffix}", version=9, storage_plugin=storage) as w:
                conns = {}
                for t, ty in topics.items():
                    if defs == "with-defs":
                        conns[t] = w.add_connection(t, ty, typestore=ts)
                    else:
                        conns[t] = w.add_connection(t, ty, msgdef="", rihs01=ts.hash_rihs01(ty))
                for topic, ty, log_time, msg in messages:
                    w.write(conns[topic], log_time, ts.serialize_cdr(msg, ty))


if __name__ == "__main__":
    main()
