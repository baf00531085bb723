#!/usr/bin/env bash
# Regenerates the example reports in reports/: one folder per bundled fixture (report.md,
# report.json, plots/*.png) with the audit summary (summary.md, summary.json, summary.parquet),
# and reports/neural-drp-left/: a drive simulated with neural perception on rendered frames and
# the hand-made patch texture (its log is generated into fixtures/generated/, not committed),
# analysed with the committed lane model. tests/reports.rs fails when reports/ drifts from this.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
cargo build --quiet --bin alc-forensics
bin="${CARGO_TARGET_DIR:-target}/debug/alc-forensics"
rm -rf reports
# Report only (no --fail-on): the exit code is 0 when every fixture was read.
"$bin" audit fixtures/sim/*.mcap -o reports --no-html --no-parquet --quiet
# The neural example: keep these arguments in step with tests/reports.rs.
mkdir -p fixtures/generated
"$bin" simulate --perception neural --model fixtures/model/lane_mlp.onnx --attack drp --patch-start-m 150 --duration-s 12 -o fixtures/generated/neural-drp-left.mcap >/dev/null
"$bin" analyze fixtures/generated/neural-drp-left.mcap --model fixtures/model/lane_mlp.onnx --enter-sigma-m 0.16 -o reports/neural-drp-left --no-html --no-parquet --quiet
echo "regenerated reports/" >&2
