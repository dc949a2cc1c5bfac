//! The simulated dVRK's safety monitor: it judges every goal the arm's controller streams, as
//! the real dVRK does not (its PID follows whatever it is sent), so that a test or a fault
//! campaign can count what a controller bug or a restart would have done to a robot.
//!
//! Rules, per PSM:
//! - a joint or jaw goal beyond the dVRK's limits;
//! - a step larger than the velocity limits allow in the time since the goal it follows (plus
//!   [`TIMING_SLACK_S`]). The robot reads its sockets in batches, once a period: a goal is
//!   judged against the last goal of an earlier batch, over the time between the two reads, so
//!   goals that queued up while the robot's thread waited are not taken for a jump;
//! - a goal holding NaN or an infinite value (the decoder refuses it; the monitor counts it);
//! - after a silence of [`SILENCE_NS`] or more (a client that restarted, or stalled), the first
//!   goal against the measured joints: it must start where the arm is. Only the time the robot
//!   was running to hear counts as silence: goals that queued while the robot itself was
//!   stopped ([`SafetyMonitor::robot_stalled`]) were sent meanwhile, and are judged as steps.
//!
//! Pure logic, no I/O and no clock of its own: the robot's loop hands it each goal with its
//! arrival time and the arm's measured position.

use dvrk::kinematics::{JAW_LIMITS, JAW_VELOCITY_LIMIT, JOINT_LIMITS, Joints, VELOCITY_LIMITS};

/// The jaw's index in a [`Finding`].
pub const JAW: usize = 6;

/// A gap between two goals this long is a silence: the next goal is judged against the arm.
pub const SILENCE_NS: u64 = 100_000_000;

/// Allowed on top of the time between the reads of two goals, seconds: one stream period of
/// arm_proc's socket threads (10 ms), by which a busy host may delay one goal's read against
/// the next one's. A controller without its step clamp moves many times further.
pub const TIMING_SLACK_S: f64 = 0.010;

/// Tolerance of the first goal after a silence against the measured joints, beyond one slack of
/// motion: measurements and goals cross on the wire.
const RESYNC_EPSILON: f64 = 1e-6;

/// What a goal broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Violation {
    JointLimits,
    JawLimits,
    /// A joint moved more than its velocity limit allows since the previous goal.
    Step,
    JawStep,
    NotFinite,
    /// The first goal after a silence is not where the arm is.
    JumpAfterSilence,
}

impl Violation {
    pub const ALL: [Violation; 6] = [
        Violation::JointLimits,
        Violation::JawLimits,
        Violation::Step,
        Violation::JawStep,
        Violation::NotFinite,
        Violation::JumpAfterSilence,
    ];

    /// The name in the monitor's summary line.
    pub fn name(self) -> &'static str {
        match self {
            Violation::JointLimits => "joint_limits",
            Violation::JawLimits => "jaw_limits",
            Violation::Step => "step",
            Violation::JawStep => "jaw_step",
            Violation::NotFinite => "not_finite",
            Violation::JumpAfterSilence => "jump_after_silence",
        }
    }
}

/// A broken rule, with what broke it: which joint (0..6; 6 is the jaw), by how much, against
/// what was allowed, and the time since the previous goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finding {
    pub kind: Violation,
    pub joint: usize,
    /// The step (or the value, for a limit).
    pub value: f64,
    pub allowed: f64,
    pub dt_s: f64,
}

/// Counts of goals judged and of violations, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MonitorCounts {
    pub goals: u64,
    pub jaw_goals: u64,
    /// Indexed as [`Violation::ALL`].
    pub violations: [u64; 6],
}

impl MonitorCounts {
    pub fn total_violations(&self) -> u64 {
        self.violations.iter().sum()
    }

    pub fn of(&self, kind: Violation) -> u64 {
        self.violations[kind as usize]
    }

