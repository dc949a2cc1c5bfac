#!/usr/bin/env bash
# The main job: sets up, builds (release) and runs the full stack in simulation on the seeded
# tier-1 knot of config/stack.toml ([world] tier, seed). The launcher starts world (the simulated
# dVRK and cable), arm_proc, camera_proc, perception_proc and planner_proc, with restart on
# failure; the planner runs Algorithm 1 (policy planner.policy) and prints a line per action;
# when it ends, the launcher stops everything with SIGTERM and checks the shared memory is
# clean. Then `report` draws the run folder's report. The run folder (runs/main-<time>/) holds
# the journal, the recording (episode.mcap: every bus stream, for Foxglove), the frames, the
# simulator's ground truth (ground_truth.txt), the annotated
# figures (figures/step_NNN.png, figures/episode.png) and report.md with the latency summary
# and that ground truth.
#   bash scripts/run_main.sh [--config FILE]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

bash scripts/setup.sh
source scripts/env.sh
echo "[main] building (release)"
cargo build --release --quiet --workspace --exclude net_gateway --bins

RUN_DIR="$ROOT/runs/main-$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$RUN_DIR"
export UNTANGLE_GROUND_TRUTH="$RUN_DIR/ground_truth.txt"
# A restarted world says so here, and resumes the cable it keeps in world_state.txt; the
# simulated dVRK's safety monitor leaves its counts beside them.
export UNTANGLE_WORLD_STARTS="$RUN_DIR/world_starts.txt"
export UNTANGLE_WORLD_STATE="$RUN_DIR/world_state.txt"
export UNTANGLE_SAFETY_MONITOR_DIR="$RUN_DIR"
# record_proc (started by --record) writes every bus stream here: open it in Foxglove.
export UNTANGLE_RECORDING="$RUN_DIR/episode.mcap"
echo "[main] run folder: $RUN_DIR"
rc=0
"$ROOT/target/release/launcher" --record "$@" -- --run-dir "$RUN_DIR" || rc=$?

# After the launcher: by then the world has written its ground truth at its shutdown, and the
# report reads it from the run folder. A report that cannot be written is said, not fatal: the
# checks below judge the episode.
if ! "$ROOT/target/release/report" "$RUN_DIR"; then
  echo "[main] report not written"
fi
echo "[main] outcome: $(grep -m1 '"kind":"end"' "$RUN_DIR/journal.jsonl" | sed 's/.*"reason":"\([^"]*\)".*/\1/' || echo 'no end record')"
[[ -f "$UNTANGLE_GROUND_TRUTH" ]] && echo "[main] ground truth: $(cat "$UNTANGLE_GROUND_TRUTH")"
echo "[main] report: $RUN_DIR/report.md"
echo "[main] recording: $RUN_DIR/episode.mcap (Foxglove: deploy/foxglove/untangle.json)"
if [[ "$rc" -ne 0 ]]; then
  echo "[main] FAILED: the launcher exited with status $rc"
  exit "$rc"
fi
if ! grep -q ", untangled" "$UNTANGLE_GROUND_TRUTH" 2>/dev/null; then
  echo "[main] the episode ended but the cable is not untangled"
  exit 1
fi
echo "[main] done: untangled"
