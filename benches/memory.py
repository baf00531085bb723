#!/usr/bin/env python3
"""Peak memory of `alc-forensics analyze` against log length and size (inputs generated here,
never committed).

1. RSS vs drive length: `simulate` drives of 1, 10 and 100 minutes (20 Hz, 192-point JSON
   perception, attacked), each analysed with every output and all nine replays.
2. A ~10 GB log with camera frames: a simulated drive with the camera rendered, its JPEG frames
   padded to --frame-mb MB each (bytes after the JPEG's end-of-image marker: still a valid
   JPEG), written uncompressed so the file really is that large, analysed with every output
   (annotated.mcap copies every camera frame).

Peak RSS is the child's ru_maxrss (os.wait4). Target (issue 13): ≤ 300 MB for the 10 GB log.

    python3 benches/memory.py [--bin target/release/alc-forensics] [--minutes 1,10,100]
                              [--big-gb 10] [--frame-mb 1] [--keep DIR] [--json OUT]
"""
import argparse
import json
import os
import shutil
import struct
import tempfile
import time

from child import ROOT, default_bin, run


def pad_cdr_compressed_image(data: bytes, size: int) -> bytes:
    """Pads the `data` field of a CDR sensor_msgs/CompressedImage to `size` bytes."""
    enc, body = data[:4], data[4:]
    off = 8  # stamp: int32 sec, uint32 nanosec
    for _ in range(2):  # frame_id, format: uint32 length (with NUL) + bytes, 4-aligned
        (n,) = struct.unpack_from("<I", body, off)
        off += 4 + n
        off = (off + 3) & ~3
    (n,) = struct.unpack_from("<I", body, off)
    jpeg = body[off + 4 : off + 4 + n]
    if jpeg[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG CompressedImage")
    padded = jpeg + bytes(max(size - len(jpeg), 0))
    return enc + body[:off] + struct.pack("<I", len(padded)) + padded


def pad_log(src, dst, frame_bytes, camera_topic="/camera/front/image"):
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        w = Writer(out, compression=CompressionType.NONE, chunk_size=4 << 20)
        w.start(profile=reader.get_header().profile, library="alc-forensics benches/memory.py")
        schemas, channels = {}, {}
        for schema, ch, msg in reader.iter_messages():
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if ch.id not in channels:
                channels[ch.id] = w.register_channel(ch.topic, ch.message_encoding, schemas.get(ch.schema_id, 0), ch.metadata)
            data = pad_cdr_compressed_image(msg.data, frame_bytes) if ch.topic == camera_topic else msg.data
            w.add_message(channels[ch.id], msg.log_time, data, msg.publish_time, msg.sequence)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        w.finish()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default=default_bin())
    ap.add_argument("--minutes", default="1,10,100")
    ap.add_argument("--big-gb", type=float, default=10.0, help="size of the camera log, GB (0: skip)")
    ap.add_argument("--frame-mb", type=float, default=1.0)
    ap.add_argument("--keep", help="work directory to keep (default: a temporary one, removed)")
    ap.add_argument("--json")
    args = ap.parse_args()
    tmp = args.keep or tempfile.mkdtemp(prefix="alc-memory-")
    os.makedirs(tmp, exist_ok=True)
    results = {"length": [], "big": None}
    try:
        for minutes in [float(m) for m in args.minutes.split(",") if m]:
            log = os.path.join(tmp, f"drive-{minutes:g}min.mcap")
            s = minutes * 60.0
            run([args.bin, "simulate", "--duration-s", f"{s:g}", "--attack", "drp", "--patch-start-m", f"{29.0 * s / 2:.0f}", "--seed", "7", "-o", log])
            out = os.path.join(tmp, f"out-{minutes:g}")
            wall, rss = run([args.bin, "analyze", log, "-o", out, "--quiet"])
            size = os.path.getsize(log) / 1e6
            results["length"].append({"minutes": minutes, "frames": int(s * 20), "log_mb": size, "wall_s": wall, "peak_rss_mb": rss})
            print(f"{minutes:6g} min ({int(s * 20):7d} frames, log {size:8.1f} MB): analyze, every output, nine replays: {wall:7.2f} s, peak RSS {rss:6.1f} MB", flush=True)
            shutil.rmtree(out, ignore_errors=True)
            os.remove(log)
        if args.big_gb > 0:
            frame_bytes = int(args.frame_mb * 1e6)
            frames = int(args.big_gb * 1e9 / frame_bytes)
            s = frames / 20.0
            base = os.path.join(tmp, "camera-base.mcap")
            run([args.bin, "simulate", "--duration-s", f"{s:g}", "--camera", "--attack", "drp", "--patch-start-m", f"{29.0 * s / 2:.0f}", "--seed", "7", "-o", base])
            big = os.path.join(tmp, "camera-big.mcap")
            t = time.perf_counter()
            pad_log(base, big, frame_bytes)
            os.remove(base)
            size = os.path.getsize(big) / 1e9
            print(f"camera log: {frames} frames padded to {args.frame_mb:g} MB, {size:.2f} GB written in {time.perf_counter() - t:.0f} s", flush=True)
            out = os.path.join(tmp, "out-big")
            wall, rss = run([args.bin, "analyze", big, "-o", out, "--quiet"])
            annotated = os.path.getsize(os.path.join(out, "annotated.mcap")) / 1e9
            results["big"] = {"frames": frames, "log_gb": size, "wall_s": wall, "peak_rss_mb": rss, "annotated_gb": annotated}
            print(f"{size:.2f} GB camera log ({frames} frames, {s / 60:.1f} min): analyze, every output (annotated.mcap {annotated:.2f} GB): {wall:.1f} s, peak RSS {rss:.1f} MB", flush=True)
            shutil.rmtree(out, ignore_errors=True)
            os.remove(big)
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
