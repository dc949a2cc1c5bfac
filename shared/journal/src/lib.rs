//! The episode journal: append-only JSON lines, each flushed and fsynced before the planner goes
//! on, so a planner killed at any point restarts from what it had done. Per step of Algorithm 1
//! two records: `sent` (the perception used and the command, written before the command goes
//! out) and `outcome` (the arm's answer). A `sent` without its `outcome` is a primitive that may
//! be running or done: the restarted planner asks the arm, never sends it again.
//!
//! Its own crate because two sides read it: the planner (resuming an episode) and the offline
//! report, which must not pull the planner's process code in, nor the planner the report's
//! drawing.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// One perception answer, as used for a decision.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PerceptionRecord {
    pub request_id: u64,
    pub frame_seq: u64,
    pub frame_capture_ns: u64,
    /// HULK's left, right, pull, hold: (x, y, confidence), frame pixels.
    pub keypoints: Vec<[f32; 3]>,
    pub refinements: Vec<RefinementRecord>,
    pub contour: ContourRecord,
    pub density: Vec<DensityRecord>,
    /// SPiDERMan's score of this frame (the descriptor the planner keeps for keyframes).
    pub score: f32,
    pub timings_ms: TimingsRecord,
    /// Names of the stages over budget.
    pub over_budget: Vec<String>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RefinementRecord {
    /// "left", "right", "pull", "hold", "centre", "far_left", "far_right".
    pub kind: String,
    pub coarse: [f32; 2],
    pub offset: [f32; 2],
    pub angle_deg: f32,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ContourRecord {
    pub found: bool,
    pub centre: [f32; 2],
    pub far_left: [f32; 2],
    pub far_right: [f32; 2],
    pub wedged_left: bool,
    pub wedged_right: bool,
    pub leaving_workspace: bool,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DensityRecord {
    /// "current", "ref", or "keyframe N".
    pub first: String,
    pub second: String,
    pub probability: f32,
    pub first_denser: bool,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingsRecord {
    pub hulk: f64,
    pub loki: f64,
    pub density: f64,
    pub contour: f64,
    /// Frame capture to answer.
    pub total: f64,
    /// Request sent to answer received, as the planner saw it.
    pub round_trip: f64,
}

/// One arm's part of a command, in pixels (for people and figures) and in table coordinates
/// (what was sent).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmRecord {
    /// "left" or "right".
    pub side: String,
    pub grasp_px: [f32; 2],
    /// Jaw closing direction in the image, degrees.
    pub angle_deg: f32,
    /// Displacement after grasping, pixels (zero: holding).
    pub move_px: [f32; 2],
    pub rotate_deg: f32,
    pub grasp: bool,
    /// x_m, y_m, theta_rad, dx_m, dy_m, dtheta_rad as sent.
    pub table: [f64; 6],
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandRecord {
    pub command_id: u64,
    /// When the command was issued (CLOCK_MONOTONIC, ns): an arm_proc started after it never
    /// heard of it. 0 in journals written before this field.
    #[serde(default)]
    pub issued_ns: u64,
    /// A `PrimitiveKind` name: "Reidemeister", "NodeDeletion", "RePoseRotation",
    /// "RePoseTranslation", "WedgedRecoveryRelease", "WedgedRecoveryRetreat".
    pub primitive: String,
    pub based_on_frame_seq: u64,
    /// The active arms only.
    pub arms: Vec<ArmRecord>,
}

/// The planner's state machine position and memory after a step, enough to resume.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StateRecord {
    /// Node Deletions completed.
    pub t_prime: u32,
    /// Keyframe scores I_0 .. I_t' (index = t').
    pub keyframe_scores: Vec<f32>,
    /// Where in Algorithm 1's loop the next decision starts (see
    /// `planner_proc::algorithm::Cursor`).
    pub cursor: String,
    pub actions: u32,
    pub node_deletions: u32,
    pub recoveries: u32,
}

/// What a command came to, for the tools that act on it (the outcome's text is for people).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutcomeKind {
    Done,
    /// The arm faulted during it, and holds.
    Fault,
    /// The arm_proc that took it restarted and never heard of it: what it came to is lost.
    Lost,
    /// Refused without motion, by the planner or the arm.
    Rejected,
    /// Refused untried because the arm held a latched fault: no action, a recovery is due.
    RejectedArmFaulted,
    /// No outcome in time.
    Timeout,
}

impl OutcomeKind {
    /// Its name in the journal.
    pub fn name(self) -> &'static str {
        match self {
            OutcomeKind::Done => "done",
            OutcomeKind::Fault => "fault",
            OutcomeKind::Lost => "lost",
            OutcomeKind::Rejected => "rejected",
            OutcomeKind::RejectedArmFaulted => "rejected_arm_faulted",
            OutcomeKind::Timeout => "timeout",
        }
    }

    /// The arm may be faulted or away from home after it: a recovery (ResetFault, Home) is
    /// due before the next primitive.
    pub fn needs_recovery(self) -> bool {
        matches!(
            self,
            OutcomeKind::Fault | OutcomeKind::Lost | OutcomeKind::RejectedArmFaulted
        )
    }
}

