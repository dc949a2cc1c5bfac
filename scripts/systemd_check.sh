#!/usr/bin/env bash
# The units under a real systemd: boots systemd 252 (Debian 12) in a container with
# systemd-nspawn, installs the stack there as deploy/systemd/README.md's "Install" says (a
# simulation machine: the world unit enabled), starts untangle.target, SIGKILLs arm_proc once
# the episode is under way and checks that systemd restarts it, then waits for the planner's end
# and the report its ExecStopPost= draws. What the container saw lands in target/systemd_check/.
#
# Needs root. The container's root, /var/lib/machines/untangle-check (Debian's minbase with
# systemd and the runtime libraries of OpenCV), is made once with debootstrap from the Debian
# archive and kept; --fresh makes it again.
#
#   sudo bash scripts/systemd_check.sh [--fresh]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
MACHINE=/var/lib/machines/untangle-check
OUT="$ROOT/target/systemd_check"
say() { echo "[systemd] $*"; }

[ "$(id -u)" -eq 0 ] || { say "needs root (systemd-nspawn, the container's root)" >&2; exit 2; }
for tool in systemd-nspawn:systemd-container debootstrap:debootstrap; do
  command -v "${tool%%:*}" >/dev/null \
    || DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${tool##*:}"
done
[ "${1:-}" = --fresh ] && rm -rf "$MACHINE"
if [ ! -e "$MACHINE/.untangle-root-ready" ]; then
  say "making the container's root in $MACHINE (debootstrap, a few minutes)"
  rm -rf "$MACHINE"
  debootstrap --variant=minbase --include=systemd,systemd-sysv,dbus bookworm "$MACHINE" \
    http://deb.debian.org/debian
  # What the robot PC needs at run time beyond the base system: OpenCV's libraries.
  systemd-nspawn --quiet --register=no --keep-unit -D "$MACHINE" \
    env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    libopencv-imgcodecs406 libopencv-videoio406
  touch "$MACHINE/.untangle-root-ready"
fi

source scripts/env.sh
say "building the release binaries"
cargo build --release --quiet --bin world --bin arm_proc --bin camera_proc --bin perception_proc \
  --bin planner_proc --bin report

say "installing the stack into the container (deploy/systemd/README.md, Install)"
R="$MACHINE"
install -D -m644 deploy/systemd/untangle.sysusers "$R/usr/lib/sysusers.d/untangle.conf"
install -D -m644 deploy/systemd/untangle.tmpfiles "$R/usr/lib/tmpfiles.d/untangle.conf"
install -D -m755 -t "$R/opt/untangle/bin" target/release/{world,arm_proc,camera_proc,perception_proc,planner_proc,report}
install -D -m644 "$ORT_DYLIB_PATH" "$R/opt/untangle/lib/libonnxruntime.so"
install -D -m644 -t "$R/opt/untangle/models" models/{hulk,loki,spiderman}.onnx models/spiderman_ref.png
install -D -m644 deploy/systemd/README.md "$R/opt/untangle/deploy/systemd/README.md"
install -D -m644 config/stack.toml "$R/etc/untangle/stack.toml"
sed -i 's|^journal_dir = .*|journal_dir = "/var/lib/untangle/journal"|' "$R/etc/untangle/stack.toml"
install -m644 -t "$R/etc/systemd/system" deploy/systemd/untangle-*.service deploy/systemd/untangle.target
# The check itself, a unit of the container that powers it off when done.
install -D -m755 scripts/systemd_check_inside.sh "$R/usr/local/bin/untangle-check"
cat > "$R/etc/systemd/system/untangle-check.service" <<'UNIT'
[Unit]
Description=The systemd check of the untangling stack (scripts/systemd_check.sh)
After=untangle.target
[Service]
Type=oneshot
ExecStart=/usr/local/bin/untangle-check
ExecStopPost=/usr/bin/systemctl poweroff --no-block
[Install]
WantedBy=multi-user.target
UNIT
systemctl --root="$R" --quiet enable untangle-world.service untangle.target untangle-check.service
# A fresh episode folder and journal, as before each episode on the robot PC.
rm -rf "$R/var/lib/untangle/episode" "$R/var/lib/untangle/journal"

rm -rf "$OUT" && mkdir -p "$OUT"
say "booting the container (systemd as PID 1)"
set +e
# The container's own limits cap what its systemd can give the arm unit (LimitMEMLOCK=,
# LimitRTPRIO=): raise them to the robot PC's (a host whose root lacks CAP_SYS_RESOURCE cannot;
# arm_proc then runs without real time and says so, and the check reports the limits it got).
timeout 400 systemd-nspawn --quiet --register=no --keep-unit -D "$R" --bind="$OUT:/check" \
  --rlimit=RLIMIT_MEMLOCK=infinity --rlimit=RLIMIT_RTPRIO=99 \
  --console=pipe --boot > "$OUT/boot.log" 2>&1
rc=$?
set -e
[ -d "$R/var/lib/untangle/episode" ] && cp -r "$R/var/lib/untangle/episode" "$OUT/episode"
cat "$OUT/result.txt" 2>/dev/null || { say "the check wrote no result (container exit $rc); see $OUT/boot.log" >&2; exit 1; }
grep -qx PASS "$OUT/result.txt" || { say "FAILED; the units' journal: $OUT/journal.txt" >&2; exit 1; }
say "passed; the units' journal: target/systemd_check/journal.txt"
