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

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (an absolute deadline, so periodic loops
/// do not drift). Returns false when a signal interrupted the sleep, so the caller can check for
/// a termination request.
pub fn sleep_until(deadline_ns: u64) -> bool {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    let rc = unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
    rc == 0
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
    fn sleep_until_reaches_the_deadline() {
        let deadline = monotonic_ns() + 3_000_000;
        assert!(sleep_until(deadline));
        assert!(monotonic_ns() >= deadline);
        // A deadline in the past returns at once.
        assert!(sleep_until(deadline - 1_000_000));
    }

    #[test]
    fn future_stamp_has_zero_age() {
        assert_eq!(age_of(monotonic_ns() + 1_000_000_000), Duration::ZERO);
        std::thread::sleep(Duration::from_millis(2));
        assert!(age_of(monotonic_ns() - 5_000_000) >= Duration::from_millis(5));
    }
}
