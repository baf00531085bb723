#!/usr/bin/env python3
"""Per-topic message counts of rosbag2 bag folders, read independently of alc-forensics:
`metadata.yaml` with PyYAML, and the storage files themselves with Python's sqlite3 module
(`.db3`: messages joined to topics) and the `mcap` package's reader (`.mcap`: every message
iterated, not the summary's statistics). Storage files are opened read-only and immutable, so
nothing is written beside them.

Prints JSON: {FOLDER: {"metadata": {topic: n} | null, "storage": {topic: n}, "files": [names]}}.

Usage: rosbag2_counts.py FOLDER...
"""

import json
import sqlite3
import sys
from collections import Counter
from pathlib import Path
from urllib.parse import quote

import yaml
from mcap.reader import make_reader


def metadata_counts(folder: Path):
    meta = folder / "metadata.yaml"
    if not meta.is_file():
        return None
    info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


def db3_counts(path: Path) -> Counter:
    uri = f"file:{quote(str(path.resolve()))}?mode=ro&immutable=1"
    con = sqlite3.connect(uri, uri=True)
    try:
        rows = con.execute(
            "SELECT topics.name, count(*) FROM messages JOIN topics ON messages.topic_id = topics.id GROUP BY topics.name"
        ).fetchall()
    finally:
        con.close()
    return Counter(dict(rows))


def mcap_counts(path: Path) -> Counter:
    counts = Counter()
    with open(path, "rb") as f:
        for _schema, channel, _message in make_reader(f).iter_messages():
            counts[channel.topic] += 1
    return counts


def main():
    out = {}
    for arg in sys.argv[1:]:
        folder = Path(arg)
        files = sorted(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap"))
        storage = Counter()
        for f in files:
            storage += db3_counts(f) if f.suffix == ".db3" else mcap_counts(f)
        out[arg] = {"metadata": metadata_counts(folder), "storage": dict(storage), "files": [f.name for f in files]}
    json.dump(out, sys.stdout, sort_keys=True)


if __name__ == "__main__":
    main()
