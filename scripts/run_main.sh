#!/usr/bin/env bash
# The main job. Until the stack can untangle (step 6) it runs what exists: the world process
# serves the simulated dVRK over UDP in the sawSocketStreamer format; arm_proc streams joint
# setpoints to it at 1 kHz; the camera process streams frames through iceoryx2 to the
# perception process, which checks every frame and reports the hand-off latency; the planner
# process runs the arm check (a Hold, a refused NaN command, a Node Deletion, a Reidemeister
# move, home). Then everything is shut down with SIGTERM and the shared memory is left clean.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

bash scripts/setup.sh
source scripts/env.sh
echo "[main] building (release)"
cargo build --release --quiet --workspace --bins

BIN="$ROOT/target/release"
SECONDS_TO_RUN="${SECONDS_TO_RUN:-1}"
pids=()
stop_all() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
}
trap stop_all EXIT

"$BIN/world" "$@" & pids+=($!)
"$BIN/arm_proc" "$@" & pids+=($!)
"$BIN/perception_proc" "$@" & pids+=($!)
sleep 0.3
"$BIN/camera_proc" "$@" & pids+=($!)

echo "[main] arm check through planner_proc (primitives on the simulated dVRK)"
check=0
"$BIN/planner_proc" "$@" || check=$?
sleep "$SECONDS_TO_RUN"
echo "[main] stopping the processes (SIGTERM)"
stop_all
trap - EXIT
if [ "$check" -ne 0 ]; then
  echo "[main] FAILED: the arm check did not pass"
  exit 1
fi
echo "[main] done"
