#!/usr/bin/env bash
# The stack on two PCs, on this machine: a "robot PC" and a "perception PC", each a network
# namespace with a mount namespace of its own (its own /dev/shm and /tmp/iceoryx2, so nothing
# of iceoryx2 is shared between them), joined by a veth pair whose addresses exist only inside
# the two namespaces. The link's delay, jitter, loss and rate are netem's where the kernel has it;
# the development machine's kernel has no netem (no sch_netem, no modules), and there the delay
# is scripts/delay_link.py, a TCP relay in the robot PC's namespace on the way to the perception
# PC (see there for what it does not model), and the rate tbf. The link cut is the veth set down
# on both ends either way. The same configuration on both, hosts.mode = "two": the robot PC's
# launcher starts the world, arm_proc, camera_proc, robot_gateway and planner_proc; the
# perception PC's starts perception_proc and perception_gateway. The planner's queries and the
# frames they name cross on Zenoh.
#
#   bash scripts/two_hosts.sh [--delay-ms D] [--cut-at S] [--cut-for S] [--power-cut-perception-at S]
#                             [--frames lz4|raw] [--rate MBIT] [--seed N] [--name NAME]
#
#   --delay-ms D      D ms added on each direction of the link (0: none)
#   --jitter-ms J, --loss-pct P
#                     netem's jitter on that delay and its random loss (only where the kernel
#                     has netem)
#   --cut-at S        S seconds after the planner's first command began, the link goes down (the
#                     veth set down on both ends: every packet lost)
#   --cut-for S       ... for S seconds (default 5), then carries again
#   --power-cut-perception-at S
#                     S seconds after the first command began, every process of the perception
#                     PC (its launcher included) SIGKILLed; its launcher started again 1 s later,
#                     as its systemd would
#   --frames          hosts.frames, how a queried frame crosses (default: the shipped config's)
#   --rate MBIT       tbf limits each direction to this rate (0: none), e.g. 1000 for 1 Gb/s
#   --one-host        the baseline: the same stack and knot on one PC (no namespaces, no gateway)
#   --require-untangled
#                     fail unless the simulator's ground truth is untangled (without it the
#                     outcome is said, not judged: it is the policy's and perception's, and the
#                     checks are the link's)
#
# Needs root (namespaces, tc). The run folder is runs/two-hosts-<name>-<time>/ (the robot
# PC's journal, report, both PCs' lines with CLOCK_MONOTONIC stamps); the last lines printed
# are its figures, and the exit status says whether every check held: the launcher's exit, an
# End record, every query answered or refused with its reason, none put to perception twice, and
# for a fault, no command begun during it and one after it.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

DELAY_MS=0 JITTER_MS=0 LOSS_PCT=0 CUT_AT="" CUT_FOR=5 KILL_AT="" FRAMES="" RATE=0 SEED="" NAME="" ONE_HOST=0 REQUIRE_UNTANGLED=0
while [ $# -gt 0 ]; do
  case "$1" in
    --delay-ms) DELAY_MS="$2"; shift 2 ;;
    --jitter-ms) JITTER_MS="$2"; shift 2 ;;
    --loss-pct) LOSS_PCT="$2"; shift 2 ;;
    --cut-at) CUT_AT="$2"; shift 2 ;;
    --cut-for) CUT_FOR="$2"; shift 2 ;;
    --power-cut-perception-at) KILL_AT="$2"; shift 2 ;;
    --frames) FRAMES="$2"; shift 2 ;;
    --rate) RATE="$2"; shift 2 ;;
    --seed) SEED="$2"; shift 2 ;;
    --name) NAME="$2"; shift 2 ;;
    --one-host) ONE_HOST=1; shift ;;
    --require-untangled) REQUIRE_UNTANGLED=1; shift ;;
    *) echo "two_hosts: unknown argument $1" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" -eq 0 ] || { echo "two_hosts: needs root (network namespaces, tc)" >&2; exit 2; }

bash scripts/setup.sh
source scripts/env.sh
# The whole workspace, the gateways included (the one-host builds leave them out: Zenoh changes
# the features cargo unifies, and cargo keeps both builds of what that changes side by side).
echo "[two-hosts] building (release)"
cargo build --release --quiet --workspace --bins
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release"

