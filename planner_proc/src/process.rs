//! The planner process: one episode through the real perception and arm processes, journaled
//! in the run folder. The report is drawn from that folder afterwards by the `report` binary,
//! so the planner links no drawing code.

use std::path::Path;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use journal::Record;
use stack_config::{Mode, StackConfig};

use crate::arm_link::{ArmLink, ArmWait};
use crate::commander::Commander;
use crate::episode::{EpisodeEnd, EpisodeSettings, run_episode, workspace_from};
use crate::live::{LiveExecutor, LivePerceiver};

/// Longest one primitive may run before the planner calls it a timeout: a minute at the
/// dVRK's full pace (a Node Deletion takes about 10 s), 1/speed_scale as long where arm_proc
/// slows every trajectory by `arm.speed_scale`.
fn primitive_timeout(speed_scale: f64) -> Duration {
    Duration::from_secs_f64(60.0 / speed_scale.clamp(0.05, 1.0))
}

/// Runs (or resumes) the episode of `run_dir`; Ok(true) when it has ended, whatever its outcome.
pub fn run(config: &StackConfig, run_dir: &Path) -> Result<bool, String> {
    let journal_path = run_dir.join("journal.jsonl");
    let records = journal::read(&journal_path).map_err(|e| e.to_string())?;
    let episode_id = records
        .iter()
        .find_map(|r| match r {
            Record::Start { episode_id, .. } => Some(*episode_id),
            _ => None,
        })
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(1)
        });
    if !records.is_empty() {
        tracing::info!(
            "resuming episode {episode_id} from {} ({} records)",
            journal_path.display(),
            records.len()
        );
    }

    let node = IpcNode::new("planner_proc", StreamSettings::from_config(&config.ipc))
        .map_err(|e| e.to_string())?;
    let mut perceiver = LivePerceiver::open(&node).map_err(|e| e.to_string())?;
    let arm = ArmLink::open(&node, episode_id).map_err(|e| e.to_string())?;
    let arm_dry_run = wait_until_the_arm_is_ready(&node, &arm)?;
    refuse_a_dry_run_the_arm_does_not_share(config.dry_run, arm_dry_run)?;
    if config.dry_run {
        tracing::warn!(
            "dry run: every command is planned and journaled, and arm_proc answers it without motion"
        );
    }
    crate::notify::ready();
    // From here on the journal carries the episode through any end of this process (a resumed
    // planner continues it): SIGTERM ends it at once instead of at the episode's end.
    platform::shutdown::let_termination_end_the_process();
    let timeout = primitive_timeout(config.arm.speed_scale);
    let heartbeat = crate::notify::start_watchdog(timeout + Duration::from_secs(30));
    perceiver.heartbeat = Some(heartbeat.clone());
    let mut executor = LiveExecutor::new(arm, timeout);
    executor.heartbeat = Some(heartbeat);
    let settings = EpisodeSettings {
        episode_id,
        policy: config.planner.policy,
        workspace: workspace_from(config),
        run_dir: Some(run_dir.to_path_buf()),
        scenario: scenario(config),
        verbose: true,
        frame_wait: Duration::from_secs(2),
        // Perception may be (re)starting: keep asking for about a minute.
        max_perception_failures: 20,
        no_cable_frames: config.planner.no_cable_frames,
    };
    let commander = Commander::new(config);
    let summary = run_episode(&settings, &commander, &mut perceiver, &mut executor)
        .map_err(|e| e.to_string())?;
    tracing::info!(
        "episode {episode_id} over: {} after {} actions ({} Node Deletions, {} recoveries)",
        summary.end.describe(),
        summary.actions,
        summary.node_deletions,
        summary.recoveries
    );
    Ok(is_over(&summary.end))
}

