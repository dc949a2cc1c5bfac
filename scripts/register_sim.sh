#!/usr/bin/env bash
# Camera registration in simulation, then an episode on what it found. The simulated camera is
# moved 1 cm along the table's x and turned 2 degrees about its own y from where the shipped
# calibration pairs put it; `register` moves PSM1 through its poses (arm_proc, camera_proc and
# the world up, no planner) and writes the registration; then the main job runs with the
# camera still moved and `calibration.file` naming that registration. Everything lands in one
# run folder: the configurations, the registration, the truth it is compared with, the logs.
#   bash scripts/register_sim.sh [--no-episode]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
EPISODE=1
[[ "${1:-}" == "--no-episode" ]] && EPISODE=0

bash scripts/setup.sh
source scripts/env.sh
echo "[register] building (release)"
cargo build --release --quiet --workspace --exclude net_gateway --bins

RUN_DIR="runs/register-$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$RUN_DIR"
moved() {
  sed -e 's/^sim_offset_m = \[0.0, 0.0, 0.0\]/sim_offset_m = [0.01, 0.0, 0.0]/' \
      -e 's/^sim_tilt_deg = \[0.0, 0.0, 0.0\]/sim_tilt_deg = [0.0, 2.0, 0.0]/' config/stack.toml
}
moved | sed -e 's/^sim_marker = false/sim_marker = true/' \
  -e 's/^namespace = "untangle"/namespace = "untangle_register"/' > "$RUN_DIR/register.toml"
# The recovery points w_l, w_c, w_r are pixels of the camera's image: the moved camera sees the
# shipped ones about 3 cm (84 px) further right on the table, w_r outside the box. A lab picks
# them again in its image; here, the shipped table points seen by the moved camera.
moved | sed -e "s|^file = \"\"|file = \"$RUN_DIR/registration.toml\"|" \
  -e 's/^w_l_px = \[120.0, 240.0\]/w_l_px = [36.0, 240.0]/' \
  -e 's/^w_c_px = \[320.0, 240.0\]/w_c_px = [236.0, 240.0]/' \
  -e 's/^w_r_px = \[520.0, 240.0\]/w_r_px = [436.0, 240.0]/' > "$RUN_DIR/episode.toml"
grep -q '^w_r_px = \[436.0, 240.0\]' "$RUN_DIR/episode.toml"
grep -q '^sim_marker = true' "$RUN_DIR/register.toml"
grep -q "^file = \"$RUN_DIR/registration.toml\"" "$RUN_DIR/episode.toml"

echo "[register] the arm, the camera and the world up (no planner)"
target/release/launcher --config "$RUN_DIR/register.toml" --only world,arm_proc,camera_proc \
  > "$RUN_DIR/stack.log" 2>&1 &
STACK=$!
trap 'kill -INT $STACK 2>/dev/null || true; wait $STACK 2>/dev/null || true' EXIT
start=$(date +%s)
rc=0
target/release/register --config "$RUN_DIR/register.toml" --out "$RUN_DIR/registration.toml" \
  2>&1 | tee "$RUN_DIR/register.log" || rc=$?
echo "[register] $(( $(date +%s) - start )) s"
kill -INT $STACK; wait $STACK || true
trap - EXIT
if (( rc != 0 )) || [[ ! -f "$RUN_DIR/registration.toml" ]]; then
  echo "[register] register failed (exit $rc): $RUN_DIR/register.log"; exit 1
fi
target/release/register --config "$RUN_DIR/register.toml" --compare-with-sim "$RUN_DIR/registration.toml" \
  | tee "$RUN_DIR/truth.txt"

if (( EPISODE )); then
  echo "[register] the main job on the registration"
  bash scripts/run_main.sh --config "$RUN_DIR/episode.toml" 2>&1 | tee "$RUN_DIR/episode.log"
fi
