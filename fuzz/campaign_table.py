#!/usr/bin/env python3
"""Sums the runs of the fuzz campaign (fuzz/work/logs/T[.TIME].log, as scripts/fuzz-campaign.sh
writes them) into the Markdown table of docs/reliability.md: per target the executions, the
wall time, the mean rate, the coverage (libFuzzer's `cov` edges and `ft` features at the end of
the last run), the working corpus and the crashes (fuzz/work/crashes/T/).

Usage: python3 fuzz/campaign_table.py [fuzz/work]
"""
import glob
import os
import re
import sys

TARGETS = ["mcap", "ros1_bag", "rosbag2_metadata", "db3", "msgdef", "cdr", "ros1_wire", "json_profile", "image", "config_toml"]


def stats(path):
    text = open(path, errors="replace").read()
    units = re.search(r"stat::number_of_executed_units: (\d+)", text)
    rate = re.search(r"stat::average_exec_per_sec:\s+(\d+)", text)
    if units:
        n = int(units.group(1))
    else:  # a run still going or killed: its last status line
        lines = re.findall(r"^#(\d+)\s", text, re.M)
        n = int(lines[-1]) if lines else 0
    status = re.findall(r"cov: (\d+) ft: (\d+) corp: (\d+)/(\S+)", text)
    if not rate:  # the last status line's rate
        rate = (re.findall(r"exec/s: (\d+)", text) or [None])[-1]
        rate = re.match(r"(\d+)", rate) if rate else None
    secs = n / int(rate.group(1)) if rate and int(rate.group(1)) else None
    crashed = "ERROR: libFuzzer" in text or "panicked at" in text
    return n, secs, status[-1] if status else None, crashed


def main():
    work = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "work")
    print("| target | runs | executions | time (s) | exec/s | coverage (edges / features) | working corpus | crashes (fixed) |")
    print("|---|---|---|---|---|---|---|---|")
    for t in TARGETS:
        logs = sorted(glob.glob(os.path.join(work, "logs", f"{t}.log")) + glob.glob(os.path.join(work, "logs", f"{t}.*.log")), key=os.path.getmtime)
        total, secs, last, crashes = 0, 0.0, None, 0
        for log in logs:
            n, s, st, crashed = stats(log)
            total += n
            secs += s or 0.0
            last = st or last
            crashes += int(crashed)
        crash_files = len(glob.glob(os.path.join(work, "crashes", t, "*")))
        cov = f"{last[0]} / {last[1]}" if last else "–"
        corp = f"{last[2]} inputs, {last[3]}" if last else "–"
        rate = f"{total / secs:,.0f}" if secs else "–"
        print(f"| `{t}` | {len(logs)} | {total:,} | {secs:,.0f} | {rate} | {cov} | {corp} | {max(crashes, crash_files)} |")


if __name__ == "__main__":
    main()
