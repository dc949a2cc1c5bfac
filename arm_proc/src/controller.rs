//! The control loop's logic for one tick, free of I/O and allocation: follow the plan, enforce
//! the safety envelope, latch faults. What it returns is streamed to the backend.
//!
//! Safety rules applied every tick:
//! - nothing is commanded before the first measurement, and the first setpoint is the measured
//!   pose (a restarted arm_proc never starts from a remembered setpoint);
//! - measurements older than the timeout (and not renewed over that many loop ticks: a loop
//!   that was itself stalled, e.g. by the host of a VM, has not seen the robot fall silent), a
//!   tracking error beyond the dVRK's tolerances, a
//!   non-finite setpoint, measurements refused as implausible [`IMPLAUSIBLE_FAULT_AFTER`] times
//!   in a row, or a fault reported from outside latch a fault: the setpoint then stays where it
//!   is (hold) until an explicit reset, which restarts from the measured pose; after a silence
//!   or refused measurements nothing is streamed at all until then (the robot may have
//!   restarted elsewhere);
//! - a reset asks the backend to judge measurements afresh (and, after a silence, to hear the
//!   streamer anew: it may have restarted); after a silence or refused measurements the reset
//!   completes only on a measurement received after it, so it never restarts from a stale
//!   pose;
//! - every setpoint moves at most one tick's worth of each joint's velocity limit;
//! - a motion pauses while the newest measurement is older than [`PAUSE_AFTER_NS`]: the
//!   controller does not run ahead of a robot that stopped answering, whose socket would
//!   otherwise queue goals it then applies all at once when it comes back;
//! - after a pause, and for an arm the robot heard no goal for a while (`Measurement::unheard`),
//!   the setpoint restarts from the measured pose; the link sends such an arm nothing else.

use core::fmt::Write;

use bus::fixed::FixedStr;
use bus::messages::{ArmStatus, FaultKind, PrimitiveKind};
use dvrk::kinematics::{JAW_VELOCITY_LIMIT, TRACKING_TOLERANCE, VELOCITY_LIMITS};

use crate::backend::Measurement;
use crate::primitives::Plan;
use crate::trajectory::DualPose;

pub type Reason = FixedStr<128>;

/// A measurement older than this pauses the motion: five periods of the dVRK's 500 Hz
/// streamer, so a late datagram or two does not, and a robot gone silent has the goals it
/// will read on its return at most this much motion ahead of where it stopped.
pub const PAUSE_AFTER_NS: u64 = 10_000_000;

/// How much faster than planned trajectories run: 1, except in the deliberately broken build
/// the fault campaign checks its safety monitor with (feature `broken-step-clamp`).
const BROKEN_SPEEDUP: f64 = if cfg!(feature = "broken-step-clamp") {
    20.0
} else {
    1.0
};

/// Implausible measurements of one arm in a row that fault it.
pub const IMPLAUSIBLE_FAULT_AFTER: u32 = 3;

/// What a reset asks of the backend (`ArmBackend::resync`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resync {
    /// Hear the next matching streamer: the fault was a silence.
    pub release_peers: bool,
}

/// What the rest of arm_proc hands the loop.
#[derive(Debug)]
pub enum Input {
    Execute(Box<Plan>),
    /// Stop where the arms are; reported as done for this command id.
    Hold(u64),
    /// Clear a latched fault (command id of the reset).
    Reset(u64),
    /// Fault from outside the loop (e.g. the planner died mid-primitive).
    Fault(Reason),
}

enum Mode {
    /// No measurement yet: nothing is commanded.
    Starting,
    Idle,
    Executing {
        plan: Box<Plan>,
        start_ns: u64,
    },
    Faulted,
}

/// What the loop reports each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    pub status: ArmStatus,
    pub command_id: u64,
    pub primitive: u32,
    pub phase: u32,
    pub fault: Reason,
    pub fault_kind: FaultKind,
    pub setpoint: DualPose,
    pub measured: DualPose,
    /// When each arm's measurement was last renewed whole (`Measurement::received_ns`); 0 for
    /// an arm not heard from since the loop started.
    pub measured_ns: [u64; 2],
    pub commanding: bool,
}

