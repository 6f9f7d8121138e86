#!/usr/bin/env bash
# Fuzzing (fuzz/README.md). `scripts/fuzz.sh smoke` runs the fuzz workspace's unit tests,
# builds every target (ASan, libFuzzer), replays each committed corpus under fuzz/corpus/<target>/ and fuzzes each target briefly
# (FUZZ_SMOKE_SECONDS, default 15); `scripts/fuzz.sh long [SECONDS]` fuzzes each target SECONDS
# (default 600) and keeps what it learns in $FUZZ_TARGET_DIR/corpus/<target>. Fails on the
# first crash, leak or hang; the input is saved under fuzz/artifacts/<target>/.
# Installs cargo-fuzz into /var/tmp/engine-tools when missing. Stable toolchain only:
# RUSTC_BOOTSTRAP=1 lets cargo fuzz pass its -Z flags.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=${1:-smoke}
case "$mode" in
  smoke) seconds=${FUZZ_SMOKE_SECONDS:-15} ;;
  long) seconds=${2:-600} ;;
  *) echo "usage: scripts/fuzz.sh smoke | long [SECONDS]" >&2; exit 2 ;;
esac

tools=/var/tmp/engine-tools
export PATH="$tools/bin:$PATH"
command -v cargo-fuzz >/dev/null 2>&1 || cargo install --locked cargo-fuzz --root "$tools"
export RUSTC_BOOTSTRAP=1
target_dir=${FUZZ_TARGET_DIR:-/var/tmp/engine-fuzz-target}
# The fuzz workspace's own unit tests (the seed generators, the record formats) build without
# sanitizers, next to the main workspace's test builds.
test_target_dir=${CARGO_TARGET_DIR:-/var/tmp/engine-target}
# The main workspace's target dir and flags must not leak into the sanitizer build.
unset CARGO_TARGET_DIR RUSTFLAGS

started=$(date +%s)
cargo fmt --manifest-path fuzz/Cargo.toml -- --check
(unset RUSTC_BOOTSTRAP; cargo test -q --locked --manifest-path fuzz/Cargo.toml --lib --target-dir "$test_target_dir")
cargo fuzz build --fuzz-dir fuzz --target-dir "$target_dir"
bin_dir="$target_dir/x86_64-unknown-linux-gnu/release"
echo "fuzz build: $(( $(date +%s) - started )) s"

summary=()
for t in $(cargo fuzz list --fuzz-dir fuzz); do
  seeds="fuzz/corpus/$t"
  artifacts="fuzz/artifacts/$t"
  mkdir -p "$artifacts"
  if [ "$mode" = smoke ]; then
    work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
  else
    work="$target_dir/corpus/$t"; mkdir -p "$work"
  fi
  log=$(mktemp)
  flags=(-artifact_prefix="$artifacts/" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1)
  # Replay: every committed input once, nothing generated.
  if ! "$bin_dir/$t" "${flags[@]}" -runs=0 "$seeds" >"$log" 2>&1; then
    tail -40 "$log"; echo "fuzz $t: a committed corpus input fails" >&2; exit 1
  fi
  replayed=$(find "$seeds" -type f | wc -l)
  if ! "$bin_dir/$t" "${flags[@]}" -max_total_time="$seconds" "$work" "$seeds" >"$log" 2>&1; then
    tail -60 "$log"; echo "fuzz $t: crash, saved under $artifacts/ (see fuzz/README.md)" >&2; exit 1
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1)
  summary+=("$t: replayed $replayed seeds, ${runs:-?} runs in ${seconds} s, ${cov:-cov: ?}")
  rm -f "$log"
  if [ "$mode" = smoke ]; then rm -rf "$work"; trap - EXIT; fi
done
printf '%s\n' "${summary[@]}"
echo "fuzz $mode: ${#summary[@]} targets clean in $(( $(date +%s) - started )) s"