TAG="$$"
NS_R="utr$TAG" NS_P="utp$TAG"
VETH_R="utr$TAG" VETH_P="utp$TAG"
# An address pair of the 10/8 private range, only inside the two namespaces.
ADDR_R="10.231.$((TAG % 250)).1" ADDR_P="10.231.$((TAG % 250)).2"
# netem, if this kernel has it (a namespace of its own to ask in).
NETEM=0
ip netns add "utq$TAG"
if ip netns exec "utq$TAG" tc qdisc add dev lo root netem delay 1ms 2>/dev/null; then NETEM=1; fi
ip netns del "utq$TAG"
if [ "$NETEM" != 1 ] && { [ "$JITTER_MS" != 0 ] || [ "$LOSS_PCT" != 0 ]; }; then
  echo "two_hosts: --jitter-ms and --loss-pct need netem, which this kernel does not have (no sch_netem)" >&2
  exit 2
fi
# The robot PC's gateway reaches the perception PC straight, or through the delay relay.
if [ "$NETEM" != 1 ] && [ "$DELAY_MS" != 0 ]; then ROBOT_SIDE="127.0.0.1:7448"; else ROBOT_SIDE="$ADDR_P:7447"; fi
RUN_DIR="$ROOT/runs/two-hosts-${NAME:-run}-$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$RUN_DIR"
CONFIG="$RUN_DIR/stack.toml"
# The shipped configuration, on two PCs, in a namespace of its own.
TWO="two"; [ "$ONE_HOST" = 1 ] && TWO="one"
sed -e "s/^mode = \"one\"/mode = \"$TWO\"/" \
    -e "s/^perception_listen = .*/perception_listen = \"$ADDR_P:7447\"/" \
    -e "s/^perception_address = .*/perception_address = \"$ROBOT_SIDE\"/" \
    -e "s/^namespace = .*/namespace = \"two_hosts_$TAG\"/" \
    config/stack.toml > "$CONFIG"
if [ -n "$FRAMES" ]; then sed -i "s/^frames = .*/frames = \"$FRAMES\"/" "$CONFIG"; fi
if [ -n "$SEED" ]; then sed -i "/^\[world\]/,/^\[/ s/^seed = .*/seed = $SEED/" "$CONFIG"; fi

cleanup() {
  set +e
  [ -n "${ROBOT_PID:-}" ] && kill "$ROBOT_PID" 2>/dev/null
  [ -n "${PERC_PID:-}" ] && kill "$PERC_PID" 2>/dev/null
  sleep 1
  ip netns pids "$NS_P" 2>/dev/null | xargs -r kill -9
  ip netns pids "$NS_R" 2>/dev/null | xargs -r kill -9
  ip netns del "$NS_P" 2>/dev/null
  ip netns del "$NS_R" 2>/dev/null
}
trap cleanup EXIT

if [ "$ONE_HOST" != 1 ]; then
  ip netns add "$NS_R"
  ip netns add "$NS_P"
  ip link add "$VETH_R" type veth peer name "$VETH_P"
  ip link set "$VETH_R" netns "$NS_R"
  ip link set "$VETH_P" netns "$NS_P"
  ip -n "$NS_R" addr add "$ADDR_R/24" dev "$VETH_R"
  ip -n "$NS_P" addr add "$ADDR_P/24" dev "$VETH_P"
  for ns in "$NS_R" "$NS_P"; do ip -n "$ns" link set lo up; done
  ip -n "$NS_R" link set "$VETH_R" up
  ip -n "$NS_P" link set "$VETH_P" up
  # The link as configured: netem where the kernel has it; else a rate limit (tbf) on each
  # direction and the delay relay on the robot PC's side.
  if [ "$NETEM" != 1 ] && [ "$RATE" != 0 ]; then
    ip netns exec "$NS_R" tc qdisc replace dev "$VETH_R" root tbf rate "${RATE}mbit" burst 256kb latency 50ms
    ip netns exec "$NS_P" tc qdisc replace dev "$VETH_P" root tbf rate "${RATE}mbit" burst 256kb latency 50ms
  fi
  if [ "$NETEM" = 1 ]; then
    # netem: delay (and --jitter-ms, --loss-pct) on each end's egress, the rate limit under it.
    for end in "$NS_R $VETH_R" "$NS_P $VETH_P"; do
      set -- $end
      args=(delay "${DELAY_MS}ms")
      [ "$JITTER_MS" != 0 ] && args+=("${JITTER_MS}ms")
      [ "$LOSS_PCT" != 0 ] && args+=(loss "${LOSS_PCT}%")
      [ "$RATE" != 0 ] && args+=(rate "${RATE}mbit")
      ip netns exec "$1" tc qdisc replace dev "$2" root netem "${args[@]}"
    done
  elif [ "$DELAY_MS" != 0 ]; then
    ip netns exec "$NS_R" python3 -u "$ROOT/scripts/delay_link.py" "$ROBOT_SIDE" "$ADDR_P:7447" "$DELAY_MS" \
      2>> "$RUN_DIR/delay_link.log" &
    disown
  fi
  link() { # link up|down: both ends of the veth
    ip -n "$NS_R" link set "$VETH_R" "$1"
    ip -n "$NS_P" link set "$VETH_P" "$1"
  }
