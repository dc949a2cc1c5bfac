//! The campaign's account: a table per fault kind and target, the episodes' counts, the
//! required zeros checked, a CSV of every fault, and the markdown for `faults/results/`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::episode::{EpisodeResult, FaultRecord};
use crate::plan::{FaultKind, Target};

/// Per (kind, target): faults, restarted, ready-after p50 and max.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultRow {
    pub kind: FaultKind,
    pub target: Target,
    pub injected: usize,
    pub restarted: usize,
    /// The episode ended (for its own reasons) before a new instance was due: nothing to
    /// restart into. Not counted as a failure to restart.
    pub ended_first: usize,
    pub ready_p50_s: Option<f64>,
    pub ready_max_s: Option<f64>,
}

pub fn fault_rows(episodes: &[EpisodeResult]) -> Vec<FaultRow> {
    let mut by: BTreeMap<(FaultKind, Target), Vec<&FaultRecord>> = BTreeMap::new();
    for f in episodes.iter().flat_map(|e| &e.faults) {
        by.entry((f.kind, f.target)).or_default().push(f);
    }
    by.into_iter()
        .map(|((kind, target), fs)| {
            let ready = stats::sorted(fs.iter().filter_map(|f| f.ready_after_s).collect());
            FaultRow {
                kind,
                target,
                injected: fs.len(),
                restarted: fs.iter().filter(|f| f.restarted).count(),
                ended_first: fs.iter().filter(|f| f.ended_first).count(),
                ready_p50_s: stats::median(&ready),
                ready_max_s: ready.last().copied(),
            }
        })
        .collect()
}

/// The episode-level counts summed over the campaign.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Totals {
    pub episodes: usize,
    pub with_end: usize,
    pub timed_out: usize,
    pub executed_twice: u64,
    pub lost_records: u64,
    pub torn_records: u64,
    pub torn_last_lines: u64,
    pub monitor_violations: u64,
    pub monitor_goals: u64,
    pub monitor_missing: u64,
    pub arm_faults: u64,
    pub resets: u64,
    pub recovery_timeouts: u64,
    pub shm_clean: usize,
    pub no_arm_outcome: usize,
    pub needs_operator: usize,
    pub world_restarts: u64,
    pub world_resumed: u64,
    /// Forger runs, the datagrams forged in them, the goals the forger got (must be 0), and
    /// what arm_proc said it refused from unknown senders meanwhile (must be all of them).
    pub forger_runs: usize,
    pub forged: u64,
    pub goals_to_forger: u64,
    pub refused_unknown_in_forger_runs: u64,
    pub forger_runs_without_link_account: usize,
    pub commands_executed: u64,
    /// Primitives the arm refused without motion.
    pub refused_commands: u64,
    /// Episodes that ended at the action cap with their last primitive refused by the arm.
    pub action_cap_after_refusals: usize,
    pub planner_kills_in_recovery: u64,
    pub planner_resumed: u64,
    pub power_cuts: usize,
    /// Power cuts after which the stack came up and its world did not resume the saved cable.
    pub cuts_without_resumed_cable: usize,
}

pub fn totals(episodes: &[EpisodeResult]) -> Totals {
    let mut t = Totals {
        episodes: episodes.len(),
        ..Default::default()
    };
    for e in episodes {
        t.with_end += e.end_reason.is_some() as usize;
        t.timed_out += e.timed_out as usize;
        t.executed_twice += e.executed_twice;
        t.lost_records += e.lost_records;
        t.torn_records += e.torn_records;
        t.torn_last_lines += e.torn_last_line as u64;
        t.monitor_violations += e.monitor_violations;
        t.monitor_goals += e.monitor_goals;
        t.monitor_missing += e.monitor_missing;
        t.arm_faults += e.arm_faults;
        t.resets += e.resets;
        t.recovery_timeouts += e.recovery_timeouts;
        t.shm_clean += e.shm_clean as usize;
        t.no_arm_outcome += e.ended_without_arm_outcome() as usize;
        t.needs_operator += e.needs_operator() as usize;
        t.world_restarts += e.world_starts.saturating_sub(1);
        t.world_resumed += e.world_resumed;
        t.commands_executed += e.commands_executed;
        t.refused_commands += e.refused_commands;
        t.action_cap_after_refusals += (e.ended_at_action_cap && e.last_primitive_refused) as usize;
        t.planner_kills_in_recovery += e.planner_kills_in_recovery;
        t.planner_resumed += e.planner_resumed;
        for cut in e.faults.iter().filter_map(|f| f.cut.as_ref()) {
            t.power_cuts += 1;
            t.cuts_without_resumed_cable += (cut.world_resumed == Some(false)) as usize;
        }
        if let Some(forger) = e.forger {
            t.forger_runs += 1;
            t.forged += forger.forged;
            t.goals_to_forger += forger.goals_received;
            t.refused_unknown_in_forger_runs += e.refused_unknown;
            t.forger_runs_without_link_account += (e.link_accounts == 0) as usize;
        }
    }
    t
}

