//! The episode report a person reads after a run: from a run folder's `journal.jsonl` (the
//! records of [`crate::journal`]) and the frames it names, [`write_report`] writes
//!
//! - `figures/step_NNN.png`: each step's frame annotated like the paper's Fig. 1: HULK's four
//!   keypoints, LOKI's refinements (coarse -> refined), per active arm the grasp point with a bar
//!   along the jaw closing direction and an arrow for the move (a ring for a holding arm), the
//!   contour's p_c and far points where a Re-Pose or Wedged Recovery used them, a caption strip
//!   on top ("step N: primitive - reason - outcome") and a legend strip at the bottom;
//! - `figures/episode.png`: a contact sheet of the annotated steps in order, 3 per row at
//!   320x240, then the final frame when the `End` record names one (the paper's Fig. 1 strip);
//! - `report.md`: the outcome, the counts, one table row per step, the latency summary and the
//!   figure links.
//!
//! A frame that was not saved, is absent or does not decode is noted in the report and its step
//! drawn on a blank canvas; a missing, empty or corrupt journal is a [`ReportError`].
//!
//! Geometry conventions are the journal's: frame pixels, x right, y down; `angle_deg` is the
//! jaw closing direction (cos a, sin a) in those axes, as LOKI and the dataset generator define it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use opencv::core::{self, Mat, Point, Rect, Scalar, Size, Vector};
use opencv::imgcodecs;
use opencv::imgproc;
use opencv::prelude::*;

use crate::journal::{self, ArmRecord, CommandRecord, JournalError, PerceptionRecord, Record};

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
}

/// The stack's frame size, used for the canvas of a step whose frame is missing.
const FRAME_W: i32 = 640;
const FRAME_H: i32 = 480;
/// Contact sheet tiles.
const TILE_W: i32 = 320;
const TILE_H: i32 = 240;
const SHEET_COLS: usize = 3;