pub struct Controller {
    mode: Mode,
    setpoint: DualPose,
    report: Report,
    measurement_timeout_ns: u64,
    /// The timeout in loop ticks.
    timeout_ticks: u64,
    /// Consecutive ticks that saw no newer measurement, and the stamp they last saw.
    silent_ticks: u64,
    last_stamp_ns: u64,
    /// When the last tick ran: a paused motion's clock stands still from then.
    last_tick_ns: u64,
    /// The last tick found the measurement older than [`PAUSE_AFTER_NS`]: no goal went out.
    paused: bool,
    /// Each arm's `Measurement::received_ns` when its setpoint last restarted from the
    /// measured pose (what the link checks the first goal after a gap against).
    restarted_from_ns: [u64; 2],
    /// Largest change per tick of each coordinate (joints of both arms, then jaws).
    #[cfg_attr(feature = "broken-step-clamp", allow(dead_code))]
    step_limit: DualPose,
    /// Plans the loop is done with, handed back for dropping outside the loop.
    retired: Option<Box<Plan>>,
    /// A reset waiting for a measurement received after `after_ns`: (command id, after_ns).
    pending_reset: Option<(u64, u64)>,
    /// What the last reset asks of the backend, not yet handed over.
    resync: Option<Resync>,
    /// A dry run (`rehearsing`): plans are answered done at once and nothing is streamed.
    dry_run: bool,
}

impl Controller {
    pub fn new(tick_s: f64, measurement_timeout_s: f64) -> Self {
        let mut step_limit = DualPose::default();
        for a in 0..2 {
            for j in 0..6 {
                step_limit.joints[a][j] = VELOCITY_LIMITS[j] * tick_s;
            }
            step_limit.jaws[a] = JAW_VELOCITY_LIMIT * tick_s;
        }
        Self {
            mode: Mode::Starting,
            setpoint: DualPose::default(),
            report: Report {
                status: ArmStatus::Idle,
                command_id: 0,
                primitive: PrimitiveKind::Hold.code(),
                phase: 0,
                fault: Reason::default(),
                fault_kind: FaultKind::NoFault,
                setpoint: DualPose::default(),
                measured: DualPose::default(),
                measured_ns: [0; 2],
                commanding: false,
            },
            measurement_timeout_ns: (measurement_timeout_s * 1e9) as u64,
            timeout_ticks: (measurement_timeout_s / tick_s).ceil() as u64,
            silent_ticks: 0,
            last_stamp_ns: 0,
            last_tick_ns: 0,
            paused: false,
            restarted_from_ns: [0; 2],
            step_limit,
            retired: None,
            pending_reset: None,
            resync: None,
            dry_run: false,
        }
    }

    /// A dry run: every plan handed over is answered done at once, never run, and no setpoint
    /// is ever streamed; the setpoint follows the measured pose, so the report (and the next
    /// plan) starts where the robot is. Faults latch as in a run.
    pub fn rehearsing(mut self) -> Self {
        self.dry_run = true;
        self
    }

    /// What a reset asks of the backend, once (the loop hands it over in its write step).
    pub fn take_resync(&mut self) -> Option<Resync> {
        self.resync.take()
    }

    pub fn report(&self) -> &Report {
        &self.report
    }

    /// The stamps of the measurements each arm's setpoint last restarted from.
    pub fn restarted_from_ns(&self) -> [u64; 2] {
        self.restarted_from_ns
    }

    /// A plan the loop no longer needs (to be dropped by the caller, outside the hot path).
    pub fn take_retired(&mut self) -> Option<Box<Plan>> {
        self.retired.take()
    }

    /// Takes a retired plan back when it could not be handed out this tick.
    pub fn give_back_retired(&mut self, plan: Box<Plan>) {
        if self.retired.is_none() {
            self.retired = Some(plan);
        }
    }

    pub fn is_idle(&self) -> bool {
        matches!(self.mode, Mode::Idle)
    }

    fn fault(&mut self, kind: FaultKind, reason: core::fmt::Arguments<'_>) {
        if matches!(self.mode, Mode::Faulted) {
            return;
        }
        let mut text = heapless::String::<128>::new();
        let _ = text.write_fmt(reason);
        if let Mode::Executing { plan, .. } = core::mem::replace(&mut self.mode, Mode::Faulted) {
            self.retired = Some(plan);
        }
        self.report.status = ArmStatus::Fault;
        self.report.fault = FixedStr::from_heapless(&text);
        self.report.fault_kind = kind;
    }

