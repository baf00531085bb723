#!/usr/bin/env bash
# Trains the lane-perception network from scratch and writes fixtures/model/ (the ONNX model,
# its training metrics and its preprocessing contract). Offline only: CI does not retrain; it
# checks the committed model on committed frames (tests/it/neural.rs).
#   bash scripts/train-lane-model.sh [EPOCHS]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r scripts/requirements-train.txt
epochs="${1:-40}"
data="$(mktemp -d)"
trap 'rm -rf "$data"' EXIT
cargo build --release --quiet -p alc_sim --example lane_dataset
gen="${CARGO_TARGET_DIR:-target}/release/examples/lane_dataset"
"$gen" "$data/train" 24000 1
"$gen" "$data/val" 2000 2
"$gen" "$data/test" 3000 3
.venv/bin/python scripts/train_lane_model.py "$data" fixtures/model --seed 1 --epochs "$epochs"
echo "wrote fixtures/model/" >&2