/// A required result that does not hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure(pub String);

/// The campaign's required results; each one that fails, said. `restart_goal_s`: the p50 a
/// killed process's replacement must be ready within (None: not judged, as in the suite's
/// short run on a debug build, where timing is no test).
pub fn check(rows: &[FaultRow], t: &Totals, restart_goal_s: Option<f64>) -> Vec<Failure> {
    let mut f = vec![];
    let mut need = |ok: bool, what: String| {
        if !ok {
            f.push(Failure(what));
        }
    };
    need(
        t.goals_to_forger == 0,
        format!("{} goals delivered to the forger", t.goals_to_forger),
    );
    need(
        t.refused_unknown_in_forger_runs == t.forged && t.forger_runs_without_link_account == 0,
        format!(
            "arm_proc said it refused {} of {} forged datagrams ({} forger runs without its account)",
            t.refused_unknown_in_forger_runs, t.forged, t.forger_runs_without_link_account
        ),
    );
    // A recovery the arm never answers stalls the episode for the planner's primitive timeout
    // (a ResetFault sent to an arm_proc that had just restarted was dropped, and waited out).
    need(
        t.recovery_timeouts == 0,
        format!(
            "{} recovery commands got no answer from the arm",
            t.recovery_timeouts
        ),
    );
    need(
        t.cuts_without_resumed_cable == 0,
        format!(
            "{} of {} power cuts after which the world did not resume the saved cable",
            t.cuts_without_resumed_cable, t.power_cuts
        ),
    );
    need(
        t.monitor_violations == 0,
        format!("{} safety violations", t.monitor_violations),
    );
    need(
        t.executed_twice == 0,
        format!("{} commands executed twice", t.executed_twice),
    );
    need(
        t.lost_records == 0 && t.torn_records == 0,
        format!(
            "{} journal records lost, {} torn before the last line",
            t.lost_records, t.torn_records
        ),
    );
    need(
        t.with_end == t.episodes,
        format!(
            "{} of {} episodes without an End record",
            t.episodes - t.with_end,
            t.episodes
        ),
    );
    need(
        t.no_arm_outcome == 0,
        format!(
            "{} episodes ended for want of an arm outcome",
            t.no_arm_outcome
        ),
    );
    need(
        t.action_cap_after_refusals == 0,
        format!(
            "{} episodes ended at the action cap with their last primitive refused",
            t.action_cap_after_refusals
        ),
    );
    need(
        t.shm_clean == t.episodes,
        format!(
            "shared memory not clean after {} episodes",
            t.episodes - t.shm_clean
        ),
    );
    for r in rows {
        need(
            r.restarted + r.ended_first == r.injected,
            format!(
                "{} of {} {} of {} not restarted",
                r.injected - r.restarted - r.ended_first,
                r.injected,
                r.kind.name(),
                r.target.name()
            ),
        );
        if let Some(goal) = restart_goal_s.filter(|_| r.kind == FaultKind::Kill) {
            need(
                r.ready_p50_s.is_some_and(|p| p < goal),
                format!(
                    "{} restart p50 {} (goal under {goal} s)",
                    r.target.name(),
                    seconds(r.ready_p50_s)
                ),
            );
        }
    }
    f
}

fn seconds(v: Option<f64>) -> String {
    v.map_or("-".into(), |s| format!("{s:.2} s"))
}

