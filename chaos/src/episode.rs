//! One episode of the campaign: the whole stack started by the launcher in its own namespace,
//! ports and run folder; faults done to its processes as the schedule says, each once the stack
//! is up again after the one before; then what the journal, arm_proc's lines, the safety
//! monitor and the shared memory say about it.

use std::collections::{HashMap, VecDeque};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant};

use journal::{EndKind, OutcomeKind, Record};

use crate::forger::{Forger, ForgerCounts};
use crate::plan::{Fault, FaultKind, LinkFaults, Target};
use crate::proxy::{DatagramProxy, ProxySide};

/// How long a faulted process may take to be ready again before it counts as not restarted.
const RESTART_WAIT: Duration = Duration::from_secs(30);

/// A SIGSTOP lasts this much longer than the target's watchdog interval.
const STOP_BEYOND_WATCHDOG: Duration = Duration::from_millis(700);

/// The prefix of arm_proc's line for each command it hands to its loop.
pub const EXECUTING_PREFIX: &str = "arm_proc: executing command ";

/// The prefix of the planner's line for a command in flight it resumed from the journal.
const PLANNER_RESUMED_PREFIX: &str = "planner: resumed; ";

/// The prefix of the simulated robot's safety monitor summary (as `world` writes it).
const MONITOR_PREFIX: &str = "safety monitor: ";

/// The prefix of arm_proc's account of its robot link at exit (`arm_proc::service`).
pub const LINK_PREFIX: &str = "arm_proc: robot link at exit: ";

#[derive(Debug, Clone)]
pub struct EpisodeSetup {
    pub index: usize,
    /// The episode's folder: config, output, run folder, monitor files.
    pub dir: PathBuf,
    pub bin_dir: PathBuf,
    pub models_dir: PathBuf,
    /// First of the six UDP ports the episode uses.
    pub base_port: u16,
    pub tier: u32,
    pub knot_seed: u64,
    /// The robot link through the faulty proxy.
    pub link: Option<LinkFaults>,
    /// Process faults are done in this episode (a UDP run has none).
    pub process_faults: bool,
    /// A forger sends measured_js to arm_proc's listen addresses while the stack is up.
    pub forger: bool,
    /// The planner is SIGKILLed once, as soon as its journal shows a recovery command sent and
    /// not answered (the link's silence faults the arm; the recovery that follows is hit).
    pub kill_planner_in_recovery: bool,
    pub seed: u64,
    /// The longest an episode may run before the launcher is stopped.
    pub timeout: Duration,
    /// The planner's action cap for the episode (`planner.max_actions`); the shipped one when
    /// unset. A lower cap ends a campaign's episode soon after its faults are done.
    pub max_actions: Option<u32>,
    /// The robot link over ROS 2 CRTK in this DDS domain, not the streamer's UDP.
    pub crtk_domain: Option<u16>,
}

impl EpisodeSetup {
    pub fn namespace(&self) -> String {
        format!("chaos_{}_{}", std::process::id(), self.index)
    }

    fn run_dir(&self) -> PathBuf {
        self.dir.join("run")
    }

    fn monitor_dir(&self) -> PathBuf {
        self.dir.join("monitor")
    }
}

/// One fault done, and what followed.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultRecord {
    pub episode: usize,
    pub target: Target,
    pub kind: FaultKind,
    /// Seconds into the episode (from the launcher's start).
    pub at_s: f64,
    pub pid: i32,
    /// How long the process was stopped (SIGSTOP), seconds.
    pub stopped_s: Option<f64>,
    /// A new instance reported READY=1.
    pub restarted: bool,
    /// The episode ended before a new instance did, with the process still stopped or not yet
    /// restarted: nothing left to restart into.
    pub ended_first: bool,
    /// From the fault to the new instance's READY=1, seconds (a power cut: to the last
    /// process of the new stack's).
    pub ready_after_s: Option<f64>,
    /// What a power cut hit and left (None for the other kinds).
    pub cut: Option<CutAccount>,
}

/// A power cut's account.
#[derive(Debug, Clone, PartialEq)]
pub struct CutAccount {
    /// The primitive in flight (a `PrimitiveKind` name) and its command id.
    pub primitive: String,
    pub command_id: u64,
    /// Seconds from the command's issue to the cut.
    pub into_primitive_s: f64,
    /// Processes SIGKILLed with the launcher.
    pub processes_killed: usize,
    /// iceoryx2 files of the namespace left behind by the cut (the next start removes them).
    pub shm_files_left: usize,
    /// The world started after the cut resumed the cable saved before it (None: not known yet).
    pub world_resumed: Option<bool>,
}

/// What one episode came to.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeResult {
    pub index: usize,
    pub link: Option<LinkFaults>,
    pub faults: Vec<FaultRecord>,
    pub duration_s: f64,
    /// The launcher did not end within the timeout (it was stopped).
    pub timed_out: bool,
    pub launcher_status: Option<i32>,
    /// The journal's End reason, if it has one.
    pub end_reason: Option<String>,
    /// The End record's kind (what the checks go by; the reason is for people).
    pub end_kind: Option<EndKind>,
    /// Journal lines that do not parse, other than the last.
    pub torn_records: u64,
    /// The last line does not parse (a planner killed while writing it).
    pub torn_last_line: bool,
    /// Command ids arm_proc handed to its loop more than once.
    pub executed_twice: u64,
    /// Command ids arm_proc executed that no journal record names.
    pub lost_records: u64,
    pub commands_executed: u64,
    pub arm_faults: u64,
    pub resets: u64,
    /// Recovery commands the arm never answered (the planner waited out its primitive timeout).
    pub recovery_timeouts: u64,
    pub monitor_goals: u64,
    pub monitor_violations: u64,
    /// World instances that left no monitor file (its counts unknown).
    pub monitor_missing: u64,
    pub world_starts: u64,
    /// Of the world's restarts, those that resumed the saved cable (the others generated the
    /// knot afresh).
    pub world_resumed: u64,
    pub shm_clean: bool,
    pub proxy: Option<String>,
    /// What the forger sent and got, in a forger run.
    pub forger: Option<ForgerCounts>,
    /// Datagrams from unknown senders that arm_proc refused, summed over the instances that
    /// said so at exit (none for one killed), and how many instances said it.
    pub refused_unknown: u64,
    pub link_accounts: u64,
    /// Primitives the arm refused without motion (the journal's outcome kinds).
    pub refused_commands: u64,
    /// The End record's actions reached the configured action cap.
    pub ended_at_action_cap: bool,
    /// The episode's last primitive outcome was a refusal: with the cap reached, the planner
    /// spent its actions on a faulted arm (the recovery loop of step 0), where a refusal that
    /// was recovered from is followed by primitives the arm ran.
    pub last_primitive_refused: bool,
    /// Planner kills (scheduled or triggered) done while its journal showed a recovery command
    /// sent and not answered.
    pub planner_kills_in_recovery: u64,
    /// Planners that resumed a command in flight from the journal ("planner: resumed; ...").
    pub planner_resumed: u64,
}