/// Why an episode ended, for the tools that act on it (the End record's reason is for people).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndKind {
    /// Eq. 4: I_ref is denser than I_t'.
    Untangled,
    /// Eq. 4: I_t' is as dense as I_{t'-horizon}.
    NoProgress,
    ActionCap,
    /// A grasp outside the workspace that Re-Posing could not bring back.
    OutOfReach,
    /// The arm gave no outcome in time.
    NoArmOutcome,
    /// The arm faulted again and again, or could not be recovered: it holds for a person.
    NeedsOperator,
    PerceptionFailed,
    /// Perception saw no cable in the configured number of frames in a row.
    NoCableInView,
}

/// The primitives that recover the cable's pose or a wedged jaw (Re-Posing, the wedged
/// recovery), by their `PrimitiveKind` name as [`CommandRecord::primitive`] holds it.
pub fn is_recovery_primitive(name: &str) -> bool {
    matches!(
        name,
        "RePoseRotation" | "RePoseTranslation" | "WedgedRecoveryRelease" | "WedgedRecoveryRetreat"
    )
}

// Records are written once per step, never in a loop that cares about their size.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Record {
    /// The first line: what this episode is.
    Start {
        episode_id: u64,
        policy: String,
        /// For simulation: the knot's tier and seed; empty on a robot.
        scenario: String,
        started_unix_s: f64,
    },
    /// Written before the command goes out.
    Sent {
        step: u32,
        /// Why this primitive (the check that chose it), for a person.
        reason: String,
        perception: PerceptionRecord,
        command: CommandRecord,
        /// The annotated figures' source: the frame behind the decision, relative to the run
        /// folder (absent when frames are not saved).
        frame_png: Option<String>,
        /// The state once this step is done.
        after: StateRecord,
    },
    /// The arm's answer to the step's command.
    Outcome {
        step: u32,
        command_id: u64,
        /// "done", "fault: ...", "rejected: ...", "timeout".
        outcome: String,
        /// The outcome's kind; None in journals written before this field.
        #[serde(default)]
        outcome_kind: Option<OutcomeKind>,
        arm_s: f64,
        /// The planner's state after this outcome: where a restarted planner resumes.
        #[serde(default)]
        state: Option<StateRecord>,
        /// Decision latency: from the capture of the frame the command is based on to the
        /// command leaving the planner, ms (its clock is the frames'). None for a command that
        /// was never sent (refused, or sent by a planner before a restart).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        decision_ms: Option<f64>,
    },
    /// A recovery command (ResetFault, Home) after a fault, written before it goes out: its
    /// id is used, whatever happens next.
    RecoverySent {
        command_id: u64,
        /// When it was issued (CLOCK_MONOTONIC, ns), as for a primitive: a restarted planner
        /// awaits it and tells an arm_proc started after it. 0 in journals written before this
        /// field.
        #[serde(default)]
        issued_ns: u64,
        /// A `PrimitiveKind` name.
        primitive: String,
        /// Which recovery attempt of this fault (from 1).
        attempt: u32,
    },
    /// The arm's answer to a recovery command: "done", "fault: ...", ...
    RecoveryOutcome {
        command_id: u64,
        outcome: String,
        /// The outcome's kind; None in journals written before this field.
        #[serde(default)]
        outcome_kind: Option<OutcomeKind>,
    },
    /// The episode is over.
    End {
        /// "untangled (Eq. 4: as dense as I_ref)", "no progress (Eq. 4: I_t' vs I_t'-5)",
        /// "action cap", "arm fault", ...
        reason: String,
        /// The reason's kind; None in journals written before this field.
        #[serde(default)]
        end_kind: Option<EndKind>,
        actions: u32,
        node_deletions: u32,
        recoveries: u32,
        /// Simulation only: the ground truth at the end (crossings, knotted).
        ground_truth: Option<String>,
        /// Final frame, relative to the run folder.
        frame_png: Option<String>,
    },
}

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("journal {path} line {line}: {detail}")]
    Corrupt {
        path: PathBuf,
        line: usize,
        detail: String,
    },
}

