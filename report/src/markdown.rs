//! The report's text: `report.md` from the rebuilt episode (outcome, counts, the step table,
//! the latency section of [`crate::latency`], each step's details, figure links and notes).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use journal::ArmRecord;
use time::OffsetDateTime;
use time::format_description::BorrowedFormatItem;
use time::macros::format_description;

use crate::episode::{Episode, Frame, is_holding, move_len};

impl Episode {
    pub(crate) fn markdown(&self) -> String {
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
                self.write_ground_truth(md)?;
                writeln!(
                    md,
                    "- **Counts (planner's):** actions {}, Node Deletions {}, recoveries {}",
                    end.actions, end.node_deletions, end.recoveries
                )?;
            }
            None => {
                writeln!(md, "- **Result:** not finished (no end record)")?;
                self.write_ground_truth(md)?;
            }
        }
        let mut kinds = BTreeMap::<&str, usize>::new();
        let mut outcomes = BTreeMap::<String, usize>::new();
        for s in &self.steps {
            *kinds.entry(s.command.primitive.as_str()).or_default() += 1;
            let o = match &s.outcome {
                Some((_, Some(kind), _)) => kind.name().to_string(),
                Some((_, None, _)) => "of no kind (a journal before outcome kinds)".into(),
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
            .filter(|s| journal::is_recovery_primitive(&s.command.primitive))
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
                    Some((.., arm_s)) => format!("{arm_s:.1}"),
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

        self.write_recovery(md)?;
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

    /// The simulator's verdict when the world wrote one (the one a person judges the episode
    /// by), else what the end record holds.
    fn write_ground_truth(&self, md: &mut String) -> std::fmt::Result {
        if self.world_starts.len() > 1 {
            // Each restart says how its cable came: resumed from the state the world before it
            // kept (the tools let go), or generated afresh (the planner's state then belongs to
            // a cable that no longer exists).
            writeln!(
                md,
                "- **The simulated world restarted {} times:** {}",
                self.world_starts.len() - 1,
                self.world_starts[1..].join("; ")
            )?;
        }
        match (&self.simulator_ground_truth, &self.end) {
            (Some(truth), _) => writeln!(md, "- **Ground truth (simulator):** {truth}"),
            (None, Some(end)) => writeln!(
                md,
                "- **Ground truth:** {}",
                end.ground_truth
                    .as_deref()
                    .unwrap_or("not recorded (robot run)")
            ),
            (None, None) => Ok(()),
        }
    }

    /// Every command sent to clear a fault: the journal holds them as it holds the steps, so a
    /// gap in the command ids is never the only trace of them.
    fn write_recovery(&self, md: &mut String) -> std::fmt::Result {
        if self.recovery.is_empty() {
            return Ok(());
        }
        writeln!(
            md,
            "## Recovery commands
"
        )?;
        writeln!(md, "| command | primitive | attempt | outcome |")?;
        writeln!(md, "|---|---|---|---|")?;
        for r in &self.recovery {
            writeln!(
                md,
                "| {} | {} | {} | {} |",
                r.command_id,
                r.primitive,
                r.attempt,
                r.outcome.as_deref().unwrap_or("no outcome journaled")
            )?;
        }
        writeln!(md)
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

/// A stage time cell; "-" for a stage that did not run (0 ms) or a time that is not one.
fn ms(v: f64) -> String {
    if v.is_finite() && v > 0.0 {
        format!("{v:.1}")
    } else {
        "-".into()
    }
}

/// A markdown table cell: no pipes or line breaks.
pub(crate) fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

pub(crate) fn join_counts(it: impl Iterator<Item = (String, usize)>) -> String {
    let parts: Vec<String> = it.map(|(k, n)| format!("{k} {n}")).collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(", ")
    }
}

/// "YYYY-MM-DD HH:MM:SS UTC" for Unix seconds, whole seconds (the fraction dropped).
fn utc_text(unix_s: f64) -> String {
    const FORMAT: &[BorrowedFormatItem<'static>] =
        format_description!("[year]-[month]-[day] [hour]:[minute]:[second] UTC");
    let unknown = || format!("at an unknown time ({unix_s} s)");
    // A journal's start time is never before 1970: a negative one is as unknown as a NaN.
    if !unix_s.is_finite() || unix_s < 0.0 {
        return unknown();
    }
    OffsetDateTime::from_unix_timestamp(unix_s.floor() as i64)
        .ok()
        .and_then(|t| t.format(FORMAT).ok())
        .unwrap_or_else(unknown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_text_whole_seconds_or_unknown() {
        assert_eq!(utc_text(0.0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc_text(1_700_000_000.9), "2023-11-14 22:13:20 UTC");
        assert_eq!(utc_text(-1.0), "at an unknown time (-1 s)");
        assert_eq!(utc_text(f64::NAN), "at an unknown time (NaN s)");
        assert!(utc_text(1e300).starts_with("at an unknown time"));
    }
}
