#!/usr/bin/env bash
# Sets up everything the tests need, idempotently: the Python venv with the pinned interop
# writers in .venv/, and ONNX Runtime (the onnxruntime wheel carries libonnxruntime.so, which
# alc_perceive finds in .venv at run time). Safe to run repeatedly; a no-op when the pins have not changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
req="$root/scripts/requirements-interop.txt"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$req" | cut -d' ' -f1)"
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
