#!/usr/bin/env python3
"""Writes a ROS 2 service's event topic, as `ros2 bag record --services` records it, with the
third-party `rosbags` writer: both storages (sqlite3, mcap), the topic
`/add_two_ints/_service_event` of type `example_interfaces/srv/AddTwoInts_Event`, and the
definition rosbag2 stores for it (rosbag2_cpp's LocalMessageDefinitionSource: a separator, an
`SRV:` section with the `.srv` text, request fields `---` response fields). In the sqlite3
storage the definition is filed under the service type, as rosbag2 files it (`rosbags` files it
under the topic's type). Prints the messages written, as JSON.

Usage: service_events.py OUTDIR
"""

import json
import sqlite3
import sys
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

SERVICE = "example_interfaces/srv/AddTwoInts"
TOPIC = "/add_two_ints/_service_event"
SRV_DEFINITION = "=" * 80 + f"\nSRV: {SERVICE}\nint64 a\nint64 b\n---\nint64 sum\n"


def main():
    out = Path(sys.argv[1])
    ts = get_typestore(Stores.ROS2_JAZZY)
    # rosbags names every type pkg/msg/Name: the serialiser's types live under that spelling
    # (the CDR bytes do not depend on names); the bag names the real type.
    ser = "example_interfaces/msg/AddTwoInts"
    types = {}
    types.update(get_types_from_msg("int64 a\nint64 b\n", f"{ser}_Request"))
    types.update(get_types_from_msg("int64 sum\n", f"{ser}_Response"))
    types.update(
        get_types_from_msg(
            f"service_msgs/msg/ServiceEventInfo info\n{ser}_Request[<=1] request\n{ser}_Response[<=1] response\n",
            f"{ser}_Event",
        )
    )
    ts.register(types)
    Event = ts.types[f"{ser}_Event"]
    Info = ts.types["service_msgs/msg/ServiceEventInfo"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Req = ts.types[f"{ser}_Request"]
    Resp = ts.types[f"{ser}_Response"]
    import numpy as np

    events = []
    # Two calls, each seen as request sent / received and response sent / received.
    for call, (a, b) in enumerate([(2, 3), (-40, 1_000_000_000_000)]):
        for kind in range(4):
            t = 1_700_000_000_000_000_000 + call * 1_000_000_000 + kind * 1_000_000
            gid = np.array([(call * 16 + i) % 256 for i in range(16)], dtype=np.uint8)
            info = Info(event_type=kind, stamp=Time(sec=t // 10**9, nanosec=t % 10**9), client_gid=gid, sequence_number=call + 1)
            req = [Req(a=a, b=b)] if kind < 2 else []
            resp = [Resp(sum=a + b)] if kind >= 2 else []
            events.append((t, Event(info=info, request=req, response=resp), {"event_type": kind, "sequence_number": call + 1, "client_gid": gid.tolist(), "stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "request": [{"a": a, "b": b}] if req else [], "response": [{"sum": a + b}] if resp else []}))
    written = {}
    for storage, name in [(StoragePlugin.SQLITE3, "services-db3"), (StoragePlugin.MCAP, "services-mcap")]:
        path = out / name
        with Writer(path, version=9, storage_plugin=storage) as w:
            # The type hash of the serialiser's spelling (the reader does not check type hashes).
            conn = w.add_connection(TOPIC, f"{SERVICE}_Event", msgdef=SRV_DEFINITION, rihs01=ts.hash_rihs01(f"{ser}_Event"))
            for t, msg, _ in events:
                w.write(conn, t, ts.serialize_cdr(msg, f"{ser}_Event"))
        if storage == StoragePlugin.SQLITE3:
            db = next(path.glob("*.db3"))
            with sqlite3.connect(db) as c:
                c.execute("UPDATE message_definitions SET topic_type = ? WHERE topic_type = ?", (SERVICE, f"{SERVICE}_Event"))
        written[name] = str(path)
    print(json.dumps({"bags": written, "topic": TOPIC, "type": f"{SERVICE}_Event", "messages": [e for _, _, e in events]}))


if __name__ == "__main__":
    main()