pub struct Journal {
    path: PathBuf,
    file: File,
}

impl Journal {
    /// Opens (creating) the journal at `path` for appending.
    pub fn open(path: &Path) -> Result<Self, JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        end_at_a_line(&mut file).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one record and syncs it to disk before returning.
    pub fn append(&mut self, record: &Record) -> Result<(), JournalError> {
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        let mut line = serde_json::to_string(record).map_err(|e| JournalError::Corrupt {
            path: self.path.clone(),
            line: 0,
            detail: e.to_string(),
        })?;
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// Makes a journal whose last line is unterminated (its writer was killed mid-line) end at a
/// line before anything is appended, as [`read`] saw it: a torn line is cut off (`read` drops
/// it), a whole record that lacks only its newline gets it. Otherwise the next record would be
/// glued to the torn one, and the joined line, no longer the last, would make every later
/// `read` of the journal fail.
fn end_at_a_line(file: &mut File) -> std::io::Result<()> {
    let mut bytes = Vec::new();
    file.seek(SeekFrom::Start(0))?;
    file.read_to_end(&mut bytes)?;
    if bytes.is_empty() || bytes.ends_with(b"\n") {
        return Ok(());
    }
    let start = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let tail = bytes[start..]
        .strip_suffix(b"\r")
        .unwrap_or(&bytes[start..]);
    let kept = std::str::from_utf8(tail)
        .is_ok_and(|t| t.trim().is_empty() || serde_json::from_str::<Record>(t).is_ok());
    if kept {
        file.write_all(b"\n")?;
    } else {
        file.set_len(start as u64)?;
    }
    file.sync_data()
}

/// Every record of the journal at `path` (none when it does not exist). A torn last line (the
/// process died while writing it) is dropped; a bad line elsewhere is an error.
pub fn read(path: &Path) -> Result<Vec<Record>, JournalError> {
    let file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(JournalError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    read_from(BufReader::new(file), path)
}

/// Every record of a journal's text, read from `reader` (`path` names it in errors), by the
/// rules of [`read`]. A line that is not UTF-8 is a bad line like any other: a kill mid-write
/// can cut a character in two.
pub fn read_from(reader: impl BufRead, path: &Path) -> Result<Vec<Record>, JournalError> {
    let mut lines = Vec::new();
    for line in reader.split(b'\n') {
        let mut line = line.map_err(|source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        // As `BufRead::lines` reads them: a CRLF ends a line too.
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        lines.push(line);
    }
    let mut records = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        let parsed = match std::str::from_utf8(line) {
            Ok(text) if text.trim().is_empty() => continue,
            Ok(text) => serde_json::from_str(text).map_err(|e| e.to_string()),
            Err(e) => Err(format!("not UTF-8: {e}")),
        };
        match parsed {
            Ok(r) => records.push(r),
            Err(_) if i + 1 == lines.len() => break,
            Err(detail) => {
                return Err(JournalError::Corrupt {
                    path: path.to_path_buf(),
                    line: i + 1,
                    detail,
                });
            }
        }
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A journal path in a folder of its own, removed with the returned guard.
    fn temp(name: &str) -> (test_support::TempDir, PathBuf) {
        let dir = test_support::temp_dir(&format!("journal_{name}"));
        let path = dir.path().join("journal.jsonl");
        (dir, path)
    }

    #[test]
    fn appends_reads_back_and_drops_a_torn_last_line() {
        let (_dir_path, path) = temp("torn");
        let mut j = Journal::open(&path).unwrap();
        let start = Record::Start {
            episode_id: 7,
            policy: "H+L+S".into(),
            scenario: "tier 1 seed 3".into(),
            started_unix_s: 1.5,
        };
        let outcome = Record::Outcome {
            step: 0,
            command_id: 1,
            outcome: "done".into(),
            outcome_kind: Some(OutcomeKind::Done),
            arm_s: 10.0,
            state: Some(StateRecord::default()),
            decision_ms: Some(31.5),
        };
        j.append(&start).unwrap();
        j.append(&outcome).unwrap();
        drop(j);
        assert_eq!(read(&path).unwrap(), vec![start.clone(), outcome.clone()]);
        // A process killed mid-write leaves half a line.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"{\"kind\":\"outcome\",\"st").unwrap();
        assert_eq!(read(&path).unwrap(), vec![start, outcome]);
        // Garbage before the last line is an error naming the line.
        let (_dir_bad, bad) = temp("bad");
        std::fs::write(&bad, "nonsense\n{\"kind\":\"outcome\",\"step\":0,\"command_id\":1,\"outcome\":\"done\",\"arm_s\":1.0}\n").unwrap();
        let e = read(&bad).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
        assert!(read(&temp("absent").1).unwrap().is_empty());
    }

    /// A planner restarted after a kill mid-write appends after the torn line, not onto it.
    #[test]
    fn appending_after_a_torn_line_keeps_the_journal_readable() {
        let start = Record::Start {
            episode_id: 1,
            policy: "H".into(),
            scenario: String::new(),
            started_unix_s: 0.0,
        };
        let end = Record::End {
            reason: "action cap".into(),
            end_kind: Some(EndKind::ActionCap),
            actions: 1,
            node_deletions: 0,
            recoveries: 0,
            ground_truth: None,
            frame_png: None,
        };
        let whole = serde_json::to_string(&end).unwrap();
        // Torn mid-record: cut off; whole but for its newline: kept.
        for (tail, kept) in [
            (&whole[..whole.len() / 2], vec![]),
            (&whole[..], vec![end.clone()]),
        ] {
            let (_dir_path, path) = temp("append_torn");
            Journal::open(&path).unwrap().append(&start).unwrap();
            let mut f = OpenOptions::new().append(true).open(&path).unwrap();
            f.write_all(tail.as_bytes()).unwrap();
            drop(f);
            let before = read(&path).unwrap();
            Journal::open(&path).unwrap().append(&start).unwrap();
            let mut want = vec![start.clone()];
            want.extend(kept);
            assert_eq!(before, want);
            want.push(start.clone());
            assert_eq!(read(&path).unwrap(), want);
        }
    }

    /// The kinds are what tools decide by: their journal names are fixed, so a renamed kind
    /// breaks here rather than in a tool reading an old journal.
    #[test]
    fn the_kinds_keep_their_journal_names() {
        let names = |v: serde_json::Value| v.as_str().map(str::to_string);
        for (kind, name) in [
            (OutcomeKind::Done, "done"),
            (OutcomeKind::Fault, "fault"),
            (OutcomeKind::Lost, "lost"),
            (OutcomeKind::Rejected, "rejected"),
            (OutcomeKind::RejectedArmFaulted, "rejected_arm_faulted"),
            (OutcomeKind::Timeout, "timeout"),
        ] {
            assert_eq!(kind.name(), name);
            assert_eq!(
                names(serde_json::to_value(kind).unwrap()).as_deref(),
                Some(name)
            );
        }
        for (kind, name) in [
            (EndKind::Untangled, "untangled"),
            (EndKind::NoProgress, "no_progress"),
            (EndKind::ActionCap, "action_cap"),
            (EndKind::OutOfReach, "out_of_reach"),
            (EndKind::NoArmOutcome, "no_arm_outcome"),
            (EndKind::NeedsOperator, "needs_operator"),
            (EndKind::PerceptionFailed, "perception_failed"),
            (EndKind::NoCableInView, "no_cable_in_view"),
        ] {
            assert_eq!(
                names(serde_json::to_value(kind).unwrap()).as_deref(),
                Some(name)
            );
        }
        // A journal written before the kinds reads with none.
        let old: Record = serde_json::from_str(
            r#"{"kind":"end","reason":"action cap","actions":1,"node_deletions":0,"recoveries":0,"ground_truth":null,"frame_png":null}"#,
        )
        .unwrap();
        assert!(matches!(old, Record::End { end_kind: None, .. }));
    }

    /// Found by `tests/fuzz_decoders.rs`: a line torn inside a multi-byte character was an I/O
    /// error ("stream did not contain valid UTF-8") that stopped every resume, not a torn line.
    #[test]
    fn a_line_torn_inside_a_character_is_a_torn_line() {
        let end = Record::End {
            reason: "untangled".into(),
            end_kind: Some(EndKind::Untangled),
            actions: 3,
            node_deletions: 1,
            recoveries: 0,
            ground_truth: None,
            frame_png: Some("\u{e9}t\u{e9}.png".into()),
        };
        let line = serde_json::to_string(&end).unwrap();
        let cut = line.find('\u{e9}').unwrap() + 1;
        let mut text = format!("{line}\n").into_bytes();
        text.extend(&line.as_bytes()[..cut]);
        assert_eq!(
            read_from(&text[..], Path::new("j")).unwrap(),
            vec![end.clone()]
        );
        // Not UTF-8 before the last line: a bad line, named.
        let mut text = line.as_bytes()[..cut].to_vec();
        text.push(b'\n');
        text.extend(line.as_bytes());
        assert!(matches!(
            read_from(&text[..], Path::new("j")),
            Err(JournalError::Corrupt { line: 1, .. })
        ));
    }
}