    pub fn apply(&mut self, input: Input, now_ns: u64, measured: &Measurement) {
        match input {
            Input::Execute(plan) => {
                if !matches!(self.mode, Mode::Idle) {
                    // Refused upstream already; never start a plan mid-motion or while faulted.
                    self.retired = Some(plan);
                    return;
                }
                if self.dry_run {
                    self.answer_without_motion(plan);
                    return;
                }
                self.report.status = ArmStatus::Busy;
                self.report.command_id = plan.command_id;
                self.report.primitive = plan.primitive.code();
                self.report.phase = 0;
                self.mode = Mode::Executing {
                    plan,
                    start_ns: now_ns,
                };
            }
            Input::Hold(id) => {
                if matches!(self.mode, Mode::Faulted | Mode::Starting) {
                    return;
                }
                if let Mode::Executing { plan, .. } = core::mem::replace(&mut self.mode, Mode::Idle)
                {
                    self.retired = Some(plan);
                }
                self.report.status = ArmStatus::Done;
                self.report.command_id = id;
                self.report.primitive = PrimitiveKind::Hold.code();
            }
            Input::Reset(id) => {
                if measured.oldest_ns() == 0 || matches!(self.mode, Mode::Starting) {
                    // A planner resetting an arm_proc that has just restarted (its robot not
                    // heard yet: a DDS robot takes a discovery and a bring-up) gets its answer
                    // once the robot is heard, not never.
                    self.pending_reset = Some((id, now_ns));
                    return;
                }
                if !matches!(self.mode, Mode::Faulted) {
                    self.reset_without_fault(id);
                    return;
                }
                let kind = self.report.fault_kind;
                self.resync = Some(Resync {
                    release_peers: kind == FaultKind::MeasurementGap,
                });
                if matches!(
                    kind,
                    FaultKind::MeasurementGap | FaultKind::ImplausibleMeasurement
                ) {
                    // What the backend holds may be stale or refused: wait for the robot.
                    self.pending_reset = Some((id, now_ns));
                } else {
                    self.clear_fault(id, measured);
                }
            }
            Input::Fault(reason) => {
                self.fault(FaultKind::External, format_args!("{}", reason.as_str()));
            }
        }
    }

    /// A dry run's plan: reported done, as a run would report it at its end, and retired.
    fn answer_without_motion(&mut self, plan: Box<Plan>) {
        self.report.status = ArmStatus::Done;
        self.report.command_id = plan.command_id;
        self.report.primitive = plan.primitive.code();
        self.report.phase = plan.segments.len() as u32;
        self.retired = Some(plan);
    }

    /// A reset with no fault latched (a planner that lost track of a restarted arm_proc, which
    /// starts unfaulted): done at once, so the planner's recovery goes on to Home. A motion
    /// under way stops where it is.
    fn reset_without_fault(&mut self, id: u64) {
        if let Mode::Executing { plan, .. } = core::mem::replace(&mut self.mode, Mode::Idle) {
            self.retired = Some(plan);
        }
        self.report.status = ArmStatus::Done;
        self.report.command_id = id;
        self.report.primitive = PrimitiveKind::ResetFault.code();
    }

    /// After a silence or refused measurements the robot's pose is unknown: it may have
    /// restarted, at its home. Streaming the held setpoint would make it jump there, so nothing
    /// is sent (the dVRK holds its last goal) until a reset restarts from a fresh measurement.
    fn commands_nothing(&self) -> bool {
        matches!(self.mode, Mode::Faulted)
            && matches!(
                self.report.fault_kind,
                FaultKind::MeasurementGap | FaultKind::ImplausibleMeasurement
            )
    }

    /// Ends a fault: start again from where the arms are, not from the held setpoint.
    fn clear_fault(&mut self, id: u64, measured: &Measurement) {
        self.pending_reset = None;
        self.restart_from(measured);
        self.mode = Mode::Idle;
        self.report.status = ArmStatus::Done;
        self.report.command_id = id;
        self.report.primitive = PrimitiveKind::ResetFault.code();
        self.report.fault = Reason::default();
        self.report.fault_kind = FaultKind::NoFault;
        // The silence is over: count it afresh.
        self.silent_ticks = 0;
        self.last_stamp_ns = measured.oldest_ns();
    }

    /// A reset that came before the first measurement: done now that the arm is heard (there
    /// was no fault to clear).
    fn answer_a_reset_sent_before_the_start(&mut self) {
        if let Some((id, _)) = self.pending_reset.take() {
            self.reset_without_fault(id);
        }
    }

