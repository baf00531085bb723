#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets (fuzz/corpus/<target>/), small by design.

Usage: .venv/bin/python fuzz/make_seeds.py ALC_FORENSICS_BINARY

Seeds come from a short simulated drive (our writer; JPEG camera frames), its OpenPilot
layouts (tests/interop/openpilot_layouts.py, the third-party `mcap` writer) and the interop
writers of tests/interop/generate.py (`mcap`, `mcap-ros2-support`, `rosbags`: ROS 1 bags with
none/bz2/lz4 chunks, a rosbag2 sqlite3 bag), each cut to a few messages per channel so that
every seed stays a few KiB and the fuzzer spends its executions on structure, not bulk.
"""

import json
import shutil
import sqlite3
import struct
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "interop"))

import generate  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer as McapWriter  # noqa: E402
from rosbags.rosbag1 import Writer as Ros1Writer  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

CORPUS = ROOT / "fuzz" / "corpus"


def put(target, name, data):
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())


def read_mcap(path, per_channel):
    """The first `per_channel` messages of every channel, with schema and channel."""
    out, seen = [], {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if seen.get(channel.id, 0) >= per_channel:
                continue
            seen[channel.id] = seen.get(channel.id, 0) + 1
            out.append((schema, channel, message))
    return out


def write_mcap(path, msgs, compression, chunked=True, skip_images=True, full_schemas=False):
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=2048, compression=compression, use_chunking=chunked)
        w.start(profile="", library="fuzz/make_seeds.py")
        schemas, channels = {}, {}
        for schema, channel, message in msgs:
            if skip_images and len(message.data) > 4096:
                continue
            if schema is not None and schema.id not in schemas:
                # JSON channels do not use their schema to decode: a stub keeps the seed small.
                data = schema.data if full_schemas or schema.encoding != "jsonschema" else b"{}"
                schemas[schema.id] = w.register_schema(name=schema.name, encoding=schema.encoding, data=data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(topic=channel.topic, message_encoding=channel.message_encoding,
                                                          schema_id=schemas.get(schema.id, 0) if schema else 0)
            w.add_message(channel_id=channels[channel.id], log_time=message.log_time,
                          publish_time=message.publish_time, sequence=message.sequence, data=message.data)
        w.add_metadata("seed", {"k": "v"})
        w.finish()


def png(width, height, color_type, rows):
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    raw = b"".join(b"\x00" + r for r in rows)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, color_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def rlog_seeds(tmp):
    import bz2

    import zstandard

    op = tmp / "op"
    if not (op / "cereal.mcap").exists():
        raise SystemExit("rlog seeds need the OpenPilot layouts in " + str(op))
    subprocess.run([sys.executable, str(ROOT / "tests" / "interop" / "rlog_layouts.py"), str(op), str(ROOT.parent / "shared" / "data" / "cereal"), str(tmp / "rlog")], check=True)
    raw = (tmp / "rlog" / "rlog").read_bytes()
    # The first 8 events: initData, then carState, modelV2 and the lateral plan, in turn.
    out, at = b"", 0
    for _ in range(8):
        segments = struct.unpack_from("<I", raw, at)[0] + 1
        sizes = struct.unpack_from(f"<{segments}I", raw, at + 4)
        end = at + ((1 + segments) * 4 + 7) // 8 * 8 + 8 * sum(sizes)
        out += raw[at:end]
        at = end
    put("rlog", "events.rlog", out)
    put("rlog", "events.rlog.bz2", bz2.compress(out, 9))
    put("rlog", "events.rlog.zst", zstandard.ZstdCompressor(level=3).compress(out))


def main():
    binary = sys.argv[1]
    if CORPUS.exists():
        shutil.rmtree(CORPUS)
    tmp = Path(tempfile.mkdtemp())
    sim = tmp / "sim.mcap"
    subprocess.run([binary, "simulate", "--duration-s", "1", "--camera", "-o", str(sim)], check=True, stdout=subprocess.DEVNULL)
    subprocess.run([sys.executable, str(ROOT / "tests" / "interop" / "openpilot_layouts.py"), str(sim), str(tmp / "op")], check=True)

    # MCAP: canonical JSON (zstd, lz4, none, unchunked), the cereal layout, the cdr interop file.
    canonical = read_mcap(sim, 1)
    write_mcap(tmp / "a.mcap", canonical, CompressionType.ZSTD, full_schemas=True)
    put("mcap", "canonical-zstd.mcap", (tmp / "a.mcap").read_bytes())
    write_mcap(tmp / "b.mcap", canonical, CompressionType.LZ4)
    put("mcap", "canonical-lz4.mcap", (tmp / "b.mcap").read_bytes())
    write_mcap(tmp / "c.mcap", canonical[:6], CompressionType.NONE)
    put("mcap", "canonical-none.mcap", (tmp / "c.mcap").read_bytes())
    write_mcap(tmp / "d.mcap", canonical[:6], CompressionType.NONE, chunked=False)
    put("mcap", "canonical-unchunked.mcap", (tmp / "d.mcap").read_bytes())
    cereal = read_mcap(tmp / "op" / "cereal.mcap", 1)
    write_mcap(tmp / "e.mcap", cereal, CompressionType.ZSTD)
    put("mcap", "cereal-zstd.mcap", (tmp / "e.mcap").read_bytes())
    image_msgs = [m for m in canonical if m[1].topic.endswith("image")][:1]
    write_mcap(tmp / "f.mcap", image_msgs, CompressionType.NONE, skip_images=False)
    put("mcap", "camera-frame.mcap", (tmp / "f.mcap").read_bytes())

    # OpenPilot rlogs: the cereal layout as rlog events (pycapnp, tests/interop/rlog_layouts.py),
    # a few events, uncompressed, bzip2 and zstd.
    rlog_seeds(tmp)

    # JSON messages: every canonical type and every cereal event, once.
    for schema, channel, message in canonical + cereal:
        if len(message.data) <= 16384 and channel.message_encoding == "json":
            put("json_profile", channel.topic.strip("/").replace("/", "-") + ".json", message.data)

    # Camera frames: the sim's JPEG (format hint byte 0 = "jpeg"), tiny PNGs (1 = "png").
    for schema, channel, message in image_msgs:
        # The CDR CompressedImage ends with its JPEG (then at most 3 bytes of padding).
        data = bytes(message.data)
        jpeg = data[data.index(b"\xff\xd8"):data.rindex(b"\xff\xd9") + 2]
        put("image", "sim-frame.jpg", b"\x00" + jpeg)
    put("image", "grey-8x4.png", b"\x01" + png(8, 4, 0, [bytes(range(i, i + 8)) for i in range(4)]))
    put("image", "rgb-4x2.png", b"\x02" + png(4, 2, 2, [bytes(12), bytes(range(12))]))

    # Interop writers: a few messages of each canonical topic.
    messages = generate.make_messages()
    few, per = [], {}
    for m in messages:
        if per.get(m[0], 0) < 1:
            per[m[0]] = per.get(m[0], 0) + 1
            few.append(m)
    for comp in (None, Ros1Writer.CompressionFormat.BZ2, Ros1Writer.CompressionFormat.LZ4):
        name = f"interop-{comp.name.lower() if comp else 'none'}.bag"
        generate.write_ros1(tmp / name, few, comp)
        put("ros1_bag", name, (tmp / name).read_bytes())
    generate.write_ros2(tmp / "ros2", few, StoragePlugin.SQLITE3)
    # Minimal storage files: with a message definition table (newer rosbag2) and without.
    for name, defs in (("minimal.db3", True), ("minimal-old.db3", False)):
        con = sqlite3.connect(tmp / name)
        con.executescript("""
            PRAGMA page_size = 512;
            CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
            CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
            INSERT INTO topics VALUES(1, '/chatter', 'std_msgs/msg/String', 'cdr', '');
            INSERT INTO topics VALUES(2, '/twist', 'geometry_msgs/msg/Twist', 'cdr', '');
        """)
        if defs:
            con.executescript("""
                CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, type_description_hash TEXT NOT NULL);
                INSERT INTO message_definitions VALUES(1, 'std_msgs/msg/String', 'ros2msg', 'string data', '');
            """)
        for i in range(3):
            con.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES(1, ?, ?)", (1_000_000_000 + i, b"\x00\x01\x00\x00\x06\x00\x00\x00hello\x00"))
        con.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES(2, ?, ?)", (1_000_000_100, b"\x00\x01\x00\x00" + bytes(48)))
        con.commit()
        con.close()
        put("db3", name, (tmp / name).read_bytes())
    meta = (tmp / "ros2" / "metadata.yaml").read_text().replace("ros2.db3", "bag_0.db3")
    put("rosbag2_metadata", "interop.yaml", meta)
    put("rosbag2_metadata", "compressed-message.yaml", meta.replace("compression_format: ''", "compression_format: zstd").replace("compression_mode: ''", "compression_mode: MESSAGE"))
    generate.write_cdr_mcap(tmp / "cdr.mcap", few)
    put("mcap", "interop-cdr-lz4.mcap", (tmp / "cdr.mcap").read_bytes())

    # Layouts and wire bytes: `type \n definition \0 message`.
    for dialect, store, target in ((2, Stores.ROS2_HUMBLE, "cdr"), (1, Stores.ROS1_NOETIC, "ros1_wire")):
        ts = get_typestore(store)
        generate.register_custom(ts)
        for topic, _log, value in few:
            ty = generate.TOPICS[topic]
            msg = generate.to_rosbags(ts, ty, value)
            text, _md5 = ts.generate_msgdef(ty, ros_version=dialect)
            wire = ts.serialize_cdr(msg, ty) if dialect == 2 else ts.serialize_ros1(msg, ty)
            name = ty.split("/")[-1]
            put(target, f"{name}.bin", ty.encode() + b"\n" + text.encode() + b"\0" + bytes(wire))
            put("msgdef", f"{name}-ros{dialect}.msg", ty + "\n" + text)

    # Configuration files.
    default = subprocess.run([binary, "config"], check=True, capture_output=True).stdout
    put("config_toml", "default.toml", default)
    put("config_toml", "small.toml", "variants = [\"hold-best\"]\n[detector]\nenter_confidence = 0.6\n[topics]\nperception = \"/lanes\"\n[limits]\nmax_channels = 100\n")
    shutil.rmtree(tmp)
    for d in sorted(CORPUS.iterdir()):
        files = list(d.iterdir())
        print(f"{d.name}: {len(files)} seeds, {sum(f.stat().st_size for f in files)} bytes")


if __name__ == "__main__":
    main()
