#!/usr/bin/env bash
# What record_proc costs the stack: PAIRS pairs of the main job's episode (release, the knot of
# config/stack.toml), one with the recorder (`launcher --record`) and one without, alternated so
# that a busy spell of the machine falls on both. Prints one row an episode from the lines the
# processes say at exit: arm_proc's `loop at exit` (ticks, missed deadlines, lateness),
# camera_proc's overrun periods and record_proc's `recorder cost`, and from the episode's journal
# its decision latencies (frame capture to the command leaving the planner, `decision_ms`) and
# how it ended; then the decision latencies of all episodes pooled, with and without the
# recorder. benches/RESULTS.md quotes it.
#   bash benches/recorder_cost.sh [PAIRS]     (default 3; about a minute a pair)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PAIRS="${1:-3}"

bash scripts/setup.sh
source scripts/env.sh
cargo build --release --quiet --workspace --exclude net_gateway --bins

WORK="$(mktemp -d)"
KEEP=0 # an episode whose lines are not all there keeps the folder for a look
trap '[ "$KEEP" = 1 ] && echo "[bench] logs kept in $WORK" >&2 || rm -rf "$WORK"' EXIT
NS="bench_rec_$$"
sed -e "s/^namespace = \"untangle\"/namespace = \"$NS\"/" config/stack.toml > "$WORK/stack.toml"

# The value of "KEY":N in the last line of LOG that holds PATTERN.
# (Absent, it is empty: without the recorder there is no recorder line.)
last_line() { grep "$2" "$1" | tail -1 || true; }
json_field() { last_line "$1" "$2" | sed -n "s/.*\"$3\":\([0-9.]*\).*/\1/p"; }
# p50 / p99 of the decision latencies in FILE (one per line, ms), as the stack's `stats` defines
# them: the median (the mean of the middle two for an even count), p99 by nearest rank.
quantiles() {
  python3 - "$1" <<'PY'
import math, sys
v = sorted(float(x) for x in open(sys.argv[1]) if x.strip())
if not v:
    print("-"); sys.exit()
n = len(v)
median = v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2
p99 = v[max(0, math.ceil(0.99 * n) - 1)]
print(f"{median:.1f} / {p99:.1f} ({n})")
PY
}

episode() {
  local label="$1" run="$WORK/$1-$2"; shift 2
  mkdir -p "$run"
  UNTANGLE_RECORDING="$run/episode.mcap" UNTANGLE_GROUND_TRUTH="$run/ground_truth.txt" \
    UNTANGLE_WORLD_STATE="$run/world_state.txt" UNTANGLE_SAFETY_MONITOR_DIR="$run" \
    target/release/launcher --config "$WORK/stack.toml" "$@" -- --run-dir "$run" > "$run/log" 2>&1 \
    || { echo "[bench] the $label episode failed:" >&2; tail -30 "$run/log" >&2; exit 1; }
  local overruns cost
  grep -q 'loop at exit' "$run/log" || { KEEP=1; echo "[bench] no 'loop at exit' line: $run/log" >&2; }
  if grep -q 'after SIGTERM: SIGKILL' "$run/log"; then
    KEEP=1; echo "[bench] a process did not stop on SIGTERM: $run/log" >&2
  fi
  overruns="$(last_line "$run/log" 'overrun periods' | sed -n 's/.*waiting, \([0-9]*\) overrun periods.*/\1/p')"
  cost="$(last_line "$run/log" 'recorder cost:' | sed -n 's/.*recorder cost: //p')"
  grep -o '"decision_ms":[0-9.]*' "$run/journal.jsonl" | cut -d: -f2 > "$run/decisions.txt" || true
  cat "$run/decisions.txt" >> "$WORK/decisions-$label.txt"
  printf '| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n' "$label" \
    "$(json_field "$run/log" 'loop at exit' ticks)" \
    "$(json_field "$run/log" 'loop at exit' missed_deadlines)" \
    "$(json_field "$run/log" 'loop at exit' p99_lateness_under_us)" \
    "$(json_field "$run/log" 'loop at exit' p999_lateness_under_us)" \
    "$(json_field "$run/log" 'loop at exit' max_lateness_us)" \
    "${overruns:-?}" "${cost:--}" "$(quantiles "$run/decisions.txt")" \
    "$(sed -n 's/^final cable: \([0-9]* crossings, [a-z ]*untangled\).*/\1/p' "$run/ground_truth.txt" 2>/dev/null || echo '?')"
  find /dev/shm /tmp/iceoryx2 -name "${NS}_*" -delete 2>/dev/null || true
}

echo "| recorder | arm loop ticks | missed deadlines | p99 lateness under (us) | p99.9 under (us) | worst (us) | camera overrun periods | recorder cost | decision latency p50 / p99 ms (commands) | cable at the end |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for i in $(seq 1 "$PAIRS"); do
  episode with "$i" --record
  episode without "$i"
done
echo
for label in with without; do
  echo "decision latency $label the recorder, $PAIRS episodes pooled: p50 / p99 $(quantiles "$WORK/decisions-$label.txt") ms"
done
