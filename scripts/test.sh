#!/usr/bin/env bash
# The test command: sets up what the tests need (idempotent), then runs the whole test suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
cargo test --workspace --locked "$@"
