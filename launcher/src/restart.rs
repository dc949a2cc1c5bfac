//! When to restart a failed process, and when to give up: systemd's `Restart=on-failure` with
//! the graph's start limit (`StartLimitIntervalSec=60` / `StartLimitBurst=5`: at most 5 starts,
//! the first one included, in any 60 s), and a backoff that doubles from 0.1 s to 8 s with the
//! failures in that window (`process_graph::RestartPolicy`).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartPolicy {
    pub first_delay: Duration,
    pub max_delay: Duration,
    /// Most starts allowed within `interval`.
    pub burst: usize,
    pub interval: Duration,
}

impl From<&process_graph::RestartPolicy> for RestartPolicy {
    fn from(graph: &process_graph::RestartPolicy) -> Self {
        Self {
            first_delay: graph.backoff_first,
            max_delay: graph.backoff_max,
            burst: graph.start_limit_burst as usize,
            interval: graph.start_limit_interval,
        }
    }
}

/// The policy every process of the graph has.
impl Default for RestartPolicy {
    fn default() -> Self {
        Self::from(&process_graph::RESTART)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Start it again after this delay.
    RestartAfter(Duration),
    /// Another start would exceed the limit: stop the stack.
    GiveUp { failures: usize },
}

/// One process's starts and failures.
#[derive(Debug, Clone, Default)]
pub struct StartHistory {
    starts: VecDeque<Instant>,
    failures: VecDeque<Instant>,
}

impl StartHistory {
    pub fn record_start(&mut self, now: Instant) {
        self.starts.push_back(now);
    }

    /// The process failed at `now`: restart (after the backoff) or give up.
    pub fn on_failure(&mut self, now: Instant, policy: &RestartPolicy) -> Verdict {
        self.failures.push_back(now);
        let recent = |q: &mut VecDeque<Instant>| {
            while q
                .front()
                .is_some_and(|t| now.duration_since(*t) > policy.interval)
            {
                q.pop_front();
            }
            q.len()
        };
        let failures = recent(&mut self.failures);
        if recent(&mut self.starts) >= policy.burst {
            return Verdict::GiveUp { failures };
        }
        let doublings = (failures.saturating_sub(1)).min(16) as u32;
        Verdict::RestartAfter(
            policy
                .first_delay
                .saturating_mul(1 << doublings)
                .min(policy.max_delay),
        )
    }

    /// Failures within the policy's interval before `now`.
    pub fn recent_failures(&self, now: Instant, policy: &RestartPolicy) -> usize {
        self.failures
            .iter()
            .filter(|t| now.duration_since(**t) <= policy.interval)
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    /// A process that dies `run` after each start, restarted as told.
    fn crash_loop(run: Duration, policy: &RestartPolicy) -> (Vec<Duration>, Verdict) {
        let t0 = Instant::now();
        let mut h = StartHistory::default();
        let mut now = t0;
        h.record_start(now);
        let mut delays = vec![];
        loop {
            now += run;
            match h.on_failure(now, policy) {
                Verdict::RestartAfter(d) => {
                    delays.push(d);
                    now += d;
                    h.record_start(now);
                }
                give_up => return (delays, give_up),
            }
        }
    }

    #[test]
    fn backoff_doubles_and_five_starts_in_a_minute_is_the_limit() {
        let p = RestartPolicy::default();
        let (delays, verdict) = crash_loop(ms(10), &p);
        assert_eq!(delays, [ms(100), ms(200), ms(400), ms(800)]);
        assert_eq!(verdict, Verdict::GiveUp { failures: 5 });
    }

    #[test]
    fn the_delay_is_capped() {
        let p = RestartPolicy {
            burst: 100,
            interval: Duration::from_secs(3600),
            ..RestartPolicy::default()
        };
        let (delays, _) = crash_loop(ms(10), &p);
        assert_eq!(
            &delays[..8],
            [100, 200, 400, 800, 1600, 3200, 6400, 8000].map(ms)
        );
    }

    #[test]
    fn failures_far_apart_restart_forever_at_the_first_delay() {
        let p = RestartPolicy::default();
        let t0 = Instant::now();
        let mut h = StartHistory::default();
        h.record_start(t0);
        for i in 1..20u32 {
            let now = t0 + Duration::from_secs(61) * i;
            assert_eq!(h.on_failure(now, &p), Verdict::RestartAfter(ms(100)));
            h.record_start(now + ms(100));
            assert_eq!(h.recent_failures(now, &p), 1);
        }
    }

    #[test]
    fn a_long_runner_gets_five_restarts_before_the_limit() {
        // Its first start has left the window: five restarts fit in 60 s, the sixth does not.
        let p = RestartPolicy::default();
        let t0 = Instant::now();
        let mut h = StartHistory::default();
        h.record_start(t0);
        let mut now = t0 + Duration::from_secs(3600);
        let mut restarts = 0;
        loop {
            match h.on_failure(now, &p) {
                Verdict::RestartAfter(d) => {
                    restarts += 1;
                    now += d;
                    h.record_start(now);
                    now += ms(100);
                }
                Verdict::GiveUp { failures } => {
                    assert_eq!((restarts, failures), (5, 6));
                    break;
                }
            }
        }
    }
}
