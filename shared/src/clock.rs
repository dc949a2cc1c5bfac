//! CLOCK_MONOTONIC time, the one clock of the stack: every timestamp in every message is
//! nanoseconds of this clock, so stamps from different processes on one machine compare directly.

use std::time::Duration;

/// Nanoseconds since an arbitrary fixed point (boot), from CLOCK_MONOTONIC.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Age of a stamp relative to now; a stamp from the future (clock of another machine, or a
/// corrupt message) counts as age zero rather than wrapping around.
pub fn age_of(stamp_ns: u64) -> Duration {
    Duration::from_nanos(monotonic_ns().saturating_sub(stamp_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_never_goes_back() {
        let mut last = monotonic_ns();
        for _ in 0..10_000 {
            let now = monotonic_ns();
            assert!(now >= last);
            last = now;
        }
    }

    #[test]
    fn future_stamp_has_zero_age() {
        assert_eq!(age_of(monotonic_ns() + 1_000_000_000), Duration::ZERO);
        std::thread::sleep(Duration::from_millis(2));
        assert!(age_of(monotonic_ns() - 5_000_000) >= Duration::from_millis(5));
    }
}
