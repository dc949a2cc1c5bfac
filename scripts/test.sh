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

# Each step's time, printed when the command ends (docs/TESTING.md keeps the table).
STEP=""
STEP_T0=$SECONDS
TIMES=()
step() {
  [ -z "$STEP" ] || TIMES+=("$(printf '%6d s  %s' $((SECONDS - STEP_T0)) "$STEP")")
  STEP="$1"
  STEP_T0=$SECONDS
  [ -z "$1" ] || echo "[test] $1"
}
SMOKE_DIR="$(mktemp -d)"
finish() {
  local rc=$?
  step ""
  echo "[test] step times (rc $rc, $SECONDS s in all):"
  printf '[test] %s\n' "${TIMES[@]}"
  rm -rf "$SMOKE_DIR"
}
trap finish EXIT

step "setup (idempotent)"
bash scripts/setup.sh --training
source scripts/env.sh

step "cargo fmt --check"
cargo fmt --all -- --check
step "cargo clippy -D warnings, and the build: every target of the workspace once (tests, benches, binaries; the dev profile)"
# One compile for both. clippy-driver is rustc with clippy's lints: as the workspace's compiler
# (what `cargo clippy` makes it, over `cargo check`) it lints every target while it builds it,
# and the dependencies are compiled once, not checked for clippy and then built again.
# CLIPPY_ARGS is how `cargo clippy -- -D warnings` hands clippy-driver its flags.
export RUSTC_WORKSPACE_WRAPPER=clippy-driver
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
# That hand-over is clippy's, not a documented interface: a lint it no longer denies must fail
# this step, not pass it silently. A crate with a clippy warning is refused, a clean one is not.
PROBE="$SMOKE_DIR/clippy_probe"
mkdir -p "$PROBE"
printf 'fn main() {\n    let v = vec![1];\n    let _ = v.len() == 0;\n}\n' > "$PROBE/linted.rs"
printf 'fn main() {}\n' > "$PROBE/clean.rs"
probe() { clippy-driver rustc "$PROBE/$1.rs" --crate-name "$1" --edition 2021 --emit=metadata --out-dir "$PROBE" 2>/dev/null; }
if probe linted || ! probe clean; then
  echo "[test] clippy-driver with CLIPPY_ARGS no longer denies clippy's warnings: run cargo clippy -- -D warnings instead" >&2
  exit 1
fi
# The workspace but the two-host gateways (net_gateway): Zenoh is a hundred crates, two minutes
# of this machine's build, and its checks need network namespaces: scripts/test_two_hosts.sh
# lints, tests and runs it. What crosses between the hosts (gateway_wire) is tested here. The
# launcher's tests build with the same selection (launcher/tests/common), so nothing is
# compiled twice.
WORKSPACE=(--workspace --exclude net_gateway)
# One build for everything below: the tests, the smoke retrain's binaries, the campaign and
# the recorded episode all run what this builds (features unified as in the tests).
cargo build "${WORKSPACE[@]}" --all-targets --quiet
# The broken arm (built without its step clamp, for the safety monitor's check at the end) is
# compiled now, while no test runs: the build replaces target/debug/arm_proc, which the tests and
# the campaigns run. The real one is put back by copy, not rebuilt (--remove-destination: cargo
# hard-links target/debug/arm_proc to its build, which must keep the broken binary it holds).
BROKEN="$SMOKE_DIR/broken_arm"
mkdir -p "$BROKEN"
cp target/debug/arm_proc "$BROKEN/arm_proc.real"
# The whole workspace selected, its arm_proc binary built: cargo unifies features over the
# selected crates, and `-p arm_proc` alone gave some thirty dependencies (syn, proc-macro2, libc,
# the rustdds stack) other features than the build above, compiled again (~100 s); selected
# with the workspace, only arm_proc and the crossbeam crates it links are compiled again.
cargo build --quiet "${WORKSPACE[@]}" --bin arm_proc --features arm_proc/broken-step-clamp
cp target/debug/arm_proc "$BROKEN/arm_proc"
cp --remove-destination "$BROKEN/arm_proc.real" target/debug/arm_proc
for b in world camera_proc perception_proc planner_proc launcher; do ln -sf "$ROOT/target/debug/$b" "$BROKEN/$b"; done
step "training: smoke retrain (datagen smoke preset -> train, export, check, cards)"
bash scripts/train_all.sh --smoke --data "$SMOKE_DIR/data" --models "$SMOKE_DIR/models" \
  --bin-dir target/debug