fi

# Each line of a PC's launcher with its CLOCK_MONOTONIC time (python's monotonic is it).
stamp() { python3 -u -c 'import sys,time
for l in sys.stdin: print(f"{time.monotonic():.3f} {l}", end="", flush=True)'; }
# A PC: its network namespace, and a mount namespace whose /dev/shm and /tmp/iceoryx2 are its own.
on_pc() { # on_pc <ns> <command...>
  local ns="$1"; shift
  mkdir -p /tmp/iceoryx2
  ip netns exec "$ns" unshare --mount --propagation private sh -c \
    'mount -t tmpfs tmpfs /dev/shm && mount -t tmpfs tmpfs /tmp/iceoryx2 && exec "$@"' sh "$@"
}
start_perception_pc() {
  on_pc "$NS_P" "$BIN/launcher" --config "$CONFIG" --bin-dir "$BIN" --host perception \
    > >(stamp >> "$RUN_DIR/perception_pc.log") 2>&1 &
  PERC_PID=$!
}

export UNTANGLE_GROUND_TRUTH="$RUN_DIR/ground_truth.txt"
export UNTANGLE_WORLD_STARTS="$RUN_DIR/world_starts.txt"
export UNTANGLE_WORLD_STATE="$RUN_DIR/world_state.txt"
export UNTANGLE_SAFETY_MONITOR_DIR="$RUN_DIR"
echo "[two-hosts] run folder: $RUN_DIR"
if [ "$ONE_HOST" = 1 ]; then
  echo "[two-hosts] one PC (the baseline): every process on this machine's iceoryx2"
  "$BIN/launcher" --config "$CONFIG" --bin-dir "$BIN" -- --run-dir "$RUN_DIR" \
    > >(stamp >> "$RUN_DIR/robot_pc.log") 2>&1 &
else
  echo "[two-hosts] robot PC $ADDR_R ($NS_R), perception PC $ADDR_P ($NS_P); ${DELAY_MS} ms added each way ($([ "$NETEM" = 1 ] && echo netem || echo 'relay, no netem here')), rate ${RATE} Mbit/s (0: none), frames $(sed -n 's/^frames = "\([a-z0-9]*\)".*/\1/p' "$CONFIG")"
  start_perception_pc
  on_pc "$NS_R" "$BIN/launcher" --config "$CONFIG" --bin-dir "$BIN" --host robot -- --run-dir "$RUN_DIR" \
    > >(stamp >> "$RUN_DIR/robot_pc.log") 2>&1 &
fi
ROBOT_PID=$!

# The faults, timed from the start of the planner's first command (the first primitive takes
# 11-13 s here): a fault from 9 s into it for 5 s spans the primitive's end, and so the query
# the planner then sends for its next step.
first_command_at() {
  while ! grep -q 'arm_proc: executing command' "$RUN_DIR/robot_pc.log" 2>/dev/null; do
    kill -0 "$ROBOT_PID" 2>/dev/null || return 1
    sleep 0.02
  done
}
now() { python3 -c 'import time; print(f"{time.monotonic():.3f}")'; }
if [ -n "$CUT_AT" ] || [ -n "$KILL_AT" ]; then
  (
    first_command_at || exit 0
    if [ -n "$CUT_AT" ]; then
      sleep "$CUT_AT"
      echo "cut_start $(now)" >> "$RUN_DIR/faults.txt"
      link down
      sleep "$CUT_FOR"
      link up
      echo "cut_end $(now)" >> "$RUN_DIR/faults.txt"
    fi
    if [ -n "$KILL_AT" ]; then
      sleep "$KILL_AT"
      echo "perception_pc_killed $(now) $(ip netns pids "$NS_P" | wc -l) processes" >> "$RUN_DIR/faults.txt"
      ip netns pids "$NS_P" | xargs -r kill -9
      sleep 1
      echo "perception_pc_booted $(now)" >> "$RUN_DIR/faults.txt"
      on_pc "$NS_P" "$BIN/launcher" --config "$CONFIG" --bin-dir "$BIN" --host perception \
        > >(stamp >> "$RUN_DIR/perception_pc.log") 2>&1 &
      echo "$!" > "$RUN_DIR/perception_launcher.pid"
    fi
  ) &
fi

rc=0
wait "$ROBOT_PID" || rc=$?
ROBOT_PID=""
# The episode is over: the perception PC's share stops as its launcher is told to.
for pid in "${PERC_PID:-}" "$(cat "$RUN_DIR/perception_launcher.pid" 2>/dev/null)"; do
  [ -n "$pid" ] && kill -TERM "$pid" 2>/dev/null || true
done
ip netns pids "$NS_P" 2>/dev/null | xargs -r kill -TERM 2>/dev/null || true
sleep 2
"$BIN/report" "$RUN_DIR" > /dev/null || echo "[two-hosts] report not written"

python3 - "$RUN_DIR" "$rc" "$REQUIRE_UNTANGLED" <<'EOF'
import json, re, sys, pathlib
run, rc, require_untangled = pathlib.Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "1"
robot = (run / "robot_pc.log").read_text(errors="replace").splitlines()
perc = (run / "perception_pc.log").read_text(errors="replace").splitlines() if (run / "perception_pc.log").exists() else []
faults = {}
if (run / "faults.txt").exists():
    for l in (run / "faults.txt").read_text().splitlines():
        k, t = l.split()[:2]
        faults[k] = float(t)
journal = run / "journal.jsonl"
records = [json.loads(l) for l in journal.read_text().splitlines() if l.strip()] if journal.exists() else []
end = next((r for r in reversed(records) if r.get("kind") == "end"), None)
truth = (run / "ground_truth.txt").read_text().strip() if (run / "ground_truth.txt").exists() else ""
report = (run / "report.md").read_text() if (run / "report.md").exists() else ""
m = re.search(r"over (\d+) commands sent: \*\*p50 ([\d.]+) ms, p99 ([\d.]+) ms\*\* \(max ([\d.]+) ms\)", report)
executing = [(float(l.split()[0]), l) for l in robot if "arm_proc: executing command" in l]
def last(lines, pattern):
    hits = [l for l in lines if pattern in l]
    return hits[-1].split(" ", 1)[1] if hits else "-"
checks = []
def check(ok, what):
    checks.append((ok, what))
check(rc == 0, f"the robot PC's launcher exited with status {rc}")
check(end is not None, "the journal has an End record" if end else "the journal has NO End record")
# Whether the knot came undone is the policy's and perception's, not the link's: judged only when
# asked for (--require-untangled), always said.
untangled = ", untangled" in truth
if require_untangled:
    check(untangled, f"ground truth: {truth or 'none'}")
gw = last(robot, "robot_gateway: queries")
mg = re.search(r"queries (\d+) \(answered (\d+), refused: perception PC unreachable (\d+), no frame (\d+)", gw)
if mg:
    q, a, u, nf = map(int, mg.groups())
    check(q == a + u + nf, f"robot gateway: {q} queries = {a} answered + {u} refused unreachable + {nf} no frame (none lost silently)")
pg = [l.split(" ", 1)[1] for l in perc if "perception_gateway: queries" in l]
asked_twice = [int(x) for l in pg for x in re.findall(r"asked twice (\d+)", l)]
if asked_twice:
    check(max(asked_twice) == 0, f"perception gateway: {max(asked_twice)} queries put to perception twice")
if "cut_start" in faults:
    a, b = faults["cut_start"], faults["cut_end"]
    during = [l for t, l in executing if a < t < b]
    check(len(during) == 0, f"commands the arm began during the {b - a:.1f} s cut: {len(during)}")
    check(any(t > b for t, _ in executing), "the episode carried on after the cut (a command after it)")
if "perception_pc_killed" in faults:
    k = faults["perception_pc_killed"]
    check(any(t > k + 1 for t, _ in executing), "the episode carried on after the perception PC's processes were killed")
waits = [l.split(" ", 1)[1] for l in robot if "planner: perception" in l]
print(f"[two-hosts] outcome: {end['reason'] if end else 'no end record'}; {truth}")
print(f"[two-hosts] untangled: {'yes' if untangled else 'no'}")
if m:
    print(f"[two-hosts] decision latency over {m.group(1)} commands: p50 {m.group(2)} ms, p99 {m.group(3)} ms (max {m.group(4)} ms)")
if gw != "-":
    print(f"[two-hosts] {gw}")
if pg:
    print(f"[two-hosts] {pg[-1]}")
for w in waits[:3]:
    print(f"[two-hosts] the planner said: {w}")
if len(waits) > 3:
    print(f"[two-hosts] ... and {len(waits) - 3} more such lines")
for ok, what in checks:
    print(f"[two-hosts] {'ok' if ok else 'FAILED'}: {what}")
sys.exit(0 if all(ok for ok, _ in checks) else 1)
EOF
