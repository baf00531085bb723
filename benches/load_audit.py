#!/usr/bin/env python3
"""The audit under load (docs/reliability.md): N generated small logs — valid drives, damaged
copies (cut, bytes smashed) and files that are not logs — audited with `--jobs J`; prints the
throughput and the peak memory of the whole process tree (the audit and its workers, sampled
from /proc every 50 ms) and of the largest single process (ru_maxrss).

Usage: benches/load_audit.py [--logs 1000] [--jobs 2] [--bin PATH] [--keep DIR]
"""
import argparse
import json
import os
import random
import resource
import shutil
import subprocess
import sys
import tempfile
import time

from child import default_bin


def tree_rss_kib(root_pid):
    """The summed RSS of `root_pid` and its descendants, KiB."""
    parents, rss = {}, {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            parents[int(pid)] = int(fields[1])
            with open(f"/proc/{pid}/statm") as f:
                rss[int(pid)] = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
        except (OSError, IndexError, ValueError):
            continue
    total, stack = 0, [root_pid]
    while stack:
        p = stack.pop()
        total += rss.get(p, 0)
        stack.extend(c for c, pp in parents.items() if pp == p)
    return total


def make_logs(binary, n, dest):
    """n logs: 70 % valid (8 distinct short drives, copied), 15 % damaged, 15 % not logs."""
    rng = random.Random(7)
    drives = []
    for i in range(8):
        p = os.path.join(dest, f"src-{i}.mcap")
        attack = ["--attack", "drp"] if i % 2 else []
        subprocess.run([binary, "simulate", "--duration-s", str(2 + i % 3), "--seed", str(i), *attack, "-o", p], check=True, stdout=subprocess.DEVNULL)
        drives.append(open(p, "rb").read())
        os.remove(p)
    kinds = {"valid": 0, "damaged": 0, "not-a-log": 0}
    for i in range(n):
        r = rng.random()
        sub = os.path.join(dest, f"site-{i % 10}")
        os.makedirs(sub, exist_ok=True)
        data = drives[i % len(drives)]
        if r < 0.70:
            kind, out = "valid", data
        elif r < 0.85:
            kind = "damaged"
            out = bytearray(data[: rng.randrange(len(data) // 4, len(data))])
            for _ in range(rng.randrange(0, 8)):
                out[rng.randrange(len(out))] = rng.randrange(256)
            out = bytes(out)
        else:
            kind = "not-a-log"
            out = rng.choice([b"", b"hello", os.urandom(rng.randrange(1, 4096)), b"\x89MCAP0\r\n" + os.urandom(100)])
        kinds[kind] += 1
        with open(os.path.join(sub, f"log-{i:04d}.mcap"), "wb") as f:
            f.write(out)
    return kinds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--bin", default=default_bin())
    ap.add_argument("--keep")
    a = ap.parse_args()
    work = a.keep or tempfile.mkdtemp(prefix="alc-load-")
    logs, out = os.path.join(work, "logs"), os.path.join(work, "out")
    shutil.rmtree(logs, ignore_errors=True)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(logs)
    kinds = make_logs(a.bin, a.logs, logs)
    size = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(logs) for f in fs)
    t = time.perf_counter()
    p = subprocess.Popen([a.bin, "audit", logs, "-o", out, "--jobs", str(a.jobs), "--quiet", "--timeout-per-log", "60"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak_tree, samples = 0, 0
    while p.poll() is None:
        peak_tree = max(peak_tree, tree_rss_kib(p.pid))
        samples += 1
        time.sleep(0.05)
    wall = time.perf_counter() - t
    largest = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    if p.returncode not in (0, 1, 4, 5):
        sys.exit(f"audit failed ({p.returncode}): {p.stderr.read().decode(errors='replace')[-2000:]}")
    s = json.load(open(os.path.join(out, "summary.json")))
    print(f"logs: {a.logs} ({kinds['valid']} valid, {kinds['damaged']} damaged, {kinds['not-a-log']} not logs; {size / 1e6:.1f} MB)")
    print(f"audit --jobs {a.jobs}: {wall:.1f} s, {a.logs / wall:.1f} logs/s ({3600 * a.logs / wall:.0f} logs/h), exit code {p.returncode}")
    print(f"summary: {s['logs']} cases, {s['ok']} ok, {s['failed']} failed, {s['errors']} errors, {len(s['skipped'])} skipped")
    print(f"peak RSS: process tree {peak_tree / 1024:.1f} MB ({samples} samples), largest single process {largest:.1f} MB")
    if not a.keep:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
