#!/usr/bin/env python3
"""A simulated dVRK on ROS 2 CRTK topics, over DDS (Eclipse Cyclone DDS from PyPI), to test
arm_proc's `crtk` backend against a peer that shares none of our code.

Per arm (PSM1, PSM2), as the dVRK 2.x ROS bridge names them:
  published:  /PSMn/measured_js, /PSMn/jaw/measured_js (sensor_msgs/JointState, 100 Hz, reliable,
              keep-last 100), /PSMn/operating_state (crtk_msgs/OperatingState, reliable, transient
              local: a late subscriber gets the current state)
  subscribed: /PSMn/servo_jp, /PSMn/jaw/servo_jp (sensor_msgs/JointState, reliable; the dVRK
              keeps one, this peer every goal, to judge each),
              /PSMn/state_command (crtk_msgs/StringStamped: enable, disable, home, unhome)

The arm follows each servo goal (the dVRK's PID tracks a servo_jp goal within a few ms). Every goal
is judged against the PSM's joint limits and velocity limits (the dVRK's own figures, written out
here, not imported) and against the arm's state: a goal before the arm is enabled and homed is
counted apart, as is the first goal's distance from the measured joints (a jump).

At the end (SIGTERM, SIGINT, or --duration) it writes its counts as one JSON object to --report
(and stdout): goals per arm and per second, violations by kind, goals before the arm was ready.
"""

import argparse
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class OperatingState(IdlStruct, typename="crtk_msgs::msg::dds_::OperatingState_"):
    header: Header
    state: str
    is_homed: bool
    is_busy: bool


@dataclass
class StringStamped(IdlStruct, typename="crtk_msgs::msg::dds_::StringStamped_"):
    header: Header
    string: str


# The Classic PSM's joint limits (share/kinematic/PSM.json): yaw, pitch (rad), insertion (m),
# roll, wrist pitch, wrist yaw (rad); and the jaw's.
JOINT_LIMITS = [(-1.588, 1.588), (-0.925025, 0.925025), (0.0, 0.24),
                (-4.53786, 4.53786), (-1.39626, 1.39626), (-1.39626, 1.39626)]
JAW_LIMITS = (-0.698, 1.396)
# The dVRK's PSM motion limits (its move_jp defaults): rad/s, m/s for the insertion; the jaw's.
VELOCITY_LIMITS = [1.5708, 1.5708, 0.2, 18.85, 18.85, 18.85]
JAW_VELOCITY_LIMIT = 18.85
# Slack on a step between two goals: DDS delivers in bursts, so the time between two goals'
# arrivals understates the time between their sending; a step is judged over at least this long.
MIN_STEP_S = 0.002
STEP_SLACK = 1.5
# A first goal further than this from the measured joints (rad, or m for the insertion) is a jump.
JUMP = 0.005

HOME = [0.0, 0.0, 0.12, 0.0, 0.0, 0.0]


def now_header():
    t = time.time()
    return Header(Time(int(t), int((t % 1) * 1e9)), "")


@dataclass
class Arm:
    name: str
    position: list = field(default_factory=lambda: list(HOME))
    jaw: float = 0.0
    state: str = "DISABLED"
    homed: bool = False
    homing_until: float = None  # monotonic s: homing takes a while, as on a dVRK
    last_goal: tuple = None  # (arrival s, goal)
    last_jaw_goal: tuple = None
    counts: dict = field(default_factory=lambda: {
        "goals": 0, "jaw_goals": 0, "joint_limit": 0, "jaw_limit": 0, "velocity": 0,
        "jaw_velocity": 0, "not_finite": 0, "wrong_length": 0, "before_ready": 0,
        "first_goal_jump": 0, "state_commands": [], "refused_state_commands": 0})
    first_goal_s: float = None


