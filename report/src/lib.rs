//! The episode report a person reads after a run: from a run folder's `journal.jsonl` (the
//! records of the `journal` crate) and the frames it names, [`write_report`] writes
//!
//! - `figures/step_NNN.png`: each step's frame annotated like the paper's Fig. 1: HULK's four
//!   keypoints, LOKI's refinements (coarse -> refined), per active arm the grasp point with a bar
//!   along the jaw closing direction and an arrow for the move (a ring for a holding arm), the
//!   contour's p_c and far points where a Re-Pose or Wedged Recovery used them, a caption strip
//!   on top ("step N: primitive - reason - outcome") and a legend strip at the bottom;
//! - `figures/episode.png`: a contact sheet of the annotated steps in order, 3 per row at
//!   320x240, then the final frame when the `End` record names one (the paper's Fig. 1 strip);
//! - `report.md`: the outcome (with the simulator's ground truth when the world left it in the
//!   run folder), the counts, one table row per step, the latency summary and the figure links.
//!
//! A frame that was not saved, is absent or does not decode is noted in the report and its step
//! drawn on a blank canvas; a missing, empty or corrupt journal is a [`ReportError`].
//!
//! Given a recording (record_proc's MCAP) instead, [`write_recording_report`] writes what its
//! channels hold and its answered frames drawn with their recorded annotations.
//!
//! Offline work, in its own crate: the planner process writes the journal and the frames and
//! links no OpenCV; this crate (the `report` binary, or the evaluation in process) draws.

mod episode;
mod figures;
mod ground_truth;
mod latency;
mod markdown;
pub mod recording;

pub use recording::{RecordingSummary, write_recording_report};

use std::path::{Path, PathBuf};

use journal::JournalError;

use crate::episode::Episode;
use crate::ground_truth::{GroundTruth, read_ground_truth, read_world_starts};

/// What [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportSummary {
    /// Steps (`Sent` records) in the journal.
    pub steps: usize,
    /// PNG files written under `figures/` (the step figures and the contact sheet).
    pub figures_written: usize,
    pub report_path: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("no episode journal at {0} (a run folder holds journal.jsonl)")]
    MissingJournal(PathBuf),
    #[error("episode journal {0} holds no records")]
    EmptyJournal(PathBuf),
    #[error("cannot read the episode journal: {0}")]
    Journal(#[from] JournalError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("OpenCV failed drawing {what}: {source}")]
    OpenCv { what: String, source: opencv::Error },
    #[error("OpenCV could not write the PNG {0}")]
    ImageWrite(PathBuf),
    #[error("recording {path}: {why}")]
    Recording { path: PathBuf, why: String },
}

/// Reads `run_dir/journal.jsonl`, the frames it names and, when present, the simulator's
/// `ground_truth.txt`; writes `run_dir/figures/step_NNN.png`, `run_dir/figures/episode.png` and
/// `run_dir/report.md`.
pub fn write_report(run_dir: &Path) -> Result<ReportSummary, ReportError> {
    let mut episode = Episode::from_records(read_journal(run_dir)?);
    match read_ground_truth(run_dir) {
        GroundTruth::Absent => {}
        GroundTruth::Found(truth) => episode.simulator_ground_truth = Some(truth),
        GroundTruth::Unusable(why) => episode.notes.push(why),
    }
    episode.world_starts = read_world_starts(run_dir);
    let figures_written = figures::draw_figures(run_dir, &mut episode)?;

    let report_path = run_dir.join("report.md");
    std::fs::write(&report_path, episode.markdown()).map_err(|source| ReportError::Io {
        path: report_path.clone(),
        source,
    })?;
    Ok(ReportSummary {
        steps: episode.steps.len(),
        figures_written,
        report_path,
    })
}