/// Waits for arm_proc to command both arms. While arm_proc is up and hears nothing from the
/// robot the planner waits as long as it takes, saying so (its log, and `systemctl status`):
/// the robot is what is missing, and restarting the planner would not bring it. Without any
/// arm_proc for a minute it fails, and is restarted.
/// Returns whether arm_proc is in a dry run.
fn wait_until_the_arm_is_ready(node: &IpcNode, arm: &ArmLink) -> Result<bool, String> {
    const NO_ARM_PROC: Duration = Duration::from_secs(60);
    const SAY_AGAIN: Duration = Duration::from_secs(10);
    // A starting arm_proc hears its robot within a second or so: not worth a line before.
    const SAY_FIRST: Duration = Duration::from_secs(2);
    let started = Instant::now();
    let mut heard = started;
    let mut said: Option<(ArmWait, Instant)> = None;
    loop {
        let wait = arm
            .wait_for_arm_ready(Duration::from_secs(1))
            .map_err(|e| e.to_string())?;
        match wait {
            ArmWait::Ready { dry_run } => return Ok(dry_run),
            ArmWait::Faulted { dry_run, .. } => {
                if let Some(line) = wait.describe() {
                    tracing::warn!("{line}");
                    let _ = platform::sd_notify::status(&line);
                }
                return Ok(dry_run);
            }
            _ => {}
        }
        if node.termination_requested() {
            return Err("termination requested before the arm was ready".into());
        }
        if matches!(wait, ArmWait::Up { .. }) {
            heard = Instant::now();
            // The unit's start timeout would otherwise restart a planner that waits rightly.
            let _ = platform::sd_notify::extend_start_timeout(Duration::from_secs(15));
        } else if heard.elapsed() > NO_ARM_PROC {
            return Err("no arm_proc heard from in 60 s".into());
        }
        let due = started.elapsed() >= SAY_FIRST
            && said.is_none_or(|(w, at)| w != wait || at.elapsed() >= SAY_AGAIN);
        if let (true, Some(line)) = (due, wait.describe()) {
            tracing::warn!("{line}");
            let _ = platform::sd_notify::status(&line);
            said = Some((wait, Instant::now()));
        }
    }
}

/// What the journal's Start record says the episode is.
fn scenario(config: &StackConfig) -> String {
    let world = match config.mode {
        Mode::Sim => format!(
            "simulation, tier {} seed {}",
            config.world.tier, config.world.seed
        ),
        _ => String::new(),
    };
    match (config.dry_run, world.is_empty()) {
        (false, _) => world,
        (true, true) => "dry run: commands planned and answered, none executed".into(),
        (true, false) => format!("dry run: commands planned and answered, none executed; {world}"),
    }
}

/// The planner and arm_proc must agree on a dry run. A dry planner beside an arm_proc that
/// executes would move the robot in a run its operator meant to watch only; a planner that
/// means to untangle beside a dry arm_proc would journal motions that never happened.
fn refuse_a_dry_run_the_arm_does_not_share(planner: bool, arm: bool) -> Result<(), String> {
    match (planner, arm) {
        (true, false) => Err(
            "a dry run here, but arm_proc executes commands (its configuration has no dry run): nothing sent".into(),
        ),
        (false, true) => Err(
            "arm_proc is in a dry run, but this planner is not (planner.dry_run, --dry-run): nothing sent".into(),
        ),
        _ => Ok(()),
    }
}

/// Whether `end` closes the episode, whatever its outcome (`run`'s Ok(true): the process
/// exits with success). Every end the driver returns does; a journal it cannot read or write
/// comes back as an error instead.
fn is_over(end: &EpisodeEnd) -> bool {
    match end {
        EpisodeEnd::Algorithm(_)
        | EpisodeEnd::ArmFailed(_)
        | EpisodeEnd::NeedsOperator(_)
        | EpisodeEnd::PerceptionFailed(_)
        | EpisodeEnd::NoCableInView(_)
        | EpisodeEnd::AlreadyEnded => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dry_run_goes_ahead_only_when_planner_and_arm_agree() {
        assert!(refuse_a_dry_run_the_arm_does_not_share(false, false).is_ok());
        assert!(refuse_a_dry_run_the_arm_does_not_share(true, true).is_ok());
        let moving = refuse_a_dry_run_the_arm_does_not_share(true, false).unwrap_err();
        assert!(moving.contains("arm_proc executes commands"), "{moving}");
        let dry_arm = refuse_a_dry_run_the_arm_does_not_share(false, true).unwrap_err();
        assert!(dry_arm.contains("arm_proc is in a dry run"), "{dry_arm}");
    }

    #[test]
    fn the_journal_says_a_dry_run_is_one() {
        let mut config = StackConfig::defaults().unwrap();
        assert_eq!(scenario(&config), "simulation, tier 1 seed 1");
        config.dry_run = true;
        assert!(
            scenario(&config).starts_with("dry run: "),
            "{}",
            scenario(&config)
        );
    }
}