for f in hulk.onnx loki.onnx spiderman.onnx hulk.md loki.md spiderman.md spiderman_ref.png heldout_states.jsonl; do
  [ -s "$SMOKE_DIR/models/$f" ] || { echo "[test] smoke retrain did not write $f" >&2; exit 1; }
done
# The DAgger round's states reached the training split, and the approach frames (tools in view).
grep -Eq '"train": \{[^}]*"approach_states": [1-9][0-9]*, "policy_states": [1-9]' "$SMOKE_DIR/data/manifest.json" \
  || { echo "[test] the smoke dataset lacks the policy's or the approach states:" >&2; cat "$SMOKE_DIR/data/manifest.json" >&2; exit 1; }
step "training: pytest"
(cd training && "$ROOT/.deps/venv/bin/python" -m pytest -q -p no:cacheprovider)
step "cargo test"
# Test namespaces are named t_*: what an earlier, interrupted run left is not this run's.
test_namespace_files() { find /dev/shm /tmp/iceoryx2 -name 't_*' 2>/dev/null || true; }
test_namespace_files | xargs -r rm -f
cargo test "${WORKSPACE[@]}" --all-targets
# The whole-stack checks, one after another. Side by side (two stacks on the two cores) they took
# half the time, but the starved arm_proc then broke the safety monitor's rule for the first goal
# after a silence (docs/TESTING.md): the suite checks the stack, not the machine's load.
# Four actions an episode: the faults are done within the first few, and the knot's remaining
# actions added minutes to the suite, not checks.
CHAOS=(target/debug/chaos --seed 7 --episode-timeout-s 150 --no-restart-goal --max-actions 4
  --duplicate-pct 0 --reorder-pct 0 --bitflip-pct 0 --silence-s 0)