    /// A pending reset completes on the first measurement of both arms received after it.
    fn complete_pending_reset(&mut self, measured: &Measurement) {
        if let Some((id, after_ns)) = self.pending_reset
            && measured.oldest_ns() > after_ns
            && measured.implausible_streak == [0, 0]
        {
            self.clear_fault(id, measured);
        }
    }

    /// Faults when an arm's measurements were refused too often in a row.
    fn check_plausibility(&mut self, measured: &Measurement) {
        for a in 0..2 {
            let streak = measured.implausible_streak[a];
            if streak >= IMPLAUSIBLE_FAULT_AFTER {
                self.fault(
                    FaultKind::ImplausibleMeasurement,
                    format_args!(
                        "PSM{} sent {streak} implausible measurements in a row: holding",
                        a + 1
                    ),
                );
            }
        }
    }

    /// One tick: returns the setpoint to stream, or None before the first measurement.
    pub fn tick(&mut self, now_ns: u64, measured: &Measurement) -> Option<DualPose> {
        self.report.measured = measured.pose;
        self.report.measured_ns = measured.received_ns;
        let oldest = measured.oldest_ns();
        if let Mode::Starting = self.mode {
            if oldest == 0 || now_ns.saturating_sub(oldest) > self.measurement_timeout_ns {
                return None;
            }
            self.restart_from(measured);
            self.mode = Mode::Idle;
            self.answer_a_reset_sent_before_the_start();
        }
        if matches!(self.mode, Mode::Faulted) {
            self.complete_pending_reset(measured);
        }
        if oldest != self.last_stamp_ns {
            self.last_stamp_ns = oldest;
            self.silent_ticks = 0;
        } else {
            self.silent_ticks += 1;
        }
        let age = now_ns.saturating_sub(oldest);
        let (silent, limit_ms) = (self.silent_ticks, self.measurement_timeout_ns as f64 / 1e6);
        if age > self.measurement_timeout_ns && silent >= self.timeout_ticks {
            self.fault(
                FaultKind::MeasurementGap,
                format_args!(
                "no measurement for {:.1} ms ({silent} loop ticks; limit {limit_ms:.1} ms): holding",
                age as f64 / 1e6,
            ));
        }
        self.check_plausibility(measured);
        for a in 0..2 {
            for j in 0..6 {
                let error = self.setpoint.joints[a][j] - measured.pose.joints[a][j];
                if error.abs() > TRACKING_TOLERANCE[j] {
                    self.fault(
                        FaultKind::TrackingError,
                        format_args!(
                            "PSM{} joint {} tracking error {:.4} beyond {:.2}: holding",
                            a + 1,
                            j + 1,
                            error,
                            TRACKING_TOLERANCE[j]
                        ),
                    );
                }
            }
        }

        let stale = age > PAUSE_AFTER_NS;
        if !stale && core::mem::replace(&mut self.paused, false) {
            self.resume_from_the_measured_pose(measured);
        }
        self.paused = stale;
        if !stale {
            self.restart_unheard_arms(measured);
        }
        let since_last_tick = now_ns.saturating_sub(self.last_tick_ns);
        self.last_tick_ns = now_ns;
        let target = match &mut self.mode {
            Mode::Executing { plan, start_ns } => {
                pause_while_stale(start_ns, age, since_last_tick);
                let t = now_ns.saturating_sub(*start_ns) as f64 * 1e-9 * BROKEN_SPEEDUP;
                match plan.at(t) {
                    Some((pose, phase)) if phase < plan.segments.len() => {
                        self.report.phase = phase as u32;
                        pose
                    }
                    Some((pose, phase)) => {
                        self.report.phase = phase as u32;
                        self.report.status = ArmStatus::Done;
                        if let Mode::Executing { plan, .. } =
                            core::mem::replace(&mut self.mode, Mode::Idle)
                        {
                            self.retired = Some(plan);
                        }
                        pose
                    }
                    None => self.setpoint,
                }
            }
            _ => self.setpoint,
        };
        if !target.is_finite() {
            self.fault(
                FaultKind::NonFiniteSetpoint,
                format_args!("non-finite setpoint from the trajectory: holding"),
            );
        }
        // While paused the setpoint stands still as well as the plan's clock: no goal goes out
        // (the socket threads withhold on the same age), so nothing may move unheard.
        if !matches!(self.mode, Mode::Faulted) && !stale {
            self.setpoint = self.limited_step(&target);
        }
        self.report.setpoint = self.setpoint;
        if self.commands_nothing() {
            return None;
        }
        self.report.commanding = true;
        if self.dry_run {
            self.restart_from(measured);
            self.report.setpoint = self.setpoint;
            return None;
        }
        Some(self.setpoint)
    }

