#!/usr/bin/env bash
# Regenerates the example reports in reports/ from the bundled fixtures: one folder per
# fixture (report.md, report.json, plots/*.png) and the audit summary (summary.md,
# summary.json, summary.parquet). tests/reports.rs fails when reports/ drifts from this.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
cargo build --quiet --bin alc-forensics
bin="${CARGO_TARGET_DIR:-target}/debug/alc-forensics"
rm -rf reports
# Report only (no --fail-on): the exit code is 0 when every fixture was read.
"$bin" audit fixtures/sim/*.mcap -o reports --no-html --no-parquet --quiet
echo "regenerated reports/" >&2
