#!/usr/bin/env bash
# The test command: sets up the machine (idempotent, including the training packages), then
# checks formatting and lints, runs every test of the workspace (unit, integration,
# multi-process, and each benchmark once), the training package's tests, and the smoke version
# of the full retrain (tiny simulator datasets, one short epoch per model, ONNX export, load
# and comparison against PyTorch).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

bash scripts/setup.sh --training
source scripts/env.sh

echo "[test] cargo fmt --check"
cargo fmt --all -- --check
echo "[test] cargo clippy"
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "[test] training: smoke retrain (datagen smoke preset -> train, export, check, cards)"
SMOKE_DIR="$(mktemp -d)"
trap 'rm -rf "$SMOKE_DIR"' EXIT
bash scripts/train_all.sh --smoke --data "$SMOKE_DIR/data" --models "$SMOKE_DIR/models"
for f in hulk.onnx loki.onnx spiderman.onnx hulk.md loki.md spiderman.md spiderman_ref.png heldout_states.jsonl; do
  [ -s "$SMOKE_DIR/models/$f" ] || { echo "[test] smoke retrain did not write $f" >&2; exit 1; }
done
# The DAgger round's states reached the training split, and the approach frames (tools in view).
grep -Eq '"train": \{[^}]*"approach_states": [1-9][0-9]*, "policy_states": [1-9]' "$SMOKE_DIR/data/manifest.json" \
  || { echo "[test] the smoke dataset lacks the policy's or the approach states:" >&2; cat "$SMOKE_DIR/data/manifest.json" >&2; exit 1; }
echo "[test] training: pytest"
(cd training && "$ROOT/.deps/venv/bin/python" -m pytest -q -p no:cacheprovider)
echo "[test] cargo test"
# Test namespaces are named t_*: what an earlier, interrupted run left is not this run's.
test_namespace_files() { find /dev/shm /tmp/iceoryx2 -name 't_*' 2>/dev/null || true; }
test_namespace_files | xargs -r rm -f
cargo test --workspace --all-targets
echo "[test] no iceoryx2 file of a test namespace left behind"
LEFT="$(test_namespace_files)"
[ -z "$LEFT" ] || { echo "[test] the tests left iceoryx2 files behind:" >&2; echo "$LEFT" >&2; exit 1; }
# The dependency cuts of docs/ARCHITECTURE.md: CRATE [cargo tree flags] must not link DEP.
refuse_dependency() {
  local dep="$1" crate="$2"; shift 2
  if cargo tree -p "$crate" "$@" --prefix none | grep -qw "^$dep"; then
    echo "[test] $crate $* links $dep" >&2; exit 1
  fi
}
echo "[test] dependency direction (the world never uses the controller, the planner no OpenCV, a robot camera no simulator)"
refuse_dependency arm_proc world
refuse_dependency opencv planner_proc
refuse_dependency sim camera_proc --no-default-features
cargo test -p camera_proc --no-default-features --lib
# The fault campaign, short: a kill of every process at seeded random times while the robot link
# loses 1 % of its datagrams; chaos fails on any required zero broken (safety violations,
# commands executed twice, journal records lost, an episode without its End record, a missing
# arm outcome, a process not restarted, shared memory left). Restart times are the full
# campaign's to judge (release, README: fault injection), not a debug build's. Then the same campaign catches an arm
# built on purpose without its step clamp (arm_proc's feature broken-step-clamp, built aside).
echo "[test] fault campaign, short (a SIGKILL of every process, 1 % datagram loss)"
CHAOS=(--link-always --drop-pct 1 --duplicate-pct 0 --reorder-pct 0 --bitflip-pct 0 --silence-s 0
  --min-delay-s 0.5 --max-delay-s 3 --episode-timeout-s 150 --seed 7 --no-restart-goal)
"$ROOT/target/debug/chaos" --bin-dir "$ROOT/target/debug" --kills-per-target 1 "${CHAOS[@]}" \
  --work "$SMOKE_DIR/chaos"
echo "[test] fault campaign: the safety monitor catches an arm without its step clamp"
BROKEN="$SMOKE_DIR/broken-arm"
mkdir -p "$BROKEN"
cargo build --quiet -p arm_proc --features broken-step-clamp
cp "$ROOT/target/debug/arm_proc" "$BROKEN/arm_proc"
cargo build --quiet -p arm_proc
for b in launcher world camera_proc perception_proc planner_proc; do ln -sf "$ROOT/target/debug/$b" "$BROKEN/$b"; done
"$ROOT/target/debug/chaos" --bin-dir "$BROKEN" --kills-per-target 0 --udp-runs 1 "${CHAOS[@]}" \
  --drop-pct 0 --work "$SMOKE_DIR/chaos-broken" --expect-violations
