//! The one periodic loop of the stack: ticks on absolute CLOCK_MONOTONIC deadlines (so the rate
//! does not drift by the time each tick takes), an explicit [`LatePolicy`] for what follows a
//! tick that woke a whole period or more late, and lateness statistics kept in fixed-size fields
//! (recording allocates nothing, so the arm's real-time loop can use it).
//!
//! A tick that wakes late by less than a period is only late: every policy keeps the schedule
//! and the next deadline is one period after this one. The policies differ once a tick wakes at
//! or after the *next* deadline, i.e. once at least one deadline passed without its own tick.

use crate::clock;

/// Where the loop gets the time and how it sleeps: CLOCK_MONOTONIC in the processes
/// ([`Monotonic`]), a scripted clock in tests.
pub trait Clock {
    fn now_ns(&mut self) -> u64;
    /// Sleeps until `deadline_ns` (at once when it has passed); false when a signal interrupted
    /// the sleep.
    fn sleep_until(&mut self, deadline_ns: u64) -> bool;
}

/// CLOCK_MONOTONIC, the stack's clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic;

impl Clock for Monotonic {
    fn now_ns(&mut self) -> u64 {
        clock::monotonic_ns()
    }

    fn sleep_until(&mut self, deadline_ns: u64) -> bool {
        clock::sleep_until(deadline_ns)
    }
}

/// What the loop does after a tick that woke `k >= 1` whole periods late (the `k` deadlines
/// after its own passed before it ran).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatePolicy {
    /// Drop the `k` deadlines and stay on the original grid: the next deadline is the first
    /// one of the schedule after the late tick woke. The long-run rate and the phase are
    /// exactly those of the schedule.
    KeepPhase,
    /// Drop the `k` deadlines and start the schedule again from the late tick: the next
    /// deadline is one period after it woke, so the ticks after a stall are evenly spaced
    /// from the late one (the phase moves).
    Restart,
    /// Run the `k` deadlines back to back, each its own (late) tick, until the loop is on
    /// schedule again: no deadline goes without a tick.
    CatchUp,
}

/// Lateness statistics of a loop: lateness is wake-up time minus deadline.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopStats {
    pub ticks: u64,
    /// Ticks that woke a whole period or more after their deadline (the ones the policy acted
    /// on).
    pub late_ticks: u64,
    /// Deadlines that passed without a tick of their own (dropped by `KeepPhase` or `Restart`;
    /// always 0 under `CatchUp`).
    pub missed_deadlines: u64,
    pub worst_lateness_ns: u64,
    /// The lateness of the most recent tick.
    pub last_lateness_ns: u64,
    /// Bucket i counts ticks late by [2^i, 2^(i+1)) microseconds; bucket 0 also holds < 1 us,
    /// the last bucket everything from 2^15 us up.
    pub lateness_histogram_us: [u64; 16],
}

impl LoopStats {
    /// Counts one tick `lateness_ns` late after which `missed` deadlines were dropped.
    fn record(&mut self, lateness_ns: u64, period_ns: u64, missed: u64) {
        self.ticks += 1;
        if lateness_ns >= period_ns {
            self.late_ticks += 1;
        }
        self.missed_deadlines += missed;
        self.worst_lateness_ns = self.worst_lateness_ns.max(lateness_ns);
        self.last_lateness_ns = lateness_ns;
        self.lateness_histogram_us[histogram_bucket(lateness_ns)] += 1;
    }
}

/// The log2 bucket of a lateness in microseconds.
fn histogram_bucket(lateness_ns: u64) -> usize {
    let us = lateness_ns / 1_000;
    if us == 0 {
        0
    } else {
        (63 - us.leading_zeros() as usize).min(15)
    }
}

/// One tick of the loop, as [`Periodic::wait`] returns it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// When the tick was due.
    pub deadline_ns: u64,
    /// When the loop woke for it (the time the tick's work should use).
    pub now_ns: u64,
    pub lateness_ns: u64,
    /// Deadlines dropped after this tick because it woke too late for them.
    pub missed: u64,
}

/// What a wait ended in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    Tick(Tick),
    /// A signal interrupted the sleep before the deadline: nothing was recorded and the
    /// deadline stands, so the caller can check for a termination request and wait again.
    Interrupted,
}

