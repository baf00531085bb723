#!/usr/bin/env bash
# The fuzz targets (fuzz/, cargo-fuzz on nightly). Usage:
#   scripts/fuzz.sh build            build every target (release, debug assertions, no sanitizer)
#   scripts/fuzz.sh replay           run every target once over its committed corpus and
#                                    regressions (what CI does; seconds)
#   scripts/fuzz.sh run TARGET RUNS [JOBS]
#                                    a campaign: RUNS executions (per job) from the committed
#                                    seeds into fuzz/work/TARGET (not committed), with the
#                                    target's dictionary; crashes land in fuzz/artifacts/TARGET
# Without a nightly toolchain or cargo-fuzz, `build` and `replay` say so and exit 0: the stable
# test suite replays the same corpora (crates/alc_fuzz/tests/corpus.rs).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root/fuzz"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/alc-forensics/target}/fuzz"
# Scratch files of the container targets on a tmpfs where there is one.
if [[ -d /dev/shm && -w /dev/shm ]]; then export TMPDIR=/dev/shm; fi
targets=(mcap ros1_bag rosbag2_metadata db3 rlog msgdef cdr ros1_wire json_profile image config_toml escape)
dict_of() {
  case "$1" in
    mcap) echo dict/mcap.dict ;;
    ros1_bag) echo dict/ros1_bag.dict ;;
    rosbag2_metadata) echo dict/yaml.dict ;;
    db3) echo dict/msg.dict ;;
    rlog) echo dict/rlog.dict ;;
    msgdef|cdr|ros1_wire) echo dict/msg.dict ;;
    json_profile) echo dict/json.dict ;;
    image) echo dict/image.dict ;;
    config_toml) echo dict/toml.dict ;;
    escape) echo dict/escape.dict ;;
  esac
}
have_fuzz() {
  if ! rustup run nightly rustc --version >/dev/null 2>&1; then
    echo "fuzz: no nightly toolchain; the stable corpus test covers the corpora" >&2
    return 1
  fi
  if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz" >&2
    cargo install --locked cargo-fuzz >/dev/null 2>&1 || { echo "fuzz: cargo-fuzz could not be installed" >&2; return 1; }
  fi
}
# No sanitizer: the code under test is safe Rust (unsafe is forbidden in the workspace); what the
# fuzzer looks for is panics, aborts, hangs and allocations past the limits, and the campaign
# counts executions.
flags=(--release --debug-assertions -s none)
case "${1:-}" in
  build)
    have_fuzz || exit 0
    cargo +nightly fuzz build "${flags[@]}"
    ;;
  replay)
    have_fuzz || exit 0
    cargo +nightly fuzz build "${flags[@]}"
    for t in "${targets[@]}"; do
      dirs=(corpus/"$t")
      [[ -d regressions/$t ]] && dirs+=(regressions/"$t")
      # -runs=0: every input is executed once (the INITED line), then libFuzzer stops
      if ! out="$(cargo +nightly fuzz run "${flags[@]}" "$t" "${dirs[@]}" -- -runs=0 -rss_limit_mb=2048 -timeout=10 2>&1)"; then
        echo "$out" | tail -n 40 >&2
        echo "fuzz: $t crashes on its corpus" >&2
        exit 1
      fi
      echo "$t: $(echo "$out" | grep -m1 -o 'INITED.*' || echo 'ran')"
    done
    echo "fuzz: every target ran its corpus without a crash" >&2
    ;;
  run)
    t="$2"; runs="$3"; jobs="${4:-1}"
    have_fuzz || exit 1
    mkdir -p "work/$t"
    args=(-runs="$runs" -dict="$(dict_of "$t")" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -max_len=65536 -print_final_stats=1)
    if [[ "$jobs" -gt 1 ]]; then args+=(-jobs="$jobs" -workers="$jobs"); fi
    cargo +nightly fuzz run "${flags[@]}" "$t" "work/$t" corpus/"$t" -- "${args[@]}"
    ;;
  *)
    sed -n 2,12p "$0"; exit 2 ;;
esac
