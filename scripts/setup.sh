#!/usr/bin/env bash
# Sets up everything the tests need, idempotently: the Python venv with the pinned interop
# writers in .venv/, headless Chromium (apt, when absent), and ONNX Runtime (the onnxruntime wheel carries libonnxruntime.so, which
# alc_perceive finds in .venv at run time). Safe to run repeatedly; a no-op when the pins have not changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
req="$root/scripts/requirements-interop.txt"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$req" | cut -d' ' -f1)"
# The official Foxglove JSON Schemas (npm @foxglove/schemas, pinned), for the annotated-MCAP
# tests: exported as one JSON file.
fox="$venv/foxglove-schemas-2.1.0.json"
if [[ ! -s "$fox" ]]; then
  mkdir -p "$venv" && tmp="$(mktemp -d)"
  (cd "$tmp" && npm pack --silent @foxglove/schemas@2.1.0 >/dev/null && tar xzf foxglove-schemas-2.1.0.tgz)
  node -e 'process.stdout.write(JSON.stringify(require(process.argv[1])))' "$tmp/package/dist/jsonschema/index.js" > "$fox.tmp" && mv "$fox.tmp" "$fox"
  rm -rf "$tmp"
fi
# Headless Chromium (Debian's `chromium`) for the browser test of report.html.
if ! command -v chromium >/dev/null 2>&1 && [[ -z "${ALC_CHROMIUM:-}" ]]; then
  sudo=""
  [[ "$(id -u)" != 0 ]] && sudo="sudo"
  echo "setup: installing Debian's chromium for the browser test" >&2
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >/dev/null
fi
# Debian's Cap'n Proto compiler (0.9.2) for the drift test of the committed cereal readers
# (crates/alc_cereal); building needs none.
if ! command -v capnp >/dev/null 2>&1; then
  sudo=""
  [[ "$(id -u)" != 0 ]] && sudo="sudo"
  echo "setup: installing Debian's capnproto for the cereal drift test" >&2
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq capnproto >/dev/null
fi
if [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"
if ! compgen -G "$venv/lib/python*/site-packages/onnxruntime/capi/libonnxruntime.so*" >/dev/null; then
  echo "setup: onnxruntime installed but libonnxruntime.so is not in $venv/lib/python*/site-packages/onnxruntime/capi/" >&2
  exit 1
fi
echo "$want" > "$stamp"
echo "setup: Python venv ready at $venv" >&2