class Peer:
    def __init__(self, args):
        self.args = args
        self.dp = DomainParticipant(args.domain)
        measured = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
                       Policy.History.KeepLast(100))
        # The dVRK's own command readers keep one sample; this one keeps them all (matching
        # does not depend on a reader's depth), so that every goal is judged, in order.
        command = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
                      Policy.History.KeepLast(1000))
        latched = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
                      Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
        state_cmd = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
                        Policy.History.KeepLast(10))
        self.arms = []
        for name in args.arms.split(","):
            arm = Arm(name)

            def topic(suffix, kind):
                return Topic(self.dp, f"rt/{name}/{suffix}", kind)
            arm.w_js = DataWriter(self.dp, topic("measured_js", JointState), qos=measured)
            arm.w_jaw = DataWriter(self.dp, topic("jaw/measured_js", JointState), qos=measured)
            arm.w_state = DataWriter(self.dp, topic("operating_state", OperatingState), qos=latched)
            arm.r_servo = DataReader(self.dp, topic("servo_jp", JointState), qos=command)
            arm.r_jaw = DataReader(self.dp, topic("jaw/servo_jp", JointState), qos=command)
            arm.r_cmd = DataReader(self.dp, topic("state_command", StringStamped), qos=state_cmd)
            self.arms.append(arm)
            self.publish_state(arm)
        self.started = time.monotonic()

    def publish_state(self, arm):
        arm.w_state.write(OperatingState(now_header(), arm.state, arm.homed, False))

    def on_state_command(self, arm, text):
        arm.counts["state_commands"].append(text)
        if text in self.args.refuse:
            arm.counts["refused_state_commands"] += 1
            return  # as the dVRK does with a command it will not take: the state stays
        if text == "enable":
            arm.state = "ENABLED"
        elif text == "disable":
            arm.state, arm.homed = "DISABLED", False
        elif text == "home" and arm.state == "ENABLED":
            arm.homing_until = time.monotonic() + self.args.home_s
        elif text == "unhome":
            arm.homed = False
        self.publish_state(arm)

    def judge_goal(self, arm, goal, t):
        c = arm.counts
        c["goals"] += 1
        if len(goal) != 6:
            c["wrong_length"] += 1
            return
        if not all(math.isfinite(g) for g in goal):
            c["not_finite"] += 1
            return
        if not (arm.state == "ENABLED" and arm.homed):
            c["before_ready"] += 1
        if arm.first_goal_s is None:
            arm.first_goal_s = t
            if max(abs(g - p) for g, p in zip(goal, arm.position)) > JUMP:
                c["first_goal_jump"] += 1
        if any(not (lo <= g <= hi) for g, (lo, hi) in zip(goal, JOINT_LIMITS)):
            c["joint_limit"] += 1
        if arm.last_goal is not None:
            dt = max(t - arm.last_goal[0], MIN_STEP_S)
            if any(abs(g - p) > v * dt * STEP_SLACK
                   for g, p, v in zip(goal, arm.last_goal[1], VELOCITY_LIMITS)):
                c["velocity"] += 1
        arm.last_goal = (t, goal)
        arm.position = list(goal)

    def judge_jaw_goal(self, arm, goal, t):
        c = arm.counts
        c["jaw_goals"] += 1
        if len(goal) != 1 or not math.isfinite(goal[0]):
            c["not_finite" if len(goal) == 1 else "wrong_length"] += 1
            return
        if not (JAW_LIMITS[0] <= goal[0] <= JAW_LIMITS[1]):
            c["jaw_limit"] += 1
        if arm.last_jaw_goal is not None:
            dt = max(t - arm.last_jaw_goal[0], MIN_STEP_S)
            if abs(goal[0] - arm.last_jaw_goal[1]) > JAW_VELOCITY_LIMIT * dt * STEP_SLACK:
                c["jaw_velocity"] += 1
        arm.last_jaw_goal = (t, goal[0])
        arm.jaw = goal[0]

    def step(self):
        for arm in self.arms:
            # In the order they were written (the writer's source timestamps, one host's clock):
            # a goal written before `home` was taken is judged as before it, whichever of them
            # this round takes first. A writer that leaves shows up as an invalid sample (no
            # data): skipped.
            events = []
            for kind, reader, n in (("cmd", arm.r_cmd, 16), ("servo", arm.r_servo, 1000),
                                    ("jaw", arm.r_jaw, 1000)):
                for s in reader.take(N=n):
                    if isinstance(s, (StringStamped, JointState)):
                        events.append((s.sample_info.source_timestamp, kind, s))
            for ts, kind, s in sorted(events, key=lambda e: e[0]):
                t = ts * 1e-9
                if kind == "cmd":
                    self.on_state_command(arm, s.string)
                elif kind == "servo":
                    self.judge_goal(arm, list(s.position), t)
                else:
                    self.judge_jaw_goal(arm, list(s.position), t)
            if arm.homing_until is not None and time.monotonic() >= arm.homing_until:
                arm.homing_until = None
                arm.position = list(HOME)
                arm.homed = True
                self.publish_state(arm)
            h = now_header()
            arm.w_js.write(JointState(h, [f"{arm.name}_j{i + 1}" for i in range(6)],
                                      arm.position, [0.0] * 6, [0.0] * 6))
            arm.w_jaw.write(JointState(h, ["jaw"], [arm.jaw], [0.0], [0.0]))

    def report(self):
        elapsed = time.monotonic() - self.started
        out = {"elapsed_s": round(elapsed, 3), "arms": {}}
        for arm in self.arms:
            c = dict(arm.counts)
            # Over the span from the first goal to the last.
            streamed = arm.last_goal[0] - arm.first_goal_s if arm.last_goal else 0.0
            c["goals_per_s"] = round(c["goals"] / streamed, 1) if streamed > 0 else 0.0
            c["violations"] = sum(c[k] for k in ("joint_limit", "jaw_limit", "velocity",
                                                 "jaw_velocity", "not_finite", "wrong_length",
                                                 "first_goal_jump"))
            c["state"], c["homed"] = arm.state, arm.homed
            out["arms"][arm.name] = c
        return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--domain", type=int, default=0, help="DDS domain id (ROS_DOMAIN_ID)")
    p.add_argument("--arms", default="PSM1,PSM2")
    p.add_argument("--duration", type=float, default=0.0, help="seconds; 0: until SIGTERM")
    p.add_argument("--rate-hz", type=float, default=100.0, help="measured_js rate")
    p.add_argument("--refuse", default="", help="state commands to refuse, comma separated")
    p.add_argument("--home-s", type=float, default=1.0,
                   help="how long homing takes (a goal meanwhile is one before the arm was ready)")
    p.add_argument("--report", help="where the JSON counts go (also printed)")
    args = p.parse_args()
    args.refuse = set(filter(None, args.refuse.split(",")))
    stop = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(True))
    peer = Peer(args)
    print(f"crtk_peer: {args.arms} on DDS domain {args.domain}, measured_js at {args.rate_hz:g} Hz",
          flush=True)
    period = 1.0 / args.rate_hz
    next_t = time.monotonic()
    while not stop and (args.duration <= 0 or time.monotonic() - peer.started < args.duration):
        peer.step()
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
    out = json.dumps(peer.report())
    if args.report:
        with open(args.report, "w") as f:
            f.write(out + "\n")
    print(out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
