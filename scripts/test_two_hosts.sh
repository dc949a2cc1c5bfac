#!/usr/bin/env bash
# The two-host mode's own test command (needs root: network namespaces and tc). The
# workspace's test command leaves the gateways out (scripts/test.sh: Zenoh's build); this lints
# and tests them, then runs the stack on two PCs in two network namespaces
# (scripts/two_hosts.sh): the main job at 0.2 ms and at 2 ms of added delay each way, a 5 s link
# cut mid-episode, and the perception PC's processes all SIGKILLed mid-episode (its launcher
# started again, as its systemd would). Each run prints its figures and checks (the link's:
# whether the knot came undone is said and tallied, not judged); docs/TESTING.md keeps them.
#   bash scripts/test_two_hosts.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
source scripts/env.sh
echo "[test-two-hosts] clippy -D warnings and the tests of net_gateway"
cargo clippy --quiet -p net_gateway --all-targets -- -D warnings
cargo test --quiet -p net_gateway
failed=0 untangled=0
run() {
  echo "[test-two-hosts] two_hosts.sh $*"
  local out
  out="$(mktemp)"
  bash scripts/two_hosts.sh "$@" 2>&1 | tee "$out" || failed=$((failed + 1))
  grep -q '^\[two-hosts\] untangled: yes' "$out" && untangled=$((untangled + 1))
  rm -f "$out"
}
run --delay-ms 0.2 --name delay0.2
run --delay-ms 2 --name delay2
# Both faults come shortly before the first primitive ends (11-13 s), so the planner's next
# query meets them.
run --delay-ms 0.2 --cut-at 9 --cut-for 5 --name link-cut
run --delay-ms 0.2 --power-cut-perception-at 10.5 --name perception-pc-killed
# Whether each knot came undone is the policy's (said, not judged: the checks are the link's).
echo "[test-two-hosts] untangled in $untangled of 4 episodes"
if [ "$failed" -ne 0 ]; then
  echo "[test-two-hosts] FAILED: $failed of 4 runs"
  exit 1
fi
echo "[test-two-hosts] every run held"
