#!/usr/bin/env python3
"""Rebuilds the MCAP conformance inputs from their expected-output JSON.

Usage: conformance.py CONFORMANCE_DIR OUT_DIR

Each `<Case>/<Case>-<features>.json` lists the records of the input file in streamed order
(chunks flattened, message indexes left out). This script writes them back with the Python
`mcap` record writer: records between the header and DataEnd go into one chunk when the
variant has `ch` (with message indexes after it for `mx`), and `pad` variants append the bytes
01 ff ff to every top-level record body that can hold it
(not DataEnd, Footer, Chunk or Message; never inside a chunk). The rules were found by matching
the CRCs, so a wrong guess fails loudly. The rebuild is checked byte for byte against the CRCs the JSON
carries (data section, summary section) and the offsets of the chunk and summary indexes.
"""

import json
import struct
import sys
import zlib
from pathlib import Path

from mcap import records as R
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
PAD = b"\x01\xff\xff"


def ints(v):
    return int(v)


def blob(v):
    return bytes(int(x) for x in v)


def build(rec):
    f = dict(rec["fields"])
    t = rec["type"]
    if t == "Header":
        return R.Header(profile=f["profile"], library=f["library"])
    if t == "Footer":
        return R.Footer(summary_start=ints(f["summary_start"]), summary_offset_start=ints(f["summary_offset_start"]), summary_crc=ints(f["summary_crc"]))
    if t == "Schema":
        return R.Schema(id=ints(f["id"]), name=f["name"], encoding=f["encoding"], data=blob(f["data"]))
    if t == "Channel":
        return R.Channel(id=ints(f["id"]), schema_id=ints(f["schema_id"]), topic=f["topic"], message_encoding=f["message_encoding"], metadata=f["metadata"])
    if t == "Message":
        return R.Message(channel_id=ints(f["channel_id"]), sequence=ints(f["sequence"]), log_time=ints(f["log_time"]), publish_time=ints(f["publish_time"]), data=blob(f["data"]))
    if t == "Attachment":
        return R.Attachment(log_time=ints(f["log_time"]), create_time=ints(f["create_time"]), name=f["name"], media_type=f["media_type"], data=blob(f["data"]))
    if t == "AttachmentIndex":
        return R.AttachmentIndex(offset=ints(f["offset"]), length=ints(f["length"]), log_time=ints(f["log_time"]), create_time=ints(f["create_time"]), data_size=ints(f["data_size"]), name=f["name"], media_type=f["media_type"])
    if t == "Metadata":
        return R.Metadata(name=f["name"], metadata=f["metadata"])
    if t == "MetadataIndex":
        return R.MetadataIndex(offset=ints(f["offset"]), length=ints(f["length"]), name=f["name"])
    if t == "Statistics":
        return R.Statistics(
            message_count=ints(f["message_count"]), schema_count=ints(f["schema_count"]), channel_count=ints(f["channel_count"]),
            attachment_count=ints(f["attachment_count"]), metadata_count=ints(f["metadata_count"]), chunk_count=ints(f["chunk_count"]),
            message_start_time=ints(f["message_start_time"]), message_end_time=ints(f["message_end_time"]),
            channel_message_counts={int(k): int(v) for k, v in f["channel_message_counts"].items()})
    if t == "ChunkIndex":
        return R.ChunkIndex(
            message_start_time=ints(f["message_start_time"]), message_end_time=ints(f["message_end_time"]),
            chunk_start_offset=ints(f["chunk_start_offset"]), chunk_length=ints(f["chunk_length"]),
            message_index_offsets={int(k): int(v) for k, v in f["message_index_offsets"].items()},
            message_index_length=ints(f["message_index_length"]), compression=f["compression"],
            compressed_size=ints(f["compressed_size"]), uncompressed_size=ints(f["uncompressed_size"]))
    if t == "SummaryOffset":
        return R.SummaryOffset(group_opcode=ints(f["group_opcode"]), group_start=ints(f["group_start"]), group_length=ints(f["group_length"]))
    if t == "DataEnd":
        return R.DataEnd(data_section_crc=ints(f["data_section_crc"]))
    raise ValueError(f"unknown record type {t}")