impl EpisodeResult {
    /// The episode ended for want of an arm outcome (the planner waited out its timeout).
    pub fn ended_without_arm_outcome(&self) -> bool {
        self.end_kind == Some(EndKind::NoArmOutcome)
    }

    pub fn needs_operator(&self) -> bool {
        self.end_kind == Some(EndKind::NeedsOperator)
    }
}

/// Why an episode could not be run at all.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot start the launcher {path}: {source}")]
    Launcher {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the datagram proxy: {0}")]
    Proxy(std::io::Error),
}

fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> EpisodeError + '_ {
    move |source| EpisodeError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The episode's configuration: the shipped defaults in its own namespace and ports, the
/// models by absolute path, the knot asked for, and the proxy's addresses when it has one.
pub fn episode_config(setup: &EpisodeSetup) -> String {
    let p = setup.base_port;
    let addr = |port: u16| format!("\"127.0.0.1:{port}\"");
    let mut out = String::new();
    let mut section = String::new();
    for line in stack_config::DEFAULT_TOML.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        if line.starts_with('[') {
            // A table header may carry a comment: `[crtk]   # ...`.
            section = line.split('#').next().unwrap_or("").trim().to_string();
        }
        let replaced = match (section.as_str(), key) {
            ("[ipc]", "namespace") => format!("namespace = \"{}\"", setup.namespace()),
            ("[arm]", "left_listen") => format!("left_listen = {}", addr(p)),
            ("[arm]", "right_listen") => format!("right_listen = {}", addr(p + 1)),
            ("[arm]", "left_streamer") if setup.link.is_some() => {
                format!("left_streamer = {}", addr(p + 2))
            }
            ("[arm]", "right_streamer") if setup.link.is_some() => {
                format!("right_streamer = {}", addr(p + 3))
            }
            ("[world]", "tier") => format!("tier = {}", setup.tier),
            ("[arm]", "backend") if setup.crtk_domain.is_some() => "backend = \"crtk\"".into(),
            ("[crtk]", "domain") if setup.crtk_domain.is_some() => {
                format!("domain = {}", setup.crtk_domain.unwrap_or_default())
            }
            ("[planner]", "max_actions") if setup.max_actions.is_some() => {
                format!("max_actions = {}", setup.max_actions.unwrap_or_default())
            }
            ("[world]", "seed") => format!("seed = {}", setup.knot_seed),
            ("[perception]", "models_dir") => {
                format!("models_dir = {:?}", setup.models_dir.to_string_lossy())
            }
            _ => line.to_string(),
        };
        out.push_str(&replaced);
        out.push('\n');
        if section == "[sim_robot]" && key == "lag_ms" && setup.link.is_some() {
            // The simulated streamers bind ports of their own (the proxy holds the ones arm_proc
            // takes for the streamers) and send to the proxy.
            out.push_str(&format!(
                "left_bind = \"127.0.0.1:0\"\nright_bind = \"127.0.0.1:0\"\n\
                 left_stream_to = {}\nright_stream_to = {}\n",
                addr(p + 4),
                addr(p + 5)
            ));
        }
    }
    out
}

fn proxy_sides(p: u16) -> [ProxySide; 2] {
    let a = |port: u16| std::net::SocketAddr::from(([127, 0, 0, 1], port));
    [0, 1].map(|i| ProxySide {
        arm_facing: a(p + 2 + i),
        robot_facing: a(p + 4 + i),
        arm_listen: a(p + i),
    })
}

/// arm_proc's listen addresses in an episode (`episode_config`: the first two ports).
fn arm_listen(p: u16) -> [std::net::SocketAddr; 2] {
    [p, p + 1].map(|port| std::net::SocketAddr::from(([127, 0, 0, 1], port)))
}

/// Where each process stands, from the launcher's lines.
#[derive(Default)]
struct Processes {
    pid: HashMap<Target, i32>,
    /// The pid that last reported READY=1, and when.
    ready: HashMap<Target, (i32, Instant)>,
    planner_exited: bool,
}

impl Processes {
    fn read(&mut self, line: &str, at: Instant) {
        let Some(rest) = line.strip_prefix("launcher: ") else {
            return;
        };
        for verb in ["started ", "restarted "] {
            if let Some(r) = rest.strip_prefix(verb)
                && let Some((name, pid)) = name_and_pid(r)
                && let Some(t) = Target::from_binary(name)
            {
                self.pid.insert(t, pid);
            }
        }
        if let Some((name, pid)) = name_and_pid(rest)
            && rest.contains(" ready (pid ")
            && let Some(t) = Target::from_binary(name)
        {
            self.ready.insert(t, (pid, at));
        }
        if rest.starts_with("planner_proc (pid ") && rest.contains("exited with status 0") {
            self.planner_exited = true;
        }
    }

    /// Every process of the set runs and its current instance is ready.
    fn all_up(&self) -> bool {
        self.not_ready().is_empty()
    }

    /// The processes of the set whose current instance has not reported ready.
    fn not_ready(&self) -> Vec<&'static str> {
        Target::ALL
            .iter()
            .filter(|t| !matches!((self.pid.get(t), self.ready.get(t)), (Some(p), Some((r, _))) if p == r))
            .map(|t| t.binary())
            .collect()
    }
}