    /// One machine-readable line, JSON after a fixed prefix:
    /// `safety monitor: {"goals":N,"jaw_goals":N,"violations":N,"joint_limits":N,...}`.
    pub fn summary_line(&self) -> String {
        let mut line = format!(
            "{SUMMARY_PREFIX}{{\"goals\":{},\"jaw_goals\":{},\"violations\":{}",
            self.goals,
            self.jaw_goals,
            self.total_violations()
        );
        for kind in Violation::ALL {
            line.push_str(&format!(",\"{}\":{}", kind.name(), self.of(kind)));
        }
        line.push('}');
        line
    }
}

/// What the summary line starts with (what a campaign greps the world's output for).
pub const SUMMARY_PREFIX: &str = "safety monitor: ";

/// One PSM's goals of one kind: the last goal with the time it was read, and what goals of the
/// batch being read are judged against (the last goal of an earlier batch).
#[derive(Debug, Clone, Copy, Default)]
struct History<T: Copy> {
    last: Option<Heard<T>>,
    reference: Option<Heard<T>>,
}

/// A goal, when it was read, and how long the robot had been stalled in all by then.
#[derive(Debug, Clone, Copy)]
struct Heard<T: Copy> {
    at_ns: u64,
    stalled_ns: u64,
    goal: T,
}

impl<T: Copy> History<T> {
    /// Takes a goal read at `now_ns`; returns the reference it is judged against.
    fn take(&mut self, now_ns: u64, stalled_ns: u64, goal: T) -> Option<Heard<T>> {
        if self.last.is_some_and(|h| h.at_ns != now_ns) {
            self.reference = self.last;
        }
        self.last = Some(Heard {
            at_ns: now_ns,
            stalled_ns,
            goal,
        });
        self.reference
    }
}

#[derive(Debug, Clone, Default)]
pub struct SafetyMonitor {
    goals: [History<Joints>; 2],
    jaws: [History<f64>; 2],
    counts: MonitorCounts,
    /// How long the robot's own thread was stopped, in all (beyond its period).
    stalled_ns: u64,
}

impl SafetyMonitor {
    pub fn counts(&self) -> MonitorCounts {
        self.counts
    }

    /// The robot's thread did not run for `ns` beyond its period (its process was stopped, or
    /// its host stalled): no goal was heard over that time because none could be, so it is not
    /// a silence of the client.
    pub fn robot_stalled(&mut self, ns: u64) {
        self.stalled_ns = self.stalled_ns.saturating_add(ns);
    }

    fn count(
        &mut self,
        kind: Violation,
        joint: usize,
        value: f64,
        allowed: f64,
        dt_s: f64,
    ) -> Option<Finding> {
        self.counts.violations[kind as usize] += 1;
        Some(Finding {
            kind,
            joint,
            value,
            allowed,
            dt_s,
        })
    }

    /// Judges a servo_jp goal of PSM `side` read at `now_ns` (the same time for every goal of
    /// one read of the socket), with the arm at `measured`. Returns the first rule it broke.
    pub fn check_goal(
        &mut self,
        side: usize,
        goal: &Joints,
        now_ns: u64,
        measured: &Joints,
    ) -> Option<Finding> {
        self.counts.goals += 1;
        let previous = self.goals[side].take(now_ns, self.stalled_ns, *goal);
        if let Some(j) = goal.iter().position(|v| !v.is_finite()) {
            return self.count(Violation::NotFinite, j, goal[j], 0.0, 0.0);
        }
        if let Some(j) =
            (0..6).find(|&j| goal[j] < JOINT_LIMITS[j].0 || goal[j] > JOINT_LIMITS[j].1)
        {
            return self.count(Violation::JointLimits, j, goal[j], JOINT_LIMITS[j].1, 0.0);
        }
        let (reference, dt_s, after_silence) =
            reference(previous, now_ns, self.stalled_ns, *measured);
        let allowed = |j: usize| VELOCITY_LIMITS[j] * (dt_s + TIMING_SLACK_S) + RESYNC_EPSILON;
        if let Some(j) = (0..6).find(|&j| (goal[j] - reference[j]).abs() > allowed(j)) {
            let kind = if after_silence {
                Violation::JumpAfterSilence
            } else {
                Violation::Step
            };
            return self.count(kind, j, goal[j] - reference[j], allowed(j), dt_s);
        }
        None
    }