campaign_short() {
  "${CHAOS[@]}" --bin-dir target/debug --kills-per-target 1 --power-cuts 1 --link-always \
    --drop-pct 1 --min-delay-s 0.5 --max-delay-s 3 --forger-runs 1 --base-port 43000 \
    --work "$SMOKE_DIR/chaos"
}
campaign_recovery_kill() {
  "${CHAOS[@]}" --bin-dir target/debug --kills-per-target 0 --recovery-kill-runs 1 --drop-pct 0 \
    --base-port 44000 --work "$SMOKE_DIR/chaos_recovery"
}
campaign_broken_arm() {
  "${CHAOS[@]}" --bin-dir "$BROKEN" --kills-per-target 0 --udp-runs 1 --drop-pct 0 \
    --base-port 45000 --expect-violations --work "$SMOKE_DIR/chaos_broken"
}
# The link over ROS 2 CRTK (DDS) instead of UDP: each process killed once, as in the short
# campaign, the world serving the CRTK topics; a restarted world is disabled until arm_proc's
# reset brings it up again (enable, home). A DDS domain no other check uses.
campaign_crtk() {
  "${CHAOS[@]}" --bin-dir target/debug --kills-per-target 1 \
    --crtk-domain 91 --min-delay-s 0.5 --max-delay-s 3 --base-port 46000 --work "$SMOKE_DIR/chaos_crtk"
}
recorded_episode() {
  local rec="$SMOKE_DIR/recorded" ns="t_recorded_$$" launcher
  mkdir -p "$rec"
  # Four actions, as in the campaigns: the recorder is killed in the first, and what the check
  # reads back (both recordings, the replay) does not grow with the episode.
  sed -e "s/^namespace = \"untangle\"/namespace = \"$ns\"/" \
    -e "s/^max_actions = [0-9]*/max_actions = 4/" config/stack.toml > "$rec/stack.toml"
  grep -q "^max_actions = 4 " "$rec/stack.toml" || { echo "[test] could not cap the recorded episode's actions" >&2; return 1; }
  UNTANGLE_RECORDING="$rec/episode.mcap" UNTANGLE_GROUND_TRUTH="$rec/ground_truth.txt" \
    UNTANGLE_WORLD_STATE="$rec/world_state.txt" UNTANGLE_SAFETY_MONITOR_DIR="$rec" \
    target/debug/launcher --config "$rec/stack.toml" --record -- --run-dir "$rec" > "$rec/launcher.log" 2>&1 &
  launcher=$!
  # Killed once its first chunks are on disk, a few seconds into the episode.
  for _ in $(seq 1 600); do [ -s "$rec/episode.mcap" ] && break; sleep 0.1; done
  sleep 8
  pkill -KILL -f "record_proc --config $rec/stack.toml" || { echo "[test] no record_proc to kill" >&2; cat "$rec/launcher.log" >&2; return 1; }
  wait "$launcher" || { echo "[test] the recorded episode failed:" >&2; tail -40 "$rec/launcher.log" >&2; return 1; }
  # The stack carried on: the planner ended the episode on its own judgement of the cable (Eq. 4,
  # the action cap, the workspace), not on a fault. Whether the knot came apart is the policy's
  # score (the evaluation's table), not the recorder's: the same knot is untangled in most
  # episodes and not in some, as the closed loop's timing varies.
  grep -qE '"kind":"end".*"end_kind":"(untangled|no_progress|action_cap|out_of_reach)"' "$rec/journal.jsonl" || {
    echo "[test] the recorded episode did not end on the planner's judgement of the cable:" >&2
    grep '"kind":"end"' "$rec/journal.jsonl" >&2 || echo "[test] (no End record in its journal)" >&2
    tail -40 "$rec/launcher.log" >&2
    return 1
  }
  [ -s "$rec/ground_truth.txt" ] || { echo "[test] the world wrote no ground truth" >&2; return 1; }
  echo "[test] the recorded episode: $(grep -m1 '"kind":"end"' "$rec/journal.jsonl" | sed 's/.*"reason":"\([^"]*\)".*/\1/'); $(cat "$rec/ground_truth.txt")"
  grep -q "restarted record_proc" "$rec/launcher.log" || { echo "[test] the launcher did not restart record_proc:" >&2; grep record_proc "$rec/launcher.log" >&2; return 1; }
  "$ROOT/.deps/venv/bin/python" scripts/check_recording.py killed "$rec/episode.mcap"
  "$ROOT/.deps/venv/bin/python" scripts/check_recording.py closed "$rec/episode-1.mcap"
  target/debug/replay_check --config "$rec/stack.toml" "$rec/episode-1.mcap"
  find /dev/shm /tmp/iceoryx2 -name "${ns}_*" -delete 2>/dev/null || true
}
live_view() {
  "$ROOT/.deps/venv/bin/python" scripts/check_recording.py live target/debug
}
# The dependency cuts of docs/ARCHITECTURE.md: CRATE [cargo tree flags] must not link DEP
# (what its build links: normal and build dependencies; its tests may use more).
refuse_dependency() {
  local dep="$1" crate="$2"; shift 2
  if cargo tree -p "$crate" "$@" -e normal,build --prefix none | grep -qw "^$dep"; then
    echo "[test] $crate $* links $dep" >&2; return 1
  fi
}
dependency_cuts() {
  refuse_dependency arm_proc world
  refuse_dependency opencv planner_proc
  refuse_dependency sim camera_proc --no-default-features
  refuse_dependency sim register --no-default-features
  # The robot build's unit tests (clippy-driver lints it too). It compiles camera_proc and some
  # of its dependencies again, with other features.
  cargo test -p camera_proc --no-default-features --lib
}
step "fault campaign, short: each process killed once at a seeded random time, a power cut of the robot PC, 1% datagram loss; a forger run"
campaign_short
step "fault campaign: the planner SIGKILLed during a recovery command (the link's silence faults the arm first)"
campaign_recovery_kill
step "fault campaign over ROS 2 CRTK: each process SIGKILLed once, the robot link on DDS (the world's CRTK front end)"
campaign_crtk
step "fault campaign: an arm_proc built without its step clamp is caught by the safety monitor"
campaign_broken_arm
step "a recorded episode: record_proc SIGKILLed mid-episode and restarted, the stack carries on; both recordings read back; a replay through perception gives the live keypoints"
recorded_episode
step "the live view: a Foxglove WebSocket client subscribes to the frames and decodes one"
live_view
step "dependency direction (the world never uses the controller, the planner no OpenCV, a robot camera or registration no simulator)"
dependency_cuts
step "no iceoryx2 file of a test namespace left behind"
LEFT="$(test_namespace_files)"
[ -z "$LEFT" ] || { echo "[test] the tests left iceoryx2 files behind:" >&2; echo "$LEFT" >&2; exit 1; }