/// What a timed-out episode was doing: the processes not (or no longer) ready, and the
/// stack's last lines. The episode's folder is often a temporary one, gone when it is read.
fn say_why_still_running(index: usize, procs: &Processes, lines: &[String], say: &dyn Fn(&str)) {
    let not_ready = procs.not_ready();
    if !not_ready.is_empty() {
        say(&format!(
            "episode {index}: not ready: {}",
            not_ready.join(", ")
        ));
    }
    say(&format!("episode {index}: the stack's last lines:"));
    for line in &lines[lines.len().saturating_sub(LAST_LINES_SHOWN)..] {
        say(&format!("  {line}"));
    }
}

/// How many of a timed-out episode's last lines are shown.
const LAST_LINES_SHOWN: usize = 25;

/// "name (pid N)..." -> (name, N).
fn name_and_pid(text: &str) -> Option<(&str, i32)> {
    let (name, rest) = text.split_once(" (pid ")?;
    let name = name.split_whitespace().next()?;
    let pid = rest.split(')').next()?.parse().ok()?;
    Some((name, pid))
}

fn watchdog_of(target: Target) -> Duration {
    process_graph::by_binary(target.binary())
        .map_or(Duration::from_secs(5), |p| p.watchdog.interval)
}

/// What the episode loop is waiting for.
enum Phase {
    /// The stack to be up (all ready) before the next fault is scheduled.
    WaitingUp,
    /// The next fault's moment.
    Scheduled { at: Instant, fault: Fault },
    /// A stopped process's SIGCONT.
    Stopped { until: Instant, record: usize },
    /// The faulted process's replacement.
    Restarting { record: usize, since: Instant },
    /// A power cut is due now: the loop cuts the host and starts the launcher again.
    CutPower { record: usize },
}

fn send_signal(pid: i32, signal: i32) {
    // SAFETY: kill(2) on a process the launcher started for this episode.
    unsafe {
        libc::kill(pid, signal);
    }
}

