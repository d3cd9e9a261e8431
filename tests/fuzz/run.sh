#!/usr/bin/env bash
# Runs both libFuzzer targets of BUILD (a -DSOAK_FUZZ=ON build) for SECONDS
# each: the scene target on the shipped and test scenes, the checkpoint target
# on its own solver's checkpoint.  Findings (crash-*, leak-*, timeout-*,
# oom-*) land in BUILD/fuzz-findings; the script fails if there is one.
set -euo pipefail
build=${1:?usage: run.sh BUILD [SECONDS]}
secs=${2:-60}
src=$(cd "$(dirname "$0")/../.." && pwd)
corpus=$build/fuzz-corpus
findings=$build/fuzz-findings
mkdir -p "$corpus/scene" "$corpus/checkpoint" "$findings"
for f in "$src"/bench/scenes/*.json "$src"/bench/scenes/paper/*.json "$src"/tests/data/*.json; do
  cp "$f" "$corpus/scene/$(basename "$(dirname "$f")")_$(basename "$f")"  # paper/ has names of its own
done
export SOAK_CACHE_DIR=${SOAK_CACHE_DIR:-$build/fuzz-cache}
# the OpenCL runtime is not instrumented and keeps its allocations: no leak checks
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
flags=(-max_total_time="$secs" -rss_limit_mb=2048 -timeout=60 -artifact_prefix="$findings/" -print_final_stats=1)
"$build/tests/fuzz/fuzz_scene" "${flags[@]}" "$corpus/scene"
SOAK_FUZZ_SEED_DIR="$corpus/checkpoint" "$build/tests/fuzz/fuzz_checkpoint" "${flags[@]}" "$corpus/checkpoint"
if [ -n "$(ls -A "$findings")" ]; then
  echo "fuzz findings in $findings:" && ls "$findings"
  exit 1
fi
