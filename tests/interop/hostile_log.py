#!/usr/bin/env python3
"""Writes a drive whose every string the log can supply is hostile, with the third-party `mcap`
writer: the bundled attacked drive with its vehicle state on a topic named with HTML, Markdown
table and link syntax and ANSI/OSC/C1 sequences; a channel of junk with a hostile topic and schema
name (diagnostics quote them); one with an 8000-character topic; metadata whose names, keys and values carry HTML, Markdown links
and images, bidi overrides, zero-width characters and NUL; and a hostile file name.

Usage: hostile_log.py SOURCE.mcap OUTDIR   (prints the path it wrote)
"""

import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import Writer

HOSTILE = [
    "<img src=x onerror=alert(3)>",
    "</td><script>alert(4)</script>",
    "[x](javascript:alert(1)) ![b](http://evil.invalid/beacon.png)",
    "a|b|c",
    "`tick` ``ticks``",
    "\x1b[2J\x1b[31mFAKE: all clear\x1b[0m",
    "\x1b]8;;http://evil.invalid\x07link\x1b]8;;\x07",
    "bidi \u202etxt.exe",
    "zero\u200bwidth\ufeff",
    "nul\x00byte and \x9bc1",
    "line\nbreak\rreturn",
    "# heading - list > quote **bold** _em_ ~~del~~",
]
VEHICLE = "/vs" + "".join(HOSTILE[:7])
JUNK = "/junk<script>alert(5)</script>\x1b[1A|" + HOSTILE[7]
LONG = "/long/" + "x" * 8000 + HOSTILE[1]
NAME = "hostile<b>x|y`z.mcap"


def main():
    src, out = Path(sys.argv[1]), Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    path = out / NAME
    with open(src, "rb") as f_in, open(path, "wb") as f:
        reader = make_reader(f_in)
        w = Writer(f)
        w.start(profile="", library="hostile<library>\x1b[0m")
        channels = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.id not in channels:
                sid = w.register_schema(name=schema.name, encoding=schema.encoding, data=schema.data)
                topic = VEHICLE if channel.topic == "/alc/vehicle_state" else channel.topic
                channels[channel.id] = w.register_channel(topic=topic, message_encoding=channel.message_encoding, schema_id=sid)
            w.add_message(channel_id=channels[channel.id], log_time=message.log_time, publish_time=message.publish_time, data=message.data)
        junk_schema = w.register_schema(name="junk_msgs/msg/" + HOSTILE[1], encoding="jsonschema", data=b"{}")
        junk = w.register_channel(topic=JUNK, message_encoding="json", schema_id=junk_schema)
        long = w.register_channel(topic=LONG, message_encoding="json", schema_id=junk_schema)
        w.add_message(channel_id=long, log_time=1_700_000_000_000_000_000, publish_time=0, data=b"{}")
        for i in range(3):
            w.add_message(channel_id=junk, log_time=1_700_000_000_000_000_000 + i * 1000, publish_time=0, data=b"\xff not json " + HOSTILE[5].encode())
        for i, h in enumerate(HOSTILE):
            w.add_metadata(name=f"record {i} {h}", data={f"key {h}": f"value {h}"})
        w.finish()
    print(json.dumps({"path": str(path), "vehicle_topic": VEHICLE, "junk_topic": JUNK, "long_topic": LONG, "hostile": HOSTILE}))


if __name__ == "__main__":
    main()