/// Reads `run_dir/journal.jsonl` and the frames it names; writes `run_dir/figures/step_NNN.png`,
/// `run_dir/figures/episode.png` and `run_dir/report.md`.
pub fn write_report(run_dir: &Path) -> Result<ReportSummary, ReportError> {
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
    let mut episode = Episode::from_records(records);

    let figures_dir = run_dir.join("figures");
    std::fs::create_dir_all(&figures_dir).map_err(|source| ReportError::Io {
        path: figures_dir.clone(),
        source,
    })?;

    let mut figures_written = 0;
    let mut tiles = Vec::new();
    let mut used_names = BTreeMap::<String, u32>::new();
    for (index, step) in episode.steps.iter_mut().enumerate() {
        let what = format!("the figure of step {}", step.step);
        let (mut image, frame) = load_frame(run_dir, step.frame_png.as_deref());
        if let Some(note) = frame.note() {
            episode.notes.push(format!(
                "step {}: {note}; figure drawn on a blank canvas",
                step.step
            ));
        }
        step.frame = frame;
        cv(&what, draw_geometry(&mut image, step))?;
        let caption = tile_caption(index, step);
        tiles.push(cv(&what, tile(&image, &caption, step.status()))?);
        cv(
            &what,
            draw_caption(&mut image, &step.caption(), step.status()),
        )?;
        cv(&what, draw_legend(&mut image))?;

        let mut name = format!("step_{:03}", step.step);
        let seen = used_names.entry(name.clone()).or_insert(0);
        *seen += 1;
        if *seen > 1 {
            name = format!("{name}_{seen}");
        }
        let path = figures_dir.join(format!("{name}.png"));
        write_png(&path, &image)?;
        step.figure = Some(format!("figures/{name}.png"));
        figures_written += 1;
    }

    if let Some(end) = &mut episode.end
        && let Some(rel) = end.frame_png.clone()
    {
        let (image, frame) = load_frame(run_dir, Some(&rel));
        if let Some(note) = frame.note() {
            episode.notes.push(format!("final frame: {note}"));
        }
        let letter = sheet_letter(tiles.len());
        let caption = format!("{letter}  final: {}", end.reason);
        tiles.push(cv(
            "the final frame's tile",
            tile(&image, &caption, Status::Final),
        )?);
        end.frame = frame;
    }
    if !tiles.is_empty() {
        let sheet = cv("the contact sheet", contact_sheet(&tiles))?;
        write_png(&figures_dir.join("episode.png"), &sheet)?;
        episode.contact_sheet = true;
        figures_written += 1;
    } else {
        episode
            .notes
            .push("no steps and no final frame: no contact sheet".to_string());
    }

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

fn cv<T>(what: &str, r: opencv::Result<T>) -> Result<T, ReportError> {
    r.map_err(|source| ReportError::OpenCv {
        what: what.to_string(),
        source,
    })
}

fn write_png(path: &Path, image: &Mat) -> Result<(), ReportError> {
    let what = format!("{} (encoding)", path.display());
    if cv(&what, imgcodecs::imwrite(path, image, &Vector::new()))? {
        Ok(())
    } else {
        Err(ReportError::ImageWrite(path.to_path_buf()))
    }
}

// ---------------------------------------------------------------------------------------------
// The episode, from the journal's records.

struct StartInfo {
    episode_id: u64,
    policy: String,
    scenario: String,
    started_unix_s: f64,
}

struct EndInfo {
    reason: String,
    actions: u32,
    node_deletions: u32,
    recoveries: u32,
    ground_truth: Option<String>,
    frame_png: Option<String>,
    frame: Frame,
}

struct Step {
    step: u32,
    reason: String,
    perception: PerceptionRecord,
    command: CommandRecord,
    frame_png: Option<String>,
    /// (outcome, arm seconds) once its `Outcome` record is read.
    outcome: Option<(String, f64)>,
    frame: Frame,
    /// The figure's path relative to the run folder, once written.
    figure: Option<String>,
}

/// What became of a frame the journal names.
#[derive(Debug, Clone, PartialEq)]
enum Frame {
    Loaded,
    NotSaved,
    Missing(String),
    Unreadable(String),
}

impl Frame {
    fn note(&self) -> Option<String> {
        match self {
            Frame::Loaded => None,
            Frame::NotSaved => Some("no frame saved (frame_png absent from the journal)".into()),
            Frame::Missing(p) => Some(format!("frame {p} is missing (no such file)")),
            Frame::Unreadable(p) => Some(format!("frame {p} could not be decoded as an image")),
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Status {
    Done,
    Failed,
    Pending,
    Final,
}

impl Status {
    fn colour(self) -> Scalar {
        match self {
            Status::Done => bgr(0, 200, 0),
            Status::Failed => bgr(0, 0, 255),
            Status::Pending => bgr(128, 128, 128),
            Status::Final => bgr(255, 255, 255),
        }
    }
}

impl Step {
    fn outcome_text(&self) -> &str {
        match &self.outcome {
            Some((o, _)) => o,
            None => "no outcome recorded",
        }
    }

    fn status(&self) -> Status {
        match &self.outcome {
            Some((o, _)) if o == "done" => Status::Done,
            Some(_) => Status::Failed,
            None => Status::Pending,
        }
    }

    fn caption(&self) -> String {
        format!(
            "step {}: {} - {} - {}",
            self.step,
            self.command.primitive,
            self.reason,
            self.outcome_text()
        )
    }

    fn uses_contour(&self) -> bool {
        let p = &self.command.primitive;
        self.perception.contour.found
            && (p.starts_with("RePose") || p.starts_with("WedgedRecovery"))
    }
}

struct Episode {
    start: Option<StartInfo>,
    steps: Vec<Step>,
    end: Option<EndInfo>,
    /// Anything a reader should know that is not in the tables: missing frames, records out of
    /// place.
    notes: Vec<String>,
    contact_sheet: bool,
}

impl Episode {
    fn from_records(records: Vec<Record>) -> Self {
        let mut episode = Episode {
            start: None,
            steps: Vec::new(),
            end: None,
            notes: Vec::new(),
            contact_sheet: false,
        };
        let mut starts = 0;
        for record in records {
            match record {
                Record::Start {
                    episode_id,
                    policy,
                    scenario,
                    started_unix_s,
                } => {
                    starts += 1;
                    if episode.start.is_none() {
                        episode.start = Some(StartInfo {
                            episode_id,
                            policy,
                            scenario,
                            started_unix_s,
                        });
                    }
                }
                Record::Sent {
                    step,
                    reason,
                    perception,
                    command,
                    frame_png,
                    after: _,
                } => episode.steps.push(Step {
                    step,
                    reason,
                    perception,
                    command,
                    frame_png,
                    outcome: None,
                    frame: Frame::NotSaved,
                    figure: None,
                }),
                Record::Outcome {
                    step,
                    command_id,
                    outcome,
                    arm_s,
                    ..
                } => {
                    let sent = episode.steps.iter_mut().rev().find(|s| {
                        s.step == step && s.command.command_id == command_id && s.outcome.is_none()
                    });
                    match sent {
                        Some(s) => s.outcome = Some((outcome, arm_s)),
                        None => episode.notes.push(format!(
                            "an outcome for step {step} (command {command_id}, \"{outcome}\") \
                             has no sent record before it; ignored"
                        )),
                    }
                }
                Record::End {
                    reason,
                    actions,
                    node_deletions,
                    recoveries,
                    ground_truth,
                    frame_png,
                } => {
                    if episode.end.is_some() {
                        episode.notes.push(
                            "the journal holds more than one end record; the last is used".into(),
                        );
                    }
                    episode.end = Some(EndInfo {
                        reason,
                        actions,
                        node_deletions,
                        recoveries,
                        ground_truth,
                        frame_png,
                        frame: Frame::NotSaved,
                    });
                }
            }
        }
        if starts == 0 {
            episode
                .notes
                .push("the journal has no start record (policy and scenario unknown)".into());
        } else if starts > 1 {
            episode.notes.push(format!(
                "the journal holds {starts} start records (the planner restarted?); the first is used"
            ));
        }
        for s in &episode.steps {
            if s.outcome.is_none() {
                episode.notes.push(format!(
                    "step {}: no outcome recorded (the planner stopped while its command ran?)",
                    s.step
                ));
            }
        }
        if episode.end.is_none() {
            episode
                .notes
                .push("the journal has no end record: the episode did not finish".into());
        }
        episode
    }

    fn markdown(&self) -> String {
        let mut md = String::new();
        self.write_markdown(&mut md)
            .expect("formatting into a String cannot fail");
        md
    }

    fn write_markdown(&self, md: &mut String) -> std::fmt::Result {
        let (policy, scenario) = match &self.start {
            Some(s) => (
                s.policy.as_str(),
                if s.scenario.is_empty() {
                    "robot"
                } else {
                    s.scenario.as_str()
                },
            ),
            None => ("unknown", "unknown"),
        };
        writeln!(
            md,
            "# Episode report: policy {policy}, scenario {scenario}\n"
        )?;
        if let Some(s) = &self.start {
            writeln!(
                md,
                "Episode {}, started {}.\n",
                s.episode_id,
                utc_text(s.started_unix_s)
            )?;
        }

        writeln!(md, "## Outcome\n")?;
        match &self.end {
            Some(end) => {
                writeln!(md, "- **Result:** {}", end.reason)?;
                writeln!(
                    md,
                    "- **Ground truth:** {}",
                    end.ground_truth
                        .as_deref()
                        .unwrap_or("not recorded (robot run)")
                )?;
                writeln!(
                    md,
                    "- **Counts (planner's):** actions {}, Node Deletions {}, recoveries {}",
                    end.actions, end.node_deletions, end.recoveries
                )?;
            }
            None => writeln!(md, "- **Result:** not finished (no end record)")?,
        }
        let mut kinds = BTreeMap::<&str, usize>::new();
        let mut outcomes = BTreeMap::<String, usize>::new();
        for s in &self.steps {
            *kinds.entry(s.command.primitive.as_str()).or_default() += 1;
            let o = match &s.outcome {
                Some((o, _)) => o.split(':').next().unwrap_or(o).trim().to_string(),
                None => "no outcome".into(),
            };
            *outcomes.entry(o).or_default() += 1;
        }
        let node_deletions = self
            .steps
            .iter()
            .filter(|s| s.command.primitive == "NodeDeletion")
            .count();
        let recoveries = self
            .steps
            .iter()
            .filter(|s| {
                let p = &s.command.primitive;
                p.starts_with("RePose") || p.starts_with("WedgedRecovery")
            })
            .count();
        writeln!(
            md,
            "- **Steps journaled:** {} (Node Deletions {}, recovery primitives {}); by primitive: {}",
            self.steps.len(),
            node_deletions,
            recoveries,
            join_counts(kinds.iter().map(|(k, n)| (k.to_string(), *n)))
        )?;
        writeln!(
            md,
            "- **Outcomes:** {}\n",
            join_counts(outcomes.into_iter())
        )?;

        writeln!(md, "## Steps\n")?;
        if self.steps.is_empty() {
            writeln!(md, "No steps were journaled.\n")?;
        } else {
            writeln!(
                md,
                "| step | primitive | reason | outcome | arm s | HULK ms | LOKI ms | density ms | contour ms | total ms | over budget | figure |"
            )?;
            writeln!(
                md,
                "|---:|---|---|---|---:|---:|---:|---:|---:|---:|---|---|"
            )?;
            for s in &self.steps {
                let t = &s.perception.timings_ms;
                let arm = match &s.outcome {
                    Some((_, arm_s)) => format!("{arm_s:.1}"),
                    None => "-".into(),
                };
                let budget = if s.perception.over_budget.is_empty() {
                    "-".to_string()
                } else {
                    s.perception.over_budget.join(", ")
                };
                let figure = match &s.figure {
                    Some(f) if s.frame == Frame::Loaded => format!("[png]({f})"),
                    Some(f) => format!("[png]({f}) (no frame)"),
                    None => "-".into(),
                };
                writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    s.step,
                    cell(&s.command.primitive),
                    cell(&s.reason),
                    cell(s.outcome_text()),
                    arm,
                    ms(t.hulk),
                    ms(t.loki),
                    ms(t.density),
                    ms(t.contour),
                    ms(t.total),
                    cell(&budget),
                    figure
                )?;
            }
            writeln!(md)?;
        }

        self.write_latency(md)?;
        self.write_details(md)?;

        writeln!(md, "## Figures\n")?;
        if self.contact_sheet {
            writeln!(md, "![the episode, step by step](figures/episode.png)\n")?;
        }
        for s in &self.steps {
            if let Some(f) = &s.figure {
                writeln!(md, "- [step {}: {}]({f})", s.step, s.command.primitive)?;
            }
        }
        if let Some(end) = &self.end {
            match (&end.frame_png, &end.frame) {
                (Some(p), Frame::Loaded) => writeln!(md, "- [final frame]({p})")?,
                (Some(p), _) => writeln!(md, "- final frame {p}: not available (see notes)")?,
                (None, _) => writeln!(md, "- no final frame recorded")?,
            }
        }
        writeln!(md)?;

        writeln!(md, "## Notes\n")?;
        if self.notes.is_empty() {
            writeln!(md, "None: every record in place, every frame present.")?;
        }
        for n in &self.notes {
            writeln!(md, "- {n}")?;
        }
        Ok(())
    }

    fn write_latency(&self, md: &mut String) -> std::fmt::Result {
        writeln!(md, "## Latency\n")?;
        writeln!(
            md,
            "Over the episode's steps; a stage reporting 0 ms did not run and is not counted. \
             Median of the samples; p90 by nearest rank.\n"
        )?;
        writeln!(
            md,
            "| stage | count | median ms | p90 ms | max ms | over budget |"
        )?;
        writeln!(md, "|---|---:|---:|---:|---:|---:|")?;
        type Pick = fn(&crate::journal::TimingsRecord) -> f64;
        let stages: [(&str, &str, Pick); 6] = [
            ("HULK", "hulk", |t| t.hulk),
            ("LOKI", "loki", |t| t.loki),
            ("density (SPiDERMan)", "density", |t| t.density),
            ("contour", "contour", |t| t.contour),
            ("total (capture to answer)", "total", |t| t.total),
            ("perception round trip (planner)", "round_trip", |t| {
                t.round_trip
            }),
        ];
        for (label, key, pick) in stages {
            let samples: Vec<f64> = self
                .steps
                .iter()
                .map(|s| pick(&s.perception.timings_ms))
                .filter(|v| v.is_finite() && *v > 0.0)
                .collect();
            let over = self
                .steps
                .iter()
                .filter(|s| {
                    s.perception
                        .over_budget
                        .iter()
                        .any(|b| b.eq_ignore_ascii_case(key))
                })
                .count();
            let stats = Stats::of(&samples);
            writeln!(
                md,
                "| {label} | {} | {} | {} | {} | {over} |",
                samples.len(),
                opt_ms(stats.map(|s| s.median)),
                opt_ms(stats.map(|s| s.p90)),
                opt_ms(stats.map(|s| s.max)),
            )?;
        }
        let mut flags = BTreeMap::<&str, usize>::new();
        for s in &self.steps {
            for b in &s.perception.over_budget {
                *flags.entry(b.as_str()).or_default() += 1;
            }
        }
        if flags.is_empty() {
            writeln!(md, "\nBudget flags: none.\n")?;
        } else {
            writeln!(
                md,
                "\nBudget flags: {}.\n",
                join_counts(flags.iter().map(|(k, n)| (k.to_string(), *n)))
            )?;
        }

        writeln!(md, "Arm time per primitive (steps with an outcome):\n")?;
        writeln!(md, "| primitive | count | median s | max s | total s |")?;
        writeln!(md, "|---|---:|---:|---:|---:|")?;
        let mut by_kind = BTreeMap::<&str, Vec<f64>>::new();
        for s in &self.steps {
            if let Some((_, arm_s)) = &s.outcome {
                by_kind
                    .entry(s.command.primitive.as_str())
                    .or_default()
                    .push(*arm_s);
            }
        }
        let mut all = Vec::new();
        for (kind, times) in &by_kind {
            all.extend_from_slice(times);
            let st = Stats::of(times);
            writeln!(
                md,
                "| {} | {} | {} | {} | {:.1} |",
                cell(kind),
                times.len(),
                opt_s(st.map(|s| s.median)),
                opt_s(st.map(|s| s.max)),
                times.iter().sum::<f64>()
            )?;
        }
        let st = Stats::of(&all);
        writeln!(
            md,
            "| **all** | {} | {} | {} | {:.1} |\n",
            all.len(),
            opt_s(st.map(|s| s.median)),
            opt_s(st.map(|s| s.max)),
            all.iter().sum::<f64>()
        )?;
        Ok(())
    }

    fn write_details(&self, md: &mut String) -> std::fmt::Result {
        if self.steps.is_empty() {
            return Ok(());
        }
        writeln!(md, "## Step details\n")?;
        const NAMES: [&str; 4] = ["left end", "right end", "pull", "hold"];
        for s in &self.steps {
            let p = &s.perception;
            writeln!(
                md,
                "### Step {}: {} (command {}, frame {})\n",
                s.step, s.command.primitive, s.command.command_id, p.frame_seq
            )?;
            writeln!(md, "- reason: {}", s.reason)?;
            writeln!(md, "- outcome: {}", s.outcome_text())?;
            if !p.keypoints.is_empty() {
                let kps: Vec<String> = p
                    .keypoints
                    .iter()
                    .enumerate()
                    .map(|(i, k)| {
                        let name = NAMES.get(i).copied().unwrap_or("extra");
                        format!("{name} ({:.0}, {:.0}) conf {:.2}", k[0], k[1], k[2])
                    })
                    .collect();
                writeln!(md, "- HULK: {}", kps.join("; "))?;
            }
            if !p.refinements.is_empty() {
                let rs: Vec<String> = p
                    .refinements
                    .iter()
                    .map(|r| {
                        format!(
                            "{} ({:.0}, {:.0}) -> ({:.0}, {:.0}) at {:.0} deg",
                            r.kind,
                            r.coarse[0],
                            r.coarse[1],
                            r.coarse[0] + r.offset[0],
                            r.coarse[1] + r.offset[1],
                            r.angle_deg
                        )
                    })
                    .collect();
                writeln!(md, "- LOKI: {}", rs.join("; "))?;
            }
            for d in &p.density {
                writeln!(
                    md,
                    "- density: {} vs {}: p = {:.2}, {} denser",
                    d.first,
                    d.second,
                    d.probability,
                    if d.first_denser { &d.first } else { &d.second }
                )?;
            }
            let c = &p.contour;
            if c.found {
                let mut flags = Vec::new();
                if c.wedged_left {
                    flags.push("wedged left");
                }
                if c.wedged_right {
                    flags.push("wedged right");
                }
                if c.leaving_workspace {
                    flags.push("leaving the workspace");
                }
                writeln!(
                    md,
                    "- contour: p_c ({:.0}, {:.0}), far left ({:.0}, {:.0}), far right ({:.0}, {:.0}){}{}",
                    c.centre[0],
                    c.centre[1],
                    c.far_left[0],
                    c.far_left[1],
                    c.far_right[0],
                    c.far_right[1],
                    if flags.is_empty() { "" } else { "; " },
                    flags.join(", ")
                )?;
            }
            for a in &s.command.arms {
                writeln!(md, "- {}", arm_text(a))?;
            }
            if let Some(note) = s.frame.note() {
                writeln!(md, "- {note}")?;
            }
            writeln!(md)?;
        }
        Ok(())
    }
}

fn arm_text(a: &ArmRecord) -> String {
    let action = if is_holding(a) {
        "holds".to_string()
    } else {
        let mut parts = Vec::new();
        if move_len(a) > 0.5 {
            parts.push(format!(
                "moves ({:+.0}, {:+.0}) px",
                a.move_px[0], a.move_px[1]
            ));
        }
        if a.rotate_deg.abs() > 0.5 {
            parts.push(format!("rotates {:+.0} deg", a.rotate_deg));
        }
        parts.join(", ")
    };
    format!(
        "{} arm: grasp ({:.0}, {:.0}) jaw at {:.0} deg{}, {action}",
        a.side,
        a.grasp_px[0],
        a.grasp_px[1],
        a.angle_deg,
        if a.grasp { "" } else { " (jaws open)" }
    )
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Stats {
    median: f64,
    p90: f64,
    max: f64,
}

impl Stats {
    /// Median (the mean of the middle two for an even count), p90 by nearest rank, maximum;
    /// `None` for no samples.
    fn of(samples: &[f64]) -> Option<Stats> {
        if samples.is_empty() {
            return None;
        }
        let mut v = samples.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
        let rank = ((0.9 * n as f64).ceil() as usize).clamp(1, n);
        Some(Stats {
            median,
            p90: v[rank - 1],
            max: v[n - 1],
        })
    }
}

fn ms(v: f64) -> String {
    if v.is_finite() && v > 0.0 {
        format!("{v:.1}")
    } else {
        "-".into()
    }
}

fn opt_ms(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}"))
}

fn opt_s(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}"))
}

/// A markdown table cell: no pipes or line breaks.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

fn join_counts(it: impl Iterator<Item = (String, usize)>) -> String {
    let parts: Vec<String> = it.map(|(k, n)| format!("{k} {n}")).collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(", ")
    }
}

/// "YYYY-MM-DD HH:MM:SS UTC" for Unix seconds.
fn utc_text(unix_s: f64) -> String {
    if !unix_s.is_finite() || unix_s < 0.0 {
        return format!("at an unknown time ({unix_s} s)");
    }
    let secs = unix_s.floor() as i64;
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Days to civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

// ---------------------------------------------------------------------------------------------
// Drawing.

const LEFT_END: (f64, f64, f64) = (255.0, 120.0, 0.0);
const RIGHT_END: (f64, f64, f64) = (255.0, 255.0, 0.0);
const PULL: (f64, f64, f64) = (0.0, 220.0, 0.0);
const HOLD: (f64, f64, f64) = (0.0, 0.0, 255.0);
const LOKI: (f64, f64, f64) = (0.0, 255.0, 255.0);
const ARM_LEFT: (f64, f64, f64) = (0.0, 140.0, 255.0);
const ARM_RIGHT: (f64, f64, f64) = (255.0, 0.0, 255.0);
const CONTOUR: (f64, f64, f64) = (255.0, 255.0, 255.0);

fn bgr(b: u8, g: u8, r: u8) -> Scalar {
    Scalar::new(f64::from(b), f64::from(g), f64::from(r), 0.0)
}

fn colour(c: (f64, f64, f64)) -> Scalar {
    Scalar::new(c.0, c.1, c.2, 0.0)
}

fn black() -> Scalar {
    Scalar::all(0.0)
}

/// A frame pixel as an OpenCV point; `None` for a non-finite coordinate.
fn px(p: [f32; 2]) -> Option<Point> {
    (p[0].is_finite() && p[1].is_finite())
        .then(|| Point::new(p[0].round() as i32, p[1].round() as i32))
}

fn move_len(a: &ArmRecord) -> f32 {
    a.move_px[0].hypot(a.move_px[1])
}

fn is_holding(a: &ArmRecord) -> bool {
    move_len(a) <= 0.5 && a.rotate_deg.abs() <= 0.5
}

/// The frame the journal names, as 8-bit BGR, or a blank canvas with what became of it.
fn load_frame(run_dir: &Path, rel: Option<&str>) -> (Mat, Frame) {
    let Some(rel) = rel else {
        return (blank_canvas("no frame saved"), Frame::NotSaved);
    };
    let path = run_dir.join(rel);
    if !path.is_file() {
        return (
            blank_canvas(&format!("frame missing: {rel}")),
            Frame::Missing(rel.into()),
        );
    }
    match imgcodecs::imread(&path, imgcodecs::IMREAD_COLOR) {
        Ok(m) if !m.empty() && m.typ() == core::CV_8UC3 => (m, Frame::Loaded),
        _ => (
            blank_canvas(&format!("frame unreadable: {rel}")),
            Frame::Unreadable(rel.into()),
        ),
    }
}

fn blank_canvas(text: &str) -> Mat {
    let canvas = (|| -> opencv::Result<Mat> {
        let mut m =
            Mat::new_rows_cols_with_default(FRAME_H, FRAME_W, core::CV_8UC3, Scalar::all(48.0))?;
        let lines = wrap(text, FRAME_W - 40, 0.6, 1)?;
        for (i, line) in lines.iter().enumerate() {
            outlined_text(
                &mut m,
                line,
                // Above the legend strip, clear of the geometry drawn over the canvas.
                Point::new(20, FRAME_H - 34 - 24 * (lines.len() - 1 - i) as i32),
                0.6,
                bgr(200, 200, 200),
            )?;
        }
        Ok(m)
    })();
    // Allocating and writing on a fixed-size canvas does not fail; an empty Mat would only
    // surface as an OpenCV error at the drawing that follows.
    canvas.unwrap_or_default()
}

/// Text in `c` over a black outline, legible on a bright cable or the dark table.
fn outlined_text(
    img: &mut Mat,
    text: &str,
    org: Point,
    scale: f64,
    c: Scalar,
) -> opencv::Result<()> {
    let font = imgproc::FONT_HERSHEY_SIMPLEX;
    imgproc::put_text(
        img,
        text,
        org,
        font,
        scale,
        black(),
        3,
        imgproc::LINE_AA,
        false,
    )?;
    imgproc::put_text(img, text, org, font, scale, c, 1, imgproc::LINE_AA, false)
}

/// A small labelled ring at a keypoint.
fn keypoint(img: &mut Mat, p: Point, c: Scalar, label: &str) -> opencv::Result<()> {
    imgproc::circle(img, p, 7, black(), 4, imgproc::LINE_AA, 0)?;
    imgproc::circle(img, p, 7, c, 2, imgproc::LINE_AA, 0)?;
    imgproc::circle(img, p, 2, c, -1, imgproc::LINE_AA, 0)?;
    outlined_text(img, label, p + Point::new(9, -8), 0.4, c)
}

/// HULK's keypoints, LOKI's refinements, the contour's points where used, and the arms.
fn draw_geometry(img: &mut Mat, step: &Step) -> opencv::Result<()> {
    let p = &step.perception;
    const KEYPOINTS: [(&str, (f64, f64, f64)); 4] = [
        ("L", LEFT_END),
        ("R", RIGHT_END),
        ("pull", PULL),
        ("hold", HOLD),
    ];
    for (k, (name, c)) in p.keypoints.iter().zip(KEYPOINTS) {
        if let Some(pt) = px([k[0], k[1]]) {
            keypoint(img, pt, colour(c), &format!("{name} {:.2}", k[2]))?;
        }
    }

    for r in &p.refinements {
        let (Some(a), Some(b)) = (
            px(r.coarse),
            px([r.coarse[0] + r.offset[0], r.coarse[1] + r.offset[1]]),
        ) else {
            continue;
        };
        let c = colour(LOKI);
        imgproc::line(img, a, b, black(), 3, imgproc::LINE_AA, 0)?;
        imgproc::line(img, a, b, c, 1, imgproc::LINE_AA, 0)?;
        imgproc::circle(img, a, 3, c, 1, imgproc::LINE_AA, 0)?;
        imgproc::circle(img, b, 3, c, -1, imgproc::LINE_AA, 0)?;
    }

    if step.uses_contour() {
        let c = &p.contour;
        let white = colour(CONTOUR);
        if let Some(centre) = px(c.centre) {
            for (far, label) in [(c.far_left, "far L"), (c.far_right, "far R")] {
                if let Some(f) = px(far) {
                    imgproc::line(img, centre, f, white, 1, imgproc::LINE_AA, 0)?;
                    imgproc::draw_marker(
                        img,
                        f,
                        black(),
                        imgproc::MARKER_DIAMOND,
                        14,
                        4,
                        imgproc::LINE_AA,
                    )?;
                    imgproc::draw_marker(
                        img,
                        f,
                        white,
                        imgproc::MARKER_DIAMOND,
                        14,
                        2,
                        imgproc::LINE_AA,
                    )?;
                    outlined_text(img, label, f + Point::new(9, 14), 0.4, white)?;
                }
            }
            imgproc::draw_marker(
                img,
                centre,
                black(),
                imgproc::MARKER_CROSS,
                18,
                4,
                imgproc::LINE_AA,
            )?;
            imgproc::draw_marker(
                img,
                centre,
                white,
                imgproc::MARKER_CROSS,
                18,
                2,
                imgproc::LINE_AA,
            )?;
            let mut label = "p_c".to_string();
            for (flag, text) in [
                (c.wedged_left, "wedged L"),
                (c.wedged_right, "wedged R"),
                (c.leaving_workspace, "leaving workspace"),
            ] {
                if flag {
                    label.push_str(", ");
                    label.push_str(text);
                }
            }
            // Above left of the marker: a Re-Pose grasps at p_c, and the arm's label is below
            // right.
            let w = text_width(&label, 0.4, 1)?;
            outlined_text(img, &label, centre + Point::new(-12 - w, -10), 0.4, white)?;
        }
    }

    // The arms last, on top: the command is what happened.
    for a in &step.command.arms {
        draw_arm(img, a)?;
    }
    Ok(())
}

fn draw_arm(img: &mut Mat, a: &ArmRecord) -> opencv::Result<()> {
    let Some(g) = px(a.grasp_px) else {
        return Ok(());
    };
    let right = a.side.eq_ignore_ascii_case("right");
    let c = colour(if right { ARM_RIGHT } else { ARM_LEFT });
    let aa = imgproc::LINE_AA;

    if is_holding(a) {
        imgproc::circle(img, g, 13, black(), 5, aa, 0)?;
        imgproc::circle(img, g, 13, c, 3, aa, 0)?;
    } else {
        if let Some(to) = px([a.grasp_px[0] + a.move_px[0], a.grasp_px[1] + a.move_px[1]])
            && move_len(a) > 0.5
        {
            let tip = (12.0 / f64::from(move_len(a))).min(0.4);
            imgproc::arrowed_line(img, g, to, black(), 5, aa, 0, tip)?;
            imgproc::arrowed_line(img, g, to, c, 3, aa, 0, tip)?;
        }
        if a.rotate_deg.abs() > 0.5 {
            // An arc from the jaw direction through the rotation, radius 22 px, with a head.
            let start = f64::from(a.angle_deg);
            let end = start + f64::from(a.rotate_deg);
            let axes = Size::new(22, 22);
            imgproc::ellipse(img, g, axes, 0.0, start, end, black(), 5, aa, 0)?;
            imgproc::ellipse(img, g, axes, 0.0, start, end, c, 3, aa, 0)?;
            let e = end.to_radians();
            let head = g + Point::new(
                (22.0 * e.cos()).round() as i32,
                (22.0 * e.sin()).round() as i32,
            );
            imgproc::circle(img, head, 4, c, -1, aa, 0)?;
        }
    }

    // The jaw closing direction: a bar through the grasp point.
    let th = f64::from(a.angle_deg).to_radians();
    let d = Point::new(
        (14.0 * th.cos()).round() as i32,
        (14.0 * th.sin()).round() as i32,
    );
    imgproc::line(img, g - d, g + d, black(), 6, aa, 0)?;
    imgproc::line(img, g - d, g + d, c, 3, aa, 0)?;
    imgproc::circle(img, g, 5, black(), -1, aa, 0)?;
    imgproc::circle(img, g, 4, c, -1, aa, 0)?;

    let mut label = format!("arm {}", if right { "R" } else { "L" });
    if is_holding(a) {
        label.push_str(" hold");
    }
    if a.rotate_deg.abs() > 0.5 {
        label.push_str(&format!(" rot {:+.0}deg", a.rotate_deg));
    }
    if !a.grasp {
        label.push_str(" open");
    }
    outlined_text(img, &label, g + Point::new(12, 22), 0.4, c)
}

/// Darkens `rect` of `img` to a quarter, for text over the frame.
fn darken(img: &mut Mat, rect: Rect) -> opencv::Result<()> {
    let full = Rect::new(0, 0, img.cols(), img.rows());
    let r = rect & full;
    if r.width <= 0 || r.height <= 0 {
        return Ok(());
    }
    let mut dark = Mat::default();
    Mat::roi(&*img, r)?.convert_to(&mut dark, -1, 0.25, 0.0)?;
    let mut target = Mat::roi_mut(img, r)?;
    dark.copy_to(&mut target)
}

/// Hershey fonts draw ASCII only.
fn ascii(s: &str) -> String {
    s.chars()
        .map(|ch| match ch {
            '\u{2013}' | '\u{2014}' | '\u{2212}' => '-',
            '\u{2018}' | '\u{2019}' => '\'',
            '\u{201c}' | '\u{201d}' => '"',
            c if c.is_ascii() && !c.is_ascii_control() => c,
            _ => '?',
        })
        .collect()
}

/// `text` broken at spaces into lines at most `width` px wide at `scale` (a word longer than a
/// line stands alone).
fn wrap(text: &str, width: i32, scale: f64, thickness: i32) -> opencv::Result<Vec<String>> {
    let text = ascii(text);
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let candidate = if line.is_empty() {
            word.to_string()
        } else {
            format!("{line} {word}")
        };
        if text_width(&candidate, scale, thickness)? <= width || line.is_empty() {
            line = candidate;
        } else {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    Ok(lines)
}

fn text_width(text: &str, scale: f64, thickness: i32) -> opencv::Result<i32> {
    let mut base = 0;
    Ok(imgproc::get_text_size(
        text,
        imgproc::FONT_HERSHEY_SIMPLEX,
        scale,
        thickness,
        &mut base,
    )?
    .width)
}

/// At most `max` lines; the last one cut with "..." when there was more.
fn fit_lines(
    mut lines: Vec<String>,
    max: usize,
    width: i32,
    scale: f64,
) -> opencv::Result<Vec<String>> {
    if lines.len() <= max {
        return Ok(lines);
    }
    lines.truncate(max);
    let last = lines.last_mut().expect("max >= 1");
    loop {
        let candidate = format!("{last}...");
        if text_width(&candidate, scale, 1)? <= width || last.is_empty() {
            *last = candidate;
            break;
        }
        last.pop();
    }
    Ok(lines)
}

/// The caption strip over the top of the frame, with a bar in the outcome's colour.
fn draw_caption(img: &mut Mat, caption: &str, status: Status) -> opencv::Result<()> {
    const SCALE: f64 = 0.45;
    const LINE_H: i32 = 17;
    let width = img.cols() - 16;
    let lines = fit_lines(wrap(caption, width, SCALE, 1)?, 3, width, SCALE)?;
    let height = LINE_H * lines.len().max(1) as i32 + 9;
    darken(img, Rect::new(0, 0, img.cols(), height))?;
    imgproc::rectangle(
        img,
        Rect::new(0, height - 3, img.cols(), 3),
        status.colour(),
        -1,
        imgproc::LINE_8,
        0,
    )?;
    for (i, line) in lines.iter().enumerate() {
        imgproc::put_text(
            img,
            line,
            Point::new(8, LINE_H * (i as i32 + 1)),
            imgproc::FONT_HERSHEY_SIMPLEX,
            SCALE,
            Scalar::all(255.0),
            1,
            imgproc::LINE_AA,
            false,
        )?;
    }
    Ok(())
}

/// What the colours mean, along the bottom of the frame.
fn draw_legend(img: &mut Mat) -> opencv::Result<()> {
    const ITEMS: [(&str, (f64, f64, f64)); 8] = [
        ("L end", LEFT_END),
        ("R end", RIGHT_END),
        ("pull", PULL),
        ("hold", HOLD),
        ("LOKI coarse->refined", LOKI),
        ("arm L", ARM_LEFT),
        ("arm R", ARM_RIGHT),
        ("p_c/far", CONTOUR),
    ];
    const SCALE: f64 = 0.35;
    let y = img.rows() - 18;
    darken(img, Rect::new(0, y, img.cols(), 18))?;
    let mut x = 8;
    for (label, c) in ITEMS {
        imgproc::circle(
            img,
            Point::new(x + 4, y + 9),
            4,
            colour(c),
            -1,
            imgproc::LINE_AA,
            0,
        )?;
        imgproc::put_text(
            img,
            label,
            Point::new(x + 12, y + 13),
            imgproc::FONT_HERSHEY_SIMPLEX,
            SCALE,
            Scalar::all(230.0),
            1,
            imgproc::LINE_AA,
            false,
        )?;
        x += 12 + text_width(label, SCALE, 1)? + 12;
    }
    Ok(())
}

fn sheet_letter(index: usize) -> String {
    let mut n = index;
    let mut s = String::new();
    loop {
        s.insert(0, char::from(b'A' + (n % 26) as u8));
        if n < 26 {
            break;
        }
        n = n / 26 - 1;
    }
    s
}

fn tile_caption(index: usize, step: &Step) -> String {
    format!(
        "{}  step {}: {} ({})",
        sheet_letter(index),
        step.step,
        step.command.primitive,
        step.outcome_text()
    )
}

/// One contact-sheet tile: the annotated frame at 320x240 with a one-line caption.
fn tile(image: &Mat, caption: &str, status: Status) -> opencv::Result<Mat> {
    const SCALE: f64 = 0.4;
    let mut t = Mat::default();
    imgproc::resize(
        image,
        &mut t,
        Size::new(TILE_W, TILE_H),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )?;
    let width = TILE_W - 10;
    let lines = fit_lines(wrap(caption, width, SCALE, 1)?, 1, width, SCALE)?;
    darken(&mut t, Rect::new(0, 0, TILE_W, 20))?;
    imgproc::rectangle(
        &mut t,
        Rect::new(0, 18, TILE_W, 2),
        status.colour(),
        -1,
        imgproc::LINE_8,
        0,
    )?;
    if let Some(line) = lines.first() {
        imgproc::put_text(
            &mut t,
            line,
            Point::new(5, 14),
            imgproc::FONT_HERSHEY_SIMPLEX,
            SCALE,
            Scalar::all(255.0),
            1,
            imgproc::LINE_AA,
            false,
        )?;
    }
    Ok(t)
}

/// Tiles in order, `SHEET_COLS` per row (fewer columns when there are fewer tiles), separated
/// by a dark grid line.
fn contact_sheet(tiles: &[Mat]) -> opencv::Result<Mat> {
    let cols = tiles.len().clamp(1, SHEET_COLS);
    let rows = tiles.len().div_ceil(cols).max(1);
    let mut sheet = Mat::new_rows_cols_with_default(
        TILE_H * rows as i32,
        TILE_W * cols as i32,
        core::CV_8UC3,
        Scalar::all(32.0),
    )?;
    for (i, t) in tiles.iter().enumerate() {
        let r = Rect::new(
            TILE_W * (i % cols) as i32,
            TILE_H * (i / cols) as i32,
            TILE_W,
            TILE_H,
        );
        {
            let mut target = Mat::roi_mut(&mut sheet, r)?;
            t.copy_to(&mut target)?;
        }
        imgproc::rectangle(&mut sheet, r, Scalar::all(16.0), 1, imgproc::LINE_8, 0)?;
    }
    Ok(sheet)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::journal::{
        ContourRecord, DensityRecord, Journal, RefinementRecord, StateRecord, TimingsRecord,
    };
    use opencv::core::Vec3b;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("report_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("frames")).unwrap();
        d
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
                arm_s: 10.0 + i as f64,
            })
            .unwrap();
        }
        write_frame(dir, "frames/final.png", 0);
        j.append(&Record::End {
            reason: "untangled (Eq. 4: as dense as I_ref)".into(),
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
        let dir = temp_dir("full");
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
        assert!(md.contains("fault: lost grip"), "{md}");
        assert!(md.contains("figures/episode.png"), "{md}");
        assert!(md.contains("figures/step_002.png"), "{md}");
        assert!(md.contains("None: every record in place"), "{md}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn missing_frames_are_noted_not_fatal() {
        let dir = temp_dir("missing");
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
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn missing_empty_or_corrupt_journal_is_an_error() {
        let dir = temp_dir("nojournal");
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
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn unfinished_journal_reports_what_is_there() {
        let dir = temp_dir("unfinished");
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
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn statistics_and_helpers() {
        assert_eq!(Stats::of(&[]), None);
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.median, s.p90, s.max), (2.5, 4.0, 4.0));
        let ten: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(Stats::of(&ten).unwrap().p90, 9.0);
        assert_eq!(sheet_letter(0), "A");
        assert_eq!(sheet_letter(25), "Z");
        assert_eq!(sheet_letter(26), "AA");
        assert_eq!(utc_text(0.0), "1970-01-01 00:00:00 UTC");
        assert_eq!(ascii("a \u{2014} b \u{3c4}"), "a - b ?");
    }
}