/// A loop's schedule: call [`Periodic::wait`] before each tick's work.
#[derive(Debug, Clone)]
pub struct Periodic<C: Clock = Monotonic> {
    clock: C,
    period_ns: u64,
    policy: LatePolicy,
    spin_ns: u64,
    deadline_ns: u64,
    stats: LoopStats,
}

impl Periodic<Monotonic> {
    /// A schedule on CLOCK_MONOTONIC every `period_ns` (at least 1 ns), first tick due now.
    pub fn new(period_ns: u64, policy: LatePolicy) -> Self {
        Self::with_clock(Monotonic, period_ns, policy)
    }
}

impl<C: Clock> Periodic<C> {
    /// A schedule on `clock`, first tick due at the clock's present time.
    pub fn with_clock(mut clock: C, period_ns: u64, policy: LatePolicy) -> Self {
        let deadline_ns = clock.now_ns();
        Self {
            clock,
            period_ns: period_ns.max(1),
            policy,
            spin_ns: 0,
            deadline_ns,
            stats: LoopStats::default(),
        }
    }

    /// Moves the first deadline (and with it the schedule's phase) to `deadline_ns`.
    pub fn first_deadline_at(mut self, deadline_ns: u64) -> Self {
        self.deadline_ns = deadline_ns;
        self
    }