    /// Moves from the current setpoint towards `target` by at most the per-tick step limit.
    #[cfg(feature = "broken-step-clamp")]
    fn limited_step(&self, target: &DualPose) -> DualPose {
        *target
    }

    /// Moves from the current setpoint towards `target` by at most the per-tick step limit.
    #[cfg(not(feature = "broken-step-clamp"))]
    fn limited_step(&self, target: &DualPose) -> DualPose {
        let mut out = self.setpoint;
        for a in 0..2 {
            for j in 0..6 {
                let limit = self.step_limit.joints[a][j];
                let step = (target.joints[a][j] - out.joints[a][j]).clamp(-limit, limit);
                out.joints[a][j] += step;
            }
            let limit = self.step_limit.jaws[a];
            out.jaws[a] += (target.jaws[a] - out.jaws[a]).clamp(-limit, limit);
        }
        out
    }
}

impl Controller {
    /// After a pause the setpoint starts again where the robot is, as after a silence: the
    /// robot heard no goal meanwhile and settled on the last one, which may lie a stream
    /// period (10 ms of motion) behind the setpoint; the first goal it hears must not jump
    /// (a loop stalled by its host, then a slow streamer, made one of 2.06 mm in a fault
    /// campaign). A faulted arm holds and restarts from the measured pose on its reset.
    fn resume_from_the_measured_pose(&mut self, measured: &Measurement) {
        if matches!(self.mode, Mode::Idle | Mode::Executing { .. }) {
            self.restart_from(measured);
        }
    }

    /// An arm the robot heard no goal for over a while (`Measurement::unheard`: arm_proc or its
    /// link's thread was stalled by the host while the robot ran on) starts again where it
    /// settled, as after a pause: the link sends it nothing until then. The motion goes on from
    /// there within the step limit; a jaw closed on the cable closes again onto it.
    fn restart_unheard_arms(&mut self, measured: &Measurement) {
        if !matches!(self.mode, Mode::Idle | Mode::Executing { .. }) {
            return;
        }
        for a in 0..2 {
            if measured.unheard[a] {
                self.setpoint.joints[a] = measured.pose.joints[a];
                self.setpoint.jaws[a] = measured.pose.jaws[a];
                self.restarted_from_ns[a] = measured.received_ns[a];
            }
        }
    }

    /// The setpoint of both arms is the measured pose.
    fn restart_from(&mut self, measured: &Measurement) {
        self.setpoint = measured.pose;
        self.restarted_from_ns = measured.received_ns;
    }
}

