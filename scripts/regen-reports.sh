#!/usr/bin/env bash
# Regenerates the example reports in reports/: one folder per bundled fixture (report.md,
# report.json, plots/*.png) with the audit summary (summary.md, summary.json, summary.parquet),
# reports/example (the attacked drive with every output but annotated.mcap: report.html and
# frames.parquet to open without building),
# and the neural examples of fixtures/neural-examples.json: drives simulated with neural
# perception on rendered frames (the hand-made patch texture, an optimised patch; their logs are
# generated into fixtures/generated/, not committed), analysed with the committed lane model.
# tests/it/reports.rs fails when reports/ drifts from this.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
cargo build --quiet --bin alc-forensics
bin="${CARGO_TARGET_DIR:-target}/debug/alc-forensics"
rm -rf reports
# Report only (no --fail-on): the exit code is 0 when every fixture was read.
"$bin" audit fixtures/sim/*.mcap -o reports --no-html --no-parquet --no-annotated-mcap --quiet
# The audit's bookkeeping (its plan, the workers' configuration, each log's case file with its
# wall time) is not part of the examples.
rm -f reports/audit-plan.json reports/.audit-config.toml reports/*/audit-case.json
# One complete example a reader opens without building (report.html, frames.parquet, plots).
"$bin" analyze fixtures/sim/straight-drp-left.mcap -o reports/example --no-annotated-mcap --quiet
# The neural examples, as fixtures/neural-examples.json lists them.
mkdir -p fixtures/generated
python3 - "$bin" <<'PY'
import json, subprocess, sys
bin = sys.argv[1]
for e in json.load(open("fixtures/neural-examples.json"))["examples"]:
    log = f"fixtures/generated/{e['name']}.mcap"
    subprocess.run([bin, "simulate", *e["simulate"], "-o", log], check=True, stdout=subprocess.DEVNULL)
    subprocess.run([bin, "analyze", log, *e["analyze"], "-o", f"reports/{e['name']}", "--no-html", "--no-parquet", "--no-annotated-mcap", "--quiet"], check=True)
PY
echo "regenerated reports/" >&2