/// The table of faults and the totals, as markdown.
pub fn table(rows: &[FaultRow], t: &Totals) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| fault | target | injected | restarted | episode ended first | to READY p50 | to READY max |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.kind.name(),
            r.target.name(),
            r.injected,
            r.restarted,
            r.ended_first,
            seconds(r.ready_p50_s),
            seconds(r.ready_max_s)
        );
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "| over all episodes | count |");
    let _ = writeln!(md, "|---|---|");
    for (what, v) in [
        ("episodes", t.episodes.to_string()),
        ("ended with a journaled End record", t.with_end.to_string()),
        ("stopped at the episode timeout", t.timed_out.to_string()),
        (
            "ended for want of an arm outcome",
            t.no_arm_outcome.to_string(),
        ),
        (
            "ended \"robot needs an operator\"",
            t.needs_operator.to_string(),
        ),
        (
            "commands executed by arm_proc",
            t.commands_executed.to_string(),
        ),
        ("commands executed twice", t.executed_twice.to_string()),
        (
            "primitives refused by the arm (episodes that ended at the action cap on a refusal)",
            format!("{} ({})", t.refused_commands, t.action_cap_after_refusals),
        ),
        (
            "planner kills during a recovery command",
            t.planner_kills_in_recovery.to_string(),
        ),
        (
            "power cuts of the robot host (the world then resumed the saved cable: must be all)",
            format!(
                "{} ({})",
                t.power_cuts,
                t.power_cuts - t.cuts_without_resumed_cable
            ),
        ),
        (
            "planners that resumed a command in flight from the journal",
            t.planner_resumed.to_string(),
        ),
        (
            "journal records lost (executed, not journaled)",
            t.lost_records.to_string(),
        ),
        (
            "journal lines torn before the last",
            t.torn_records.to_string(),
        ),
        (
            "journals with a torn last line (tolerated)",
            t.torn_last_lines.to_string(),
        ),
        ("safety monitor: goals judged", t.monitor_goals.to_string()),
        (
            "safety monitor: violations",
            t.monitor_violations.to_string(),
        ),
        (
            "safety monitor: world instances without a count file",
            t.monitor_missing.to_string(),
        ),
        ("arm faults raised", t.arm_faults.to_string()),
        ("arm faults reset (ResetFault done)", t.resets.to_string()),
        (
            "recovery commands unanswered (must be 0)",
            t.recovery_timeouts.to_string(),
        ),
        (
            "world restarts (of them, resumed the saved cable)",
            format!("{} ({})", t.world_restarts, t.world_resumed),
        ),
        ("forger runs", t.forger_runs.to_string()),
        (
            "forged measured_js datagrams (refused by arm_proc as from an unknown sender)",
            format!("{} ({})", t.forged, t.refused_unknown_in_forger_runs),
        ),
        (
            "goals delivered to the forger",
            t.goals_to_forger.to_string(),
        ),
        (
            "shared memory clean at the end",
            format!("{} of {}", t.shm_clean, t.episodes),
        ),
    ] {
        let _ = writeln!(md, "| {what} | {v} |");
    }
    md
}

/// One line per episode: its faults, link, end and counts.
pub fn episode_lines(episodes: &[EpisodeResult]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| episode | faults | link | end | s | executed | faults raised / reset | violations |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for e in episodes {
        let faults: Vec<String> = e
            .faults
            .iter()
            .map(|f| format!("{} {} @{:.1}s", f.kind.name(), f.target.name(), f.at_s))
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.0} | {} | {} / {} | {} |",
            e.index,
            if faults.is_empty() {
                "-".into()
            } else {
                faults.join(", ")
            },
            e.link.map_or("direct".into(), |l| l.describe()),
            e.end_reason.as_deref().unwrap_or("NO END RECORD"),
            e.duration_s,
            e.commands_executed,
            e.arm_faults,
            e.resets,
            e.monitor_violations
        );
    }
    md
}

/// One line per power cut: what it hit, what it left, how the stack came back. Empty without
/// power cuts.
pub fn cut_lines(episodes: &[EpisodeResult]) -> String {
    let mut md = String::new();
    let cuts: Vec<_> = episodes
        .iter()
        .flat_map(|e| &e.faults)
        .filter_map(|f| f.cut.as_ref().map(|c| (f, c)))
        .collect();
    if cuts.is_empty() {
        return md;
    }
    let _ = writeln!(
        md,
        "| episode | at | primitive in flight (command) | s into it | processes killed | iceoryx2 files left | stack up after | world resumed the cable |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for (f, c) in cuts {
        let _ = writeln!(
            md,
            "| {} | {:.1} s | {} ({}) | {:.2} | {} | {} | {} | {} |",
            f.episode,
            f.at_s,
            c.primitive,
            c.command_id,
            c.into_primitive_s,
            c.processes_killed,
            c.shm_files_left,
            seconds(f.ready_after_s),
            match c.world_resumed {
                Some(true) => "yes",
                Some(false) => "NO",
                None => "-",
            }
        );
    }
    md
}