/// Runs one episode, taking faults from the front of `faults` while it lasts; a fault not
/// done (the episode ended first) stays at the front for the next episode.
pub fn run_episode(
    setup: &EpisodeSetup,
    faults: &mut VecDeque<Fault>,
    say: &dyn Fn(&str),
) -> Result<EpisodeResult, EpisodeError> {
    let dir = &setup.dir;
    std::fs::create_dir_all(setup.run_dir()).map_err(io_at(dir))?;
    std::fs::create_dir_all(setup.monitor_dir()).map_err(io_at(dir))?;
    let config_path = dir.join("stack.toml");
    std::fs::write(&config_path, episode_config(setup)).map_err(io_at(&config_path))?;
    let proxy = match setup.link {
        Some(link) => Some(
            DatagramProxy::start(proxy_sides(setup.base_port), link, setup.seed)
                .map_err(EpisodeError::Proxy)?,
        ),
        None => None,
    };
    let run_dir = setup.run_dir();
    let mut child = start_launcher(setup, &config_path)?;
    // Every launcher of the episode (one more after each power cut) writes into this channel.
    let (line_tx, lines) = channel();
    read_lines(&mut child, &line_tx);
    let output_path = dir.join("output.log");
    let mut output = std::fs::File::create(&output_path).map_err(io_at(&output_path))?;

    let start = Instant::now();
    let mut result = EpisodeResult {
        index: setup.index,
        link: setup.link,
        ..Default::default()
    };
    let mut all_lines = vec![];
    let mut procs = Processes::default();
    let mut phase = Phase::WaitingUp;
    let mut link_timed = false;
    let mut forger: Option<Forger> = None;
    let status = loop {
        match lines.recv_timeout(Duration::from_millis(20)) {
            Ok((at, line)) => {
                let _ = writeln!(
                    output,
                    "{:9.3} {line}",
                    at.duration_since(start).as_secs_f64()
                );
                procs.read(&line, at);
                all_lines.push(line);
                continue; // drain what is there before acting on it
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {}
        }
        if let Ok(Some(status)) = child.try_wait() {
            break Some(status);
        }
        let now = Instant::now();
        if now.duration_since(start) > setup.timeout {
            say(&format!(
                "episode {}: still running after {:.0} s: stopping the launcher",
                setup.index,
                setup.timeout.as_secs_f64()
            ));
            say_why_still_running(setup.index, &procs, &all_lines, say);
            result.timed_out = true;
            send_signal(child.id() as i32, libc::SIGTERM);
            break wait_or_kill(&mut child, Duration::from_secs(40));
        }
        if !link_timed && procs.all_up() {
            link_timed = true;
            if let Some(p) = &proxy {
                p.set_origin(start.elapsed());
            }
            if setup.forger {
                forger = Some(Forger::start(arm_listen(setup.base_port)).map_err(io_at(dir))?);
            }
        }
        // Stopped while arm_proc still runs, so that it has counted every forged datagram.
        if procs.planner_exited
            && let Some(f) = forger.take()
        {
            result.forger = Some(f.stop());
        }
        if procs.planner_exited {
            continue;
        }
        if setup.kill_planner_in_recovery {
            phase = match phase {
                Phase::WaitingUp => {
                    kill_planner_if_in_recovery(setup, &procs, &mut result, start, now, say)
                }
                // Its restart is followed like a scheduled fault's; no other fault is taken.
                other => {
                    let mut none = VecDeque::new();
                    step(
                        other,
                        &procs,
                        &mut none,
                        &mut result,
                        (start, now),
                        &run_dir,
                        say,
                    )
                }
            };
            continue;
        }
        if !setup.process_faults {
            continue;
        }
        phase = step(
            phase,
            &procs,
            faults,
            &mut result,
            (start, now),
            &run_dir,
            say,
        );
        if let Phase::CutPower { record } = phase {
            cut_power_and_boot(setup, &mut child, &mut result.faults[record], say)?;
            child = start_launcher(setup, &config_path)?;
            read_lines(&mut child, &line_tx);
            procs = Processes::default();
            phase = Phase::Restarting {
                record,
                since: Instant::now(),
            };
        }
    };
    // What is still in the pipes after the exit.
    while let Ok((at, line)) = lines.recv_timeout(Duration::from_millis(200)) {
        let _ = writeln!(
            output,
            "{:9.3} {line}",
            at.duration_since(start).as_secs_f64()
        );
        all_lines.push(line);
    }
    // A fault under way when the episode ended is given back only if it was never done.
    match phase {
        Phase::Scheduled { fault, .. } => faults.push_front(fault),
        Phase::Stopped { record, .. }
        | Phase::Restarting { record, .. }
        | Phase::CutPower { record } => {
            result.faults[record].ended_first = true;
        }
        Phase::WaitingUp => {}
    }
    if let Some(f) = forger {
        result.forger = Some(f.stop());
    }
    result.duration_s = start.elapsed().as_secs_f64();
    result.launcher_status = status.and_then(|s| s.code());
    result.proxy = proxy.as_ref().map(|p| p.counters.describe());
    drop(proxy);
    measure(setup, &all_lines, &mut result);
    Ok(result)
}

/// The journal's last record is a recovery command sent and not yet answered.
fn recovery_in_flight(run_dir: &Path) -> bool {
    let (records, _, _) = read_journal(&run_dir.join("journal.jsonl"));
    matches!(records.last(), Some(Record::RecoverySent { .. }))
}

/// In a recovery-kill run: SIGKILLs the planner (once) while a recovery command is in flight,
/// then follows its restart like any fault's.
fn kill_planner_if_in_recovery(
    setup: &EpisodeSetup,
    procs: &Processes,
    result: &mut EpisodeResult,
    start: Instant,
    now: Instant,
    say: &dyn Fn(&str),
) -> Phase {
    let done = result.faults.iter().any(|f| f.target == Target::Planner);
    let Some(&pid) = procs.pid.get(&Target::Planner) else {
        return Phase::WaitingUp;
    };
    if done || !procs.all_up() || !recovery_in_flight(&setup.run_dir()) {
        return Phase::WaitingUp;
    }
    send_signal(pid, libc::SIGKILL);
    let at_s = now.duration_since(start).as_secs_f64();
    say(&format!(
        "episode {}: SIGKILL planner_proc (pid {pid}) at {at_s:.1} s, during a recovery command",
        result.index
    ));
    result.planner_kills_in_recovery += 1;
    result.faults.push(FaultRecord {
        episode: result.index,
        target: Target::Planner,
        kind: FaultKind::Kill,
        at_s,
        pid,
        stopped_s: None,
        restarted: false,
        ended_first: false,
        ready_after_s: None,
        cut: None,
    });
    Phase::Restarting {
        record: result.faults.len() - 1,
        since: now,
    }
}

/// One turn of the fault loop: schedule, do, and follow the next fault.
fn step(
    phase: Phase,
    procs: &Processes,
    faults: &mut VecDeque<Fault>,
    result: &mut EpisodeResult,
    (start, now): (Instant, Instant),
    run_dir: &Path,
    say: &dyn Fn(&str),
) -> Phase {
    match phase {
        Phase::WaitingUp if procs.all_up() => {
            match take_next_within_start_limit(faults, &result.faults, now, start) {
                Some(fault) => Phase::Scheduled {
                    at: now + Duration::from_secs_f64(fault.delay_s),
                    fault,
                },
                None => Phase::WaitingUp,
            }
        }
        Phase::Scheduled { at, fault } if now >= at && fault.kind == FaultKind::PowerCut => {
            cut_once_a_primitive_is_in_flight(fault, result, (start, now), run_dir)
        }
        Phase::Scheduled { at, fault } if now >= at => {
            let Some(&pid) = procs.pid.get(&fault.target) else {
                faults.push_front(fault);
                return Phase::WaitingUp;
            };
            if fault.target == Target::Planner {
                result.planner_kills_in_recovery += recovery_in_flight(run_dir) as u64;
            }
            let signal = match fault.kind {
                // (A power cut is the arm above's.)
                FaultKind::Kill | FaultKind::PowerCut => libc::SIGKILL,
                FaultKind::Stop => libc::SIGSTOP,
            };
            send_signal(pid, signal);
            say(&format!(
                "episode {}: {} {} (pid {pid}) at {:.1} s",
                result.index,
                fault.kind.name(),
                fault.target.binary(),
                now.duration_since(start).as_secs_f64()
            ));
            result.faults.push(FaultRecord {
                episode: result.index,
                target: fault.target,
                kind: fault.kind,
                at_s: now.duration_since(start).as_secs_f64(),
                pid,
                stopped_s: None,
                restarted: false,
                ended_first: false,
                ready_after_s: None,
                cut: None,
            });
            let record = result.faults.len() - 1;
            match fault.kind {
                FaultKind::Kill | FaultKind::PowerCut => Phase::Restarting { record, since: now },
                FaultKind::Stop => Phase::Stopped {
                    until: now + watchdog_of(fault.target) + STOP_BEYOND_WATCHDOG,
                    record,
                },
            }
        }
        Phase::Stopped { until, record } if now >= until => {
            let r = &mut result.faults[record];
            send_signal(r.pid, libc::SIGCONT);
            r.stopped_s = Some(now.duration_since(start).as_secs_f64() - r.at_s);
            let since = start + Duration::from_secs_f64(r.at_s);
            Phase::Restarting { record, since }
        }
        Phase::Restarting { record, since }
            if result.faults[record].kind == FaultKind::PowerCut =>
        {
            let r = &mut result.faults[record];
            if procs.all_up() {
                let last_ready = procs.ready.values().map(|&(_, at)| at).max();
                r.restarted = true;
                r.ready_after_s =
                    last_ready.map(|at| at.saturating_duration_since(since).as_secs_f64());
                if let Some(cut) = &mut r.cut {
                    cut.world_resumed = Some(last_world_start_resumed(run_dir));
                }
                Phase::WaitingUp
            } else if now.duration_since(since) > RESTART_WAIT {
                say(&format!(
                    "episode {}: the stack not up again {:.0} s after the power cut (not ready: {})",
                    r.episode,
                    RESTART_WAIT.as_secs_f64(),
                    procs.not_ready().join(", ")
                ));
                Phase::WaitingUp
            } else {
                Phase::Restarting { record, since }
            }
        }
        Phase::Restarting { record, since } => {
            let r = &mut result.faults[record];
            match procs.ready.get(&r.target) {
                Some(&(pid, at)) if pid != r.pid && at >= since => {
                    r.restarted = true;
                    r.ready_after_s = Some(at.duration_since(since).as_secs_f64());
                    Phase::WaitingUp
                }
                _ if now.duration_since(since) > RESTART_WAIT => {
                    say(&format!(
                        "episode {}: {} not ready again {:.0} s after its {}",
                        r.episode,
                        r.target.binary(),
                        RESTART_WAIT.as_secs_f64(),
                        r.kind.name()
                    ));
                    Phase::WaitingUp
                }
                _ => Phase::Restarting { record, since },
            }
        }
        other => other,
    }
}

/// A due power cut waits for a primitive in flight (the journal's last record its Sent) for
/// the fault's time into it, then is recorded and handed to the loop, which holds the launcher.
fn cut_once_a_primitive_is_in_flight(
    fault: Fault,
    result: &mut EpisodeResult,
    (start, now): (Instant, Instant),
    run_dir: &Path,
) -> Phase {
    let (records, _, _) = read_journal(&run_dir.join("journal.jsonl"));
    let Some(Record::Sent { command, .. }) = records.last() else {
        return Phase::Scheduled { at: now, fault };
    };
    let in_flight_s = monotonic_ns().saturating_sub(command.issued_ns) as f64 * 1e-9;
    if in_flight_s < fault.into_primitive_s {
        return Phase::Scheduled { at: now, fault };
    }
    result.faults.push(FaultRecord {
        episode: result.index,
        target: fault.target,
        kind: fault.kind,
        at_s: now.duration_since(start).as_secs_f64(),
        pid: 0,
        stopped_s: None,
        restarted: false,
        ended_first: false,
        ready_after_s: None,
        cut: Some(CutAccount {
            primitive: command.primitive.clone(),
            command_id: command.command_id,
            into_primitive_s: in_flight_s,
            processes_killed: 0,
            shm_files_left: 0,
            world_resumed: None,
        }),
    });
    Phase::CutPower {
        record: result.faults.len() - 1,
    }
}

/// CLOCK_MONOTONIC, ns: the clock of the journal's `issued_ns`.
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The robot PC loses power: its launcher and every process under it SIGKILLed at once, the
/// launcher reaped, and what the cut left in shared memory counted. The caller boots the
/// host again (a new launcher on the same configuration and run folder).
fn cut_power_and_boot(
    setup: &EpisodeSetup,
    launcher: &mut Child,
    record: &mut FaultRecord,
    say: &dyn Fn(&str),
) -> Result<(), EpisodeError> {
    let pid = launcher.id() as i32;
    let killed = kill_host(pid);
    let _ = launcher.wait();
    let left = shm_leftovers(&setup.namespace()).len();
    record.pid = pid;
    if let Some(cut) = &mut record.cut {
        cut.processes_killed = killed;
        cut.shm_files_left = left;
        say(&format!(
            "episode {}: power cut at {:.1} s, {:.2} s into {} (command {}): launcher (pid {pid}) and {killed} processes SIGKILLed, {left} iceoryx2 files left; booting",
            record.episode, record.at_s, cut.into_primitive_s, cut.primitive, cut.command_id
        ));
    }
    Ok(())
}

/// SIGKILLs the launcher `root` and every process under it, as near at once as signals allow:
/// the launcher stopped first, so that it starts nothing while its children die. Returns how
/// many processes under it were killed.
fn kill_host(root: i32) -> usize {
    send_signal(root, libc::SIGSTOP);
    let under = descendants(root, &parents());
    for &pid in &under {
        send_signal(pid, libc::SIGKILL);
    }
    send_signal(root, libc::SIGKILL);
    under.len()
}

/// Every process's parent, from /proc/<pid>/stat.
fn parents() -> HashMap<i32, i32> {
    let mut map = HashMap::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return map;
    };
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<i32>().ok()) else {
            continue;
        };
        if let Some(ppid) = std::fs::read_to_string(e.path().join("stat"))
            .ok()
            .and_then(|stat| parent_in_stat(&stat))
        {
            map.insert(pid, ppid);
        }
    }
    map
}

