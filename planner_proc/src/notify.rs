//! systemd readiness and watchdog for the planner. Its main thread blocks for seconds at a time
//! (a primitive runs up to a minute), so a thread feeds the watchdog, but only while the main
//! thread's heartbeat is recent: a planner stuck for longer than `stale_after` is restarted.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use platform::clock::monotonic_ns;

pub fn ready() {
    platform::sd_notify::ready_or_log();
}

/// The main thread's sign of life.
#[derive(Clone)]
pub struct Heartbeat(Arc<AtomicU64>);

impl Heartbeat {
    pub fn beat(&self) {
        self.0.store(monotonic_ns(), Ordering::Relaxed);
    }
}

/// Starts feeding the watchdog (when systemd asked for one) and returns the heartbeat to keep.
pub fn start_watchdog(stale_after: Duration) -> Heartbeat {
    let heartbeat = Heartbeat(Arc::new(AtomicU64::new(monotonic_ns())));
    let mut watchdog = platform::sd_notify::Watchdog::from_env();
    if !watchdog.enabled() {
        return heartbeat;
    }
    let beat = heartbeat.clone();
    let period = platform::sd_notify::watchdog_interval()
        .map(|i| i / 4)
        .unwrap_or(Duration::from_secs(1));
    let spawned = std::thread::Builder::new()
        .name("watchdog".into())
        .spawn(move || {
            loop {
                std::thread::sleep(period);
                let age = monotonic_ns().saturating_sub(beat.0.load(Ordering::Relaxed));
                if age < stale_after.as_nanos() as u64 {
                    watchdog.tick();
                }
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("watchdog thread not started: {e}");
    }
    heartbeat
}
