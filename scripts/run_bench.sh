#!/bin/sh
# run_bench.sh — run every benchmark program in turn; each prints its own tables.
#
# Usage: scripts/run_bench.sh BIN...   (`make bench` calls it).  Output is also kept in
# $B/bench/bench.log so docs/RESULTS.md can be refreshed from one run.
set -eu
B=${B:-build}
export TW_REPO_ROOT=$(pwd)
log="$B/bench/bench.log"
: >"$log"
for b in "$@"; do
  echo "== $(basename "$b")" | tee -a "$log"
  "$b" 2>&1 | tee -a "$log"
done
