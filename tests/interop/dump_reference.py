#!/usr/bin/env python3
"""Decodes a log with an independent reader and dumps every message as JSON.

Usage: dump_reference.py BAG OUT.json        (rosbags: ROS 1 bags, ROS 2 bag directories)
       dump_reference.py --mcap FILE OUT.json (mcap-ros2-support: cdr channels of an MCAP file)

The field trees follow the conventions of alc-forensics so both can be compared exactly:
ROS 1 `time`/`duration` as {secs, nsecs}, ROS 2 `builtin_interfaces/Time` as {sec, nanosec},
ROS 2 `byte` as an unsigned octet (rosbags presents it as int8), float32 as the exact double.
"""

import json
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader


def convert(ts, ros1, desc, v):
    kind, detail = desc
    kind = int(kind)
    if kind == 1:
        base = detail[0]
        if base == "byte" and not ros1:
            return int(v) & 0xFF
        if isinstance(v, (np.floating, float)):
            return float(v)
        if isinstance(v, (np.integer, int, bool, np.bool_)) and not isinstance(v, (bool, np.bool_)):
            return int(v)
        if isinstance(v, (bool, np.bool_)):
            return bool(v)
        return v
    if kind == 2:
        return message(ts, ros1, detail, v)
    elem, _n = detail
    return [convert(ts, ros1, elem, e) for e in v]


def message(ts, ros1, type_name, obj):
    if type_name == "builtin_interfaces/msg/Time" or type_name == "builtin_interfaces/msg/Duration":
        return {"secs": int(obj.sec), "nsecs": int(obj.nanosec)} if ros1 else {"sec": int(obj.sec), "nanosec": int(obj.nanosec)}
    _, fields = ts.fielddefs[type_name]
    return {name: convert(ts, ros1, desc, getattr(obj, name)) for name, desc in fields}


def plain(v):
    """A dynamic mcap-ros2-support message as a JSON tree."""
    slots = getattr(v, "__slots__", None)
    if slots is not None:
        if type(v).__name__ in ("Time", "Duration") and set(slots) == {"sec", "nanosec"}:
            return {"sec": int(v.sec), "nanosec": int(v.nanosec)}
        return {k: plain(getattr(v, k)) for k in slots}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    return v


def main_mcap(path, out):
    from mcap_ros2.reader import read_ros2_messages

    msgs, topics = [], {}
    for m in read_ros2_messages(str(path)):
        t = topics.setdefault(m.channel.topic, {"type": m.schema.name, "count": 0})
        t["count"] += 1
        msgs.append({"topic": m.channel.topic, "log_time": m.log_time_ns, "value": plain(m.ros_msg)})
    out.write_text(json.dumps({"topics": topics, "messages": msgs}))


def main():
    if sys.argv[1] == "--mcap":
        return main_mcap(Path(sys.argv[2]), Path(sys.argv[3]))
    bag, out = Path(sys.argv[1]), Path(sys.argv[2])
    msgs = []
    topics = {}
    with AnyReader([bag]) as r:
        ros1 = r.is2 is False
        for c in r.connections:
            t = topics.setdefault(c.topic, {"type": c.msgtype, "count": 0})
            t["count"] += c.msgcount
        for c, t, raw in r.messages():
            obj = r.deserialize(raw, c.msgtype)
            msgs.append({"topic": c.topic, "log_time": t, "value": message(r.typestore, ros1, c.msgtype, obj)})
    out.write_text(json.dumps({"topics": topics, "messages": msgs}))


if __name__ == "__main__":
    main()