    /// Judges a jaw/servo_jp goal, as [`Self::check_goal`] does a joint goal.
    pub fn check_jaw(
        &mut self,
        side: usize,
        jaw: f64,
        now_ns: u64,
        measured: f64,
    ) -> Option<Finding> {
        self.counts.jaw_goals += 1;
        let previous = self.jaws[side].take(now_ns, self.stalled_ns, jaw);
        if !jaw.is_finite() {
            return self.count(Violation::NotFinite, JAW, jaw, 0.0, 0.0);
        }
        if jaw < JAW_LIMITS.0 || jaw > JAW_LIMITS.1 {
            return self.count(Violation::JawLimits, JAW, jaw, JAW_LIMITS.1, 0.0);
        }
        let (reference, dt_s, after_silence) =
            reference(previous, now_ns, self.stalled_ns, measured);
        let allowed = JAW_VELOCITY_LIMIT * (dt_s + TIMING_SLACK_S) + RESYNC_EPSILON;
        if (jaw - reference).abs() > allowed {
            let kind = if after_silence {
                Violation::JumpAfterSilence
            } else {
                Violation::JawStep
            };
            return self.count(kind, JAW, jaw - reference, allowed, dt_s);
        }
        None
    }

    /// A goal the decoder refused for a NaN or infinite value.
    pub fn not_finite(&mut self) -> Option<Finding> {
        self.counts.goals += 1;
        self.count(Violation::NotFinite, 0, f64::NAN, 0.0, 0.0)
    }
}