/// The parent pid in a /proc/<pid>/stat line: `pid (comm) state ppid ...`, where comm may hold
/// spaces and parentheses (hence the last ')').
fn parent_in_stat(stat: &str) -> Option<i32> {
    let (_, rest) = stat.rsplit_once(')')?;
    rest.split_whitespace().nth(1)?.parse().ok()
}

/// The processes under `root` (children, theirs, ...), by the parent map.
fn descendants(root: i32, parents: &HashMap<i32, i32>) -> Vec<i32> {
    let mut found = vec![];
    let mut frontier = vec![root];
    while let Some(p) = frontier.pop() {
        for (&child, _) in parents.iter().filter(|&(_, &pp)| pp == p) {
            found.push(child);
            frontier.push(child);
        }
    }
    found.sort_unstable();
    found
}

/// The world's start log's last line says it resumed the cable saved before it.
fn last_world_start_resumed(run_dir: &Path) -> bool {
    std::fs::read_to_string(run_dir.join("world_starts.txt"))
        .unwrap_or_default()
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .is_some_and(|l| l.contains(": resumed "))
}

/// Takes the first fault of the queue whose target can take it within the start limit
/// (`process_graph::RESTART`: 5 starts in 60 s, the first included): a fifth failure of one
/// process within 60 s makes the launcher give up and stop the stack, as systemd leaves the
/// unit failed, which is that limit working, not a fault survived. A fault that would pass it
/// waits (for this episode's window to move on, or for the next episode's fresh launcher).
fn take_next_within_start_limit(
    faults: &mut VecDeque<Fault>,
    done: &[FaultRecord],
    now: Instant,
    start: Instant,
) -> Option<Fault> {
    let window = process_graph::RESTART.start_limit_interval.as_secs_f64();
    let allowed = process_graph::RESTART.start_limit_burst as usize - 1;
    let at_s = now.duration_since(start).as_secs_f64();
    let recent = |t: Target| {
        done.iter()
            .filter(|f| f.target == t && at_s - f.at_s < window)
            .count()
    };
    let index = faults.iter().position(|f| recent(f.target) < allowed)?;
    faults.remove(index)
}

