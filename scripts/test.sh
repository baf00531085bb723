#!/usr/bin/env bash
# The test command: sets up what the tests need (idempotent), then runs the whole test suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
cargo test --workspace --locked "$@"
# The fuzz targets: built with cargo-fuzz and run once over their corpora (a no-op without a
# nightly toolchain; the stable suite above replays the same inputs).
bash scripts/fuzz.sh replay