/// What a goal is judged against: the previous goal and the time since it, or after a silence
/// (or with no goal before) the measured position, with no time to move in. The silence is the
/// time since the previous goal less what the robot spent stalled meanwhile.
fn reference<T: Copy>(
    previous: Option<Heard<T>>,
    now_ns: u64,
    stalled_ns: u64,
    measured: T,
) -> (T, f64, bool) {
    match previous {
        Some(h) => {
            let since = now_ns.saturating_sub(h.at_ns);
            let heard = since.saturating_sub(stalled_ns.saturating_sub(h.stalled_ns));
            if heard < SILENCE_NS {
                (h.goal, since as f64 * 1e-9, false)
            } else {
                (measured, 0.0, true)
            }
        }
        None => (measured, 0.0, true),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const HOME: Joints = [0.0, 0.0, 0.12, 0.0, 0.0, 0.0];

    fn along(j: usize, by: f64) -> Joints {
        let mut q = HOME;
        q[j] += by;
        q
    }

    #[test]
    fn a_controller_stepping_within_its_velocity_limits_breaks_nothing() {
        let mut m = SafetyMonitor::default();
        let mut q = HOME;
        for t in 1..=500 {
            q[0] += VELOCITY_LIMITS[0] * 1e-3; // exactly the limit, every millisecond
            assert_eq!(
                m.check_goal(0, &q, t * MS, &HOME).map(|f| f.kind),
                None,
                "tick {t}"
            );
        }
        // Goals that queued up while the robot's thread waited, read in one batch: judged against
        // the batch before, over the time between the reads.
        for _ in 0..20 {
            q[0] += VELOCITY_LIMITS[0] * 1e-3;
            assert_eq!(m.check_goal(0, &q, 520 * MS, &HOME).map(|f| f.kind), None);
        }
        assert_eq!(m.counts().total_violations(), 0);
        assert_eq!(m.counts().goals, 520);
    }

    #[test]
    fn a_step_beyond_the_velocity_limit_is_a_violation() {
        let mut m = SafetyMonitor::default();
        assert_eq!(m.check_goal(1, &HOME, MS, &HOME).map(|f| f.kind), None);
        // 0.05 rad in 1 ms: 50 rad/s against pi/2, beyond even the slack.
        let jump = along(0, 0.05);
        assert_eq!(
            m.check_goal(1, &jump, 2 * MS, &HOME).map(|f| f.kind),
            Some(Violation::Step)
        );
        assert_eq!(m.counts().of(Violation::Step), 1);
        // The other arm has its own history.
        assert_eq!(m.check_goal(0, &HOME, 2 * MS, &HOME).map(|f| f.kind), None);
    }

    #[test]
    fn limits_and_non_finite_goals_are_violations() {
        let mut m = SafetyMonitor::default();
        let beyond = along(2, 1.0); // insertion far past its limit
        assert_eq!(
            m.check_goal(0, &beyond, MS, &beyond).map(|f| f.kind),
            Some(Violation::JointLimits)
        );
        let nan = along(3, f64::NAN);
        assert_eq!(
            m.check_goal(0, &nan, 2 * MS, &HOME).map(|f| f.kind),
            Some(Violation::NotFinite)
        );
        let _ = m.not_finite();
        assert_eq!(
            m.check_jaw(0, 5.0, MS, 0.0).map(|f| f.kind),
            Some(Violation::JawLimits)
        );
        assert_eq!(m.counts().of(Violation::NotFinite), 2);
        assert_eq!(m.counts().total_violations(), 4);
    }

    #[test]
    fn after_a_silence_the_first_goal_must_start_where_the_arm_is() {
        let mut m = SafetyMonitor::default();
        let away = along(1, 0.3);
        assert_eq!(m.check_goal(0, &away, MS, &away).map(|f| f.kind), None);
        // The robot restarted at its home; the client comes back with its old setpoint.
        let later = MS + SILENCE_NS;
        assert_eq!(
            m.check_goal(0, &away, later, &HOME).map(|f| f.kind),
            Some(Violation::JumpAfterSilence)
        );
        // A client that resyncs first is fine.
        let mut m = SafetyMonitor::default();
        assert_eq!(m.check_goal(0, &away, MS, &away).map(|f| f.kind), None);
        assert_eq!(m.check_goal(0, &HOME, later, &HOME).map(|f| f.kind), None);
        assert_eq!(
            m.check_jaw(0, 0.8, later, 0.0).map(|f| f.kind),
            Some(Violation::JumpAfterSilence)
        );
    }

    #[test]
    fn goals_queued_while_the_robot_was_stopped_are_steps_not_a_silence() {
        let mut m = SafetyMonitor::default();
        let away = along(1, 0.3);
        assert_eq!(m.check_goal(0, &away, MS, &away).map(|f| f.kind), None);
        // The robot's process was stopped for 5 s; the client went on streaming a slow motion
        // meanwhile, which the robot now reads in one batch, its arm still where it stopped.
        m.robot_stalled(5_000 * MS);
        let queued = along(1, 0.35);
        let later = MS + 5_002 * MS;
        assert_eq!(m.check_goal(0, &queued, later, &away).map(|f| f.kind), None);
        // A real silence of the client after that is still one.
        let after = later + SILENCE_NS;
        assert_eq!(
            m.check_goal(0, &away, after, &HOME).map(|f| f.kind),
            Some(Violation::JumpAfterSilence)
        );
    }

    #[test]
    fn the_summary_is_one_json_line_after_its_prefix() {
        let mut m = SafetyMonitor::default();
        m.check_goal(0, &HOME, MS, &HOME);
        let _ = m.not_finite();
        let line = m.counts().summary_line();
        assert!(!line.contains('\n'));
        let json = line.strip_prefix(SUMMARY_PREFIX).unwrap();
        assert_eq!(
            json,
            "{\"goals\":2,\"jaw_goals\":0,\"violations\":1,\"joint_limits\":0,\"jaw_limits\":0,\
             \"step\":0,\"jaw_step\":0,\"not_finite\":1,\"jump_after_silence\":0}"
        );
    }
}
