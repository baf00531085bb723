#!/usr/bin/env python3
"""Checks an `annotated.mcap` against the log it annotates, with the third-party `mcap` reader
and the official Foxglove JSON Schemas (npm @foxglove/schemas, exported by scripts/setup.sh).

Usage: annotated_check.py INPUT.mcap ANNOTATED.mcap FOXGLOVE_SCHEMAS.json REPORT_DIR [SKIPPED_TOPIC]

Fails (exit 1, with the reason) unless:
- every input message is in the annotated file on a channel with the same topic, schema and
  encodings, byte for byte, at the same log and publish time (but those of SKIPPED_TOPIC,
  which must be absent);
- the annotated file adds exactly the channels /alc_forensics/frames, /log, /tf, /scene/ego,
  /scene/desired and /scene/world (and /image_annotations where the input has camera frames, one per frame), one
  transform per frame and one world scene;
- every channel's messages are in log-time order;
- every /alc_forensics/log, /tf and /scene message validates against the official foxglove.Log,
  FrameTransform and SceneUpdate schema, every /alc_forensics/frames message against the schema
  the file carries for it; REPORT_DIR/foxglove-layout.json shows the added topics;
- the attachments are report.json and the plots, identical to the files in REPORT_DIR, and the
  metadata records alc_forensics.attack_windows and alc_forensics.verdict are present.
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

import jsonschema
from mcap.reader import make_reader

ADDED = {"/alc_forensics/frames", "/alc_forensics/log", "/alc_forensics/tf", "/alc_forensics/scene/ego", "/alc_forensics/scene/desired", "/alc_forensics/scene/world"}


def messages(path):
    out = defaultdict(list)
    channels = {}
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            channels[channel.topic] = (schema.name if schema else "", schema.encoding if schema else "", bytes(schema.data) if schema else b"", channel.message_encoding)
            out[channel.topic]
        for schema, channel, msg in r.iter_messages(log_time_order=False):
            channels[channel.topic] = (schema.name if schema else "", schema.encoding if schema else "", bytes(schema.data) if schema else b"", channel.message_encoding)
            out[channel.topic].append((msg.log_time, msg.publish_time, bytes(msg.data)))
    return out, channels


def fail(why):
    print(why, file=sys.stderr)
    sys.exit(1)


def main():
    inp, ann, schemas_path, report_dir = (Path(a) for a in sys.argv[1:5])
    skipped = sys.argv[5] if len(sys.argv) > 5 else None
    src, src_ch = messages(inp)
    got, got_ch = messages(ann)
    camera_in = any(ch[0] in ("sensor_msgs/msg/CompressedImage", "foxglove.CompressedImage") for t, ch in src_ch.items() if t != skipped)
    want_topics = {t for t in src if t != skipped} | ADDED | ({"/alc_forensics/image_annotations"} if camera_in else set())
    if set(got) != want_topics:
        fail(f"channels: {sorted(got)} vs {sorted(want_topics)}")
    for topic, msgs in src.items():
        if topic == skipped:
            continue
        if got_ch[topic] != src_ch[topic]:
            fail(f"{topic}: channel {got_ch[topic][:2]} differs from the input's {src_ch[topic][:2]}")
        if sorted(got[topic]) != sorted(msgs):
            fail(f"{topic}: {len(got[topic])} messages, not the input's {len(msgs)} byte for byte")
    for topic, msgs in got.items():
        times = [m[0] for m in msgs]
        if times != sorted(times):
            fail(f"{topic}: messages out of log-time order")
    fox = json.load(open(schemas_path))["Log"]
    for t, _, data in got["/alc_forensics/log"]:
        v = json.loads(data)
        jsonschema.validate(v, fox)
        if v["timestamp"]["sec"] * 1_000_000_000 + v["timestamp"]["nsec"] != t:
            fail("a foxglove.Log timestamp is not its log time")
    checks = [("/alc_forensics/tf", "FrameTransform"), ("/alc_forensics/scene/ego", "SceneUpdate"), ("/alc_forensics/scene/desired", "SceneUpdate"), ("/alc_forensics/scene/world", "SceneUpdate")]
    if camera_in:
        checks.append(("/alc_forensics/image_annotations", "ImageAnnotations"))
        if len(got["/alc_forensics/image_annotations"]) != len(got["/alc_forensics/frames"]):
            fail("one image annotation per frame")
    for topic, name in checks:
        official = json.load(open(schemas_path))[name]
        for _, _, data in got[topic]:
            jsonschema.validate(json.loads(data), official)
    if len(got["/alc_forensics/tf"]) != len(got["/alc_forensics/frames"]) or len(got["/alc_forensics/scene/world"]) != 1:
        fail("one transform per frame and one world scene")
    layout = json.load(open(report_dir / "foxglove-layout.json"))
    named = json.dumps(layout)
    for topic in ["/alc_forensics/frames", "/alc_forensics/log", "/alc_forensics/scene/ego"]:
        if topic not in named:
            fail(f"the layout does not show {topic}")
    frames_schema = json.loads(got_ch["/alc_forensics/frames"][2])
    for _, _, data in got["/alc_forensics/frames"]:
        jsonschema.validate(json.loads(data), frames_schema)
    with open(ann, "rb") as f:
        r = make_reader(f)
        attachments = {a.name: bytes(a.data) for a in r.iter_attachments()}
        metadata = {m.name for m in r.iter_metadata()}
    want_att = {"report.json"} | {f"plots/{p.name}" for p in (report_dir / "plots").glob("*.png")}
    if set(attachments) != want_att:
        fail(f"attachments {sorted(attachments)} vs {sorted(want_att)}")
    for name, data in attachments.items():
        if data != (report_dir / name).read_bytes():
            fail(f"attachment {name} differs from the file")
    if not {"alc_forensics.attack_windows", "alc_forensics.verdict"} <= metadata:
        fail(f"metadata records {sorted(metadata)}")
    print(json.dumps({"channels": len(got), "frames": len(got["/alc_forensics/frames"]), "log": len(got["/alc_forensics/log"]), "attachments": len(attachments)}))


if __name__ == "__main__":
    main()