/// The episode's launcher on its configuration and run folder (the same after a power cut).
fn start_launcher(setup: &EpisodeSetup, config_path: &Path) -> Result<Child, EpisodeError> {
    let launcher = setup.bin_dir.join("launcher");
    let run_dir = setup.run_dir();
    Command::new(&launcher)
        .arg("--config")
        .arg(config_path)
        .arg("--bin-dir")
        .arg(&setup.bin_dir)
        .arg("--")
        .arg("--run-dir")
        .arg(&run_dir)
        .env("UNTANGLE_GROUND_TRUTH", run_dir.join("ground_truth.txt"))
        .env("UNTANGLE_WORLD_STARTS", run_dir.join("world_starts.txt"))
        .env("UNTANGLE_WORLD_STATE", run_dir.join("world_state.txt"))
        .env("UNTANGLE_SAFETY_MONITOR_DIR", setup.monitor_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| EpisodeError::Launcher {
            path: launcher,
            source,
        })
}

/// The launcher's stdout and stderr, line by line with the time each was read, into `tx`.
fn read_lines(child: &mut Child, tx: &Sender<(Instant, String)>) {
    let out = child
        .stdout
        .take()
        .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>);
    let err = child
        .stderr
        .take()
        .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>);
    for stream in [out, err].into_iter().flatten() {
        let tx = tx.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines() {
                let Ok(line) = line else { break };
                if tx.send((Instant::now(), line)).is_err() {
                    break;
                }
            }
        });
    }
}

fn wait_or_kill(child: &mut Child, grace: Duration) -> Option<std::process::ExitStatus> {
    let end = Instant::now() + grace;
    while Instant::now() < end {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    child.wait().ok()
}

/// A primitive the arm refused without motion (the journal's outcome kinds).
fn is_refusal(rec: &Record) -> bool {
    matches!(
        rec,
        Record::Outcome {
            outcome_kind: Some(OutcomeKind::Rejected | OutcomeKind::RejectedArmFaulted),
            ..
        }
    )
}

/// The journal's last primitive outcome is a refusal (recovery commands are not primitives).
pub fn last_primitive_refused(records: &[Record]) -> bool {
    records
        .iter()
        .rev()
        .find(|rec| matches!(rec, Record::Outcome { .. }))
        .is_some_and(is_refusal)
}

/// Fills in what the journal, arm_proc's lines, the monitor files and the shared memory say.
fn measure(setup: &EpisodeSetup, lines: &[String], r: &mut EpisodeResult) {
    let run_dir = setup.run_dir();
    let (records, torn, torn_last) = read_journal(&run_dir.join("journal.jsonl"));
    r.torn_records = torn;
    r.torn_last_line = torn_last;
    (r.end_reason, r.end_kind) = records
        .iter()
        .rev()
        .find_map(|rec| match rec {
            Record::End {
                reason, end_kind, ..
            } => Some((Some(reason.clone()), *end_kind)),
            _ => None,
        })
        .unwrap_or_default();
    let cap = setup.max_actions.unwrap_or_else(|| {
        stack_config::StackConfig::defaults().map_or(u32::MAX, |c| c.planner.max_actions)
    });
    r.ended_at_action_cap = records
        .iter()
        .any(|rec| matches!(rec, Record::End { actions, .. } if *actions >= cap));
    r.refused_commands = records.iter().filter(|rec| is_refusal(rec)).count() as u64;
    r.last_primitive_refused = last_primitive_refused(&records);
    let mut journaled = std::collections::HashSet::new();
    let mut recovery_kind = HashMap::new();
    for rec in &records {
        match rec {
            Record::Sent { command, .. } => {
                journaled.insert(command.command_id);
            }
            Record::RecoverySent {
                command_id,
                primitive,
                ..
            } => {
                journaled.insert(*command_id);
                recovery_kind.insert(*command_id, primitive.clone());
            }
            Record::Outcome {
                outcome_kind: Some(OutcomeKind::Fault),
                ..
            } => r.arm_faults += 1,
            Record::RecoveryOutcome {
                command_id,
                outcome_kind,
                ..
            } => {
                if *outcome_kind == Some(OutcomeKind::Fault) {
                    r.arm_faults += 1;
                }
                if *outcome_kind == Some(OutcomeKind::Timeout) {
                    r.recovery_timeouts += 1;
                }
                if *outcome_kind == Some(OutcomeKind::Done)
                    && recovery_kind.get(command_id).map(String::as_str) == Some("ResetFault")
                {
                    r.resets += 1;
                }
            }
            _ => {}
        }
    }
    let mut executed: HashMap<u64, u32> = HashMap::new();
    for id in lines.iter().filter_map(|l| executed_id(l)) {
        *executed.entry(id).or_default() += 1;
    }
    r.commands_executed = executed.len() as u64;
    r.planner_resumed = lines
        .iter()
        .filter(|l| l.starts_with(PLANNER_RESUMED_PREFIX))
        .count() as u64;
    r.executed_twice = executed.values().filter(|&&n| n > 1).count() as u64;
    r.lost_records = executed.keys().filter(|id| !journaled.contains(id)).count() as u64;

    for account in lines.iter().filter_map(|l| l.strip_prefix(LINK_PREFIX)) {
        let counts: serde_json::Value = serde_json::from_str(account).unwrap_or_default();
        r.refused_unknown += counts["from_unknown"].as_u64().unwrap_or(0);
        r.link_accounts += 1;
    }

    let starts = std::fs::read_to_string(run_dir.join("world_starts.txt")).unwrap_or_default();
    r.world_starts = starts.lines().filter(|l| !l.trim().is_empty()).count() as u64;
    // The world's start log says "resumed the cable" where a restart kept it (world/main.rs).
    r.world_resumed = starts.lines().filter(|l| l.contains(": resumed ")).count() as u64;
    let (goals, violations, files) = read_monitor(&setup.monitor_dir());
    r.monitor_goals = goals;
    r.monitor_violations = violations;
    r.monitor_missing = r.world_starts.saturating_sub(files);

    let said_clean = lines
        .iter()
        .any(|l| l.starts_with("launcher: shared memory clean"));
    let leftovers = shm_leftovers(&setup.namespace());
    r.shm_clean = said_clean && leftovers.is_empty() && r.launcher_status == Some(0);
    // Whatever the verdict, the next episodes start from a clean machine.
    let _ = bus_cleanup(&setup.namespace());
}

/// The id in arm_proc's "executing command N (...)" line.
pub fn executed_id(line: &str) -> Option<u64> {
    line.strip_prefix(EXECUTING_PREFIX)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The journal's records, the lines that do not parse other than the last, and whether the
/// last does not.
pub fn read_journal(path: &Path) -> (Vec<Record>, u64, bool) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return (vec![], 0, false);
    };
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut records = vec![];
    let (mut torn, mut torn_last) = (0, false);
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str::<Record>(line) {
            Ok(r) => records.push(r),
            Err(_) if i + 1 == lines.len() => torn_last = true,
            Err(_) => torn += 1,
        }
    }
    (records, torn, torn_last)
}

