#!/usr/bin/env bash
# The test command: sets up the machine (idempotent, including the training packages), then
# checks formatting and lints, runs every test of the workspace (unit, integration,
# multi-process, and each benchmark once), a short fault campaign (and its broken-arm check), a
# recorded episode (its recorder killed once) read back and replayed, the live view,
# the training package's tests, and the smoke version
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
echo "[test] fault campaign, short: each process killed once at a seeded random time, 1% datagram loss; a forger run"
# cargo test builds no chaos binary, and the campaign runs the stack's binaries.
cargo build --quiet --bins
CHAOS=(target/debug/chaos --seed 7 --episode-timeout-s 150 --no-restart-goal
  --duplicate-pct 0 --reorder-pct 0 --bitflip-pct 0 --silence-s 0)
"${CHAOS[@]}" --bin-dir target/debug --kills-per-target 1 --link-always --drop-pct 1 \
  --min-delay-s 0.5 --max-delay-s 3 --forger-runs 1 --work "$SMOKE_DIR/chaos"
echo "[test] fault campaign: the planner SIGKILLed during a recovery command (the link's silence faults the arm first)"
"${CHAOS[@]}" --bin-dir target/debug --kills-per-target 0 --recovery-kill-runs 1 --drop-pct 0 \
  --work "$SMOKE_DIR/chaos_recovery"
echo "[test] fault campaign: an arm_proc built without its step clamp is caught by the safety monitor"
BROKEN="$SMOKE_DIR/broken_arm"
mkdir -p "$BROKEN"
cargo build --quiet -p arm_proc --features broken-step-clamp
cp target/debug/arm_proc "$BROKEN/arm_proc"
for b in world camera_proc perception_proc planner_proc launcher; do ln -sf "$ROOT/target/debug/$b" "$BROKEN/$b"; done
cargo build --quiet -p arm_proc # the real one back in place
"${CHAOS[@]}" --bin-dir "$BROKEN" --kills-per-target 0 --udp-runs 1 --drop-pct 0 \
  --expect-violations --work "$SMOKE_DIR/chaos_broken"
echo "[test] a recorded episode: record_proc SIGKILLed mid-episode and restarted, the stack carries on; both recordings read back; a replay through perception gives the live keypoints"
REC="$SMOKE_DIR/recorded"
mkdir -p "$REC"
REC_NS="t_recorded_$$"
sed -e "s/^namespace = \"untangle\"/namespace = \"$REC_NS\"/" config/stack.toml > "$REC/stack.toml"
UNTANGLE_RECORDING="$REC/episode.mcap" UNTANGLE_GROUND_TRUTH="$REC/ground_truth.txt" \
  UNTANGLE_WORLD_STATE="$REC/world_state.txt" UNTANGLE_SAFETY_MONITOR_DIR="$REC" \
  target/debug/launcher --config "$REC/stack.toml" --record -- --run-dir "$REC" > "$REC/launcher.log" 2>&1 &
LAUNCHER=$!
# Killed once its first chunks are on disk, a few seconds into the episode.
for _ in $(seq 1 600); do [ -s "$REC/episode.mcap" ] && break; sleep 0.1; done
sleep 8
pkill -KILL -f "record_proc --config $REC/stack.toml" || { echo "[test] no record_proc to kill" >&2; cat "$REC/launcher.log" >&2; exit 1; }
wait "$LAUNCHER" || { echo "[test] the recorded episode failed:" >&2; tail -40 "$REC/launcher.log" >&2; exit 1; }
grep -q ", untangled" "$REC/ground_truth.txt" || { echo "[test] the recorded episode did not untangle: $(cat "$REC/ground_truth.txt")" >&2; exit 1; }
grep -q "restarted record_proc" "$REC/launcher.log" || { echo "[test] the launcher did not restart record_proc:" >&2; grep record_proc "$REC/launcher.log" >&2; exit 1; }
"$ROOT/.deps/venv/bin/python" scripts/check_recording.py killed "$REC/episode.mcap"
"$ROOT/.deps/venv/bin/python" scripts/check_recording.py closed "$REC/episode-1.mcap"
target/debug/replay_check --config "$REC/stack.toml" "$REC/episode-1.mcap"
find /dev/shm /tmp/iceoryx2 -name "${REC_NS}_*" -delete 2>/dev/null || true
echo "[test] the live view: a Foxglove WebSocket client subscribes to the frames and decodes one"
"$ROOT/.deps/venv/bin/python" scripts/check_recording.py live target/debug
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