/// Holds a motion's clock still over this tick while the measurement is `age` old (beyond
/// [`PAUSE_AFTER_NS`]): the plan resumes where it paused once the robot answers again.
fn pause_while_stale(start_ns: &mut u64, age: u64, since_last_tick: u64) {
    if age > PAUSE_AFTER_NS {
        *start_ns = start_ns.saturating_add(since_last_tick);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn measured_at(ns: u64) -> Measurement {
        Measurement {
            received_ns: [ns; 2],
            ..Default::default()
        }
    }

    /// A controller that has started on a measurement at t = 1 ms (1 kHz loop, 30 ms timeout).
    fn started() -> Controller {
        let mut c = Controller::new(1e-3, 0.030);
        assert!(c.tick(MS, &measured_at(MS)).is_some());
        c
    }

    #[test]
    fn repeated_implausible_measurements_fault_and_hold() {
        let mut c = started();
        let mut m = measured_at(2 * MS);
        m.implausible_streak = [0, IMPLAUSIBLE_FAULT_AFTER - 1];
        c.tick(2 * MS, &m);
        assert_eq!(
            c.report().status,
            ArmStatus::Idle,
            "two refusals are tolerated"
        );
        m.implausible_streak = [0, IMPLAUSIBLE_FAULT_AFTER];
        assert_eq!(c.tick(3 * MS, &m), None, "nothing is streamed");
        assert_eq!(c.report().fault_kind, FaultKind::ImplausibleMeasurement);
        assert!(
            c.report()
                .fault
                .as_str()
                .starts_with("PSM2 sent 3 implausible")
        );
        assert_eq!(
            c.report().setpoint,
            DualPose::default(),
            "the setpoint holds"
        );
    }

    #[test]
    fn a_reset_after_refused_measurements_waits_for_a_fresh_plausible_one() {
        let mut c = started();
        let mut m = measured_at(2 * MS);
        m.implausible_streak = [IMPLAUSIBLE_FAULT_AFTER, 0];
        c.tick(2 * MS, &m);
        c.apply(Input::Reset(7), 3 * MS, &m);
        assert_eq!(
            c.take_resync(),
            Some(Resync {
                release_peers: false
            })
        );
        assert_eq!(c.take_resync(), None, "handed over once");
        c.tick(3 * MS, &m);
        assert_eq!(c.report().status, ArmStatus::Fault, "nothing newer yet");
        // A measurement after the reset, plausible again: the reset completes from it.
        let mut fresh = measured_at(4 * MS);
        fresh.pose.joints[0][0] = 0.2;
        c.tick(4 * MS, &fresh);
        assert_eq!(c.report().status, ArmStatus::Done);
        assert_eq!(c.report().command_id, 7);
        assert_eq!(c.tick(5 * MS, &fresh).unwrap().joints[0][0], 0.2);
    }

    #[test]
    fn a_reset_after_a_silence_releases_the_peers_and_waits_for_the_robot() {
        let mut c = started();
        let stale = measured_at(MS);
        for t in 2..40 {
            c.tick(t * MS, &stale);
        }
        assert_eq!(c.report().fault_kind, FaultKind::MeasurementGap);
        c.apply(Input::Reset(9), 40 * MS, &stale);
        assert_eq!(
            c.take_resync(),
            Some(Resync {
                release_peers: true
            })
        );
        c.tick(41 * MS, &stale);
        assert_eq!(c.report().status, ArmStatus::Fault, "still silent");
        c.tick(42 * MS, &measured_at(42 * MS));
        assert_eq!(
            (c.report().status, c.report().command_id),
            (ArmStatus::Done, 9)
        );
        // The silence is counted afresh: no fault on the next ticks.
        c.tick(43 * MS, &measured_at(43 * MS));
        assert_eq!(c.report().fault_kind, FaultKind::NoFault);
    }

    #[test]
    fn after_a_silence_nothing_is_streamed_until_a_reset_resyncs_to_the_robot() {
        let mut c = started();
        let stale = measured_at(MS);
        let mut streamed = 0;
        for t in 2..40 {
            streamed += c.tick(t * MS, &stale).is_some() as u32;
        }
        assert_eq!(c.report().fault_kind, FaultKind::MeasurementGap);
        // The robot comes back elsewhere (restarted at its home): still nothing goes out, so
        // the held setpoint never reaches it as a jump.
        let mut home = measured_at(40 * MS);
        home.pose.joints[0][1] = 0.4;
        assert_eq!(c.tick(40 * MS, &home), None, "faulted by the silence");
        assert!(streamed < 38, "the gap stopped the stream");
        c.apply(Input::Reset(5), 41 * MS, &home);
        let mut fresh = measured_at(42 * MS);
        fresh.pose.joints[0][1] = 0.4;
        let first = c
            .tick(42 * MS, &fresh)
            .expect("streams again after the reset");
        assert_eq!(first.joints[0][1], 0.4, "from the measured pose");
        assert_eq!(c.report().status, ArmStatus::Done);
    }

    /// A measurement of the arm at `pose`, received at `ns`.
    fn measured_pose_at(pose: DualPose, ns: u64) -> Measurement {
        Measurement {
            pose,
            ..measured_at(ns)
        }
    }

    /// A controller executing a motion of joint 1 of PSM1 to `to` in `duration_s`.
    fn executing(to: f64, duration_s: f64) -> Controller {
        let mut c = started();
        let (from, mut goal) = (DualPose::default(), DualPose::default());
        goal.joints[0][0] = to;
        let mut segments = heapless::Vec::new();
        let _ = segments.push(crate::trajectory::Segment::new(from, goal, duration_s));
        let plan = Plan {
            command_id: 4,
            primitive: PrimitiveKind::Reidemeister,
            segments,
            waypoints: heapless::Vec::new(),
            names: heapless::Vec::new(),
        };
        c.apply(Input::Execute(Box::new(plan)), MS, &measured_at(MS));
        c
    }

    #[test]
    fn a_dry_run_answers_each_plan_done_and_streams_nothing() {
        let mut c = Controller::new(1e-3, 0.030).rehearsing();
        let mut robot = DualPose::default();
        robot.joints[1][2] = 0.12;
        assert_eq!(c.tick(MS, &measured_pose_at(robot, MS)), None);
        assert!(c.report().commanding, "ready for primitives");
        let (from, mut goal) = (robot, robot);
        goal.joints[0][0] = 0.5;
        let mut segments = heapless::Vec::new();
        let _ = segments.push(crate::trajectory::Segment::new(from, goal, 1.0));
        let plan = Plan {
            command_id: 9,
            primitive: PrimitiveKind::NodeDeletion,
            segments,
            waypoints: heapless::Vec::new(),
            names: heapless::Vec::new(),
        };
        c.apply(
            Input::Execute(Box::new(plan)),
            MS,
            &measured_pose_at(robot, MS),
        );
        let r = *c.report();
        assert_eq!(
            (r.status, r.command_id),
            (ArmStatus::Done, 9),
            "answered at once"
        );
        assert_eq!(r.primitive, PrimitiveKind::NodeDeletion.code());
        assert!(
            c.take_retired().is_some(),
            "the plan is handed back, never run"
        );
        // The robot is moved by hand meanwhile: the setpoint follows it, nothing is streamed,
        // and no tracking fault comes of it.
        for t in 2..=500 {
            robot.joints[0][0] = 0.001 * t as f64;
            assert_eq!(c.tick(t * MS, &measured_pose_at(robot, t * MS)), None);
        }
        assert_eq!(c.report().status, ArmStatus::Done);
        assert_eq!(c.report().setpoint, robot);
    }

    #[test]
    fn a_motion_pauses_while_the_robot_is_silent_and_resumes_where_it_paused() {
        let mut c = executing(0.5, 1.0);
        // The robot answers for 20 ms, following the setpoint, then falls silent for 25 ms
        // (within the 30 ms timeout).
        let mut arm = DualPose::default();
        for t in 2..=20 {
            c.tick(t * MS, &measured_pose_at(arm, t * MS));
            arm = c.report().setpoint;
        }
        let moving = c.report().setpoint.joints[0][0];
        assert!(moving > 0.0, "the motion started");
        let silent = measured_pose_at(arm, 20 * MS);
        let mut at = [0.0; 46];
        for t in 21..=45 {
            c.tick(t * MS, &silent);
            at[t as usize] = c.report().setpoint.joints[0][0];
        }
        assert!(
            at[30] > moving,
            "10 ms of grace: a late datagram does not pause it"
        );
        // Beyond the grace, the setpoint stands still.
        assert_eq!(at[31], at[45], "ran ahead of a silent robot");
        assert_eq!(c.report().status, ArmStatus::Busy, "no fault yet");
        // The robot answers again, from where it settled: the motion goes on from there.
        let mut last = arm.joints[0][0];
        for t in 46..=60 {
            c.tick(t * MS, &measured_pose_at(arm, t * MS));
            let now = c.report().setpoint.joints[0][0];
            assert!(now > last, "the motion resumed at {t} ms");
            assert!(now - last <= c.step_limit.joints[0][0] + 1e-12);
            last = now;
        }
    }

    /// The socket threads send a goal every 10 ms: a robot that fell silent settled on a goal
    /// up to that much motion behind the setpoint. Its first goal after the pause is one step
    /// from where it is, not the setpoint it never heard.
    #[test]
    fn the_first_setpoint_after_a_pause_starts_where_the_robot_settled() {
        // The pause comes mid-motion, where the setpoint moves fastest; 25 ms of silence, within
        // the timeout of 30 ms.
        let mut c = executing(0.5, 0.01);
        let (mut heard, mut before) = (DualPose::default(), 0.0);
        for t in 2..=160 {
            before = c.report().setpoint.joints[0][0];
            c.tick(t * MS, &measured_pose_at(heard, t * MS));
            if t % 10 == 0 {
                heard = c.report().setpoint; // what the socket thread last sent
            }
        }
        let per_tick = c.report().setpoint.joints[0][0] - before;
        for t in 161..=170 {
            c.tick(t * MS, &measured_pose_at(heard, 160 * MS));
        }
        let settled = heard.joints[0][0];
        let ahead = c.report().setpoint.joints[0][0] - settled;
        assert!(
            ahead > 5.0 * per_tick && per_tick > 0.0,
            "the setpoint ran {ahead} ahead of the last goal sent within the grace ({per_tick} a tick)"
        );
        for t in 171..=184 {
            c.tick(t * MS, &measured_pose_at(heard, 160 * MS));
        }
        let first = c
            .tick(185 * MS, &measured_pose_at(heard, 185 * MS))
            .expect("streams again");
        let step = c.step_limit.joints[0][0];
        assert!(
            (first.joints[0][0] - settled).abs() <= step + 1e-12,
            "the first goal after the pause is {:.6} from where the robot settled (one step: {step:.6})",
            first.joints[0][0] - settled
        );
        assert_eq!(c.report().status, ArmStatus::Busy, "the motion goes on");
    }

    /// arm_proc's link thread was stalled by its host while the robot ran on: the robot
    /// settled on its last goal, PSM1's jaw stopped on the cable short of its goal. The loop
    /// restarts that arm from the measurement, and says from which one; the other arm, heard
    /// all along, goes on.
    #[test]
    fn an_unheard_arm_restarts_where_the_robot_settled() {
        let mut c = executing(0.5, 0.1);
        for t in 2..=40 {
            let robot = c.report().setpoint;
            c.tick(t * MS, &measured_pose_at(robot, t * MS));
        }
        let before = c.report().setpoint;
        let mut settled = before;
        settled.joints[0][0] -= 0.02; // behind the setpoint: the goals it never heard
        settled.jaws[0] = 0.3; // a strand between the blades
        settled.jaws[1] = 0.25;
        let mut m = measured_pose_at(settled, 41 * MS);
        m.unheard = [true, false];
        let first = c.tick(41 * MS, &m).expect("streams");
        let (step, jaw_step) = (c.step_limit.joints[0][0], c.step_limit.jaws[0]);
        assert!(
            first.joints[0][0] > settled.joints[0][0]
                && first.joints[0][0] - settled.joints[0][0] <= step + 1e-12,
            "PSM1 goes on one step from where it settled, not from the setpoint"
        );
        assert!((first.jaws[0] - settled.jaws[0]).abs() <= jaw_step + 1e-12);
        assert_eq!(c.restarted_from_ns(), [41 * MS, MS]);
        assert_eq!(first.jaws[1], before.jaws[1], "PSM2 was heard: it goes on");
        assert_eq!(c.report().status, ArmStatus::Busy, "the motion goes on");
        // Heard again: the motion follows its plan from there.
        let next = c.tick(42 * MS, &measured_pose_at(first, 42 * MS)).unwrap();
        assert_eq!(c.restarted_from_ns(), [41 * MS, MS]);
        assert!(next.joints[0][0] > first.joints[0][0]);
    }

    #[test]
    fn a_reset_with_no_fault_is_done_at_once_and_stops_a_motion() {
        let mut c = started();
        c.apply(Input::Reset(2), 2 * MS, &measured_at(2 * MS));
        assert_eq!(
            (c.report().status, c.report().command_id),
            (ArmStatus::Done, 2)
        );
        assert!(c.is_idle());
        assert_eq!(c.take_resync(), None, "nothing to resync");
    }

    /// arm_proc restarted and its robot not heard yet (a DDS robot's discovery and bring-up
    /// take a while): the planner's reset is answered once it is, not dropped (the planner
    /// waited a minute for it).
    #[test]
    fn a_reset_before_the_first_measurement_is_answered_once_the_arm_is_heard() {
        let mut c = Controller::new(1e-3, 0.030);
        c.apply(Input::Reset(4), MS, &Measurement::default());
        assert_eq!(
            c.tick(MS, &Measurement::default()),
            None,
            "nothing heard yet"
        );
        assert_ne!(
            c.report().command_id,
            4,
            "not answered before the arm is heard"
        );
        assert!(c.tick(2 * MS, &measured_at(2 * MS)).is_some());
        assert_eq!(
            (c.report().status, c.report().command_id),
            (ArmStatus::Done, 4)
        );
        assert_eq!(
            c.report().primitive,
            PrimitiveKind::ResetFault.code(),
            "answered as the reset"
        );
    }

    #[test]
    fn other_faults_reset_at_once_and_keep_the_peers() {
        let mut c = started();
        c.apply(
            Input::Fault(Reason::truncated("planner died")),
            2 * MS,
            &measured_at(2 * MS),
        );
        c.tick(2 * MS, &measured_at(2 * MS));
        c.apply(Input::Reset(3), 3 * MS, &measured_at(2 * MS));
        assert_eq!(c.report().status, ArmStatus::Done);
        assert_eq!(
            c.take_resync(),
            Some(Resync {
                release_peers: false
            })
        );
    }
}
