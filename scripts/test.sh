#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what the tests need when it is missing,
# then checks formatting, lints, the committed assets, runs every test, the bench goals, the CI
# soak and the fuzz smoke, and checks the supply chain.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
# CPU Vulkan (lavapipe) and a virtual X display for the renderer and window tests.
[ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] || [ -e /usr/share/vulkan/icd.d/lvp_icd.json ] || need_apt+=(mesa-vulkan-drivers libvulkan1)
command -v Xvfb >/dev/null 2>&1 || need_apt+=(xvfb)
# GL through EGL on Mesa's llvmpipe: the renderer's GL backend renders the same goldens.
{ [ -e /usr/lib/x86_64-linux-gnu/libEGL.so.1 ] || [ -e /usr/lib/aarch64-linux-gnu/libEGL.so.1 ]; } || need_apt+=(libegl1)
ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1 || need_apt+=(libgl1-mesa-dri)
# Synthetic keyboard and mouse input for the window test (client/tests/window_xvfb.rs).
command -v xdotool >/dev/null 2>&1 || need_apt+=(xdotool)
# A real browser for the soak's HTML report test (soak/tests/report_html.rs).
command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "installing: ${need_apt[*]}"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi
command -v cargo-nextest >/dev/null 2>&1 || cargo install --locked cargo-nextest

echo "== fmt";    cargo fmt --all -- --check
echo "== clippy"; cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== assets"; cargo xtask gen-assets --check
# --- hostile-peer suite: the aioquic peer's virtual environment (issue 8; tests/peers/) ---
ENGINE_VENV="${ENGINE_VENV:-/var/tmp/engine-venv}"
export ENGINE_VENV
if ! "$ENGINE_VENV/bin/python3" -c "import aioquic" >/dev/null 2>&1; then
  echo "creating $ENGINE_VENV (aioquic for tests/peers/aioquic_peer.py)"
  python3 -m venv "$ENGINE_VENV"
  "$ENGINE_VENV/bin/pip" install -q aioquic==1.9.3
fi
# --- end hostile-peer suite ---
# --- deploy manifests (issue 20; xtask/deploy/): validated offline against the Agones CRDs and
# swagger in ../shared/agones/ and the Kubernetes schemas kubernetes-validate ships ---
if ! "$ENGINE_VENV/bin/python3" -c "import kubernetes_validate, yaml, jsonschema" >/dev/null 2>&1; then
  echo "installing kubernetes-validate into $ENGINE_VENV (deploy-check)"
  "$ENGINE_VENV/bin/pip" install -q kubernetes-validate==1.37.0 jsonschema==4.26.0 PyYAML==6.0.5
fi
echo "== deploy"; cargo xtask deploy-check
# --- end deploy manifests ---
echo "== tests";  cargo nextest run --workspace --locked --no-fail-fast

# The bench goals (README "Benchmarks"; xtask/src/bench_goals.rs): the codec, physics, tick and
# net benches once, on the quiet machine the tests leave; fails when a goal is missed by more
# than its documented noise.
echo "== bench goals"; BENCH_DIR="${BENCH_DIR:-$(mktemp -d)}" ./scripts/bench-check.sh

# The CI soak (issue 7; README "Soak tests"): 32 bots for 2 minutes with 10 % churn per minute
# over loopback QUIC must pass the default thresholds (0 panics and invariant violations, tick
# p99 <= 50 % of the budget, max tick (CPU time) <= budget, live-heap growth <= 5 % after
# warm-up, per-client outbound within the cap). A release build, as servers are run. The
# reports stay in $SOAK_DIR (a temp dir unless set) with any reproduction file. One run, no
# rerun: a tick whose interval saw hypervisor steal is reported apart and not judged (its CPU
# clock ran while the VM was off the core), and the slowest ticks are named in the report with
# what happened in them, so a slow tick is a finding to trace, not noise to retry away.
echo "== soak"
SOAK_DIR="${SOAK_DIR:-$(mktemp -d)}"
if ! MALLOC_ARENA_MAX=2 cargo run -q --release --locked -p engine-soak --bin soak -- run \
  --bots 32 --duration 2m --churn 0.1 --seed 2011 --report "$SOAK_DIR/soak.json" \
  --report-html "$SOAK_DIR/soak.html" --out-dir "$SOAK_DIR/run"; then
  echo "soak failed (report: $SOAK_DIR/soak.json)"; exit 1
fi

# --- fuzzing and supply chain (issue 8; fuzz/README.md) ---
echo "== fuzz";   ./scripts/fuzz.sh smoke
echo "== supply chain"
cargo xtask lock-policy
# The RustSec advisories, offline, against the snapshot next to the checkout (issue 19).
cargo xtask audit
# cargo-deny repeats the bans and sources with its own reading of the lock when it is installed
# (`cargo install --locked cargo-deny --root /var/tmp/engine-tools`, ~10 min to build, so CI
# does not build it).
export PATH="/var/tmp/engine-tools/bin:$PATH"
if command -v cargo-deny >/dev/null 2>&1; then
  # cargo metadata (under cargo-deny) needs every locked crate downloaded, other platforms too.
  cargo fetch --locked -q
  cargo deny --offline check bans sources
fi
# --- end fuzzing and supply chain ---