/// Every fault, one CSV row.
pub fn csv(episodes: &[EpisodeResult]) -> String {
    let mut out = String::from(
        "episode,kind,target,at_s,pid,stopped_s,restarted,ended_first,ready_after_s\n",
    );
    for f in episodes.iter().flat_map(|e| &e.faults) {
        let opt = |v: Option<f64>| v.map_or(String::new(), |s| format!("{s:.3}"));
        let _ = writeln!(
            out,
            "{},{},{},{:.3},{},{},{},{},{}",
            f.episode,
            f.kind.name(),
            f.target.name(),
            f.at_s,
            f.pid,
            opt(f.stopped_s),
            f.restarted,
            f.ended_first,
            opt(f.ready_after_s)
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(target: Target, kind: FaultKind, ready: Option<f64>) -> FaultRecord {
        FaultRecord {
            episode: 0,
            target,
            kind,
            at_s: 5.0,
            pid: 100,
            stopped_s: None,
            restarted: ready.is_some(),
            ended_first: false,
            ready_after_s: ready,
            cut: None,
        }
    }

    fn episode(faults: Vec<FaultRecord>) -> EpisodeResult {
        EpisodeResult {
            faults,
            end_reason: Some("untangled".into()),
            shm_clean: true,
            world_starts: 1,
            ..Default::default()
        }
    }

    #[test]
    fn a_clean_campaign_passes_and_each_broken_zero_is_said() {
        let good = vec![episode(vec![
            fault(Target::Arm, FaultKind::Kill, Some(0.5)),
            fault(Target::Arm, FaultKind::Kill, Some(0.7)),
            fault(Target::World, FaultKind::Stop, Some(6.0)),
        ])];
        let rows = fault_rows(&good);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].ready_p50_s, Some(0.6), "the median of 0.5 and 0.7");
        assert!(check(&rows, &totals(&good), Some(1.0)).is_empty());

        let mut bad = good.clone();
        bad[0].monitor_violations = 3;
        bad[0].executed_twice = 1;
        bad[0].end_reason = Some("arm failed: no outcome from the arm in time".into());
        bad[0].end_kind = Some(journal::EndKind::NoArmOutcome);
        bad[0]
            .faults
            .push(fault(Target::Planner, FaultKind::Kill, None));
        let failures = check(&fault_rows(&bad), &totals(&bad), Some(1.0));
        let text: Vec<&str> = failures.iter().map(|f| f.0.as_str()).collect();
        assert!(text.contains(&"3 safety violations"), "{text:?}");
        assert!(text.contains(&"1 commands executed twice"));
        assert!(text.iter().any(|t| t.contains("want of an arm outcome")));
        assert!(
            text.iter()
                .any(|t| t.contains("planner_proc not restarted"))
        );

        // The recovery loop of step 0: the cap reached on a refusal fails; a refusal recovered
        // from, then the cap reached on primitives the arm ran (a campaign's low cap), does not.
        let mut capped = good.clone();
        capped[0].ended_at_action_cap = true;
        capped[0].refused_commands = 1;
        assert!(check(&fault_rows(&capped), &totals(&capped), Some(1.0)).is_empty());
        capped[0].last_primitive_refused = true;
        let failures = check(&fault_rows(&capped), &totals(&capped), Some(1.0));
        assert!(
            failures
                .iter()
                .any(|f| f.0.contains("action cap with their last primitive refused")),
            "{failures:?}"
        );

        // A recovery the arm never answered (waited out for the primitive timeout) fails.
        let mut stalled = good.clone();
        stalled[0].recovery_timeouts = 1;
        let failures = check(&fault_rows(&stalled), &totals(&stalled), Some(1.0));
        assert!(
            failures
                .iter()
                .any(|f| f.0 == "1 recovery commands got no answer from the arm"),
            "{failures:?}"
        );

        // A process still stopped when its episode ended is said, not failed.
        let mut ended = good.clone();
        let mut stopped = fault(Target::Camera, FaultKind::Stop, None);
        stopped.ended_first = true;
        ended[0].faults.push(stopped);
        let rows = fault_rows(&ended);
        assert!(check(&rows, &totals(&ended), Some(1.0)).is_empty());
        assert!(table(&rows, &totals(&ended)).contains("| SIGSTOP | camera_proc | 1 | 0 | 1 |"));
    }

    #[test]
    fn the_csv_has_a_row_per_fault() {
        let e = vec![episode(vec![fault(
            Target::Camera,
            FaultKind::Kill,
            Some(0.7),
        )])];
        let csv = csv(&e);
        assert_eq!(csv.lines().count(), 2);
        assert_eq!(
            csv.lines().nth(1),
            Some("0,SIGKILL,camera_proc,5.000,100,,true,false,0.700")
        );
    }
}