    /// Sleeps only until `spin_ns` before each deadline and spins the rest: waking a halted CPU
    /// from a timer costs tens of microseconds on some machines (VMs, deep C-states), more than
    /// a 1 kHz loop can afford. 0 (the default) sleeps all the way.
    pub fn spin_before_deadline(mut self, spin_ns: u64) -> Self {
        self.spin_ns = spin_ns;
        self
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    pub fn policy(&self) -> LatePolicy {
        self.policy
    }

    /// When the next tick is due.
    pub fn next_deadline_ns(&self) -> u64 {
        self.deadline_ns
    }

    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// Waits for the next deadline (returns at once when it has passed), records the tick's
    /// lateness and sets the deadline after it by the policy. Allocates nothing.
    pub fn wait(&mut self) -> Wake {
        let deadline = self.deadline_ns;
        if !self.sleep_until(deadline) {
            return Wake::Interrupted;
        }
        let now = self.clock.now_ns();
        let lateness = now.saturating_sub(deadline);
        let (next, missed) = self.next_deadline(deadline, now);
        self.deadline_ns = next;
        self.stats.record(lateness, self.period_ns, missed);
        Wake::Tick(Tick {
            deadline_ns: deadline,
            now_ns: now,
            lateness_ns: lateness,
            missed,
        })
    }

    /// Sleeps (and spins, when configured) until `deadline`; false when a signal interrupted.
    fn sleep_until(&mut self, deadline: u64) -> bool {
        if self.spin_ns == 0 {
            return self.clock.sleep_until(deadline);
        }
        if !self
            .clock
            .sleep_until(deadline.saturating_sub(self.spin_ns))
        {
            return false;
        }
        while self.clock.now_ns() < deadline {
            std::hint::spin_loop();
        }
        true
    }

    /// The deadline after a tick due at `deadline` that woke at `now`, and how many deadlines
    /// the policy dropped.
    fn next_deadline(&self, deadline: u64, now: u64) -> (u64, u64) {
        let p = self.period_ns;
        // Deadlines after this tick's own that had passed when it woke.
        let passed = now.saturating_sub(deadline) / p;
        if passed == 0 {
            return (deadline + p, 0);
        }
        match self.policy {
            LatePolicy::KeepPhase => (deadline + (passed + 1) * p, passed),
            LatePolicy::Restart => (now + p, passed),
            LatePolicy::CatchUp => (deadline + p, 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// A scripted clock: time moves only when the loop sleeps (to the deadline, plus the
    /// wake-up delay queued for that sleep) or when a test says the work took time.
    struct Scripted {
        now: u64,
        wake_delays: std::collections::VecDeque<u64>,
        /// Added to the time at every read: lets a spinning wait make progress.
        read_cost: u64,
        interrupt_next: bool,
    }

    impl Scripted {
        fn at(now: u64) -> Self {
            Self {
                now,
                wake_delays: Default::default(),
                read_cost: 0,
                interrupt_next: false,
            }
        }
    }

    impl Clock for Scripted {
        fn now_ns(&mut self) -> u64 {
            self.now += self.read_cost;
            self.now
        }

        fn sleep_until(&mut self, deadline_ns: u64) -> bool {
            if std::mem::take(&mut self.interrupt_next) {
                return false;
            }
            self.now = self.now.max(deadline_ns) + self.wake_delays.pop_front().unwrap_or(0);
            true
        }
    }

    fn tick(p: &mut Periodic<Scripted>) -> Tick {
        match p.wait() {
            Wake::Tick(t) => t,
            Wake::Interrupted => panic!("not interrupted"),
        }
    }

    /// Ticks of a 1 ms loop started at 0 whose second tick's work takes `work` ns.
    fn stalled_once(policy: LatePolicy, work: u64) -> (Vec<Tick>, LoopStats) {
        let mut p = Periodic::with_clock(Scripted::at(0), MS, policy);
        let mut ticks = vec![tick(&mut p), tick(&mut p)];
        p.clock.now += work;
        for _ in 0..3 {
            ticks.push(tick(&mut p));
        }
        (ticks, *p.stats())
    }

    fn woke(ticks: &[Tick]) -> Vec<u64> {
        ticks.iter().map(|t| t.now_ns).collect()
    }

    #[test]
    fn on_time_ticks_follow_the_absolute_schedule() {
        let mut p = Periodic::with_clock(Scripted::at(5 * MS), MS, LatePolicy::KeepPhase)
            .first_deadline_at(6 * MS);
        // Small wake-up delays (jitter) do not move the deadlines that follow.
        p.clock.wake_delays.extend([20_000, 300_000, 0]);
        let ticks: Vec<Tick> = (0..3).map(|_| tick(&mut p)).collect();
        let deadlines: Vec<u64> = ticks.iter().map(|t| t.deadline_ns).collect();
        assert_eq!(deadlines, [6 * MS, 7 * MS, 8 * MS]);
        assert_eq!(woke(&ticks), [6 * MS + 20_000, 7 * MS + 300_000, 8 * MS]);
        let s = p.stats();
        assert_eq!((s.ticks, s.late_ticks, s.missed_deadlines), (3, 0, 0));
        assert_eq!(s.worst_lateness_ns, 300_000);
        assert_eq!(s.last_lateness_ns, 0);
    }

    #[test]
    fn less_than_a_period_late_keeps_the_schedule_under_every_policy() {
        for policy in [
            LatePolicy::KeepPhase,
            LatePolicy::Restart,
            LatePolicy::CatchUp,
        ] {
            // The second tick's work ends at 2.6 ms, 0.6 ms after the third tick was due.
            let (ticks, stats) = stalled_once(policy, 1_600_000);
            assert_eq!(
                woke(&ticks),
                [0, MS, 2_600_000, 3 * MS, 4 * MS],
                "{policy:?}"
            );
            assert_eq!(ticks[2].lateness_ns, 600_000);
            assert_eq!((stats.late_ticks, stats.missed_deadlines), (0, 0));
        }
    }

    #[test]
    fn keep_phase_drops_the_missed_deadlines_and_stays_on_the_grid() {
        // The second tick's work ends at 3.5 ms: the deadlines at 2 and 3 ms have passed.
        let (ticks, stats) = stalled_once(LatePolicy::KeepPhase, 2_500_000);
        assert_eq!(woke(&ticks), [0, MS, 3_500_000, 4 * MS, 5 * MS]);
        assert_eq!(ticks[2].deadline_ns, 2 * MS);
        assert_eq!(ticks[2].lateness_ns, 1_500_000);
        assert_eq!(ticks[2].missed, 1);
        assert_eq!((stats.late_ticks, stats.missed_deadlines), (1, 1));
    }

    #[test]
    fn restart_drops_the_missed_deadlines_and_restarts_from_the_late_tick() {
        let (ticks, stats) = stalled_once(LatePolicy::Restart, 2_500_000);
        assert_eq!(woke(&ticks), [0, MS, 3_500_000, 4_500_000, 5_500_000]);
        assert_eq!(ticks[2].missed, 1);
        assert_eq!((stats.late_ticks, stats.missed_deadlines), (1, 1));
    }

    #[test]
    fn catch_up_runs_the_missed_deadlines_back_to_back() {
        let (ticks, stats) = stalled_once(LatePolicy::CatchUp, 2_500_000);
        // The ticks due at 2 and 3 ms both run at 3.5 ms; the one due at 4 ms is on time.
        assert_eq!(woke(&ticks), [0, MS, 3_500_000, 3_500_000, 4 * MS]);
        let deadlines: Vec<u64> = ticks.iter().map(|t| t.deadline_ns).collect();
        assert_eq!(deadlines, [0, MS, 2 * MS, 3 * MS, 4 * MS]);
        assert_eq!((stats.late_ticks, stats.missed_deadlines), (1, 0));
    }

    #[test]
    fn a_long_stall_counts_every_dropped_deadline() {
        for policy in [LatePolicy::KeepPhase, LatePolicy::Restart] {
            // Work until 10.25 ms: the deadlines at 2..=10 ms passed; the tick due at 2 ms
            // runs late and the other 8 are dropped.
            let (ticks, stats) = stalled_once(policy, 9_250_000);
            assert_eq!(ticks[2].missed, 8, "{policy:?}");
            assert_eq!((stats.late_ticks, stats.missed_deadlines), (1, 8));
            assert_eq!(stats.worst_lateness_ns, 8_250_000);
        }
    }

    #[test]
    fn a_tick_a_whole_period_late_has_missed_the_next_deadline() {
        // Woken exactly at the next deadline: that deadline counts as missed, not as a second
        // tick due at once.
        let mut p = Periodic::with_clock(Scripted::at(0), MS, LatePolicy::KeepPhase);
        p.clock.wake_delays.push_back(MS);
        let t = tick(&mut p);
        assert_eq!((t.lateness_ns, t.missed), (MS, 1));
        assert_eq!(p.next_deadline_ns(), 2 * MS);
        assert_eq!(p.stats().late_ticks, 1);
    }

    #[test]
    fn an_interrupted_sleep_records_nothing_and_keeps_the_deadline() {
        let mut p =
            Periodic::with_clock(Scripted::at(0), MS, LatePolicy::Restart).first_deadline_at(MS);
        p.clock.interrupt_next = true;
        assert_eq!(p.wait(), Wake::Interrupted);
        assert_eq!(p.next_deadline_ns(), MS);
        assert_eq!(p.stats().ticks, 0);
        assert_eq!(tick(&mut p).now_ns, MS);
    }

    #[test]
    fn spinning_wakes_at_the_deadline_not_at_the_coarse_sleep() {
        let mut p = Periodic::with_clock(Scripted::at(0), MS, LatePolicy::KeepPhase)
            .first_deadline_at(MS)
            .spin_before_deadline(200_000);
        p.clock.read_cost = 1_000;
        let t = tick(&mut p);
        // The coarse sleep ends at 0.8 ms; the spin reads the clock until it reaches 1 ms.
        assert!(t.now_ns >= MS && t.now_ns <= MS + 2_000, "{t:?}");
    }

    #[test]
    fn spinning_on_the_real_clock_never_wakes_early() {
        let mut p = Periodic::new(MS, LatePolicy::KeepPhase).spin_before_deadline(200_000);
        for _ in 0..5 {
            let Wake::Tick(t) = p.wait() else {
                continue;
            };
            assert!(t.now_ns >= t.deadline_ns);
        }
    }

    #[test]
    fn lateness_histogram_buckets() {
        let mut s = LoopStats::default();
        for ns in [0, 999, 1_000, 3_000, 70_000, 1_000_000, 5_000_000_000] {
            s.record(ns, 1_000_000, 0);
        }
        let h = s.lateness_histogram_us;
        assert_eq!(h[0], 3); // 0, 999 ns, 1 us
        assert_eq!(h[1], 1); // 3 us
        assert_eq!(h[6], 1); // 70 us
        assert_eq!(h[9], 1); // 1 ms
        assert_eq!(h[15], 1); // 5 s, clamped to the last bucket
        assert_eq!(s.late_ticks, 2);
        assert_eq!(s.worst_lateness_ns, 5_000_000_000);
        assert_eq!(s.last_lateness_ns, 5_000_000_000);
    }
}
