//! The systemd notification protocol (sd_notify(3)), through the `sd-notify` crate, plus the
//! rate limiting of watchdog keep-alives for periodic loops, which is ours.
//!
//! - [`ready`] once startup has succeeded (`Type=notify` units wait for it), [`status`] for a
//!   line `systemctl status` shows, [`stopping`] when an orderly shutdown begins;
//! - [`Watchdog`] in a periodic loop: `tick()` every iteration sends `WATCHDOG=1` at most every
//!   half watchdog interval (`WatchdogSec=`, passed as `$WATCHDOG_USEC`) and never blocks; a
//!   tick that does not send costs a clock read and allocates nothing.
//!
//! Without `$NOTIFY_SOCKET` (not started by systemd, nor by the launcher) every call is a no-op.
//! The crate reaches a socket file (what systemd and the launcher give), not an abstract `@name`.

use std::io;
use std::time::Duration;

use sd_notify::NotifyState;

use crate::clock::monotonic_ns;

/// A service manager listens: `$NOTIFY_SOCKET` is set and not empty (an empty one means none,
/// as for libsystemd).
fn manager_listens() -> bool {
    std::env::var_os("NOTIFY_SOCKET").is_some_and(|s| !s.is_empty())
}

fn notify(state: NotifyState<'_>) -> io::Result<()> {
    if !manager_listens() {
        return Ok(());
    }
    sd_notify::notify(&[state])
}

/// Startup is complete: a `Type=notify` unit counts as started from now on.
pub fn ready() -> io::Result<()> {
    notify(NotifyState::Ready)
}

/// An orderly shutdown has begun.
pub fn stopping() -> io::Result<()> {
    notify(NotifyState::Stopping)
}

/// One watchdog keep-alive.
pub fn watchdog() -> io::Result<()> {
    notify(NotifyState::Watchdog)
}

/// A one-line status for the service manager to show.
pub fn status(text: &str) -> io::Result<()> {
    notify(NotifyState::Status(text))
}

/// Startup is still under way and may take `by` longer than the unit's start timeout allows
/// from now (`EXTEND_TIMEOUT_USEC`): a process waiting on something it names in its
/// [`status`] (the robot, for the planner) is not killed for it.
pub fn extend_start_timeout(by: Duration) -> io::Result<()> {
    notify(NotifyState::ExtendTimeoutUsec(
        by.as_micros().min(u32::MAX as u128) as u32,
    ))
}

/// [`ready`] for a process binary: a failure to notify is logged (a warning; the log names the
/// process), never fatal: the service manager's start timeout is what deals with it.
pub fn ready_or_log() {
    if let Err(e) = ready() {
        tracing::warn!("sd_notify READY=1: {e}");
    }
}

/// The watchdog interval asked of this process: `$WATCHDOG_USEC`, provided `$WATCHDOG_PID` is
/// unset or names this process (a variable inherited from a parent is not ours). Zero is no
/// watchdog: keep-alives every half of it would be sent on every tick.
pub fn watchdog_interval() -> Option<Duration> {
    sd_notify::watchdog_enabled().filter(|d| !d.is_zero())
}

/// Keep-alives for a periodic loop: [`Watchdog::tick`] on every iteration sends `WATCHDOG=1`
/// when half the interval has passed since the last one, so a tick costs a clock read and a
/// send happens twice per interval. A failed send is logged once and then ignored (the service
/// manager notices the silence if it persists).
pub struct Watchdog {
    /// None: disabled.
    half_interval_ns: Option<u64>,
    last_sent_ns: Option<u64>,
    error_said: bool,
    send: fn() -> io::Result<()>,
}

impl Watchdog {
    /// From the environment; disabled (ticks do nothing) unless both `$NOTIFY_SOCKET` and a
    /// watchdog interval for this process are set.
    pub fn from_env() -> Self {
        match watchdog_interval() {
            Some(interval) if manager_listens() => Self::sending(interval, watchdog),
            _ => Self::disabled(),
        }
    }

    /// Keep-alives through `send`, every `interval / 2` at most.
    fn sending(interval: Duration, send: fn() -> io::Result<()>) -> Self {
        Self {
            half_interval_ns: Some((interval.as_nanos() / 2).min(u64::MAX as u128) as u64),
            last_sent_ns: None,
            error_said: false,
            send,
        }
    }

    pub fn disabled() -> Self {
        Self {
            half_interval_ns: None,
            last_sent_ns: None,
            error_said: false,
            send: || Ok(()),
        }
    }

    pub fn enabled(&self) -> bool {
        self.half_interval_ns.is_some()
    }

    /// Call every iteration; returns true when a keep-alive went out.
    pub fn tick(&mut self) -> bool {
        if !self.enabled() {
            return false;
        }
        self.tick_at(monotonic_ns())
    }

    /// [`Self::tick`] at a given CLOCK_MONOTONIC time (tests).
    pub fn tick_at(&mut self, now_ns: u64) -> bool {
        let Some(half_interval_ns) = self.half_interval_ns else {
            return false;
        };
        if self
            .last_sent_ns
            .is_some_and(|last| now_ns.saturating_sub(last) < half_interval_ns)
        {
            return false;
        }
        // Counted as sent either way: a failing socket is not retried on every iteration.
        self.last_sent_ns = Some(now_ns);
        match (self.send)() {
            Ok(()) => true,
            Err(e) => {
                if !self.error_said {
                    self.error_said = true;
                    tracing::warn!(
                        "sd_notify WATCHDOG=1 not sent: {e} (further errors not logged)"
                    );
                }
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn watchdog_sends_at_most_every_half_interval() {
        let mut w = Watchdog::sending(Duration::from_millis(100), || Ok(()));
        assert!(w.enabled());
        let t0 = 1_000_000_000;
        assert!(w.tick_at(t0), "the first tick sends");
        assert!(!w.tick_at(t0 + 10_000_000));
        assert!(!w.tick_at(t0 + 49_999_999));
        assert!(w.tick_at(t0 + 50_000_000));
        assert!(!w.tick_at(t0 + 60_000_000));
        assert!(w.tick_at(t0 + 500_000_000));
    }

    #[test]
    fn a_vanished_manager_neither_blocks_nor_panics() {
        static TRIES: AtomicUsize = AtomicUsize::new(0);
        let mut w = Watchdog::sending(Duration::from_secs(2), || {
            TRIES.fetch_add(1, Ordering::Relaxed);
            Err(io::Error::from(io::ErrorKind::ConnectionRefused))
        });
        for i in 0..5 {
            assert!(!w.tick_at(i * 1_000_000_000));
            // Still rate limited while failing: not retried before half the interval.
            assert!(!w.tick_at(i * 1_000_000_000 + 1));
        }
        assert!(w.error_said);
        assert_eq!(TRIES.load(Ordering::Relaxed), 5);
    }

    #[test]
    fn a_disabled_watchdog_does_nothing() {
        let mut w = Watchdog::disabled();
        assert!(!w.enabled());
        assert!(!w.tick());
        assert!(!w.tick_at(0));
    }
}
