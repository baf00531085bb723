#!/usr/bin/env bash
# Regenerates the committed fixtures from their generators. The tests fail when a committed
# fixture differs from what its generator writes.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"$root/.venv/bin/python" "$root/tests/interop/generate.py" "$tmp/interop"
cp "$tmp/interop/cdr.mcap" "$root/fixtures/interop/cdr.mcap"
echo "regenerated fixtures/interop/cdr.mcap" >&2