/// The records of `run_dir/journal.jsonl`: at least one, or the error saying why not.
fn read_journal(run_dir: &Path) -> Result<Vec<journal::Record>, ReportError> {
    let journal_path = run_dir.join("journal.jsonl");
    match std::fs::metadata(&journal_path) {
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(ReportError::MissingJournal(journal_path));
        }
        Err(source) => {
            return Err(ReportError::Io {
                path: journal_path,
                source,
            });
        }
    }
    let records = journal::read(&journal_path)?;
    if records.is_empty() {
        return Err(ReportError::EmptyJournal(journal_path));
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::ARM_LEFT;
    use journal::{
        ArmRecord, CommandRecord, ContourRecord, DensityRecord, Journal, PerceptionRecord, Record,
        RefinementRecord, StateRecord, TimingsRecord,
    };
    use opencv::core::{self, Mat, Point, Scalar, Vec3b, Vector};
    use opencv::imgcodecs;
    use opencv::imgproc;
    use opencv::prelude::*;

    /// A run folder with its frames/ folder, removed with the returned guard.
    fn temp_dir(name: &str) -> (tempfile::TempDir, PathBuf) {
        let guard = tempfile::Builder::new()
            .prefix(&format!("report_{name}_"))
            .tempdir()
            .unwrap();
        let d = guard.path().to_path_buf();
        std::fs::create_dir_all(d.join("frames")).unwrap();
        (guard, d)
    }

    /// A 640x480 frame: a few bright "cable" lines on a dark table.
    fn write_frame(dir: &Path, rel: &str, shift: i32) {
        let mut m =
            Mat::new_rows_cols_with_default(480, 640, core::CV_8UC3, Scalar::all(25.0)).unwrap();
        for (a, b) in [
            ((80, 240), (560, 260)),
            ((300, 100), (340, 420)),
            ((150, 380), (500, 120)),
        ] {
            imgproc::line(
                &mut m,
                Point::new(a.0 + shift, a.1),
                Point::new(b.0 + shift, b.1),
                Scalar::new(230.0, 230.0, 210.0, 0.0),
                8,
                imgproc::LINE_AA,
                0,
            )
            .unwrap();
        }
        assert!(imgcodecs::imwrite(dir.join(rel), &m, &Vector::new()).unwrap());
    }

    fn arm(side: &str, grasp: [f32; 2], angle: f32, mv: [f32; 2], rot: f32) -> ArmRecord {
        ArmRecord {
            side: side.into(),
            grasp_px: grasp,
            angle_deg: angle,
            move_px: mv,
            rotate_deg: rot,
            grasp: true,
            table: [0.0; 6],
        }
    }

    fn perception(hulk: f64, contour_found: bool) -> PerceptionRecord {
        PerceptionRecord {
            request_id: 1,
            frame_seq: 10,
            frame_capture_ns: 0,
            keypoints: vec![
                [90.0, 240.0, 0.95],
                [550.0, 260.0, 0.9],
                [320.0, 250.0, 0.8],
                [310.0, 180.0, 0.7],
            ],
            refinements: vec![RefinementRecord {
                kind: "pull".into(),
                coarse: [320.0, 250.0],
                offset: [4.0, -3.0],
                angle_deg: 80.0,
            }],
            contour: ContourRecord {
                found: contour_found,
                centre: [330.0, 260.0],
                far_left: [90.0, 240.0],
                far_right: [550.0, 260.0],
                wedged_left: false,
                wedged_right: false,
                leaving_workspace: contour_found,
            },
            density: vec![DensityRecord {
                first: "current".into(),
                second: "ref".into(),
                probability: 0.8,
                first_denser: true,
            }],
            score: 0.5,
            timings_ms: TimingsRecord {
                hulk,
                loki: 40.0,
                density: 6.0,
                contour: 2.0,
                total: hulk + 60.0,
                round_trip: hulk + 61.0,
            },
            over_budget: if hulk > 340.0 {
                vec!["hulk".into()]
            } else {
                vec![]
            },
        }
    }

    const PRIMITIVES: [&str; 3] = ["Reidemeister", "NodeDeletion", "RePoseTranslation"];
    const HULK_MS: [f64; 3] = [301.5, 314.0, 352.0];
    /// Step 0's left arm grasps here, on the dark table (off every cable line).
    const GRASP0: [f32; 2] = [100.0, 120.0];

    /// A three-step episode; `frames[i]` is step i's frame_png (`None`: not saved), created
    /// when `create[i]`.
    fn episode(dir: &Path, frames: [Option<&str>; 3], create: [bool; 3]) {
        let mut j = Journal::open(&dir.join("journal.jsonl")).unwrap();
        j.append(&Record::Start {
            episode_id: 4,
            policy: "H+L+S".into(),
            scenario: "tier 2 seed 17".into(),
            started_unix_s: 1_700_000_000.0,
        })
        .unwrap();
        let arms = [
            vec![
                arm("left", GRASP0, 90.0, [-60.0, 0.0], 0.0),
                arm("right", [550.0, 260.0], 90.0, [60.0, 0.0], 0.0),
            ],
            vec![
                arm("left", [324.0, 247.0], 80.0, [0.0, 70.0], 0.0),
                arm("right", [310.0, 180.0], 10.0, [0.0, 0.0], 0.0),
            ],
            vec![arm("right", [330.0, 260.0], 30.0, [-10.0, -40.0], 45.0)],
        ];
        for (i, arms) in arms.into_iter().enumerate() {
            if let (Some(rel), true) = (frames[i], create[i]) {
                write_frame(dir, rel, 10 * i as i32);
            }
            let step = i as u32;
            j.append(&Record::Sent {
                step,
                reason: format!("reason for step {i} | with a pipe"),
                perception: perception(HULK_MS[i], i == 2),
                command: CommandRecord {
                    command_id: 100 + step as u64,
                    primitive: PRIMITIVES[i].into(),
                    based_on_frame_seq: 10,
                    issued_ns: 0,
                    arms,
                },
                frame_png: frames[i].map(String::from),
                after: StateRecord {
                    actions: step + 1,
                    ..Default::default()
                },
            })
            .unwrap();
            j.append(&Record::Outcome {
                state: None,
                step,
                command_id: 100 + step as u64,
                outcome: if i == 2 {
                    "fault: lost grip".into()
                } else {
                    "done".into()
                },
                outcome_kind: Some(if i == 2 {
                    journal::OutcomeKind::Fault
                } else {
                    journal::OutcomeKind::Done
                }),
                arm_s: 10.0 + i as f64,
                decision_ms: Some(40.0 + i as f64),
            })
            .unwrap();
        }
        write_frame(dir, "frames/final.png", 0);
        j.append(&Record::End {
            reason: "untangled (Eq. 4: as dense as I_ref)".into(),
            end_kind: Some(journal::EndKind::Untangled),
            actions: 3,
            node_deletions: 1,
            recoveries: 1,
            ground_truth: Some("0 crossings, not knotted".into()),
            frame_png: Some("frames/final.png".into()),
        })
        .unwrap();
    }

    fn size(path: &Path) -> (i32, i32) {
        let m = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR).unwrap();
        assert!(!m.empty(), "{} does not decode", path.display());
        (m.cols(), m.rows())
    }

    fn pixel(path: &Path, p: [f32; 2]) -> Vec3b {
        let m = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR).unwrap();
        *m.at_2d::<Vec3b>(p[1] as i32, p[0] as i32).unwrap()
    }

    #[test]
    fn writes_figures_contact_sheet_and_report() {
        let (_guard, dir) = temp_dir("full");
        let frames = [
            Some("frames/step_000.png"),
            Some("frames/step_001.png"),
            Some("frames/step_002.png"),
        ];
        episode(&dir, frames, [true; 3]);
        let summary = write_report(&dir).unwrap();
        assert_eq!(summary.steps, 3);
        assert_eq!(summary.figures_written, 4);
        assert_eq!(summary.report_path, dir.join("report.md"));

        for i in 0..3 {
            let fig = dir.join(format!("figures/step_{i:03}.png"));
            assert_eq!(size(&fig), (640, 480), "{}", fig.display());
        }
        // 3 steps + the final frame, 3 per row at 320x240.
        assert_eq!(size(&dir.join("figures/episode.png")), (960, 480));

        // The grasp point is drawn in the left arm's colour over the dark table.
        let before = pixel(&dir.join("frames/step_000.png"), GRASP0);
        let after = pixel(&dir.join("figures/step_000.png"), GRASP0);
        assert_ne!(before, after, "grasp point not annotated");
        let want = Vec3b::from([ARM_LEFT.0 as u8, ARM_LEFT.1 as u8, ARM_LEFT.2 as u8]);
        let close = (0..3).all(|c| (i32::from(after[c]) - i32::from(want[c])).abs() <= 40);
        assert!(close, "grasp point {after:?}, arm colour {want:?}");
        // The caption strip darkens the top of the frame (the table there is 25 grey).
        let top = pixel(&dir.join("figures/step_000.png"), [630.0, 3.0]);
        assert!(top[0] < 25, "caption strip missing: {top:?}");

        let md = std::fs::read_to_string(&summary.report_path).unwrap();
        for p in PRIMITIVES {
            assert!(md.contains(&format!("| {p} |")), "no row for {p}:\n{md}");
        }
        assert!(md.contains("policy H+L+S, scenario tier 2 seed 17"), "{md}");
        assert!(md.contains("untangled (Eq. 4: as dense as I_ref)"), "{md}");
        assert!(md.contains("0 crossings, not knotted"), "{md}");
        assert!(md.contains("2023-11-14 22:13:20 UTC"), "{md}");
        assert!(md.contains("reason for step 1 \\| with a pipe"), "{md}");
        // HULK 301.5, 314.0, 352.0: median 314.0, p90 and max 352.0, one over budget.
        let hulk = md
            .lines()
            .find(|l| l.starts_with("| HULK |"))
            .unwrap_or_else(|| panic!("no HULK latency row:\n{md}"));
        assert_eq!(hulk, "| HULK | 3 | 314.0 | 352.0 | 352.0 | 1 |");
        let arm_all = md.lines().find(|l| l.starts_with("| **all** |")).unwrap();
        assert_eq!(arm_all, "| **all** | 3 | 11.0 | 12.0 | 33.0 |");
        // Decisions 40, 41, 42 ms: p50 41, p99 (nearest rank) 42.
        assert!(
            md.contains("over 3 commands sent: **p50 41.0 ms, p99 42.0 ms** (max 42.0 ms)"),
            "{md}"
        );
        assert!(md.contains("fault: lost grip"), "{md}");
        assert!(md.contains("figures/episode.png"), "{md}");
        assert!(md.contains("figures/step_002.png"), "{md}");
        assert!(md.contains("None: every record in place"), "{md}");
    }

    #[test]
    fn missing_frames_are_noted_not_fatal() {
        let (_guard, dir) = temp_dir("missing");
        let frames = [Some("frames/step_000.png"), Some("frames/gone.png"), None];
        episode(&dir, frames, [true, false, false]);
        let summary = write_report(&dir).unwrap();
        assert_eq!(summary.steps, 3);
        // Every step still gets its figure (on a blank canvas), and the sheet.
        assert_eq!(summary.figures_written, 4);
        assert_eq!(size(&dir.join("figures/step_001.png")), (640, 480));
        let md = std::fs::read_to_string(&summary.report_path).unwrap();
        assert!(
            md.contains("step 1: frame frames/gone.png is missing"),
            "missing frame not noted:\n{md}"
        );
        assert!(md.contains("step 2: no frame saved"), "{md}");
        assert!(!md.contains("step 0: frame"), "{md}");
    }

    #[test]
    fn missing_empty_or_corrupt_journal_is_an_error() {
        let (_guard, dir) = temp_dir("nojournal");
        let e = write_report(&dir).unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, ReportError::MissingJournal(_)), "{text}");
        assert!(
            text.contains(&dir.join("journal.jsonl").display().to_string()),
            "{text}"
        );

        std::fs::write(dir.join("journal.jsonl"), "").unwrap();
        let e = write_report(&dir).unwrap_err();
        assert!(matches!(e, ReportError::EmptyJournal(_)), "{e}");

        std::fs::write(
            dir.join("journal.jsonl"),
            "nonsense\n{\"kind\":\"outcome\",\"step\":0,\"command_id\":1,\"outcome\":\"done\",\"arm_s\":1.0}\n",
        )
        .unwrap();
        let text = write_report(&dir).unwrap_err().to_string();
        assert!(
            text.contains("line 1") && text.contains("journal.jsonl"),
            "{text}"
        );
        assert!(!dir.join("report.md").exists());
    }

    #[test]
    fn unfinished_journal_reports_what_is_there() {
        let (_guard, dir) = temp_dir("unfinished");
        let mut j = Journal::open(&dir.join("journal.jsonl")).unwrap();
        j.append(&Record::Start {
            episode_id: 1,
            policy: "H".into(),
            scenario: String::new(),
            started_unix_s: 0.0,
        })
        .unwrap();
        j.append(&Record::Sent {
            step: 0,
            reason: "first move".into(),
            perception: perception(300.0, false),
            command: CommandRecord {
                command_id: 1,
                primitive: "Reidemeister".into(),
                based_on_frame_seq: 1,
                issued_ns: 0,
                arms: vec![arm("left", GRASP0, 0.0, [-50.0, 0.0], 0.0)],
            },
            frame_png: None,
            after: StateRecord::default(),
        })
        .unwrap();
        let summary = write_report(&dir).unwrap();
        assert_eq!(summary.steps, 1);
        // One step figure and a one-tile sheet.
        assert_eq!(summary.figures_written, 2);
        assert_eq!(size(&dir.join("figures/episode.png")), (320, 240));
        let md = std::fs::read_to_string(&summary.report_path).unwrap();
        assert!(md.contains("scenario robot"), "{md}");
        assert!(md.contains("step 0: no outcome recorded"), "{md}");
        assert!(md.contains("did not finish"), "{md}");
    }

    #[test]
    fn the_simulators_ground_truth_replaces_the_journals() {
        let (_guard, dir) = temp_dir("truth");
        let frames = [
            Some("frames/step_000.png"),
            Some("frames/step_001.png"),
            Some("frames/step_002.png"),
        ];
        episode(&dir, frames, [true; 3]);
        let truth = "final cable: 0 crossings, untangled (the paper's success: at most one \
                     crossing and no knot)";
        std::fs::write(dir.join("ground_truth.txt"), format!("{truth}\n")).unwrap();
        let summary = write_report(&dir).unwrap();
        let md = std::fs::read_to_string(&summary.report_path).unwrap();
        let line = format!("- **Ground truth (simulator):** {truth}");
        assert!(md.lines().any(|l| l == line), "{md}");
        assert!(!md.contains("- **Ground truth:**"), "{md}");
        assert!(md.contains("None: every record in place"), "{md}");

        // An unfinished episode still shows it, under its result.
        let (_guard, unfinished) = temp_dir("truth_unfinished");
        std::fs::write(unfinished.join("ground_truth.txt"), format!("{truth}\n")).unwrap();
        let mut j = Journal::open(&unfinished.join("journal.jsonl")).unwrap();
        j.append(&Record::Start {
            episode_id: 2,
            policy: "H".into(),
            scenario: "tier 1 seed 1".into(),
            started_unix_s: 0.0,
        })
        .unwrap();
        let md = std::fs::read_to_string(write_report(&unfinished).unwrap().report_path).unwrap();
        let result = md.lines().position(|l| l.contains("not finished")).unwrap();
        assert_eq!(md.lines().nth(result + 1), Some(line.as_str()), "{md}");

        // An empty file is noted, and the journal's ground truth stays.
        std::fs::write(dir.join("ground_truth.txt"), "").unwrap();
        let md = std::fs::read_to_string(write_report(&dir).unwrap().report_path).unwrap();
        assert!(
            md.contains("- **Ground truth:** 0 crossings, not knotted"),
            "{md}"
        );
        assert!(md.contains("- ground_truth.txt is empty"), "{md}");
    }
}
