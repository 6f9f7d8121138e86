#!/usr/bin/env bash
# Fuzzing (fuzz/README.md). `scripts/fuzz.sh smoke` runs the fuzz workspace's unit tests,
# builds every target (ASan, libFuzzer), replays each committed corpus under fuzz/corpus/<target>/ and fuzzes each target briefly
# (FUZZ_SMOKE_SECONDS, default 15); `scripts/fuzz.sh long [SECONDS]` fuzzes each target SECONDS
# (default 600) and keeps what it learns in $FUZZ_TARGET_DIR/corpus/<target>. Fails on the
# first crash, leak or hang; the input is saved under fuzz/artifacts/<target>/.
# `scripts/fuzz.sh coverage [TARGET...]` builds the targets with coverage instrumentation
# (`cargo fuzz coverage`), replays the committed and the grown corpus of each and prints the
# lines and functions of the workspace's code they reach, per crate (llvm-cov from rustup's
# llvm-tools, installed when missing).
# Installs cargo-fuzz into /var/tmp/engine-tools when missing. Stable toolchain only:
# RUSTC_BOOTSTRAP=1 lets cargo fuzz pass its -Z flags.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=${1:-smoke}
case "$mode" in
  smoke) seconds=${FUZZ_SMOKE_SECONDS:-15} ;;
  long) seconds=${2:-600} ;;
  coverage) seconds=0 ;;
  *) echo "usage: scripts/fuzz.sh smoke | long [SECONDS] | coverage [TARGET...]" >&2; exit 2 ;;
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

if [ "$mode" = coverage ]; then
  shift
  sysroot_bin="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
  [ -x "$sysroot_bin/llvm-cov" ] || rustup component add llvm-tools
  targets=("$@")
  [ ${#targets[@]} -gt 0 ] || mapfile -t targets < <(cargo fuzz list --fuzz-dir fuzz)
  for t in "${targets[@]}"; do
    corpora=("fuzz/corpus/$t")
    [ -d "$target_dir/corpus/$t" ] && corpora+=("$target_dir/corpus/$t")
    # Its own target dir: the instrumented build must not replace the fuzzing binaries.
    cov_dir="$target_dir-coverage"
    cargo fuzz coverage --fuzz-dir fuzz --target-dir "$cov_dir" "$t" "${corpora[@]}" >"$cov_dir.log" 2>&1 \
      || { tail -30 "$cov_dir.log"; echo "fuzz coverage $t: failed (log: $cov_dir.log)" >&2; exit 1; }
    bin=$(find "$cov_dir" -path "*coverage*" -type f -name "$t" -perm -u+x | head -1)
    count=$(find "${corpora[@]}" -type f | wc -l)
    # Lines and functions of the workspace's own sources (not the fuzz crate, not dependencies),
    # in all and per crate directory.
    "$sysroot_bin/llvm-cov" export -summary-only "$bin" \
        -instr-profile="fuzz/coverage/$t/coverage.profdata" 2>/dev/null \
      | python3 -c '
import json, os, sys
root = os.getcwd() + "/"
target, inputs = sys.argv[1], sys.argv[2]
per, total = {}, [0, 0, 0, 0]
for f in json.load(sys.stdin)["data"][0]["files"]:
    name = f["filename"]
    if not name.startswith(root) or name.startswith(root + "fuzz/"):
        continue
    crate = name[len(root):].split("/")[0]
    s = f["summary"]
    row = per.setdefault(crate, [0, 0, 0, 0])
    for i, v in enumerate((s["lines"]["covered"], s["lines"]["count"], s["functions"]["covered"], s["functions"]["count"])):
        row[i] += v
        total[i] += v
pct = lambda a, b: 100.0 * a / b if b else 0.0
crates = "; ".join(f"{c}/ {pct(r[0], r[1]):.1f} %" for c, r in sorted(per.items()) if r[0])
print(f"{target} ({inputs} inputs): lines {total[0]}/{total[1]} ({pct(total[0], total[1]):.1f} %), functions {total[2]}/{total[3]} ({pct(total[2], total[3]):.1f} %); {crates}")
' "$t" "$count"
  done
  exit 0
fi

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
