#!/usr/bin/env bash
# Copyright 2026 The transelevator_ros authors
# Licensed under the Apache License, Version 2.0 (see package.xml).
#
# The suite on a busy machine: run a command (default: the README's test command) beside busy
# loops (default: one per core), several times in a row (default 3), and report the wall time
# and status of each run. Exits non-zero if any run failed.
#
#   bash scripts/load_check.sh                         # 3 x `bash scripts/quickstart.sh test`
#   bash scripts/load_check.sh -n 1 -- bash scripts/quickstart.sh test test/test_sim_node.py
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"

runs=3
loops="$(nproc 2>/dev/null || echo 2)"
while [ $# -gt 0 ]; do
  case "$1" in
    -n) runs="$2"; shift 2 ;;
    -l) loops="$2"; shift 2 ;;
    --) shift; break ;;
    -h|--help) sed -n '4,10p' "$0"; exit 0 ;;
    *) echo "load_check: unknown argument $1 (try --help)" >&2; exit 2 ;;
  esac
done
[ $# -gt 0 ] || set -- bash scripts/quickstart.sh test

pids=()
stop_loops() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null; done
  pids=()
}
trap stop_loops EXIT
trap 'exit 130' INT TERM  # (after the run in progress: Ctrl-C stops that one too)

for _ in $(seq "$loops"); do
  ( while :; do :; done ) &
  pids+=("$!")
done
echo "load_check: $loops busy loops (pids ${pids[*]}), $runs runs of: $*" >&2

failed=0
summary=()
for run in $(seq "$runs"); do
  start=$(date +%s%N)
  "$@"
  status=$?
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  line="run $run/$runs: status $status, wall $((ms / 1000)).$(printf '%03d' $((ms % 1000))) s"
  line="$line, load average $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "load_check: $line" >&2
  summary+=("$line")
  [ "$status" -eq 0 ] || failed=1
done
stop_loops
printf 'load_check: %s\n' "${summary[@]}"
exit "$failed"
