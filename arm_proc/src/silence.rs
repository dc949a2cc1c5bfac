//! arm_proc says when it is up and hears nothing from a PSM. A lab that starts the stack before
//! the dVRK, or points it at the wrong address, learns it from arm_proc two seconds in, with
//! the address it listens for, instead of from the planner a minute later (which then blamed
//! arm_proc, though it was up).

use std::time::Duration;

/// The first notice, after arm_proc started.
pub const FIRST_NOTICE: Duration = Duration::from_secs(2);
/// Then again this often while a PSM stays silent.
pub const NOTICE_EVERY: Duration = Duration::from_secs(10);

/// When to say which PSMs are silent; pure, the clock passed in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SilenceNotice {
    boot_ns: u64,
    /// The next notice's time; `u64::MAX` once both PSMs were heard.
    next_ns: u64,
}

impl SilenceNotice {
    pub fn new(boot_ns: u64) -> Self {
        Self {
            boot_ns,
            next_ns: boot_ns.saturating_add(FIRST_NOTICE.as_nanos() as u64),
        }
    }

    /// The PSMs to name as silent now (true: never heard since the loop started), if it is
    /// time to say so. `measured_ns` is the loop's report: 0 for a PSM not heard from.
    pub fn due(&mut self, now_ns: u64, measured_ns: [u64; 2]) -> Option<[bool; 2]> {
        let silent = measured_ns.map(|ns| ns == 0);
        if !silent.contains(&true) {
            // Heard from both: a later silence is the controller's measurement timeout.
            self.next_ns = u64::MAX;
            return None;
        }
        if now_ns < self.next_ns {
            return None;
        }
        self.next_ns = now_ns.saturating_add(NOTICE_EVERY.as_nanos() as u64);
        Some(silent)
    }

    /// Seconds since arm_proc started, for the notice's text.
    pub fn up_for_s(&self, now_ns: u64) -> f64 {
        now_ns.saturating_sub(self.boot_ns) as f64 / 1e9
    }
}

/// The notice's line: which PSMs are silent and where each is expected (`sources`, as the
/// backend describes them).
pub fn describe(up_for_s: f64, silent: [bool; 2], sources: &[String; 2]) -> String {
    let names: Vec<String> = (0..2)
        .filter(|&i| silent[i])
        .map(|i| format!("PSM{} ({})", i + 1, sources[i]))
        .collect();
    format!(
        "up for {up_for_s:.1} s and hearing nothing from {}: the robot is not streaming to this \
         address, or is not running; nothing is commanded until it is heard",
        names.join(" or ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_silent_psm_is_named_two_seconds_in_then_every_ten() {
        let boot = 100 * S;
        let mut n = SilenceNotice::new(boot);
        assert_eq!(n.due(boot + S, [0, 0]), None, "too soon");
        assert_eq!(n.due(boot + 2 * S, [0, 5]), Some([true, false]));
        assert_eq!(n.due(boot + 3 * S, [0, 5]), None, "said a second ago");
        assert_eq!(n.due(boot + 12 * S, [0, 0]), Some([true, true]));
        assert_eq!(n.up_for_s(boot + 12 * S), 12.0);
    }

    #[test]
    fn once_both_are_heard_nothing_more_is_said() {
        let boot = 7 * S;
        let mut n = SilenceNotice::new(boot);
        assert_eq!(n.due(boot + S, [3, 4]), None);
        assert_eq!(
            n.due(boot + 30 * S, [0, 0]),
            None,
            "a later gap is a measurement timeout"
        );
    }

    #[test]
    fn the_line_names_each_silent_psm_and_where_it_is_expected() {
        let sources = [
            "its streamer 10.0.0.5:47001, listened for on 0.0.0.0:47101".to_string(),
            "its streamer 10.0.0.5:47002, listened for on 0.0.0.0:47102".to_string(),
        ];
        let line = describe(2.0, [true, false], &sources);
        assert!(
            line.starts_with(
                "up for 2.0 s and hearing nothing from PSM1 (its streamer 10.0.0.5:47001"
            ),
            "{line}"
        );
        assert!(!line.contains("PSM2"), "{line}");
        let both = describe(12.0, [true, true], &sources);
        assert!(
            both.contains("PSM1 (") && both.contains(" or PSM2 (its streamer 10.0.0.5:47002"),
            "{both}"
        );
    }
}