/// The safety monitor's findings that the worlds of a campaign in `work` logged, each with its
/// episode's folder: `ep003: ... safety violation: PSM1 step joint 2: ...`.
pub fn violation_lines(work: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(work) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
    dirs.sort();
    let mut lines = Vec::new();
    for dir in dirs {
        let Ok(log) = std::fs::read_to_string(dir.join("output.log")) else {
            continue;
        };
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned());
        for line in log.lines().filter(|l| l.contains("safety violation:")) {
            lines.push(format!("{}: {line}", name.as_deref().unwrap_or("?")));
        }
    }
    lines
}

/// The monitor files of every world instance: goals, violations, and how many files.
fn read_monitor(dir: &Path) -> (u64, u64, u64) {
    let (mut goals, mut violations, mut files) = (0, 0, 0);
    let Ok(entries) = std::fs::read_dir(dir) else {
        return (0, 0, 0);
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.extension().and_then(|x| x.to_str()) != Some("json") {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let Some(json) = text.trim().strip_prefix(MONITOR_PREFIX) else {
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(json) else {
            continue;
        };
        files += 1;
        goals += v["goals"].as_u64().unwrap_or(0);
        violations += v["violations"].as_u64().unwrap_or(0);
    }
    (goals, violations, files)
}

/// Files of the namespace left in iceoryx2's folders.
fn shm_leftovers(namespace: &str) -> Vec<PathBuf> {
    let mut left = vec![];
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        let Ok(entries) = walk(Path::new(dir)) else {
            continue;
        };
        // The node-counter segment stays by design (see `bus::ipc::remove_namespace`).
        left.extend(entries.into_iter().filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.starts_with(namespace) && !name.ends_with("global_mgmt")
        }));
    }
    left
}

fn walk(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = vec![];
    for e in std::fs::read_dir(dir)?.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p).unwrap_or_default());
        } else {
            out.push(p);
        }
    }
    Ok(out)
}

