#!/usr/bin/env bash
# Runs inside the container of scripts/systemd_check.sh, as a unit after untangle.target: kills
# arm_proc mid-episode and checks what systemd does; writes /check/result.txt (last line PASS or
# FAIL) and the units' journal.
set -u
RESULT=/check/result.txt
: > "$RESULT"
failed=0
say() { echo "$*" | tee -a "$RESULT"; }
fail() { say "FAIL: $*"; failed=1; }
show() { systemctl show -p "$2" --value "untangle-$1.service"; }
# Waits up to $2 s for "$1" to hold.
within() {
  local end=$((SECONDS + $2))
  until eval "$1"; do [ $SECONDS -ge $end ] && return 1; sleep 0.2; done
}

say "$(systemctl --version | head -1)"
for u in world arm camera perception planner; do
  within "systemctl -q is-active untangle-$u.service" 60 || fail "untangle-$u.service not active"
done
say "all five units active (Type=notify: each sent READY=1)"

# The episode is under way once the arm has executed a command.
within "journalctl -b -q -u untangle-arm.service | grep -q 'executing command'" 120 \
  || fail "arm_proc executed no command"
old=$(show arm MainPID)
t0=$(date +%s.%N)
kill -KILL "$old"
within "[ \"\$(show arm MainPID)\" != 0 ] && [ \"\$(show arm MainPID)\" != $old ] && systemctl -q is-active untangle-arm.service" 20 \
  || fail "arm_proc not restarted"
t1=$(date +%s.%N)
new=$(show arm MainPID)
say "arm_proc (pid $old) SIGKILLed mid-episode; systemd restarted it as pid $new, active after $(awk "BEGIN { printf \"%.2f\", $t1 - $t0 }") s (RestartSec=1), NRestarts=$(show arm NRestarts)"
[ "$(show arm NRestarts)" = 1 ] || fail "NRestarts is $(show arm NRestarts), not 1"
say "arm_proc's limits: $(grep -E 'locked memory|realtime priority' /proc/$new/limits | tr -s ' ' | tr '\n' ';') (the unit asks $(systemctl show -p LimitMEMLOCK -p LimitRTPRIO --value untangle-arm.service | tr '\n' ' '); PID 1 has $(grep -E 'locked memory|realtime priority' /proc/1/limits | tr -s ' ' | tr '\n' ';'))"
say "arm_proc's real-time setup: $(journalctl -b -q -o cat _PID=$new | grep -m1 'real-time setup' | sed 's/^arm_proc: //')"

# The planner notices the restart (its outcome is lost), recovers, and ends the episode.
within "[ \"\$(show planner ActiveState)\" != active ] && [ \"\$(show planner ActiveState)\" != deactivating ]" 300 \
  || fail "the planner did not end its episode within 300 s"
say "planner: $(show planner Result), exit status $(show planner ExecMainStatus), NRestarts $(show planner NRestarts)"
[ "$(show planner ExecMainStatus)" = 0 ] || fail "the planner did not exit 0"
end=$(grep -h '"kind":"end"' /var/lib/untangle/episode/journal.jsonl 2>/dev/null | tail -1)
[ -n "$end" ] && say "journal end: $end" || fail "no End record in /var/lib/untangle/episode/journal.jsonl"
journalctl -b -q -u untangle-planner.service | grep -q "arm_proc restarted" \
  && say "the planner said: $(journalctl -b -q -u untangle-planner.service -o cat | grep -m1 'arm_proc restarted')" \
  || say "the planner saw no lost outcome (the kill fell between commands)"
within "[ -s /var/lib/untangle/episode/report.md ]" 60 \
  && say "report drawn by ExecStopPost=: /var/lib/untangle/episode/report.md" \
  || fail "no report.md from ExecStopPost="
for u in world arm camera perception; do
  systemctl -q is-active "untangle-$u.service" || fail "untangle-$u.service not active after the episode"
done
journalctl -b -q -u 'untangle-*' -o short-monotonic --no-pager > /check/journal.txt
[ $failed = 0 ] && say PASS || say FAIL