# Records whose body cannot take trailing padding: fixed-size framing records and messages,
# whose data runs to the end of the record.
UNPADDED = (R.DataEnd, R.Footer, R.Message, R.Chunk)


def serialize(record, pad):
    b = RecordBuilder()
    record.write(b)
    raw = b.end()
    if not pad or isinstance(record, UNPADDED):
        return raw
    opcode, length = struct.unpack("<BQ", raw[:9])
    return struct.pack("<BQ", opcode, length + len(PAD)) + raw[9:] + PAD


def rebuild(path):
    doc = json.loads(path.read_text())
    features = set(doc["meta"]["variant"]["features"])
    pad = "pad" in features
    recs = doc["records"]
    types = [r["type"] for r in recs]
    data_end = types.index("DataEnd")
    chunk_indexes = [dict(r["fields"]) for r in recs if r["type"] == "ChunkIndex"]
    out = bytearray(MAGIC)
    out += serialize(build(recs[0]), pad)
    body = recs[1:data_end]
    if "ch" in features:
        inner = [r for r in body if r["type"] in ("Schema", "Channel", "Message")]
        outer = [r for r in body if r["type"] not in ("Schema", "Channel", "Message")]
        if inner:
            chunk_bytes = bytearray()
            index = {}
            times = []
            for r in inner:
                rec = build(r)
                if r["type"] == "Message":
                    index.setdefault(rec.channel_id, []).append((rec.log_time, len(chunk_bytes)))
                    times.append(rec.log_time)
                chunk_bytes += serialize(rec, False)  # records inside a chunk are never padded
            chunk = R.Chunk(compression="", data=bytes(chunk_bytes), message_start_time=min(times, default=0),
                            message_end_time=max(times, default=0), uncompressed_crc=zlib.crc32(chunk_bytes),
                            uncompressed_size=len(chunk_bytes))
            start = len(out)
            out += serialize(chunk, pad)
            if chunk_indexes:
                ci = chunk_indexes[0]
                assert int(ci["chunk_start_offset"]) == start, f"{path.name}: chunk at {start}, index says {ci['chunk_start_offset']}"
                assert int(ci["chunk_length"]) == len(out) - start, f"{path.name}: chunk length"
            if "mx" in features:
                for channel_id, entries in index.items():
                    if chunk_indexes:
                        want = int(chunk_indexes[0]["message_index_offsets"][str(channel_id)])
                        assert want == len(out), f"{path.name}: message index offset {len(out)} != {want}"
                    out += serialize(R.MessageIndex(channel_id=channel_id, records=entries), pad)
        for r in outer:
            out += serialize(build(r), pad)
    else:
        for r in body:
            out += serialize(build(r), pad)
    crc = int(dict(recs[data_end]["fields"])["data_section_crc"])
    if crc:
        got = zlib.crc32(out)
        assert got == crc, f"{path.name}: rebuilt data section CRC {got} != {crc}"
    out += serialize(build(recs[data_end]), pad)
    summary_start = len(out)
    for r in recs[data_end + 1:-1]:
        out += serialize(build(r), pad)
    footer = dict(recs[-1]["fields"])
    if int(footer["summary_start"]):
        assert int(footer["summary_start"]) == summary_start, f"{path.name}: summary start"
    footer_bytes = serialize(build(recs[-1]), pad)
    if int(footer["summary_crc"]):
        got = zlib.crc32(bytes(out[summary_start:]) + footer_bytes[: 9 + 16])
        assert got == int(footer["summary_crc"]), f"{path.name}: rebuilt summary CRC"
    out += footer_bytes + MAGIC
    return bytes(out)


def main():
    src, dst = Path(sys.argv[1]), Path(sys.argv[2])
    dst.mkdir(parents=True, exist_ok=True)
    n = 0
    for path in sorted(src.glob("*/*.json")):
        (dst / (path.stem + ".mcap")).write_bytes(rebuild(path))
        n += 1
    print(f"rebuilt {n} conformance inputs", file=sys.stderr)


if __name__ == "__main__":
    main()