fn bus_cleanup(namespace: &str) -> Result<(), bus::ipc::NamespaceCleanupError> {
    bus::ipc::remove_namespace(namespace)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(link: bool) -> EpisodeSetup {
        EpisodeSetup {
            index: 3,
            dir: PathBuf::from("/tmp/x"),
            bin_dir: PathBuf::from("/tmp/bin"),
            forger: false,
            kill_planner_in_recovery: false,
            models_dir: PathBuf::from("/repo/models"),
            base_port: 41000,
            tier: 2,
            knot_seed: 9,
            link: link.then(LinkFaults::default),
            process_faults: true,
            seed: 1,
            timeout: Duration::from_secs(60),
            max_actions: None,
            crtk_domain: None,
        }
    }

    fn outcome(command_id: u64, kind: OutcomeKind) -> Record {
        Record::Outcome {
            step: command_id as u32,
            command_id,
            outcome: format!("{kind:?}"),
            outcome_kind: Some(kind),
            arm_s: 1.0,
            state: None,
            decision_ms: None,
        }
    }

    #[test]
    fn a_refusal_followed_by_a_primitive_the_arm_ran_is_not_the_last_word() {
        let recovery = Record::RecoveryOutcome {
            command_id: 3,
            outcome: "done".into(),
            outcome_kind: Some(OutcomeKind::Done),
        };
        let looped = [
            outcome(1, OutcomeKind::Done),
            outcome(2, OutcomeKind::RejectedArmFaulted),
            recovery.clone(),
        ];
        assert!(
            last_primitive_refused(&looped),
            "a recovery is not a primitive"
        );
        let recovered = [
            outcome(1, OutcomeKind::RejectedArmFaulted),
            recovery,
            outcome(4, OutcomeKind::Done),
        ];
        assert!(!last_primitive_refused(&recovered));
        assert!(!last_primitive_refused(&[]));
    }

    #[test]
    fn the_episode_config_is_valid_and_routes_the_link_through_the_proxy() {
        let plain = stack_config::StackConfig::from_toml_str(&episode_config(&setup(false)))
            .expect("a valid configuration");
        assert_eq!(plain.world.tier, 2);
        let shipped = stack_config::StackConfig::defaults().expect("the shipped config");
        assert_eq!(plain.planner.max_actions, shipped.planner.max_actions);
        let capped = EpisodeSetup {
            max_actions: Some(3),
            ..setup(false)
        };
        let capped = stack_config::StackConfig::from_toml_str(&episode_config(&capped))
            .expect("a valid configuration");
        assert_eq!(capped.planner.max_actions, 3);
        let over_crtk = EpisodeSetup {
            crtk_domain: Some(93),
            ..setup(false)
        };
        let over_crtk = stack_config::StackConfig::from_toml_str(&episode_config(&over_crtk))
            .expect("a valid configuration");
        assert_eq!(over_crtk.arm.backend, stack_config::ArmBackend::Crtk);
        assert_eq!(over_crtk.crtk.domain, 93);
        assert_eq!(plain.arm.backend, stack_config::ArmBackend::Socket);
        assert_eq!(plain.world.seed, 9);
        assert!(plain.ipc.namespace.starts_with("chaos_"));
        assert_eq!(plain.arm.left_listen.port(), 41000);
        assert_eq!(
            plain.sim_robot.stream_to[0].port(),
            41000,
            "straight to arm_proc"
        );

        let proxied = stack_config::StackConfig::from_toml_str(&episode_config(&setup(true)))
            .expect("a valid configuration");
        let sides = proxy_sides(41000);
        assert_eq!(proxied.arm.streamers[0].bind_address(), sides[0].arm_facing);
        assert_eq!(proxied.sim_robot.stream_to[1], sides[1].robot_facing);
        assert_eq!(proxied.sim_robot.bind[0].port(), 0, "not the proxy's port");
        assert_eq!(sides[1].arm_listen, proxied.arm.right_listen);
    }

    #[test]
    fn a_fault_that_would_pass_the_start_limit_waits_its_turn() {
        let fault = |target| Fault {
            target,
            kind: FaultKind::Kill,
            delay_s: 1.0,
            into_primitive_s: 0.0,
        };
        let done = |at_s| FaultRecord {
            episode: 0,
            target: Target::Arm,
            kind: FaultKind::Kill,
            at_s,
            pid: 1,
            stopped_s: None,
            restarted: true,
            ended_first: false,
            ready_after_s: Some(0.2),
            cut: None,
        };
        let start = Instant::now();
        let now = start + Duration::from_secs(50);
        // Four arm_proc failures in the last 60 s: a fifth would make the launcher give up.
        let four = [5.0, 10.0, 20.0, 40.0].map(done);
        let mut queue: VecDeque<_> = [fault(Target::Arm), fault(Target::World)].into();
        let next = take_next_within_start_limit(&mut queue, &four, now, start);
        assert_eq!(next.map(|f| f.target), Some(Target::World));
        assert_eq!(queue.len(), 1, "the arm's fault stays queued");
        assert_eq!(
            take_next_within_start_limit(&mut queue, &four, now, start),
            None
        );
        // Once the first of them is more than 60 s old, its turn comes.
        let later = start + Duration::from_secs(66);
        let next = take_next_within_start_limit(&mut queue, &four, later, start);
        assert_eq!(next.map(|f| f.target), Some(Target::Arm));
    }

    #[test]
    fn launcher_lines_tell_pids_readiness_and_the_end() {
        let mut p = Processes::default();
        let t = Instant::now();
        for b in Target::ALL.map(Target::binary) {
            p.read(&format!("launcher: started {b} (pid 10)"), t);
            assert!(!p.all_up());
            p.read(
                &format!("launcher: {b} ready (pid 10) 0.5 s after start"),
                t,
            );
        }
        assert!(p.all_up());
        p.read("launcher: restarted arm_proc (pid 11)", t);
        assert!(!p.all_up(), "the new arm_proc is not ready yet");
        assert_eq!(p.not_ready(), ["arm_proc"]);
        p.read("launcher: arm_proc ready (pid 11) 0.6 s after start", t);
        assert!(p.all_up());
        assert_eq!(p.pid[&Target::Arm], 11);
        p.read(
            "launcher: planner_proc (pid 10) exited with status 0 after 20.0 s",
            t,
        );
        assert!(p.planner_exited);
        assert_eq!(
            executed_id("arm_proc: executing command 12 (Home)"),
            Some(12)
        );
        assert_eq!(executed_id("arm_proc: command 12 refused"), None);
    }

    #[test]
    fn the_parent_is_read_past_a_command_name_with_spaces_and_parentheses() {
        assert_eq!(
            parent_in_stat("4242 (a b) (c)) S 17 4242 4242 0 -1"),
            Some(17)
        );
        assert_eq!(parent_in_stat("4242 (x"), None);
        let parents: HashMap<i32, i32> = [(2, 1), (3, 2), (4, 3), (5, 1), (6, 2)].into();
        assert_eq!(descendants(2, &parents), [3, 4, 6]);
        assert_eq!(descendants(4, &parents), Vec::<i32>::new());
    }

    /// Whether a process is gone: no /proc entry, or a zombie no one reaped.
    fn dead(pid: i32) -> bool {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).map_or(true, |stat| {
            stat.rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().next().map(|s| s == "Z"))
                .unwrap_or(true)
        })
    }

    #[test]
    fn a_power_cut_kills_the_host_and_every_process_under_it() {
        // A "launcher" whose children have children of their own, in process groups of their
        // own as the launcher's are: a process-group kill would miss them.
        let mut host = Command::new("sh")
            .arg("-c")
            .arg("setsid sh -c 'sleep 60 & exec sleep 61' & setsid sleep 60 & wait")
            .spawn()
            .expect("sh");
        let root = host.id() as i32;
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut under = vec![];
        while Instant::now() < deadline {
            under = descendants(root, &parents());
            // The two setsid children and the sleep under the first: sleeps all (the inner sh
            // execs its sleep), none of which ends when another is killed.
            if under.len() >= 3 {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_eq!(under.len(), 3, "{under:?}");
        assert_eq!(kill_host(root), 3);
        let status = host.wait().expect("reaped");
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(libc::SIGKILL));
        let deadline = Instant::now() + Duration::from_secs(5);
        while !under.iter().all(|&p| dead(p)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(under.iter().all(|&p| dead(p)), "{under:?} outlived the cut");
    }

    #[test]
    fn journal_lines_that_do_not_parse_are_counted_apart_from_a_torn_last_one() {
        let dir = test_support::temp_dir("chaos_journal");
        let path = dir.path().join("journal.jsonl");
        let end = r#"{"kind":"end","reason":"x","actions":1,"node_deletions":0,"recoveries":0,"ground_truth":null,"frame_png":null}"#;
        std::fs::write(
            &path,
            format!("{end}\n{{\"kind\":\"bad\"}}\n{end}\n{{\"kind\":"),
        )
        .unwrap();
        let (records, torn, torn_last) = read_journal(&path);
        assert_eq!((records.len(), torn, torn_last), (2, 1, true));
    }
}
