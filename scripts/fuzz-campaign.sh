#!/usr/bin/env bash
# The fuzz campaign of docs/reliability.md: every target up to RUNS executions (default 10
# million) or its time budget, two lanes in parallel (one per core), at low priority. Each
# target starts from its committed seeds (fuzz/corpus/T) and grows its working corpus in
# fuzz/work/T; one log per run in fuzz/work/logs/T.<time>.log, crashes in fuzz/work/crashes/T/.
# Build first with `scripts/fuzz.sh build`; `fuzz/campaign_table.py` sums the runs into the
# table of docs/reliability.md. Usage: scripts/fuzz-campaign.sh [RUNS] [BUDGET_SCALE] [TARGET...]
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root/fuzz"
runs="${1:-10000000}"
scale="${2:-1}"
bin="${CARGO_TARGET_DIR:-$HOME/.cache/alc-forensics/target}/fuzz/x86_64-unknown-linux-gnu/release"
if [[ -d /dev/shm && -w /dev/shm ]]; then export TMPDIR=/dev/shm; fi
mkdir -p work/logs
source <(sed -n '/^dict_of()/,/^}/p' "$root/scripts/fuzz.sh")
one() { # target, time budget (s)
  local t="$1" budget=$(( $2 * scale ))
  mkdir -p "work/$t" "work/crashes/$t"
  local max_len=65536
  echo "$(date -u +%FT%TZ) start $t runs=$runs budget=${budget}s" >> work/logs/campaign.log
  nice -n 19 "$bin/$t" "work/$t" "corpus/$t" -runs="$runs" -max_total_time="$budget" -dict="$(dict_of "$t")" \
    -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -max_len="$max_len" -print_final_stats=1 \
    -artifact_prefix="work/crashes/$t/" > "work/logs/$t.$(date -u +%Y%m%dT%H%M%S).log" 2>&1
  local rc=$?
  echo "$(date -u +%FT%TZ) end $t rc=$rc" >> work/logs/campaign.log
}
shift $(( $# > 2 ? 2 : $# ))
if [[ $# -gt 0 ]]; then
  # Named targets, one lane each (at most two at a time).
  for t in "$@"; do one "$t" 1800 & [[ $(jobs -r | wc -l) -ge 2 ]] && wait -n; done
  wait
  exit 0
fi
( for t in msgdef cdr ros1_wire json_profile config_toml; do one "$t" 900; done; one image 1500; one mcap 3000 ) &
( one ros1_bag 1800; one rosbag2_metadata 1200; one db3 2100 ) &
wait
