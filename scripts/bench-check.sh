#!/usr/bin/env bash
# The benchmark goals as a check (README "Benchmarks"; the goals, their sources and the noise
# each is allowed are in xtask/src/bench_goals.rs). Runs each bench once, saves its output in
# $BENCH_DIR/<bench>.txt (a temp dir unless set) and fails when a goal is missed by more than
# its noise, or when a goal's result is missing. Timings need a quiet machine: CI runs it after
# the tests, before the soak, with nothing else running. This shared VM still has slow
# minutes: a bench with a goal missed beyond its noise is run once more, and the check fails
# only when the rerun misses too (both verdicts are printed).
#
#   scripts/bench-check.sh         codec, physics, tick, net (about 2 min once built)
#   scripts/bench-check.sh --all   and the renderer's benches on lavapipe: render and
#                                  input_latency (about 4.5 min; builds the client in release)
set -euo pipefail
cd "$(dirname "$0")/.."

all=0
case "${1:-}" in
  "") ;;
  --all) all=1 ;;
  *) echo "usage: scripts/bench-check.sh [--all]" >&2; exit 2 ;;
esac
BENCH_DIR="${BENCH_DIR:-$(mktemp -d)}"
mkdir -p "$BENCH_DIR"
started=$(date +%s)

run() {
  local name=$1; shift
  local t0; t0=$(date +%s)
  if ! cargo bench -q --locked "$@" >"$BENCH_DIR/$name.txt" 2>"$BENCH_DIR/$name.err"; then
    tail -30 "$BENCH_DIR/$name.err"; echo "bench $name failed (output in $BENCH_DIR)" >&2; exit 1
  fi
  echo "bench $name: $(( $(date +%s) - t0 )) s"
}

run codec -p engine-protocol --bench codec
run physics -p engine-sim --bench physics
run tick -p engine-server --bench tick
run net -p engine-server --bench net
if [ "$all" = 1 ]; then
  run render -p engine-client --bench render
  run input_latency -p engine-client --bench input_latency
fi
if ! cargo xtask bench-goals "$BENCH_DIR" | tee "$BENCH_DIR/verdict.txt"; then
  missed=$(grep -E 'MISSED|MISSING' "$BENCH_DIR/verdict.txt" | awk '{print $1}' | sort -u || true)
  [ -n "$missed" ] || exit 1
  echo "bench-check: missed in $(echo $missed | tr '\n' ' ')- measuring again once"
  for name in $missed; do
    case "$name" in
      codec) run codec -p engine-protocol --bench codec ;;
      physics) run physics -p engine-sim --bench physics ;;
      tick) run tick -p engine-server --bench tick ;;
      net) run net -p engine-server --bench net ;;
      render) run render -p engine-client --bench render ;;
      input_latency) run input_latency -p engine-client --bench input_latency ;;
      *) exit 1 ;;
    esac
  done
  cargo xtask bench-goals "$BENCH_DIR"
fi
echo "bench-check: $(( $(date +%s) - started )) s (outputs in $BENCH_DIR)"
