//! The simulator's ground truth: the simulated world writes its verdict on the final cable
//! (crossings, untangled or not) at its shutdown, after the planner has journaled the end, so the
//! report reads it from the run folder rather than from the journal. A robot run has none.

use std::path::Path;

/// The file's name in the run folder (the main job points the world's `UNTANGLE_GROUND_TRUTH`
/// at it).
pub(crate) const GROUND_TRUTH_FILE: &str = "ground_truth.txt";

/// The simulated world's start log in the run folder, beside the ground truth: one line per
/// start. More than one: the world restarted and regenerated its cable.
pub const WORLD_STARTS_FILE: &str = "world_starts.txt";

/// Each start of the simulated world, from `run_dir`'s start log (none written: empty), as
/// the world wrote it ("start 2: tier 1 seed 1 pid 77: resumed the cable …").
pub(crate) fn read_world_starts(run_dir: &Path) -> Vec<String> {
    std::fs::read_to_string(run_dir.join(WORLD_STARTS_FILE))
        .map(|t| {
            t.lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .map(String::from)
                .collect()
        })
        .unwrap_or_default()
}

/// What the run folder says about the simulator's verdict.
#[derive(Debug, PartialEq)]
pub(crate) enum GroundTruth {
    /// No file: a robot run, or a simulation that did not write one.
    Absent,
    /// The verdict, trimmed.
    Found(String),
    /// A file the report cannot use: why, for the report's notes.
    Unusable(String),
}

/// Reads `run_dir`'s ground-truth file.
pub(crate) fn read_ground_truth(run_dir: &Path) -> GroundTruth {
    match std::fs::read_to_string(run_dir.join(GROUND_TRUTH_FILE)) {
        Ok(text) if text.trim().is_empty() => {
            GroundTruth::Unusable(format!("{GROUND_TRUTH_FILE} is empty"))
        }
        Ok(text) => GroundTruth::Found(text.trim().to_string()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => GroundTruth::Absent,
        Err(e) => GroundTruth::Unusable(format!("{GROUND_TRUTH_FILE} could not be read: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absent_found_empty_or_unreadable() {
        let guard = tempfile::Builder::new()
            .prefix("report_truth_")
            .tempdir()
            .unwrap();
        let dir = guard.path().to_path_buf();
        assert_eq!(read_ground_truth(&dir), GroundTruth::Absent);

        let file = dir.join(GROUND_TRUTH_FILE);
        std::fs::write(&file, "final cable: 0 crossings, untangled\n").unwrap();
        assert_eq!(
            read_ground_truth(&dir),
            GroundTruth::Found("final cable: 0 crossings, untangled".into())
        );

        std::fs::write(&file, " \n").unwrap();
        assert!(matches!(read_ground_truth(&dir), GroundTruth::Unusable(_)));

        // Not UTF-8 text.
        std::fs::write(&file, [0xff, 0xfe, 0x00]).unwrap();
        assert!(matches!(read_ground_truth(&dir), GroundTruth::Unusable(_)));
    }
}
